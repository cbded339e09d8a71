"""The native board engine is the Python board: Board(native=True) (firmware_model/native: chip.py's event
model in C around firmware/core) and Board(native=False) (the Python Chip and Firmware, the reference),
fed the same edges and host bytes, give the same USB packets (arrival ps and bytes), the same frame
trace (values and types), the same handler cycles and the same firmware and register state, step by step.

Runs: the paper preset's world for 20 s (its object and a twelve-sensor one with eight GPIO sensors, with
the identity test's command schedule), the ideal, two-stations and four-stations presets' worlds, free-
running stations from the synthetic station edges, the low-latency preset per pulse at 921600 baud, an
overloaded board (edge ring, TX ring and command queue full, RX FIFO overrun), zero edges, and one
input fed in one huge advance against hundreds of random small ones (zero-length and 1 ps steps too).
"""
from __future__ import annotations

import collections
import dataclasses
import json
import os
import random
import runpy
import subprocess
import sys
import tomllib
from importlib import resources
from pathlib import Path

import pytest

import protocol
from dualsweep.rig import load_rig
from emulator import World, WorldConfig
from firmware_model import Board
from firmware_model.board import use_native
from firmware_model.chip import Chip
from firmware_model.firmware import Firmware
from firmware_model.native import board_engine
from firmware_model.native.board_engine import STATE, available
from tests.helpers.native_core import command_schedule, dozen, lockstep, python_state, world_table
from tests.helpers.stations_edges import station_edges

pytestmark = pytest.mark.skipif(not available(), reason="the native board engine is not built "
                                                        "(python setup.py build_ext --inplace)")

ROOT = Path(__file__).resolve().parents[2]
# the golden stream test's module, loaded by path as pytest loads it: its record() under each engine
GOLDEN_TEST = ROOT / "tests" / "firmware_model" / "test_golden_stream.py"
STEP_PS = 20 * 10**9  # dualsweep run's step
NEVER = 1 << 126      # peripherals.NEVER (the C engine's is INT64_MAX): a timer not started yet


def python_words(b: Board) -> dict[str, int]:
    """The native engine's state words (board_engine.STATE), read from a Python board's Chip and Firmware."""
    fw, chip = b.firmware, b.chip
    words = python_state(fw)
    words.update({
        "index_axis": fw.index_axis, "axis1_period": fw.period[1],
        "dropped": sum(d << s for s, d in enumerate(fw.dropped)), "handler_cycles": chip.handler_cycles,
        "start0": chip.start[0], "pr1": chip.pr1, "now": chip.now, "booted": int(chip.booted),
        **{f"cr0_{t}": chip.cr0[t] for t in range(4)}, "rx_fifo_len": len(chip.rx_fifo),
        **{f"rx_fifo_{i}": chip.rx_fifo[i] if i < len(chip.rx_fifo) else 0 for i in range(16)},
        "lsr_oe": int(chip.lsr_oe), "status_ticks": fw.status_ticks, "tx_queued": fw.tx_queued})
    assert set(words) == set(STATE) and len(set(STATE)) == len(STATE) - 1  # "period0" twice: the board's, station 0's
    return words


def assert_same_state(python: Board, native: Board) -> None:
    """Every state word, handler cycles and the firmware view's names agree."""
    assert native.firmware.state() == python_state(python.firmware)  # the view, under the core harness's names
    want, got = python_words(python), native.engine.state()
    if want["start0"] == NEVER:  # not booted yet: the engines spell "never" differently
        want["start0"] = got["start0"]
    assert got == want
    assert native.handler_cycles == python.handler_cycles
    n, p = native.firmware, python.firmware
    assert (n.locked, n.index, n.period, n.stream, n.tx_seq, n.dropped, n.edges, n.overwritten, n.syncs_ok,
            n.uart_overruns, n.master_high) == \
           (p.locked, p.index, p.period, p.stream, p.tx_seq, p.dropped, p.edges, p.overwritten, p.syncs_ok,
            p.uart_overruns, p.master_high)
    assert type(n.stream) is type(p.stream)


def pair(config, **kw) -> tuple[Board, Board]:
    """A Python board and a native board, otherwise alike."""
    python, native = Board(config, native=False, **kw), Board(config, native=True, **kw)
    assert isinstance(python.chip, Chip) and isinstance(python.firmware, Firmware) and python.engine is None
    assert native.engine is not None
    return python, native


def first_difference(want: list, got: list) -> str:
    for k, (a, b) in enumerate(zip(want, got)):
        if a != b:
            return f"packet {k}: python {a!r}, native {b!r}"
    return f"python sent {len(want)} packets, native {len(got)}"


