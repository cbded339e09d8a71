"""The C firmware core (firmware/core) compiled for this machine and driven by firmware_model's Python chip,
and the world and command recipes the identity tests of the native core and the native board share.

``NativeFirmware`` has the interface of firmware_model.firmware.Firmware (boot, the three handlers,
main_next, tx_seq, trace), so the unchanged Chip runs the C core as it runs the Python firmware: the
handlers' and main loop's model cycle costs are charged here exactly as Firmware charges them, the
boot's register writes are the same calls, and every HAL call of the core (match registers, CT32B0's
TC and IR, the UART FIFO) goes back to the chip at the cycle the Python firmware would make it.

The shared library is built with the host C compiler (``$CC``, else gcc or cc) from the core's
sources and tests/helpers/native_core_shim.c, with big buffers so any BoardConfig runs, and cached
by a hash of sources, flags and compiler outside the source tree. ctypes loads it: no dependency.
"""
from __future__ import annotations

import ctypes
import functools
import hashlib
import math
import os
import shutil
import subprocess
import tempfile
import tomllib
from importlib import resources
from pathlib import Path

import protocol
from firmware_model import Board
from firmware_model.chip import GPIO_PINS
from firmware_model.firmware import GPIO_EXTRA_PIN_CYCLES, boot_peripherals
from firmware_model.firmware_params import FirmwareParams
from protocol import GetInfo, Ping, ResetCounters, SetStream, StreamMode
from protocol.conformance.exchange import plan

