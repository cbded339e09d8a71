"""One tracked object's board: crystal, LPC1313, firmware and USB-serial bridge, as one object.

Comparator edges in (emulated picoseconds), bytes with their arrival time at the host out; optionally
(evaluation only) a trace of when each frame passed each stage on the way.

With ``[board] firmware = "model"`` the chip and firmware run in one of two engines that give the same
bytes, times, frame trace and handler cycles: the native one (firmware_model/native: chip.py's event
model in C around the C firmware core, one C call per advance) or the pure-Python Chip + Firmware.
``Board(..., native=None)`` (the default) takes the native engine when its extension was built and the
environment variable DUALSWEEP_PURE_PYTHON is not "1"; ``native=True`` requires it, ``native=False``
runs Python (whose ``board.firmware`` and ``board.chip`` are the full Python objects; the native
board's are read-only views of the counters and registers).
"""
from __future__ import annotations

import dataclasses
import os
from collections import deque
from dataclasses import dataclass
from fractions import Fraction
from operator import le
from typing import Sequence

import numpy as np

from .bridge import UsbBridge
from .chip import MAX_SENSORS, Chip
from .config import BoardConfig
from .crystal import Crystal
from .firmware import Firmware
from .firmware_params import FirmwareParams
from .native.board_engine import BoardEngine, ChipView, FirmwareView, available as native_available
from .sync_spec import build_sync_spec

STREAM_BOARD = 41  # this stage's random stream number (docs/architecture.md, "Units and time")
# NVIC priorities the C firmware compiles in (firmware/hw/hw.h), as [board] keys
IMAGE_PRIORITIES = {"timer_irq_priority": 1, "gpio_irq_priority": 1, "uart_irq_priority": 3}
HOST_BUFFER_BYTES = 128  # the bridge's host-to-UART buffer (the FT232R's 128-byte transmit buffer)
PURE_PYTHON_ENV = "DUALSWEEP_PURE_PYTHON"  # "1": never the native engine


def use_native(config: BoardConfig, native: bool | None) -> bool:
    """Whether a Board runs the native engine: ``native`` if given (True needs the model firmware and the
    built extension), else when both are there and DUALSWEEP_PURE_PYTHON is not "1"."""
    if native is None:
        return config.firmware == "model" and native_available() and os.environ.get(PURE_PYTHON_ENV) != "1"
    if native and config.firmware != "model":
        raise ValueError(f"Board(native=True) runs the model firmware; [board] firmware = {config.firmware!r} "
                         f"runs the ARM image (use native=None or False)")
    if native and not native_available():
        raise ValueError("Board(native=True): the native board engine is not built (python "
                         "`python setup.py build_ext --inplace`, or pip install with a C compiler); use native=None")
    return bool(native)


@dataclass(frozen=True)
class FrameTrace:
    """When one frame the firmware sent passed each stage, in emulated ps (docs/firmware.md, "Frame trace")."""

    seq: int
    type: int                    # protocol.MessageType
    window_close_ps: int | None  # Sweep: the end of its sweep window (the MR1 match); Crossing (1.2): the capture
                                 # of its pulse's falling edge (its rise with NO_FALL); None for other types
    queued_ps: int               # the frame entered the TX ring (end of the main-loop pass that built it)
    first_byte_start_ps: int     # start bit of its first byte on the UART line
    last_byte_end_ps: int        # stop bit of its last byte on the UART line
    delivered_ps: int            # the USB packet holding its last byte reached the host


_FRAME_FIELDS = tuple(f.name for f in dataclasses.fields(FrameTrace))


def _frame_trace(values: tuple) -> FrameTrace:
    """FrameTrace(*values) without the frozen __init__'s setattr per field (one is made per frame sent)."""
    trace = object.__new__(FrameTrace)
    trace.__dict__.update(zip(_FRAME_FIELDS, values))
    return trace