@dataclasses.dataclass
class Totals:
    edges: int = 0
    packets: int = 0
    bytes: int = 0
    frames: int = 0
    overruns: int = 0            # the most UART overruns a step ended with (ResetCounters clears them)
    ring_full: int = 0           # steps ending with a full edge ring
    types: collections.Counter = dataclasses.field(default_factory=collections.Counter)


def step_both(python: Board, native: Board, until: int, edges: list, totals: Totals) -> list:
    """One advance of both; asserts the packets and the frame trace (values and types) agree."""
    want, got = python.advance(until, edges), native.advance(until, edges)
    assert got == want, f"the streams part before {until} ps: {first_difference(want, got)}"
    if python._done is not None:
        tw, tg = python.take_frame_trace(), native.take_frame_trace()
        assert tg == tw, f"the frame traces part before {until} ps"
        assert repr(tg) == repr(tw)  # MessageType, None and int alike
        totals.frames += len(tw)
        totals.types.update(f.type for f in tw)
    totals.edges += len(edges)
    totals.overruns = max(totals.overruns, python.firmware.uart_overruns)
    totals.ring_full += any(python.firmware.dropped)
    totals.packets += len(want)
    totals.bytes += sum(len(d) for _, d in want)
    return want


def run_world(preset: str, seed: int, duration_s: int, board: dict | None = None, table: dict | None = None,
              commands: bool = True, trace: bool = True) -> tuple[list[tuple[Board, Board]], Totals]:
    """Every object of a preset's world (or ``table``) on a Python and a native board, in dualsweep run's
    steps, with the command schedule; state compared every second."""
    rig = load_rig(preset=preset, seed=seed)
    config = dataclasses.replace(rig.board, **(board or {}))
    table = table or tomllib.loads((resources.files("emulator") / "presets" / f"{preset}.toml").read_text())
    world_config = WorldConfig.from_table(table)
    world = World(world_config, seed)
    boards = [pair(config, sensor_count=o.constellation.size, device_id=i + 1, seed=seed,
                   nominal_rotor_hz=world_config.rotor_rate_hz, trace=trace) for i, o in enumerate(world.objects)]
    pending = command_schedule(duration_s, len(boards)) if commands else []
    totals = Totals()
    for until in range(STEP_PS, duration_s * 10**12 + 1, STEP_PS):
        while pending and pending[0][0] < until:
            t, i, data = pending.pop(0)
            for b in boards[i]:
                b.write(t, data)
        edges = world.advance(until)
        for i, (p, n) in enumerate(boards):
            step_both(p, n, until, [e for e in edges if e.object_id == i], totals)
            if until % 10**12 == 0:
                assert_same_state(p, n)
    for p, n in boards:
        assert_same_state(p, n)
    return boards, totals


def test_paper_world_20_s_with_a_gpio_object_and_host_commands(tmp_path):
    table = world_table("paper", dozen(tmp_path / "dozen.toml"))
    boards, totals = run_world("paper", 31, 20, table=table)
    assert [p.sensor_count for p, _ in boards] == [3, 12, 6]
    assert totals.edges > 20_000 and totals.frames > 3_000 and totals.bytes > 100_000
    assert all(p.firmware.locked and p.firmware.edges > 1000 for p, _ in boards)


# the NVIC's other paths (the UART preempting captures, GPIO below the timers, no wait states, the most
# jitter), a prescaler with a fast crystal (segments of different lengths), and the bridge's extremes
VARIANTS = {
    "uart-preempts-captures": {"uart_irq_priority": 0, "gpio_irq_priority": 2, "irq_jitter_cycles": 12,
                               "flash_wait_states": 0, "status_interval_ms": 50},
    "timers-below-uart-prescaled": {"timer_irq_priority": 3, "gpio_irq_priority": 3, "uart_irq_priority": 1,
                                    "prescaler": 2, "crystal_ppm": 150.0, "drift_ppm": 100.0,
                                    "drift_period_s": 3.0},
    "tiny-packets-fast-line": {"usb_packet_bytes": 8, "usb_latency_timer_ms": 1, "baud": 1_000_000,
                               "stream": "per_pulse"},
    "big-packets-slow-line": {"usb_packet_bytes": 512, "usb_latency_timer_ms": 255, "baud": 1200,
                              "tx_buffer_bytes": 65_536, "edge_buffer_entries": 4096},
}


@pytest.mark.parametrize("name", VARIANTS)
def test_board_variants(name, tmp_path):
    table = world_table("paper", dozen(tmp_path / "dozen.toml"))
    boards, totals = run_world("paper", 41, 8, VARIANTS[name], table=table)
    assert totals.bytes > 800 and totals.frames > 20  # 1200 baud carries 120 bytes a second


