"""Python face of the native board engine (engine.c through the cffi extension ``_board``).

``BoardEngine`` is the Python ``Chip`` + ``Firmware`` + UART line + ``UsbBridge`` + frame trace of one
board in one object: comparator edges (ps) in, USB packets and delivered frames (FrameTrace's fields as
tuples: board.py makes them, with the window end's ps) out, one C call per advance. The crystal's segment frequencies come from
the board's Python ``Crystal``, so the integers are its own.
``FirmwareView`` and ``ChipView`` give the counters and registers code and tests read from
``board.firmware`` and ``board.chip`` on the Python path, read-only (the view's names are the Python
firmware's). ``available()`` says whether the extension was built; without it Board runs Python.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from protocol import MessageType, StreamMode

from ..config import BoardConfig
from ..crystal import SEGMENT_PS, Crystal
from ..firmware_params import FirmwareParams
from ..uart import TxLine

try:  # built by `pip install` (setup.py) or `python setup.py build_ext --inplace`; optional
    from ._board import ffi, lib
except ImportError as error:  # no compiler at install time, or a source checkout never built
    ffi = lib = None
    IMPORT_ERROR: ImportError | None = error
else:
    IMPORT_ERROR = None

MAX_STATIONS = 4
_MESSAGE_TYPES = {int(t): t for t in MessageType}   # a frame's type word as its enum, without Enum's call per frame
MAX_PS = 1 << 62               # int64 ps in C, with room for the UART's bytes after the last advance
# the UART's bytes reach the bridge after the advance that sent them: at most 17 byte times (16 in the FIFO,
# one in the shift register), 142 ms at 1200 baud
_SEGMENT_MARGIN_PS = SEGMENT_PS
_STATION_STATE = ("locked", "misses", "index", "period", "cycle")
# engine_state's words, in engine.h's enum engine_state_word order; the first 36 are tests/helpers/
# native_core.py's state() names
STATE = ("edges", "overwritten", "syncs_ok", "syncs_rejected", "uart_overruns", "master_high", "locked",
         "misses", "index", "stream", "seq", "ring_count", "cmd_queued", "tx_len", "tx_running", "period0",
         *(f"{name}{k}" for k in range(MAX_STATIONS) for name in _STATION_STATE),
         "index_axis", "axis1_period", "dropped", "handler_cycles", "start0", "pr1", "now", "booted",
         "cr0_0", "cr0_1", "cr0_2", "cr0_3", "rx_fifo_len", *(f"rx_fifo_{i}" for i in range(16)), "lsr_oe",
         "status_ticks", "tx_queued")
CORE_STATE = STATE[:16 + 5 * MAX_STATIONS]
_CONFIG_KEYS = ("prescaler", "flash_wait_states", "sync_delay_cycles", "irq_jitter_cycles", "gpio_sync_cycles",
                "capture_read_cycles", "capture_handler_cycles", "match_handler_cycles", "gpio_read_cycles",
                "gpio_handler_cycles", "uart_handler_cycles", "main_edge_cycles", "main_frame_cycles",
                "main_byte_cycles", "timer_irq_priority", "gpio_irq_priority", "uart_irq_priority", "boot_cycles",
                "timer_start_gap_cycles", "usb_latency_timer_ms", "usb_packet_bytes")


def available() -> bool:
    """Whether the native engine's extension imports (and its state layout is the one this module knows)."""
    return lib is not None and lib.ES_WORDS == len(STATE)


