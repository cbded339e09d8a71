"""Python face of the native board engine (engine.c through the cffi extension ``_board``).

``BoardEngine`` is the Python ``Chip`` + ``Firmware`` of one board in one object: pin changes in, TX
chunks (first start bit in TxLine sub-cycles, bytes) and frame-trace records out, per advance one C call.
``FirmwareView`` and ``ChipView`` give the counters and registers code and tests read from
``board.firmware`` and ``board.chip`` on the Python path, read-only (the view's names are the Python
firmware's). ``available()`` says whether the extension was built; without it Board runs Python.
"""
from __future__ import annotations

from collections.abc import Sequence

from protocol import MessageType, StreamMode

from ..config import BoardConfig
from ..firmware_params import FirmwareParams
from ..uart import TxLine

try:  # built by `pip install` (setup.py) or `python firmware_model/native/build.py`; optional
    from ._board import ffi, lib
except ImportError as error:  # no compiler at install time, or a source checkout never built
    ffi = lib = None
    IMPORT_ERROR: ImportError | None = error
else:
    IMPORT_ERROR = None

MAX_STATIONS = 4
_STATION_STATE = ("locked", "misses", "index", "period", "cycle")
# engine_state's words, in engine.h's enum engine_state_word order; the first 36 are tests/helpers/
# native_core.py's state() names
STATE = ("edges", "overwritten", "syncs_ok", "syncs_rejected", "uart_overruns", "master_high", "locked",
         "misses", "index", "stream", "seq", "ring_count", "cmd_queued", "tx_len", "tx_running", "period0",
         *(f"{name}{k}" for k in range(MAX_STATIONS) for name in _STATION_STATE),
         "index_axis", "period1", "dropped", "handler_cycles", "start0", "pr1", "now", "booted",
         "cr0_0", "cr0_1", "cr0_2", "cr0_3", "rx_fifo_len", *(f"rx_fifo_{i}" for i in range(16)), "lsr_oe",
         "status_ticks", "tx_queued")
CORE_STATE = STATE[:16 + 5 * MAX_STATIONS]
_CONFIG_KEYS = ("prescaler", "flash_wait_states", "sync_delay_cycles", "irq_jitter_cycles", "gpio_sync_cycles",
                "capture_read_cycles", "capture_handler_cycles", "match_handler_cycles", "gpio_read_cycles",
                "gpio_handler_cycles", "uart_handler_cycles", "main_edge_cycles", "main_frame_cycles",
                "main_byte_cycles", "timer_irq_priority", "gpio_irq_priority", "uart_irq_priority", "boot_cycles",
                "timer_start_gap_cycles")


def available() -> bool:
    """Whether the native engine's extension imports (and its state layout is the one this module knows)."""
    return lib is not None and lib.ES_WORDS == len(STATE)


class BoardEngine:
    """One board's LPC1313 and firmware core in C, at reset until the first advance."""

    def __init__(self, config: BoardConfig, params: FirmwareParams, jitter_seed: int, trace: bool) -> None:
        if not available():
            raise RuntimeError(f"the native board engine is not built ({IMPORT_ERROR or 'state layout differs'}); "
                               f"build it with `python firmware_model/native/build.py` or pip install, or use "
                               f"Board(..., native=False)")
        line = TxLine(config.uart_divider())
        c = ffi.new("struct engine_config *")
        for key in _CONFIG_KEYS:
            setattr(c, key, getattr(config, key))
        c.sensor_count, c.uart_scale, c.uart_byte_sub = params.sensor_count, line.scale, line.byte_sub
        self.scale, self.byte_sub = line.scale, line.byte_sub
        engine = lib.engine_new(c, params.pack(), jitter_seed, bool(trace))
        if engine == ffi.NULL:
            raise MemoryError("the native board engine could not allocate its state")
        self._e = ffi.gc(engine, lib.engine_free)
        self._out = lib.engine_output(engine)  # lives as long as the engine
        self._words = ffi.new("int64_t[]", len(STATE))

    def advance(self, sensors: Sequence[int], cycles: Sequence[int], levels: Sequence[int], until: int) -> None:
        """Pin changes (sensor, PCLK cycle sampled at, level), time-ordered, then run to cycle ``until``."""
        n = len(sensors)
        if n:
            done = lib.engine_advance(self._e, n, ffi.new("int32_t[]", sensors), ffi.new("int64_t[]", cycles),
                                      ffi.new("uint8_t[]", levels), until)
        else:
            done = lib.engine_advance(self._e, 0, ffi.NULL, ffi.NULL, ffi.NULL, until)
        if done:
            raise MemoryError("the native board engine ran out of memory")

    def tx_chunks(self) -> list[tuple[int, bytes]]:
        """The last advance's uart_send calls: (first start bit in TxLine sub-cycles, bytes)."""
        out = self._out
        if not out.chunks:
            return []
        data = ffi.buffer(out.bytes, out.nbytes)[:]
        words = ffi.unpack(out.chunk, 2 * out.chunks)
        chunks, at = [], 0
        for i in range(0, len(words), 2):
            n = words[i + 1]
            chunks.append((words[i], data[at:at + n]))
            at += n
        return chunks

    def trace(self) -> list[tuple[int, int, int, int, int, int]]:
        """The last advance's queued frames: (seq, type, window end tick or -1, queued cycle, first byte, length),
        the type a protocol.MessageType as the Python firmware's."""
        out = self._out
        words = ffi.unpack(out.trace, 6 * out.traces) if out.traces else []
        return [(words[i], MessageType(words[i + 1]), *words[i + 2:i + 6]) for i in range(0, len(words), 6)]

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
        return [s["period0"], s["period1"]]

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

    @property
    def start(self) -> list[int]:
        """Cycle each timer started (CT32B0's only; the others follow it by the boot's fixed gaps)."""
        return [self._engine.word("start0")]

    @property
    def pr1(self) -> int:
        """Prescaler + 1."""
        return self._engine.word("pr1")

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