def test_ideal_world_per_revolution():
    boards, totals = run_world("ideal", 32, 10, {"stream": "per_revolution", "status_interval_ms": 100})
    assert totals.frames > 500 and all(p.firmware.locked for p, _ in boards)


@pytest.mark.parametrize("preset", ["two-stations", "four-stations"])
def test_time_division_stations_worlds(preset):
    boards, totals = run_world(preset, 33, 12)
    stations = {"two-stations": 2, "four-stations": 4}[preset]
    state = python_state(boards[0][0].firmware)
    assert sum(state[f"locked{k}"] for k in range(4)) == stations  # each station locked: real multi-station output
    assert totals.frames > 300


def test_low_latency_per_pulse_at_921600_baud():
    boards, totals = run_world("low-latency", 34, 10, {"stream": "per_pulse", "status_interval_ms": 100})
    assert boards[0][0].config.baud == 921_600 and boards[0][0].config.usb_latency_timer_ms == 1
    # per pulse until the schedule's first SetStream, and again whenever it sets it
    assert totals.types[protocol.MessageType.CROSSING] > 200 and totals.types[protocol.MessageType.SWEEP_START] > 20


@pytest.mark.parametrize("count,rates", [(2, (15.0, 15.011)), (4, (15.0, 15.004, 14.993, 15.009))])
def test_free_running_stations(count, rates):
    config = dataclasses.replace(load_rig(preset="paper", seed=35).board, status_interval_ms=250)
    stations = tuple(range(count))
    edges = station_edges(sharing="free-running", stations=stations, duration_s=15, sensors=6, seed=35 + count,
                          rates_hz=rates, dark=((stations[-1], 5.0, 8.0),))
    python, native = pair(config, sensor_count=6, device_id=3, seed=35, nominal_rotor_hz=15.0, trace=True)
    totals, messages = Totals(), []
    decoder = protocol.Decoder()
    for until, chunk in lockstep((python, native), edges, command_schedule(15, 1), 15, STEP_PS):
        for _, data in step_both(python, native, until, chunk, totals):
            messages += decoder.feed(data)
    assert_same_state(python, native)
    sweeps = [m for m in messages if isinstance(m, protocol.Sweep)]
    assert {m.base_station for m in sweeps} == set(stations)


def test_an_overloaded_board_fills_every_queue_alike():
    """Slow handlers and main loop, small rings and a slow line: overwritten captures, a full edge ring, a
    full TX ring and a full command queue happen on the world's own edges (the identity test's recipe)."""
    board = {"capture_handler_cycles": 1500, "gpio_handler_cycles": 2000, "main_edge_cycles": 3000,
             "main_frame_cycles": 20_000, "edge_buffer_entries": 4, "tx_buffer_bytes": 128, "baud": 9600,
             "usb_packet_bytes": 16, "status_interval_ms": 20}
    boards, totals = run_world("paper", 36, 12, board)
    assert all(p.firmware.overwritten > 0 for p, _ in boards)
    assert totals.overruns > 0 and totals.ring_full > 0 and totals.bytes > 5_000


def test_rx_fifo_overrun_and_a_command_flood():
    """Twenty bytes land in one cycle (the 16-byte RX FIFO overruns: U0LSR.OE), then a flood of pings;
    both engines lose the same bytes, count the same overruns and answer alike."""
    config = dataclasses.replace(load_rig(preset="paper", seed=37).board, status_interval_ms=0)
    python, native = pair(config, sensor_count=4, device_id=2, seed=37, nominal_rotor_hz=15.0, trace=True)
    totals = Totals()
    step_both(python, native, 2 * 10**9, [], totals)  # booted
    cycle = python.crystal.cycle_at(3 * 10**9)
    for b in (python, native):
        for k in range(20):
            b.chip.rx_byte(cycle, 0x55 if k < 19 else 0)
    step_both(python, native, 3 * 10**9, [], totals)
    assert python.chip.lsr_oe and native.chip.lsr_oe and native.chip.rx_fifo == bytes(python.chip.rx_fifo)
    assert_same_state(python, native)
    flood = b"".join(protocol.encode(protocol.Ping(i, seq=i)) for i in range(12))
    for b in (python, native):
        b.write(4 * 10**9, flood)
    for until in range(5 * 10**9, 2 * 10**12, 10**11):
        step_both(python, native, until, [], totals)
    assert_same_state(python, native)
    assert python.firmware.uart_overruns >= 1 and totals.packets > 0