ROOT = Path(__file__).resolve().parents[2]
CORE = ROOT / "firmware" / "core"
SHIM = Path(__file__).with_name("native_core_shim.c")
# big enough for every BoardConfig (edge_buffer_entries <= 4096, tx_buffer_bytes <= 65536) and for
# the frames of one main-loop pass over a full ring (at most two per edge)
LIMITS = {"EDGE_RING_MAX": 4096, "TX_RING_MAX": 65536, "PASS_FRAMES_MAX": 16384, "PASS_BYTES_MAX": 4 << 20}
CFLAGS = ["-std=c11", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror"]
CORE_FLAGS = ["-ffreestanding"]  # the core must build without libc, as on the chip
MR0, CR0 = 0x01, 0x10
U32 = 0xFFFFFFFF
MAX_STATIONS = 4
_STATION_STATE = ("locked", "misses", "index", "period", "cycle")
# the board's (station 0's lock under the old one-station names), then each station's
_STATE = ("edges", "overwritten", "syncs_ok", "syncs_rejected", "uart_overruns", "master_high", "locked",
          "misses", "index", "stream", "seq", "ring_count", "cmd_queued", "tx_len", "tx_running", "period0",
          *(f"{name}{k}" for k in range(MAX_STATIONS) for name in _STATION_STATE))


# ---- run recipes the identity tests share (tests/firmware, tests/firmware_model/test_native_board.py) ----
SIX = str(ROOT / "tests" / "firmware_model" / "golden" / "hex6.toml")  # six sensors, two on GPIO


def dozen(path) -> str:
    """Twelve sensors on a ring: four on the timer captures, eight on GPIO."""
    rows = "".join(f"  {{position = [{0.06 * math.cos(k * math.pi / 6):.4f}, {0.06 * math.sin(k * math.pi / 6):.4f}, "
                   f"{0.01 * (k % 3):.2f}], normal = [0.0, 0.0, 1.0]}},\n" for k in range(12))
    path.write_text(f'name = "dozen"\nsensors = [\n{rows}]\n')
    return str(path)


def world_table(preset: str, twelve: str) -> dict:
    """A preset's world with two more objects like its first: ``twelve`` (dozen()) and the golden six-sensor one."""
    table = tomllib.loads((resources.files("emulator") / "presets" / f"{preset}.toml").read_text())
    first = table["objects"][0]
    objects = [first]
    for constellation, where in ((twelve, [0.3, 1.5, 0.1]), (SIX, [-0.3, 2.0, 0.2])):
        trajectory = dict(first["trajectory"])
        trajectory["center_m" if "center_m" in trajectory else "position_m"] = where
        objects.append(dict(first, constellation=constellation, trajectory=trajectory))
    table["objects"] = objects
    return table


def lockstep(boards, edges: list, commands: list, duration_s: int, step_ps: int):
    """Steps of boards driven together on one object's time-ordered ``edges``: before each step's
    (until, edges) is yielded, every command (time ps, _, bytes) due before it is written to every board."""
    pending, i = list(commands), 0
    for until in range(step_ps, duration_s * 10**12 + 1, step_ps):
        while pending and pending[0][0] < until:
            t, _, data = pending.pop(0)
            for b in boards:
                b.write(t, data)
        first = i
        while i < len(edges) and edges[i].time_ps < until:
            i += 1
        yield until, edges[first:i]


def command_schedule(duration_s: int, objects: int) -> list[tuple[int, int, bytes]]:
    """(time ps, object, bytes): one item every 0.7 s per object, cycling through every kind of command."""
    seq = iter(range(1, 1 << 30))
    encode = protocol.encode

    def kinds():
        ping = encode(Ping(0xC0FFEE00 + next(seq), seq=next(seq)))
        damaged = bytearray(ping)
        damaged[5] ^= 0x40
        yield encode(GetInfo(seq=next(seq)))
        yield ping
        yield encode(SetStream(StreamMode.PER_REVOLUTION, 250, seq=next(seq)))
        yield encode(ResetCounters(seq=next(seq)))
        yield encode(SetStream(StreamMode.PER_PULSE, 100, seq=next(seq)))   # mid-window: SweepStarts for the open ones
        yield bytes(damaged)
        yield encode(SetStream(StreamMode.OFF, 0, seq=next(seq)))
        yield bytes(range(1, 101)) + b"\x00"                          # oversize: 100 bytes, BAD_FRAME
        yield encode(SetStream(StreamMode.PER_SWEEP, 100, seq=next(seq)))
        yield encode(GetInfo(seq=next(seq)))[:-1] + encode(Ping(7, seq=next(seq)))  # a lost delimiter
        yield b"".join(encode(Ping(i, seq=next(seq))) for i in range(7))  # a flood: the queue holds 4
        yield b"\x05\x11\x22\x00\x00\x00"                               # bad COBS, then empty frames
        for probe in plan(1.0)[6:13]:                                    # the conformance suite's malformed ones
            yield probe.data
        yield encode(SetStream(StreamMode.PER_SWEEP, 0, seq=next(seq)))
        yield encode(SetStream(StreamMode.PER_SWEEP, 1000, seq=next(seq)))

    out = []
    for i in range(objects):
        items = list(kinds())
        t = (200 + 97 * i) * 10**9
        k = 0
        while t < duration_s * 10**12:
            out.append((t, i, items[k % len(items)]))
            t += 700 * 10**9
            k += 1
    return sorted(out, key=lambda c: (c[0], c[1]))


def compiler() -> str | None:
    """The host C compiler the harness uses, or None when there is none."""
    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def _cache_dir() -> Path:
    return Path(os.environ.get("DUALSWEEP_NATIVE_CACHE") or Path(tempfile.gettempdir()) / "dualsweep-native-core")


def build(limits: tuple[tuple[str, int], ...] = tuple(LIMITS.items())) -> Path:
    """The shared library of the core and the shim with these buffer sizes, compiled once per source,
    flag and compiler hash."""
    cc = compiler()
    if cc is None:
        raise RuntimeError("no host C compiler (gcc or cc, or $CC) to build firmware/core for the tests")
    sources = sorted(CORE.glob("*.c"))
    headers = sorted(CORE.glob("*.h"))
    defines = [f"-D{k}={v}u" for k, v in limits]
    version = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout
    digest = hashlib.sha256("\0".join([cc, version, *CFLAGS, *CORE_FLAGS, *defines]).encode())
    for path in [*sources, *headers, SHIM]:
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    out = _cache_dir() / f"core-{digest.hexdigest()[:16]}.so"
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out.parent) as tmp:
        objects = []
        for i, src in enumerate([*sources, SHIM]):
            obj = Path(tmp) / f"{i}-{src.stem}.o"
            flags = CORE_FLAGS if src != SHIM else []
            cmd = [cc, *CFLAGS[:-1], *flags, *defines, f"-I{CORE}", "-c", str(src), "-o", str(obj)]
            done = subprocess.run(cmd, capture_output=True, text=True)
            if done.returncode:
                raise RuntimeError(f"compiling {src.relative_to(ROOT)} failed:\n{' '.join(cmd)}\n{done.stderr}")
            objects.append(str(obj))
        so = Path(tmp) / "core.so"
        done = subprocess.run([cc, "-shared", *objects, "-o", str(so)], capture_output=True, text=True)
        if done.returncode:
            raise RuntimeError(f"linking the native core failed:\n{done.stderr}")
        os.replace(so, out)  # atomic: a parallel test run sees the whole library or none
    return out


