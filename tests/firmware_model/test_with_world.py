"""The board on the emulator's edges: the ideal chain is exact to one tick; runs are reproducible."""
import dataclasses
import math

from dualsweep.rig import load_rig
from emulator import World
from firmware_model import Board
from protocol import Decoder, Sweep

DURATION_PS = 2 * 10**12
STEP_PS = 10**10


def run_rig(preset="ideal", seed=None, board_config=None):
    rig = load_rig(preset=preset, seed=seed)
    world = World(rig.world, rig.seed)
    config = board_config or rig.board
    boards = [Board(config, sensor_count=o.constellation.size, device_id=i, seed=rig.seed,
                    nominal_rotor_hz=rig.world.rotor_rate_hz) for i, o in enumerate(world.objects)]
    streams = [bytearray() for _ in boards]
    edges_seen = []
    for until in range(STEP_PS, DURATION_PS + 1, STEP_PS):
        edges = world.advance(until)
        edges_seen += edges
        for i, b in enumerate(boards):
            for _, data in b.advance(until, [e for e in edges if e.object_id == i]):
                streams[i] += data
    return world, boards, streams, edges_seen


def sweeps(stream):
    return [m for m in Decoder().feed(bytes(stream)) if isinstance(m, Sweep)]


def test_ideal_sweep_ticks_are_the_true_angles_within_one_tick():
    # ideal rig: rotors exact, crystal exact, so a sensor at sweep-plane angle a is crossed
    # a / 2pi * 4,800,000 ticks after its sync's zero; the pulse centre (rise + fall) / 2 must say so
    world, boards, streams, _ = run_rig("ideal")
    b = boards[0]
    crossings = [c for c in world.crossings if c.object_id == 0 and c.lit]
    errors = []
    for m in sweeps(streams[0]):
        assert m.period_ticks == 72_000_000 // 15
        sync_ps = b.tick_to_ps(m.sync_tick)
        for s, p in enumerate(m.pulses):
            if not p.seen:
                continue
            crossing = [c for c in crossings if c.sensor == s and c.axis == m.axis
                        and sync_ps < c.time_ps < sync_ps + world.rotor_period_ps // 2]
            assert len(crossing) == 1
            true_ticks = crossing[0].angle_rad / (2 * math.pi) * m.period_ticks
            errors.append((p.rise + p.fall) / 2 - true_ticks)
    assert len(errors) > 100
    assert max(abs(e) for e in errors) <= 1.0, (min(errors), max(errors))


def test_same_seed_same_bytes_other_seed_other_bytes():
    a = run_rig("paper", seed=3)[2]
    b = run_rig("paper", seed=3)[2]
    c = run_rig("paper", seed=4)[2]
    assert a == b and len(a[0]) > 1000
    assert a != c


def test_crystal_error_scales_ticks_but_not_angle_ratios():
    rig = load_rig(preset="ideal")
    fast = dataclasses.replace(rig.board, crystal_ppm=50.0)
    _, boards_fast, streams_fast, _ = run_rig("ideal", board_config=fast)
    _, _, streams_ideal, _ = run_rig("ideal")
    ppm = boards_fast[0].crystal_ppm
    assert abs(ppm) > 1
    fs, ideal = sweeps(streams_fast[0]), sweeps(streams_ideal[0])
    assert len(fs) == len(ideal)
    for f, i in zip(fs, ideal):
        assert abs(f.period_ticks - i.period_ticks * (1 + ppm * 1e-6)) <= 2
        for pf, pi in zip(f.pulses, i.pulses):
            if pf.seen:
                assert abs(pf.rise / f.period_ticks - pi.rise / i.period_ticks) * i.period_ticks <= 2.0  # each side quantised to a tick


def test_output_does_not_depend_on_the_advance_step():
    rig = load_rig(preset="paper")
    world = World(rig.world, rig.seed)
    edges = world.advance(10**12)
    streams = []
    for step in (10**10, 10**9, 37 * 10**9 + 1):
        b = Board(rig.board, sensor_count=world.objects[0].constellation.size, device_id=0, seed=rig.seed,
                  nominal_rotor_hz=rig.world.rotor_rate_hz)
        out, i, now = [], 0, 0
        while now < 10**12:
            now = min(10**12, now + step)
            j = i
            while j < len(edges) and edges[j].time_ps < now:
                j += 1
            out += b.advance(now, [e for e in edges[i:j] if e.object_id == 0])
            i = j
        streams.append((b"".join(d for _, d in out), [t for t, _ in out]))
    assert streams[0][0] and streams[0] == streams[1] == streams[2]