def test_zero_edges():
    """No light at all: Status frames and command answers only, alike."""
    config = dataclasses.replace(load_rig(preset="paper", seed=38).board, status_interval_ms=100)
    python, native = pair(config, sensor_count=5, device_id=4, seed=38, nominal_rotor_hz=15.0, trace=True)
    totals = Totals()
    for b in (python, native):
        b.write(10**12, protocol.encode(protocol.GetInfo(seq=9)))
    for until in range(STEP_PS, 5 * 10**12 + 1, STEP_PS):
        step_both(python, native, until, [], totals)
    assert_same_state(python, native)
    assert totals.frames >= 49 and python.firmware.edges == 0


def _paper_edges(seed: int, duration_s: int) -> tuple[list, float]:
    table = tomllib.loads((resources.files("emulator") / "presets" / "paper.toml").read_text())
    world_config = WorldConfig.from_table(table)
    world = World(world_config, seed)
    return world.advance(duration_s * 10**12), world_config.rotor_rate_hz


def _steps(rng: random.Random, end: int) -> list[int]:
    """Random step ends up to ``end``: 1 ps, zero-length, microseconds to 50 ms."""
    out, now = [], 0
    while now < end:
        kind = rng.random()
        step = 0 if kind < 0.05 else 1 if kind < 0.1 else rng.randrange(1, 10**6) if kind < 0.3 else \
            rng.randrange(10**6, 5 * 10**10)
        now = min(end, now + step)
        out.append(now)
    return out


def _feed(board: Board, edges: list, steps: list[int], writes: list) -> tuple[list, list]:
    packets, trace, i, w, now = [], [], 0, 0, 0
    for until in steps:
        while w < len(writes) and writes[w][0] < until:
            board.write(*writes[w])
            w += 1
        chunk = []
        while i < len(edges) and edges[i].time_ps < until:
            chunk.append(edges[i])
            i += 1
        packets += board.advance(until, chunk)
        trace += board.take_frame_trace()
        now = until
    assert i == len(edges) and now == steps[-1]
    return packets, trace


def test_step_size_does_not_matter():
    """One input in one huge advance, in 20 ms steps and in hundreds of random ones (zero-length and 1 ps
    among them): the Python and native boards agree in each, and every split gives the same stream."""
    duration = 6
    edges, rotor = _paper_edges(39, duration)
    config = dataclasses.replace(load_rig(preset="paper", seed=39).board, status_interval_ms=250)
    kw = dict(sensor_count=3, device_id=5, seed=39, nominal_rotor_hz=rotor, trace=True)
    writes = [(2 * 10**12 + 17, protocol.encode(protocol.SetStream(protocol.StreamMode.PER_PULSE, 100, seq=1))),
              (4 * 10**12, protocol.encode(protocol.SetStream(protocol.StreamMode.PER_REVOLUTION, 250, seq=2)))]
    end = duration * 10**12
    splits = [[end], list(range(STEP_PS, end + 1, STEP_PS)), _steps(random.Random(1), end),
              _steps(random.Random(2), end)]
    assert max(len(s) for s in splits) > 300
    results = []
    for steps in splits:
        python, native = pair(config, **kw)
        want, got = _feed(python, edges, steps, writes), _feed(native, edges, steps, writes)
        assert got[0] == want[0], first_difference(want[0], got[0])
        assert got[1] == want[1] and repr(got[1]) == repr(want[1])
        assert_same_state(python, native)
        results.append(got)
    assert all(r == results[0] for r in results)
    assert len(results[0][1]) > 300


@pytest.mark.parametrize("pure_python", [False, True], ids=["native", "DUALSWEEP_PURE_PYTHON=1"])
def test_the_golden_stream_with_each_engine(pure_python, monkeypatch):
    if pure_python:
        monkeypatch.setenv("DUALSWEEP_PURE_PYTHON", "1")
    else:
        monkeypatch.delenv("DUALSWEEP_PURE_PYTHON", raising=False)
    made = _count_engines(monkeypatch)
    golden = runpy.run_path(str(GOLDEN_TEST))
    assert golden["record"]() == json.loads(golden["GOLDEN"].read_text())
    assert made == ({"native": 0, "python": 2} if pure_python else {"native": 2, "python": 0})


def _count_engines(monkeypatch) -> dict[str, int]:
    """Counts the Boards made from now on by the engine they run."""
    made = {"native": 0, "python": 0}
    original = Board.__init__

    def init(self, *args, **kw):
        original(self, *args, **kw)
        made["native" if self.engine is not None else "python"] += 1
    monkeypatch.setattr(Board, "__init__", init)
    return made