class CoreFrame(ctypes.Structure):
    """struct core_frame (core.h)."""

    _fields_ = [("window_end", ctypes.c_int64), ("offset_type", ctypes.c_uint32), ("len", ctypes.c_uint16),
                ("seq", ctypes.c_uint16)]

    @property
    def type(self) -> int:
        """The frame's protocol MessageType (the top byte of offset_type)."""
        return self.offset_type >> 24


_SET_MATCH = ctypes.CFUNCTYPE(None, ctypes.c_uint, ctypes.c_uint32)
_READ = ctypes.CFUNCTYPE(ctypes.c_uint32)
_SEND = ctypes.CFUNCTYPE(None, ctypes.POINTER(ctypes.c_uint8), ctypes.c_uint)


@functools.cache
def library(**limits: int) -> ctypes.CDLL:
    """The loaded native core (built on first use) with LIMITS, or these buffer sizes instead; entry points typed."""
    lib = ctypes.CDLL(str(build(tuple({**LIMITS, **limits}.items()))))
    p, u, i32, u32, i64 = ctypes.c_void_p, ctypes.c_uint, ctypes.c_int, ctypes.c_uint32, ctypes.c_int64
    for name, args, res in [
        ("shim_init", [p, p], None), ("shim_boot", [p, p], None),
        ("shim_timer_irq", [p, u, u32, u32, u, u32, u32], None), ("shim_gpio_irq", [p, u32, u32, u32, u32], None),
        ("shim_uart_irq", [p, p, u, i32, i32], None), ("shim_main_pass", [p], u),
        ("shim_queue_frames", [p], None), ("shim_queue_frame", [p, u], i32), ("shim_queue_done", [p], None),
        ("shim_state", [p, p], None), ("shim_set_index", [p, u32], None), ("shim_frame", [p, u, u, u, p, u], u),
        ("core_sync_spec", [p, i64], None), ("core_tx_seq", [p], u), ("session_receive", [p, p, i32], i32),
        ("broadcast_decode", [p, p], i32), ("crc32_iso_hdlc", [p, u], u32), ("crc8_smbus", [p, u], ctypes.c_uint8),
        ("cobs_encode", [p, p, u], u), ("cobs_encoded_len", [p, u], u), ("cobs_decode", [p, p, u], i32),
    ]:
        fn = getattr(lib, name)
        fn.argtypes, fn.restype = args, res
    names = ("shim", "fw", "pass", "frame", "frames_at", "frames_max", "tx_queued_at", "count_at", "lost_at",
             "lost_bytes_at")
    lib.layout = dict(zip(names, (ctypes.c_uint32 * len(names)).in_dll(lib, "shim_layout")))
    if lib.layout["frame"] != ctypes.sizeof(CoreFrame):
        raise RuntimeError("struct core_frame and its ctypes mirror differ: update CoreFrame")
    return lib


