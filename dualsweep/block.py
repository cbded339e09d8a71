"""Some of a rig's objects, each with its board and host pipeline, stepped together in emulated time.

The unit `dualsweep run` spreads over processes (dualsweep/workers.py). An object's light, board and
host depend on no other object's (each has its own random streams, as each real object is its own USB
device), so a block gives its objects the same bytes and poses in whichever process it runs. What one
step produced comes back as plain data (BlockStep) for the run to score against the truth, in object
order; nothing of the truth goes into the host.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import NamedTuple, Sequence

from emulator import CrossingTimes
from host.link import Chunk, SerialLink
from host.filter import PoseEstimate
from host.pipeline import HostPipeline, PipelineStats, PoseOutput

from .chain import Chain
from .ports import PtyPort
from .rig import Rig


class FrameTimes(NamedTuple):
    """What scoring needs of a frame's trace (firmware_model.board.FrameTrace's names), as a tuple."""

    seq: int
    window_close_ps: int | None
    queued_ps: int
    last_byte_end_ps: int
    delivered_ps: int


def pack_outputs(outputs: list) -> list[tuple]:
    """PoseOutputs as plain tuples of their fields (and their estimates'): unpickling a frozen dataclass
    costs more than scoring it, so a worker sends these and the run rebuilds the same objects."""
    return [(tuple(getattr(o, name) for name in _OUTPUT_FIELDS),
             tuple(getattr(o.estimate, name) for name in _ESTIMATE_FIELDS)) for o in outputs]


def unpack_outputs(packed: list[tuple]) -> list:
    """The PoseOutputs of pack_outputs, field for field (every value as it was, no __init__ checks)."""
    new, put, out = object.__new__, object.__setattr__, []
    for values, estimate in packed:
        est = new(PoseEstimate)
        for name, value in zip(_ESTIMATE_FIELDS, estimate):
            put(est, name, value)
        o = new(PoseOutput)
        for name, value in zip(_OUTPUT_FIELDS, values):
            put(o, name, est if name == "estimate" else value)
        out.append(o)
    return out


_OUTPUT_FIELDS = tuple(f.name for f in dataclasses.fields(PoseOutput))
_ESTIMATE_FIELDS = tuple(f.name for f in dataclasses.fields(PoseEstimate))


@dataclass
class HostChunk:
    """One USB packet at the host and what the host made of it."""

    arrival_ps: int         # emulated arrival time of the packet at the host
    data: bytes | None      # its bytes, when the run asked for them (byte listeners), else None
    host_s: float           # wall seconds the host pipeline took over it
    outputs: list           # host.pipeline.PoseOutput (compact blocks: pack_outputs' tuples)
    times_ps: list[int]     # each output's instant on the emulated clock (its board's tick, through its crystal)


@dataclass
class ObjectStep:
    """What one object's board and host did in one step."""

    index: int                     # the object's index in the rig (its object id)
    frame_trace: list              # firmware_model.board.FrameTrace (or FrameTimes) since the last step (traced boards)
    chunks: list[HostChunk]


@dataclass
class BlockStep:
    """One step of a block: the world's crossings of its objects (ground truth), then each object's step."""

    crossings: CrossingTimes                 # the world's, time-ordered: columns, cheap to send between processes
    objects: list[ObjectStep]
    stats: list[PipelineStats] = field(default_factory=list)   # each object's host counters after the step
    devices: list[tuple[int, ...]] = field(default_factory=list)  # each pipeline's device ids so far
    quiet: bool = False   # every host is quiet (HostPipeline.quiet): it will send its board nothing more


class ObjectBlock:
    """Objects ``object_ids`` of ``rig``: their world, boards and host pipelines, in this process."""

    def __init__(self, rig: Rig, object_ids: Sequence[int] | None = None, *, trace: bool = False,
                 keep_bytes: bool = False, pty: bool = False, compact: bool = False,
                 horizon_ps: int | None = None) -> None:
        """``compact``: frame traces as FrameTimes tuples (a block in a worker process, whose steps are
        pickled), else the boards' own objects. ``horizon_ps``: the run's end, if known (emulator.World)."""
        ids = list(range(len(rig.world.objects)) if object_ids is None else object_ids)
        self.object_ids = ids
        self.trace = trace
        self.keep_bytes = keep_bytes
        self.compact = compact
        self.chain = Chain.for_rig(rig, trace=trace, object_ids=object_ids, horizon_ps=horizon_ps)
        self.world, self.boards = self.chain.world, self.chain.boards
        # The host gets the rig's host section and the object's constellation (what a user tells
        # `dualsweep track`); everything else, the base station's calibration too, only as bytes.
        self.pipelines = [HostPipeline(obj.constellation, rig.host) for obj in self.world.objects]
        # --pty: each board writes into a pseudo-terminal and the host reads it with the SerialLink
        # that serves real boards, so the kernel's tty layer and the host's reader thread are in the loop
        self.ptys = [PtyPort(block=True) for _ in self.boards] if pty else []
        self.links = [SerialLink(p.path).start() for p in self.ptys]
        self.pacer = None    # set by the run when paced (the pty path writes each packet at its time)
        self._mono0_ns = time.monotonic_ns()
        for index, pipeline in enumerate(self.pipelines):  # the emulated boards start in their configured stream
            self._send(index, pipeline.connect(0.0), 0)

    def start_clock(self) -> None:
        """The run starts now: wall time since then is emulated time on the pty path."""
        self._mono0_ns = time.monotonic_ns()

    def step(self, until_ps: int) -> BlockStep:
        """Advance the block to ``until_ps``: boards on their edges, hosts on their bytes, replies sent back."""
        step = self.chain.advance(until_ps)
        objects = []
        for index, (board, pipeline) in enumerate(zip(self.boards, self.pipelines)):
            trace = board.take_frame_trace() if self.trace else []
            if self.compact:
                trace = [FrameTimes(f.seq, f.window_close_ps, f.queued_ps, f.last_byte_end_ps, f.delivered_ps)
                         for f in trace]
            chunks = step.packets[index]
            if self.ptys:
                chunks = self._through_pty(index, chunks, until_ps)
            out = []
            for arrival_ps, data in chunks:
                start = time.perf_counter()
                outputs = pipeline.feed(data, arrival_ps * 1e-12)
                host_s = time.perf_counter() - start
                times = [board.tick_to_ps(int(round(o.estimate.time_s * pipeline.devices[o.object_id].tick_hz)))
                         for o in outputs] if outputs else []
                out.append(HostChunk(arrival_ps, data if self.keep_bytes else None, host_s,
                                     pack_outputs(outputs) if self.compact else outputs, times))
                self._send(index, pipeline.outgoing(), arrival_ps)
            objects.append(ObjectStep(self.object_ids[index], trace, out))
        return BlockStep(step.crossings, objects, [p.stats for p in self.pipelines],
                         [tuple(p.devices) for p in self.pipelines], all(p.quiet for p in self.pipelines))

    def _send(self, index: int, data: bytes, time_ps: int) -> None:
        if not data:
            return
        if self.links:
            self.links[index].write(data)
        else:
            self.chain.write(index, time_ps, data)

    def _through_pty(self, index: int, chunks, until_ps: int) -> list:
        """Write the board's packets into its pty when their time comes; return what the host read, its
        arrival mapped back to emulated time (the run is paced, so wall time since start is emulated time)."""
        pty = self.ptys[index]
        for arrival_ps, data in chunks:
            self.pacer.wait_until(arrival_ps)
            pty.write(data)
        commands = pty.read()
        if commands:
            self.chain.write(index, until_ps, commands)
        mono0 = self._mono0_ns
        return [(max(0, (c.mono_ns - mono0) * 1000), c.data) for c in self.links[index].drain()
                if isinstance(c, Chunk)]

    def close(self) -> None:
        """Release the pseudo-terminals, if any."""
        for link in self.links:
            link.close()
        for pty in self.ptys:
            pty.close()
