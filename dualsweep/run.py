"""The emulated rig end to end: world → firmware model → UART bytes → the host code real boards use.

Each object has its own board and its own host pipeline (as each real tracked object is its own
USB device). The loop advances emulated time in steps; bytes reach the host at the emulated time the
USB bridge delivers them, so latency is reproducible; the host's own processing is measured on the
wall clock and reported apart.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from emulator import CrossingTimes, World
from host.pipeline import HostPipeline, PipelineStats

from .block import ObjectBlock, unpack_outputs
from .chain import steps
from .evaluation import Evaluator, RunSummary
from .pacer import RealTimePacer
from .rig import Rig
from .workers import ProcessBlocks

# Every stage runs event to event, so results do not depend on the loop's step, except that a host command
# reaches its board at the end of the step it was sent in (the board has run to there). So the loop steps
# 20 ms while any host may still send (connecting, waiting for a reply or a DeviceInfo), and 0.2 s once
# every host is quiet: a step has fixed costs in every stage, and caches stay warm through a longer one.
# A host that speaks again inside a long step (a new board on its link) is answered at that step's end.
# Paced runs keep 20 ms: their poses reach the listeners (the live view) a step at a time.
STEP_PS = 20_000_000_000
QUIET_STEP_PS = 200_000_000_000


@dataclass(frozen=True)
class RunOptions:
    """How to run a rig: emulated duration, and whether to pace it or route it through ptys."""

    duration_s: float = 10.0
    realtime: bool = False
    pty: bool = False  # through real pseudo-terminals (paced to the wall clock, as a real link is)
    keep_records: bool = True  # every PoseRecord in evaluator.records; False: memory bounded for any duration


@dataclass
class Progress:
    """What the live line shows while a run goes on."""

    emulated_s: float = 0.0
    duration_s: float = 0.0
    poses: int = 0
    frames_ok: int = 0
    frames_bad: int = 0
    last_error_m: float = float("nan")
    wall_s: float = 0.0
    lag_s: float = float("nan")  # behind the wall clock when paced (nan: not paced)


class RigRun:
    """One run of a rig: builds world, boards and host pipelines, and steps them in emulated time;
    ``workers`` > 1 spreads the objects over that many processes (dualsweep/workers.py), with the same
    results."""

    def __init__(self, rig: Rig, options: RunOptions, workers: int = 1) -> None:
        if workers < 1:
            raise ValueError(f"workers = {workers}: allowed 1 or more")
        if workers > 1 and options.pty:
            raise ValueError("--pty runs every board in this process (each pty is paced to the wall clock "
                             "here): use --workers 1 with --pty")
        self.rig = rig
        self.options = options
        # the latency split needs the Python firmware's frame trace; the ARM image does not report when it
        # queues a frame, so its runs give end-to-end latency without the split
        self._traced = rig.board.firmware == "model"
        self.pacer: RealTimePacer | None = None
        self.listeners: list[Callable[[list], None]] = []  # called with each step's PoseRecords
        self.pose_listeners: list[Callable[[list], None]] = []  # ... with its host PoseOutputs, as `track` writes them
        self.byte_listeners: list[Callable[[int, int, bytes], None]] = []  # (object, arrival ps, bytes)
        self._block: ObjectBlock | None = None
        self._workers: ProcessBlocks | None = None
        self._asked: int | None = None   # the step the workers were asked for ahead, not yet taken
        self._quiet = False              # every host quiet after the last step (BlockStep.quiet)
        # Unpaced, the world may make the light up to the run's end in as few batches as it can (the same
        # light); paced, its batches stay small, as a batch's cost is the step's lag
        horizon = (int(round(options.duration_s * 1e12)) if math.isfinite(options.duration_s)
                   and not (options.realtime or options.pty) else None)
        if workers > 1 and len(rig.world.objects) > 1:
            # every block's bytes come back only if someone listens to them: they are most of a step's data
            self._workers = ProcessBlocks(rig, workers, trace=self._traced, keep_bytes=True, horizon_ps=horizon)
            self.world = World(rig.world, rig.seed)  # the truth, for scoring only: never advanced
        else:
            self._block = ObjectBlock(rig, trace=self._traced, keep_bytes=True, pty=options.pty, horizon_ps=horizon)
            self.world = self._block.world
        self._stats: list = [PipelineStats() for _ in rig.world.objects]
        self._devices: list = [() for _ in rig.world.objects]
        self.evaluator = Evaluator(self.world, len(rig.world.objects), keep_records=options.keep_records)
        self._wall0 = time.perf_counter()
        self.now_ps = 0  # how far the run has got, in emulated picoseconds

    @property
    def block(self) -> ObjectBlock:
        """The objects' boards and host pipelines, when they run in this process (workers = 1)."""
        if self._block is None:
            raise AttributeError("the boards and host pipelines run in worker processes (workers > 1)")
        return self._block

    @property
    def boards(self) -> list:
        """The objects' boards (workers = 1)."""
        return self.block.boards

    @property
    def pipelines(self) -> list:
        """The objects' host pipelines (workers = 1)."""
        return self.block.pipelines

    @property
    def host_stations(self) -> dict:
        """The base stations the host has a pose for ({id: StationPose}): its configuration's, the same for
        every object's pipeline (the live view draws them)."""
        if self._block is not None:
            return self._block.pipelines[0].stations
        return HostPipeline(self.world.objects[0].constellation, self.rig.host).stations

    @property
    def stats(self) -> list:
        """Each object's host counters (host.pipeline.PipelineStats) as of the last step."""
        return self._stats

    @property
    def devices(self) -> list[tuple[int, ...]]:
        """Each object's host pipeline's device ids as of the last step."""
        return self._devices

    def step(self, until_ps: int, ahead_to: int | None = None) -> list:
        """Advance everything to ``until_ps``; returns the scored poses (PoseRecord) produced. ``ahead_to``:
        the run's end, if the steps are unpaced, so workers start on the next step while this one is scored."""
        if self._workers is None:
            blocks = [self._block.step(until_ps)]
        else:
            if self._asked != until_ps:
                self._workers.send(until_ps)
            blocks = self._workers.receive()
            self._asked = None
        self._quiet = all(b.quiet for b in blocks)
        if self._workers is not None and ahead_to is not None and ahead_to > until_ps:
            self._asked = min(until_ps + self.step_ps(), ahead_to)
            self._workers.send(self._asked)
        self.now_ps = until_ps
        evaluator = self.evaluator
        if len(blocks) == 1:
            evaluator.add_crossing_times(blocks[0].crossings)
        else:  # in the order one world gives, (time, object, sensor): each block's are its own objects'
            merged = {f.name: np.concatenate([getattr(b.crossings, f.name) for b in blocks])
                      for f in dataclasses.fields(CrossingTimes)}
            # stable: a block's own ties keep their order
            order = np.lexsort((merged["sensor"], merged["object_id"], merged["time_ps"]))
            evaluator.add_crossing_times(CrossingTimes(**{k: c[order] for k, c in merged.items()}))
        chunks = []    # (arrival ps, object index, HostChunk) of every object
        for block in blocks:
            for obj in block.objects:
                if self._traced:
                    evaluator.add_frame_trace(obj.index, obj.frame_trace)
                chunks += [(chunk.arrival_ps, obj.index, chunk) for chunk in obj.chunks]
        if len(blocks) > 1 or len(blocks[0].objects) > 1:
            # in arrival order across the objects (stable: each object's own order kept), so the running
            # figures are summed in one order whatever the steps' lengths and the workers' split
            chunks.sort(key=lambda item: item[:2])
        produced = []  # PoseRecords
        poses = []     # the host's PoseOutputs
        for arrival_ps, index, chunk in chunks:
            for listener in self.byte_listeners:
                listener(index, arrival_ps, chunk.data)
            outputs = unpack_outputs(chunk.outputs) if self._workers else chunk.outputs
            poses += outputs
            for out, t_ps in zip(outputs, chunk.times_ps):
                produced.append(evaluator.add_pose(out, arrival_ps, chunk.host_s, t_ps))
        for block in blocks:
            first = block.objects[0].index if block.objects else 0
            self._stats[first:first + len(block.stats)] = block.stats
            self._devices[first:first + len(block.devices)] = block.devices
        for listener in self.listeners:
            listener(produced)
        for listener in self.pose_listeners:
            listener(poses)
        return produced

    def step_ps(self) -> int:
        """The next step's length: long once every host is quiet, unless paced (see QUIET_STEP_PS)."""
        return QUIET_STEP_PS if self._quiet and self.pacer is None else STEP_PS

    def write(self, index: int, time_ps: int, data: bytes) -> None:
        """Host-to-board bytes for object ``index``'s board (workers = 1)."""
        self.block.chain.write(index, time_ps, data)

    def close(self) -> None:
        """Stop the worker processes and release the pseudo-terminals, if any."""
        if self._workers is not None:
            self._workers.close()
        if self._block is not None:
            self._block.close()

    def run(self, on_progress: Callable[[Progress], None] | None = None,
            stop: Callable[[], bool] = lambda: False) -> RunSummary:
        """Run for the options' duration (or until ``stop()``), paced to the wall clock if asked; returns the summary."""
        end_ps = int(round(self.options.duration_s * 1e12))
        wall0 = self._wall0 = time.perf_counter()
        if self._workers is not None:
            self._workers.start_clock()
        else:
            self._block.start_clock()
        if self.options.realtime or self.options.pty:
            self.pacer = RealTimePacer(clock=time.perf_counter)
            if self._block is not None:
                self._block.pacer = self.pacer
        progress = Progress(duration_s=self.options.duration_s)
        next_report = 0.0
        for until_ps in steps(self, end_ps, self.step_ps, self.pacer, stop=stop):
            # unpaced, the next step is known (steps' own rule), so workers can start it now
            self.step(until_ps, None if self.pacer else end_ps)
            wall = time.perf_counter() - wall0
            if on_progress and (wall >= next_report or self.now_ps >= end_ps):
                next_report = wall + 0.2
                progress.emulated_s = self.now_ps * 1e-12
                progress.poses = self.evaluator.pose_count
                progress.frames_ok = sum(s.frames_ok for s in self._stats)
                progress.frames_bad = sum(s.frames_bad for s in self._stats)
                progress.last_error_m = self.evaluator.last_error_m
                progress.wall_s = wall
                progress.lag_s = self.pacer.lag_s if self.pacer else float("nan")
                on_progress(progress)
        return self.summary()

    def summary(self) -> RunSummary:
        """The figures of what has run so far."""
        wall = time.perf_counter() - self._wall0
        return self.evaluator.summary(self.now_ps * 1e-12, wall, self.stats, self.devices, self.rig.seed)

    def live_stats(self) -> dict:
        """Figures for the live view's side panel."""
        stats = self._stats
        return {"pose_rate_hz": sum(s.pose_rate_hz for s in stats) / max(1, len(stats)),
                "residual_rad": stats[0].last_residual if stats else float("nan"),
                "frames_ok": sum(s.frames_ok for s in stats), "frames_bad": sum(s.frames_bad for s in stats),
                "position_error_m": self.evaluator.last_error_m,
                "latency_p50_s": float(np.median(self.evaluator.recent_latencies))
                if self.evaluator.recent_latencies else float("nan")}