class NativeFirmware:
    """The C core behind firmware_model.firmware.Firmware's interface, for one board."""

    def __init__(self, config, *, sensor_count: int, device_id: int, period_ticks: int, rotor_rate_mhz: int,
                 lib: ctypes.CDLL | None = None) -> None:
        lib = self.lib = lib or library()
        self.cfg = config
        self.n = sensor_count
        self.params = FirmwareParams.for_board(config, sensor_count=sensor_count, device_id=device_id,
                                               period_ticks=period_ticks, rotor_rate_mhz=rotor_rate_mhz)
        lay = lib.layout
        self._mem = ctypes.create_string_buffer(lay["shim"])
        self.sh = ctypes.addressof(self._mem)
        fw_at, pass_at = self.sh + lay["fw"], self.sh + lay["pass"]
        self._count = ctypes.c_uint32.from_address(pass_at + lay["count_at"])
        self._lost = ctypes.c_uint32.from_address(pass_at + lay["lost_at"])
        self._lost_bytes = ctypes.c_uint32.from_address(pass_at + lay["lost_bytes_at"])
        self._frames = (CoreFrame * lay["frames_max"]).from_address(pass_at + lay["frames_at"])
        self._fw = fw_at
        self._tx_queued = ctypes.c_uint64.from_address(fw_at + lay["tx_queued_at"])
        self.chip = None
        self.x = 0  # the cycle of the core call running now: where its HAL calls happen
        # evaluation only, as Firmware.trace: (seq, type, window end tick or -1, queued cycle, first byte, length)
        self.trace: list | None = None
        # the HAL: ctypes keeps no reference to a callback, so this object does
        self._hal = (_SET_MATCH(lambda k, value: self.chip.set_match(0, k, value, True, self.x)),
                     _READ(lambda: self.chip.tc(0, self.x)), _READ(lambda: self.chip.ir[0]),
                     _SEND(lambda data, n: self.chip.uart_send(self.x, ctypes.string_at(data, n))))
        for i, fn in enumerate(self._hal):
            ctypes.c_void_p.from_address(self.sh + i * ctypes.sizeof(ctypes.c_void_p)).value = \
                ctypes.cast(fn, ctypes.c_void_p).value
        block = ctypes.create_string_buffer(self.params.pack())
        lib.shim_init(self.sh, block)
        self._timer_irq, self._gpio_irq, self._uart_irq = lib.shim_timer_irq, lib.shim_gpio_irq, lib.shim_uart_irq
        self._main_pass = lib.shim_main_pass
        c = config
        self._capture, self._match, self._gpio, self._uart = (c.capture_handler_cycles, c.match_handler_cycles,
                                                              c.gpio_handler_cycles, c.uart_handler_cycles)
        self._step, self._per_frame, self._per_byte = c.main_edge_cycles, c.main_frame_cycles, c.main_byte_cycles

    # ---- what Chip calls ----------------------------------------------------------------------
    def boot(self, chip, x: int) -> None:
        """Reset handler: the register writes of Firmware.boot, then core_boot with the measured offsets."""
        self.chip = chip
        c, measured = boot_peripherals(chip, self.cfg, self.n, x)
        offset = (ctypes.c_uint32 * 4)(*measured)
        self.x = c
        self.lib.shim_boot(self.sh, offset)

    def timer_irq(self, x: int, t: int, ir: int, cr0: int, pin: int, tc0: int, ir0: int) -> int:
        """TIMERn_IRQHandler; returns the model's cycles for it (Firmware.timer_irq)."""
        self._timer_irq(self.sh, t, ir, cr0, pin, tc0, ir0)
        cycles = self._capture if ir & CR0 else 0
        if ir & 0x0F:
            cycles += self._match
        return cycles or self._match

    def gpio_irq(self, x: int, mis: int, levels: int, tc0: int, ir0: int) -> int:
        """PIOINT2_IRQHandler; returns the model's cycles for it (Firmware.gpio_irq)."""
        self._gpio_irq(self.sh, mis, levels, tc0, ir0)
        pins = bin(mis & ((1 << GPIO_PINS) - 1)).count("1")
        return self._gpio + GPIO_EXTRA_PIN_CYCLES * max(0, pins - 1)

    def uart_irq(self, x: int, rx: bytes, thre: bool, overrun: bool = False) -> int:
        """UART_IRQHandler; returns the model's cycles for it."""
        self.x = x
        self._uart_irq(self.sh, rx, len(rx), thre, overrun)
        return self._uart

    def main_next(self, x: int):
        """One main-loop pass: (cycles, completion action or None), or None (WFI), as Firmware.main_next."""
        self.x = x
        steps = self._main_pass(self.sh)
        if not steps:
            return None
        count, lost = self._count.value, self._lost.value
        cost = steps * self._step
        if not (count or lost):
            return cost, None
        frames = self._frames
        size = sum(frames[i].len for i in range(count)) + self._lost_bytes.value
        cost += (count + lost) * self._per_frame + self._per_byte * size
        return cost, self._queue

    def _queue(self, at: int) -> None:
        self.x = at
        if self.trace is None:
            self.lib.shim_queue_frames(self.sh)
            return
        frames = self._frames
        for i in range(self._count.value):
            first = self._tx_queued.value
            if self.lib.shim_queue_frame(self.sh, i):
                f = frames[i]
                self.trace.append((f.seq, f.type, f.window_end, at, first, f.len))
        self.lib.shim_queue_done(self.sh)

    @property
    def tx_seq(self) -> int:
        """The seq of the next frame the board sends."""
        return self.lib.core_tx_seq(self._fw)

    def set_sweep_index(self, index: int) -> None:
        """Move the sweep index (tests of its wrap): the next window's index follows from it."""
        self.lib.shim_set_index(self.sh, index)

    def state(self) -> dict[str, int]:
        """Counters and lock state, named as the Python firmware's attributes (tests compare them)."""
        out = (ctypes.c_int64 * len(_STATE))()
        self.lib.shim_state(self.sh, out)
        return dict(zip(_STATE, out))