class BoardEngine:
    """One board's LPC1313 and firmware core in C, with its UART line, USB bridge and frame trace, at reset
    until the first advance; ``crystal`` (the board's Python Crystal) gives the segment frequencies."""

    def __init__(self, config: BoardConfig, params: FirmwareParams, jitter_seed: int, trace: bool,
                 crystal: Crystal) -> None:
        if not available():
            raise RuntimeError(f"the native board engine is not built ({IMPORT_ERROR or 'state layout differs'}); "
                               f"build it with `python setup.py build_ext --inplace` or pip install, or use "
                               f"Board(..., native=False)")
        line = TxLine(config.uart_divider())
        c = ffi.new("struct engine_config *")
        for key in _CONFIG_KEYS:
            setattr(c, key, getattr(config, key))
        c.sensor_count, c.uart_scale, c.uart_byte_sub = params.sensor_count, line.scale, line.byte_sub
        engine = lib.engine_new(c, params.pack(), jitter_seed, bool(trace))
        if engine == ffi.NULL:
            raise MemoryError("the native board engine could not allocate its state")
        self._e = ffi.gc(engine, lib.engine_free)
        self._out = lib.engine_output(engine)  # lives as long as the engine
        self._words = ffi.new("int64_t[]", len(STATE))
        self._crystal = crystal
        self._segments_until = 0  # ps: the engine knows the crystal's segments before this time

    def advance(self, times_ps: Sequence[int], codes: Sequence[int],
                until_ps: int) -> tuple[list[tuple[int, bytes]], list[tuple]]:
        """Board.advance on checked input: the edges (ps, sensor * 2 + level), time-ordered, then the chip to
        ``until_ps``; the USB packets (arrival ps, data) and the frames delivered (trace on, else []) as
        board.FrameTrace's fields but the first time: the window's end tick (-1: none), not its ps."""
        if until_ps + _SEGMENT_MARGIN_PS > self._segments_until:
            self._add_segments(until_ps)
        n = len(codes)
        if n:
            if isinstance(codes, np.ndarray):   # (Board.advance_arrays: int64 and int32, contiguous)
                times_c, codes_c = ffi.from_buffer("int64_t[]", times_ps), ffi.from_buffer("int32_t[]", codes)
            else:
                times_c, codes_c = ffi.new("int64_t[]", times_ps), ffi.new("int32_t[]", codes)
            done = lib.engine_advance(self._e, n, times_c, codes_c, until_ps)
        else:
            done = lib.engine_advance(self._e, 0, ffi.NULL, ffi.NULL, until_ps)
        if done:
            raise MemoryError("the native board engine ran out of memory") if done == -1 else \
                RuntimeError("the native board engine needed a crystal segment it was not given")
        out = self._out
        packets = []
        if out.packets:
            data = ffi.buffer(out.packet_bytes, out.nbytes)[:]
            words = ffi.unpack(out.packet, 2 * out.packets)
            at = 0
            for i in range(0, len(words), 2):
                n = words[i + 1]
                packets.append((words[i], data[at:at + n]))
                at += n
        frames = []
        if out.dones:
            w = ffi.unpack(out.done, 8 * out.dones)
            for i in range(0, len(w), 8):
                frames.append((w[i], _MESSAGE_TYPES[w[i + 1]], *w[i + 2:i + 7]))
        return packets, frames

    def _add_segments(self, until_ps: int) -> None:
        """Give the engine the crystal's segments through until_ps and a margin (the UART's bytes in flight)."""
        if until_ps >= MAX_PS:
            raise ValueError(f"advance(until_ps={until_ps}): the native board engine runs to {MAX_PS} ps "
                             f"({MAX_PS / 86400e12:.0f} days); for longer runs use Board(..., native=False)")
        have = lib.engine_segments(self._e)
        need = (until_ps + _SEGMENT_MARGIN_PS) // SEGMENT_PS + 2
        counts = [self._crystal.segment_hz(k) for k in range(have, need)]
        if lib.engine_add_segments(self._e, len(counts), ffi.new("int64_t[]", counts)):
            raise MemoryError("the native board engine ran out of memory")
        self._segments_until = (need - 1) * SEGMENT_PS

    def rx_byte(self, cycle: int, value: int) -> None:
        """A byte from the host completes its stop bit at ``cycle``."""
        if lib.engine_rx_byte(self._e, cycle, value):
            raise MemoryError("the native board engine ran out of memory")

    def state(self) -> dict[str, int]:
        """Every word of engine_state by name (STATE)."""
        lib.engine_state(self._e, self._words)
        return dict(zip(STATE, self._words))

    def word(self, name: str) -> int:
        """One word of the state."""
        lib.engine_state(self._e, self._words)
        return self._words[STATE.index(name)]

    def set_index(self, index: int) -> None:
        """Station 0's sweep index of its next window (tests of its u32 wrap)."""
        lib.engine_set_index(self._e, index & 0xFFFFFFFF)