def test_selection():
    config = load_rig(preset="paper").board
    env = os.environ.get("DUALSWEEP_PURE_PYTHON")
    assert use_native(config, None) == (env != "1")
    assert use_native(config, True) and not use_native(config, False)
    arm = dataclasses.replace(config, firmware="arm")
    assert not use_native(arm, None) and not use_native(arm, False)
    with pytest.raises(ValueError, match=r"Board\(native=True\) runs the model firmware"):
        use_native(arm, True)


def test_without_the_extension_the_python_path_runs(monkeypatch):
    config = load_rig(preset="paper").board
    monkeypatch.setattr(board_engine, "lib", None)  # as when `from ._board import ...` failed
    assert not available()
    b = Board(config, sensor_count=3, device_id=0, seed=1, nominal_rotor_hz=15.0)
    assert b.engine is None and isinstance(b.chip, Chip)
    with pytest.raises(ValueError, match="native board engine is not built"):
        Board(config, sensor_count=3, device_id=0, seed=1, nominal_rotor_hz=15.0, native=True)


# a short run whose stream and trace are hashed; run in a fresh interpreter that cannot import the extension
_PROBE = """
import hashlib, sys
sys.modules["firmware_model.native._board"] = None  # `import` of it raises ImportError
import tomllib
from importlib import resources
import protocol
from dualsweep.rig import load_rig
from emulator import World, WorldConfig
from firmware_model import Board
from firmware_model.native import board_engine

def probe(**kw):
    rig = load_rig(preset="paper", seed=40)
    table = tomllib.loads((resources.files("emulator") / "presets" / "paper.toml").read_text())
    world = World(WorldConfig.from_table(table), 40)
    b = Board(rig.board, sensor_count=3, device_id=1, seed=40, nominal_rotor_hz=15.0, trace=True, **kw)
    b.write(10**11, protocol.encode(protocol.GetInfo(seq=1)))
    h = hashlib.sha256()
    for until in range(2 * 10**10, 3 * 10**12 + 1, 2 * 10**10):
        for t, d in b.advance(until, world.advance(until)):
            h.update(b"%d:%s;" % (t, d.hex().encode()))
        h.update(repr(b.take_frame_trace()).encode())
    return h.hexdigest() + " " + str(b.handler_cycles) + " " + ("native" if b.engine is not None else "python")

if __name__ == "__main__":
    print(board_engine.IMPORT_ERROR is not None, probe())
"""


def test_an_import_error_falls_back_to_the_same_bytes(tmp_path):
    script = tmp_path / "probe.py"
    script.write_text(_PROBE)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    env.pop("DUALSWEEP_PURE_PYTHON", None)
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    fallback = done.stdout.split()
    assert fallback[0] == "True" and fallback[-1] == "python"
    namespace: dict = {}
    exec(compile(_PROBE.replace('sys.modules["firmware_model.native._board"] = None', ""), "probe", "exec"),
         namespace)
    native = namespace["probe"](native=True).split()
    assert native[-1] == "native" and native[:2] == fallback[1:3]


@pytest.mark.parametrize("edges,message", [
    ("late", r"edge at \d+ ps is outside \[0, 1000000000\) or out of order"),
    ("order", r"edge at \d+ ps is outside \[0, 1000000000\) or out of order"),
    ("sensor", r"edge of sensor 3: this board has 3 sensors"),
])
def test_bad_edges_are_refused_alike(edges, message):
    from emulator import Edge
    bad = {"late": [Edge(10**9, 0, 0, True)], "order": [Edge(500, 0, 0, True), Edge(400, 0, 0, False)],
           "sensor": [Edge(500, 0, 3, True)]}[edges]
    for native in (False, True):
        b = Board(load_rig(preset="paper").board, sensor_count=3, device_id=0, seed=1, nominal_rotor_hz=15.0,
                  native=native)
        with pytest.raises(ValueError, match=message):
            b.advance(10**9, bad)



def test_the_native_engine_refuses_times_beyond_its_int64_range():
    b = Board(load_rig(preset="paper").board, sensor_count=3, device_id=0, seed=1, nominal_rotor_hz=15.0,
              native=True)
    with pytest.raises(ValueError, match=r"native board engine runs to 4611686018427387904 ps .*native=False"):
        b.advance(board_engine.MAX_PS, [])
    assert b.now_ps == 0
    b.advance(3 * 10**12, [])  # still usable: the refused call changed nothing
    assert b.now_ps == 3 * 10**12 and b.firmware.tx_seq > 0  # Status frames went out
