"""The C core is the Python firmware: boards running firmware/core natively and boards running
firmware_model's Firmware, on the same world edges and host commands, give byte-identical streams
(arrival ps and bytes), the same frame trace, handler cycles and counters, over more than 10^6 edges.

Each world run drives three objects (the preset's, twelve sensors of which eight are on GPIO, and six)
through the emulator's World, and writes a schedule of commands into each board: GetInfo, Ping,
SetStream per revolution / per pulse / off / per sweep with several Status intervals, ResetCounters, the
conformance suite's malformed commands, damaged, merged, oversize and flooding frames. The station
runs feed one object's synthetic edges of two and four base stations, time-division and free-running,
with the same schedule of commands.
"""
from __future__ import annotations

import dataclasses

import pytest

import protocol
from dualsweep.rig import load_rig
from emulator import World, WorldConfig
from firmware_model import Board
from tests.helpers.native_core import command_schedule, compiler, dozen, lockstep, native_board, python_state, world_table
from tests.helpers.stations_edges import station_edges

pytestmark = pytest.mark.skipif(compiler() is None, reason="no host C compiler (gcc, cc or $CC) for firmware/core")

STEP_PS = 20 * 10**9  # dualsweep run's step


@dataclasses.dataclass(frozen=True)
class Run:
    name: str
    preset: str
    seed: int
    duration_s: int
    min_edges: int                 # what the run must feed each firmware; the runs' sum is over 10^6
    board: dict = dataclasses.field(default_factory=dict)


RUNS = [
    Run("paper", "paper", 11, 70, 250_000),
    Run("ideal-per-revolution", "ideal", 12, 70, 250_000, {"stream": "per_revolution", "status_interval_ms": 100}),
    Run("paper-prescaled-fast-crystal", "paper", 13, 70, 250_000,
        {"prescaler": 2, "crystal_ppm": 150.0, "sync_tolerance_us": 50, "lock_syncs": 5, "unlock_misses": 1,
         "forward_broadcast": False, "status_interval_ms": 250}),
    # slow handlers and main loop, small rings, a slow line: overwritten captures, a full edge ring,
    # a full TX ring and a full command queue all happen on the world's own edges
    Run("paper-overloaded", "paper", 14, 70, 250_000,
        {"capture_handler_cycles": 1500, "gpio_handler_cycles": 2000, "main_edge_cycles": 3000,
         "main_frame_cycles": 20_000, "edge_buffer_entries": 4, "tx_buffer_bytes": 128, "baud": 9600,
         "usb_packet_bytes": 16, "status_interval_ms": 20}),
    # per pulse from power-on: a SweepStart and Crossings, until the schedule switches the mode
    Run("paper-per-pulse", "paper", 15, 40, 140_000, {"stream": "per_pulse", "status_interval_ms": 100}),
]
assert sum(r.min_edges for r in RUNS) >= 10**6


@pytest.mark.parametrize("run", RUNS, ids=lambda r: r.name)
def test_native_core_streams_are_the_python_firmwares(run, tmp_path):
    table = world_table(run.preset, dozen(tmp_path / "dozen.toml"))
    rig = load_rig(preset=run.preset, seed=run.seed)
    config = dataclasses.replace(rig.board, **run.board)
    world_config = WorldConfig.from_table(table)
    world = World(world_config, run.seed)
    kw = [dict(sensor_count=o.constellation.size, device_id=i + 1, seed=run.seed,
               nominal_rotor_hz=world_config.rotor_rate_hz, trace=True) for i, o in enumerate(world.objects)]
    assert [k["sensor_count"] for k in kw][1:] == [12, 6]
    python = [Board(config, native=False, **k) for k in kw]
    native = [native_board(config, **k) for k in kw]
    pending = command_schedule(run.duration_s, len(python))
    edges_fed = 0
    sent = [0] * len(python)
    overruns = ring_full = 0  # seen in any step (ResetCounters clears the counters)
    for until in range(STEP_PS, run.duration_s * 10**12 + 1, STEP_PS):
        while pending and pending[0][0] < until:
            t, i, data = pending.pop(0)
            python[i].write(t, data)
            native[i].write(t, data)
        edges = world.advance(until)
        for i, (p, n) in enumerate(zip(python, native)):
            mine = [e for e in edges if e.object_id == i]
            edges_fed += len(mine)
            want, got = p.advance(until, mine), n.advance(until, mine)
            assert got == want, f"object {i}: the streams part before {until} ps: {first_difference(want, got)}"
            assert n.take_frame_trace() == p.take_frame_trace(), f"object {i}: the frame traces part before {until} ps"
            sent[i] += sum(len(d) for _, d in want)
            overruns = max(overruns, p.firmware.uart_overruns)
            ring_full += any(p.firmware.dropped)
    for p, n in zip(python, native):
        assert n.handler_cycles == p.handler_cycles
        assert n.firmware.state() == python_state(p.firmware)
        assert n.firmware.tx_seq == p.firmware.tx_seq
    print(f"{run.name}: {edges_fed} edges, {sum(sent)} bytes to the host, {overruns} overruns, "
          f"{ring_full} steps ending with a full edge ring")
    assert edges_fed >= run.min_edges
    assert min(sent) > 5_000  # every board streamed: the comparison is of real output
    if run.name == "paper-overloaded":  # the overload happened, as it was meant to
        assert all(p.firmware.overwritten > 0 for p in python) and overruns > 0 and ring_full > 0