class FirmwareView:
    """The Python Firmware's counters and lock state, read from the native core (read-only but ``index``)."""

    def __init__(self, engine: BoardEngine, sensor_count: int) -> None:
        self._engine = engine
        self.n = sensor_count

    def state(self) -> dict[str, int]:
        """Counters and lock state under tests/helpers/native_core.py's names (python_state's)."""
        s = self._engine.state()
        return {k: s[k] for k in CORE_STATE}

    def __getattr__(self, name: str) -> int:
        if name in ("edges", "overwritten", "syncs_ok", "syncs_rejected", "uart_overruns", "master_high",
                    "misses", "ring_count", "index_axis", "status_ticks", "tx_queued"):
            return self._engine.word(name)
        raise AttributeError(f"the native board's firmware view has no {name!r}; the Python firmware's internals "
                             f"need Board(..., native=False)")

    @property
    def locked(self) -> bool:
        """Whether the board is locked to station 0."""
        return bool(self._engine.word("locked"))

    @property
    def index(self) -> int:
        """Station 0's sweep_index of its next window."""
        return self._engine.word("index")

    @index.setter
    def index(self, value: int) -> None:
        self._engine.set_index(value)

    @property
    def period(self) -> list[int]:
        """Station 0's measured period by axis, ticks per rotor revolution."""
        s = self._engine.state()
        return [s["period0"], s["axis1_period"]]

    @property
    def stream(self) -> StreamMode:
        """The stream mode now."""
        return StreamMode(self._engine.word("stream"))

    @property
    def tx_seq(self) -> int:
        """The seq of the next frame the board sends."""
        return self._engine.word("seq")

    @property
    def tx_running(self) -> bool:
        """Whether the UART is sending (THRE will refill it)."""
        return bool(self._engine.word("tx_running"))

    @property
    def dropped(self) -> list[int]:
        """Per sensor: 1 when its last edge found the edge ring full."""
        bits = self._engine.word("dropped")
        return [bits >> s & 1 for s in range(self.n)]


class ChipView:
    """The registers Board and tests read from the Python Chip (``start``, ``pr1``, ``cr0``, the RX FIFO), and
    ``rx_byte``; read-only."""

    def __init__(self, engine: BoardEngine) -> None:
        self._engine = engine
        self.pr1 = engine.word("pr1")  # prescaler + 1
        self._start: list[int] | None = None

    @property
    def start(self) -> list[int]:
        """Cycle each timer started (CT32B0's only; the others follow it by the boot's fixed gaps); fixed at boot."""
        if self._start is not None:
            return self._start
        s = self._engine.state()
        if s["booted"]:
            self._start = [s["start0"]]
        return [s["start0"]]

    @property
    def cr0(self) -> list[int]:
        """Each timer's CR0."""
        s = self._engine.state()
        return [s[f"cr0_{t}"] for t in range(4)]

    @property
    def rx_fifo(self) -> bytes:
        """U0RBR's FIFO contents."""
        s = self._engine.state()
        return bytes(s[f"rx_fifo_{i}"] for i in range(s["rx_fifo_len"]))

    @property
    def lsr_oe(self) -> bool:
        """U0LSR.OE."""
        return bool(self._engine.word("lsr_oe"))

    @property
    def handler_cycles(self) -> int:
        """CPU cycles spent in handlers, entry and exit included."""
        return self._engine.word("handler_cycles")

    def rx_byte(self, cycle: int, value: int) -> None:
        """A byte from the host completes its stop bit at ``cycle``."""
        self._engine.rx_byte(cycle, value)