class Board:
    """The LPC1313 board of one tracked object, run event to event in exact PCLK cycles."""

    def __init__(self, config: BoardConfig, *, sensor_count: int, device_id: int, seed: int,
                 nominal_rotor_hz: float, trace: bool = False, native: bool | None = None) -> None:
        if not 1 <= sensor_count <= MAX_SENSORS:
            raise ValueError(f"sensor_count = {sensor_count}: the board takes 1..{MAX_SENSORS} sensors "
                             f"(4 timer captures + 12 GPIO pins)")
        if not 0 <= device_id <= 0xFFFF:
            raise ValueError(f"device_id = {device_id}: must fit the frame header's u16")
        if not nominal_rotor_hz > 0:
            raise ValueError(f"nominal_rotor_hz = {nominal_rotor_hz}: must be positive")
        self.config = config
        self.sensor_count = sensor_count
        self.device_id = device_id
        rng = np.random.default_rng([seed, STREAM_BOARD, device_id])
        error_ppm = float(rng.uniform(-config.crystal_ppm, config.crystal_ppm)) if config.crystal_ppm else 0.0
        phase = float(rng.uniform(0, 2 * np.pi))
        jitter_seed = int(rng.integers(1, 2**32))
        self.crystal = Crystal(config.pclk_hz, error_ppm, config.drift_ppm, config.drift_period_s, phase)
        tick_hz = config.pclk_hz // (config.prescaler + 1)
        period_ticks, rotor_rate_mhz = round(tick_hz / nominal_rotor_hz), round(nominal_rotor_hz * 1000)
        self.engine: BoardEngine | None = None  # the native chip and firmware, when they run
        if use_native(config, native):
            self.engine = BoardEngine(config, FirmwareParams.for_board(
                config, sensor_count=sensor_count, device_id=device_id, period_ticks=period_ticks,
                rotor_rate_mhz=rotor_rate_mhz), jitter_seed, trace, self.crystal)
            self.firmware = FirmwareView(self.engine, sensor_count)
            self.chip = ChipView(self.engine)
        elif config.firmware == "model":
            self.firmware = Firmware(config, sensor_count=sensor_count, device_id=device_id,
                                     period_ticks=period_ticks, rotor_rate_mhz=rotor_rate_mhz,
                                     spec=build_sync_spec(tick_hz))
            self.chip = Chip(config, self.firmware, jitter_seed)
        else:
            if trace:
                raise ValueError("Board(trace=True) needs [board] firmware = 'model': the ARM image does not "
                                 "report when it queues a frame, so there is no frame trace to take")
            self.firmware = None
            self.chip = _arm_chip(config, FirmwareParams.for_board(
                config, sensor_count=sensor_count, device_id=device_id, period_ticks=period_ticks,
                rotor_rate_mhz=rotor_rate_mhz))
        # the Python path's USB bridge (the native engine has its own)
        self.bridge = UsbBridge(config.usb_latency_timer_ms, config.usb_packet_bytes) if self.engine is None else None
        self._host_byte_ps = Fraction(10 * 10**12, config.baud)  # the bridge sends at the requested rate
        self._host_line_free = Fraction(0)
        self.now_ps = 0
        # frame trace: records waiting for their bytes on the line or at the host, and finished ones
        self._open: deque[list] = deque()
        self._done: list[FrameTrace] | None = None
        self._line_bytes = self._host_bytes = 0
        if trace:
            self._done = []
            if self.engine is None:
                self.firmware.trace = []

    @property
    def crystal_ppm(self) -> float:
        """This board's static crystal error in ppm (evaluation only)."""
        return self.crystal.error_ppm

    def crystal_hz(self, time_ps: int) -> int:
        """The crystal's actual PCLK frequency at ``time_ps`` (evaluation only)."""
        return self.crystal.frequency_hz(time_ps)

    def tick_to_ps(self, tick: int) -> int:
        """Emulated time of master tick ``tick`` (the 64-bit timeline of sync_tick; evaluation only)."""
        return self.crystal.edge_ps(self.chip.start[0] + tick * self.chip.pr1)

    @property
    def handler_cycles(self) -> int:
        """PCLK cycles the CPU has spent in interrupt handlers (entry and exit included)."""
        return self.chip.handler_cycles

    def advance(self, until_ps: int, edges: Sequence) -> list[tuple[int, bytes]]:
        """Run the board to ``until_ps`` on this object's edges in [previous until, until_ps), time-ordered;
        return the USB packets (arrival ps at the host, data) that reach the host before until_ps."""
        return self.advance_columns(until_ps, [e.time_ps for e in edges], [e.sensor for e in edges],
                                    [e.rising for e in edges])

    def advance_columns(self, until_ps: int, times_ps: list[int], sensors: list[int],
                        rising: list[bool]) -> list[tuple[int, bytes]]:
        """advance() with the edges as three lists of one length (their time in ps, sensor and level): what
        a world's edge columns give (emulator.World.advance_columns), without an Edge object each."""
        if until_ps < self.now_ps:
            raise ValueError(f"advance(until_ps={until_ps}): time only moves forward (now {self.now_ps})")
        if times_ps:
            if not (self.now_ps <= times_ps[0] and times_ps[-1] < until_ps and all(map(le, times_ps, times_ps[1:]))):
                self._bad_time(times_ps, until_ps)
            if not (0 <= min(sensors) and max(sensors) < self.sensor_count):
                bad = next(s for s in sensors if not 0 <= s < self.sensor_count)
                raise ValueError(f"edge of sensor {bad}: this board has {self.sensor_count} sensors")
        if self.engine is not None:
            return self._advance_native(until_ps, times_ps, [s * 2 + (1 if r else 0) for s, r in zip(sensors, rising)])
        crystal, chip = self.crystal, self.chip
        if times_ps:
            # sampled at the next PCLK edge
            chip.pin_changes(sensors, [c + 1 for c in crystal.cycles_at(times_ps)], [1 if r else 0 for r in rising])
        chip.run(crystal.cycle_at(until_ps - 1) + 1 if until_ps > 0 else 0)
        self.now_ps = until_ps
        bridge = self.bridge
        tracing = self._done is not None
        if tracing:
            self._trace_queued()
        tx = chip.tx
        scale, byte_sub = tx.scale, tx.byte_sub
        for start_sub, data in chip.tx_chunks:
            # each stop bit and the first start bit at the PCLK edge it falls on (rounded up)
            times = crystal.spaced_edges_ps(start_sub, byte_sub, scale, len(data))
            bridge.push(times, data)
            if tracing:
                self._trace_line(crystal.edge_ps(-(-start_sub // scale)), times)
        chip.tx_chunks.clear()
        packets = bridge.release(until_ps)
        if tracing:
            self._trace_delivered(packets)
        return packets

    def advance_arrays(self, until_ps: int, times_ps: np.ndarray, sensors: np.ndarray,
                       rising: np.ndarray) -> list[tuple[int, bytes]]:
        """advance_columns() with the columns as numpy arrays (int64 ps, int sensors, bool levels), as a world's
        EdgeColumns holds them: the checks and the hand-over to the native engine without a list each."""
        n = len(times_ps)
        if self.engine is None or not n:
            return self.advance_columns(until_ps, times_ps.tolist(), sensors.tolist(), rising.tolist())
        if until_ps < self.now_ps:
            raise ValueError(f"advance(until_ps={until_ps}): time only moves forward (now {self.now_ps})")
        times_ps = np.ascontiguousarray(times_ps, np.int64)
        if not (self.now_ps <= times_ps[0] and times_ps[-1] < until_ps and (times_ps[1:] >= times_ps[:-1]).all()):
            self._bad_time(times_ps.tolist(), until_ps)
        if not (0 <= sensors.min() and sensors.max() < self.sensor_count):
            bad = next(s for s in sensors.tolist() if not 0 <= s < self.sensor_count)
            raise ValueError(f"edge of sensor {bad}: this board has {self.sensor_count} sensors")
        codes = (sensors * 2 + rising).astype(np.int32)    # sensor and level in one word
        return self._advance_native(until_ps, times_ps, codes)

    def _advance_native(self, until_ps: int, times_ps, codes) -> list[tuple[int, bytes]]:
        """advance() in the native engine: chip, UART line, bridge and trace in one call; ``codes``: each
        edge's sensor * 2 + level (lists, or int64 and int32 arrays)."""
        packets, done = self.engine.advance(times_ps, codes, until_ps)
        self.now_ps = until_ps
        if self._done is not None and done:
            tick_ps = self.tick_to_ps
            self._done += [_frame_trace((seq, kind, tick_ps(end) if end >= 0 else None, *rest))
                           for seq, kind, end, *rest in done]
        return packets

    def _bad_time(self, times: list[int], until_ps: int) -> None:
        bad = next(t for t, prev in zip(times, [self.now_ps] + times) if not prev <= t < until_ps)
        raise ValueError(f"edge at {bad} ps is outside [{self.now_ps}, {until_ps}) or out of order")

    def take_frame_trace(self) -> list[FrameTrace]:
        """The frames that have reached the host since the last call, in the order sent (Board(trace=True))."""
        if self._done is None:
            raise ValueError("take_frame_trace(): this board was made without a trace; use Board(..., trace=True)")
        done, self._done = self._done, []
        return done

    # Records are [seq, type, window close ps, queued ps, first byte index, last byte index, first start ps,
    # last end ps]; bytes reach the line and the host in the order they were queued, so a frame is
    # found by its byte indices in the TX stream.
    def _trace_queued(self) -> None:
        edge_ps = self.crystal.edge_ps
        for seq, kind, window_end, x, first, length in self.firmware.trace:
            close = self.tick_to_ps(window_end) if window_end >= 0 else None
            self._open.append([seq, kind, close, edge_ps(x), first, first + length - 1, None, None])
        self.firmware.trace.clear()

    def _trace_line(self, start_ps: int, ends_ps: list[int]) -> None:
        begin = self._line_bytes
        end = begin + len(ends_ps)
        for rec in self._open:
            first, last = rec[4], rec[5]
            if first >= end:
                break
            if first >= begin:  # bytes of a chunk are back to back: each starts where the one before ended
                rec[6] = start_ps if first == begin else ends_ps[first - begin - 1]
            if begin <= last < end:
                rec[7] = ends_ps[last - begin]
        self._line_bytes = end

    def _trace_delivered(self, packets: list[tuple[int, bytes]]) -> None:
        open_, done = self._open, self._done
        for arrival, data in packets:
            self._host_bytes += len(data)
            while open_ and open_[0][5] < self._host_bytes:
                seq, kind, close, queued, _, _, start, end = open_.popleft()
                done.append(FrameTrace(seq, kind, close, queued, start, end, arrival))

    def host_room(self, time_ps: int) -> int:
        """Bytes the bridge can take from the host at ``time_ps``: its buffer less what still waits for the UART
        line. A host writing more is held back by USB flow control (the bulk OUT transfer waits), so a caller
        passing host bytes on (`dualsweep emulate`) reads no more than this."""
        waiting = -(-(self._host_line_free - time_ps) // self._host_byte_ps) if self._host_line_free > time_ps else 0
        return max(0, HOST_BUFFER_BYTES - int(waiting))

    def write(self, time_ps: int, data: bytes) -> None:
        """Host-to-board bytes written at ``time_ps``; they reach the UART's RX after the bridge's latency."""
        start = max(Fraction(max(time_ps, self.now_ps) + self.config.usb_out_latency_us * 10**6),
                    self._host_line_free)
        for i, value in enumerate(data):
            end = start + (i + 1) * self._host_byte_ps
            self.chip.rx_byte(self.crystal.cycle_at(int(end)) + 1, value)
        self._host_line_free = start + len(data) * self._host_byte_ps


def _arm_chip(config: BoardConfig, params: FirmwareParams):
    """The LPC1313 running the firmware image of ``config.firmware`` with this board's parameters block."""
    # imported here: the ARM machine needs the optional Unicorn engine, the Python firmware does not
    from .arm import ArmChip, ImageError, default_elf, read_elf
    for key, compiled in IMAGE_PRIORITIES.items():  # the image sets its own; refuse a rig that asks otherwise
        if getattr(config, key) != compiled:
            raise ImageError(f"board.{key} = {getattr(config, key)}: the firmware image sets {compiled} "
                             f"(firmware/hw/hw.h); with firmware = {config.firmware!r} leave it at {compiled}, "
                             f"or change it there and rebuild")
    path = default_elf() if config.firmware == "arm" else config.firmware
    return ArmChip(config, read_elf(path).with_params(params))