def python_state(fw) -> dict[str, int]:
    """The same names as NativeFirmware.state, read from a firmware_model Firmware."""
    return {"edges": fw.edges & U32, "overwritten": fw.overwritten & U32, "syncs_ok": fw.syncs_ok & U32,
            "syncs_rejected": fw.syncs_rejected & U32, "uart_overruns": fw.uart_overruns & U32,
            "master_high": fw.master_high & U32, "locked": int(fw.locked), "misses": fw.misses, "index": fw.index,
            "stream": int(fw.stream), "seq": fw.session.seq, "ring_count": fw.ring_count,
            "cmd_queued": len(fw.cmd_queue), "tx_len": len(fw.tx_buf), "tx_running": int(fw.tx_running),
            "period0": fw.period[0],
            **{f"{name}{k}": value for k, st in enumerate(fw.stations)
               for name, value in zip(_STATION_STATE, (int(st.locked), st.misses, st.index, st.period[0], st.cycle))}}


def native_board(config, *, sensor_count: int, device_id: int, seed: int, nominal_rotor_hz: float,
                 trace: bool = False, lib: ctypes.CDLL | None = None) -> Board:
    """A Board whose firmware is the native C core on the Python chip (Board builds the Python one; it is
    swapped before boot); ``lib``: a library() built with other buffer sizes."""
    board = Board(config, sensor_count=sensor_count, device_id=device_id, seed=seed,
                  nominal_rotor_hz=nominal_rotor_hz, trace=trace, native=False)
    py = board.firmware
    native = NativeFirmware(config, sensor_count=sensor_count, device_id=device_id,
                            period_ticks=py.period_nominal, rotor_rate_mhz=py.rotor_rate_mhz, lib=lib)
    native.trace = py.trace
    board.firmware = board.chip.fw = native
    return board