def first_difference(want: list, got: list) -> str:
    for k, (a, b) in enumerate(zip(want, got)):
        if a != b:
            return f"packet {k}: python {a!r}, native {b!r}"
    return f"python sent {len(want)} packets, native {len(got)}"


@dataclasses.dataclass(frozen=True)
class StationsRun:
    name: str
    sharing: str
    stations: tuple[int, ...]      # in slot order
    rates_hz: tuple[float, ...] | None
    seed: int
    board: dict = dataclasses.field(default_factory=dict)


# Several base stations, from tests/helpers/stations_edges.py (30 s each; the last listed station goes dark
# from 9 s to 13 s and comes back): time division with two and four stations, free-running with two and
# four stations at slightly different rates (overlapping windows, every sweep MULTIPLE).
STATION_RUNS = [
    StationsRun("two-stations-time-division", "time-division", (0, 1), None, 21),
    StationsRun("four-stations-time-division-per-revolution", "time-division", (2, 0, 3, 1), None, 22,
                {"stream": "per_revolution", "status_interval_ms": 100}),
    StationsRun("two-stations-free-running", "free-running", (1, 0), (15.0, 15.011), 23),
    StationsRun("four-stations-free-running-slow-main-loop", "free-running", (0, 1, 2, 3), (15.0, 15.004, 14.993, 15.009),
                24, {"main_edge_cycles": 2500, "edge_buffer_entries": 16, "unlock_misses": 2}),
    StationsRun("four-stations-free-running-per-pulse", "free-running", (3, 1, 0, 2), (15.0, 14.996, 15.007, 15.002),
                25, {"stream": "per_pulse"}),
    StationsRun("two-stations-time-division-per-pulse-slow-main-loop", "time-division", (1, 2), None, 26,
                {"stream": "per_pulse", "main_edge_cycles": 2500, "edge_buffer_entries": 16}),
]
STATIONS_S = 30
SENSORS = 6  # four on the timer captures, two on GPIO


@pytest.mark.parametrize("run", STATION_RUNS, ids=lambda r: r.name)
def test_native_core_streams_are_the_python_firmwares_with_several_stations(run):
    config = dataclasses.replace(load_rig(preset="paper", seed=run.seed).board, **run.board)
    edges = station_edges(sharing=run.sharing, stations=run.stations, duration_s=STATIONS_S, sensors=SENSORS,
                          seed=run.seed, rates_hz=run.rates_hz, dark=((run.stations[-1], 9.0, 13.0),))
    kw = dict(sensor_count=SENSORS, device_id=7, seed=run.seed, nominal_rotor_hz=15.0, trace=True)
    python, native = Board(config, native=False, **kw), native_board(config, **kw)
    decoder = protocol.Decoder()
    messages = []
    for until, chunk in lockstep((python, native), edges, command_schedule(STATIONS_S, 1), STATIONS_S, STEP_PS):
        want, got = python.advance(until, chunk), native.advance(until, chunk)
        assert got == want, f"the streams part before {until} ps: {first_difference(want, got)}"
        assert native.take_frame_trace() == python.take_frame_trace(), f"the frame traces part before {until} ps"
        for _, data in want:
            messages += decoder.feed(data)
    assert native.handler_cycles == python.handler_cycles
    assert native.firmware.state() == python_state(python.firmware)
    # the comparison is of real multi-station output: every station's Sweeps came, each station locked
    # with the cycle time division gives it
    sweeps = [m for m in messages if isinstance(m, protocol.Sweep)]
    assert {m.base_station for m in sweeps} == set(run.stations)
    cycle = len(run.stations) if run.sharing == "time-division" else 1
    state = python_state(python.firmware)
    assert [state[f"cycle{k}"] for k in run.stations] == [cycle] * len(run.stations)
    if run.sharing == "free-running":
        assert sum(any(p.flags & protocol.PulseFlags.MULTIPLE for p in m.pulses) for m in sweeps) > len(sweeps) // 2
    if run.board.get("stream") == "per_pulse":  # real per-pulse output of every station
        crossings = [m for m in messages if isinstance(m, protocol.Crossing)]
        starts = [m for m in messages if isinstance(m, protocol.SweepStart)]
        assert {m.base_station for m in crossings} == {m.base_station for m in starts} == set(run.stations)
        assert len(crossings) > 4 * len(starts)
    print(f"{run.name}: {len(edges)} edges, {len(sweeps)} sweeps "
          f"{ {k: sum(m.base_station == k for m in sweeps) for k in run.stations} }")
