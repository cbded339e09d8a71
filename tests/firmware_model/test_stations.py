"""Several base stations, on hand-made edges: the board locks to each station by its sync code,
learns each one's cycle under time division, tags its Sweeps, and keeps each station's lock, windows,
sweep index and broadcast apart. Every test runs on the Python firmware and on the C core.

At 15 Hz a revolution is PERIOD = 4,800,000 cycles (HALF = 2,400,000); the quiet config latches an
edge 3 cycles after it and CT32B0 starts at BOOT = 72,000, so a sync at cycle c has tick c + 3 - BOOT.
The sync tolerance is 200 us = 14,400 ticks. A station's window ends where its rotor reaches the
other axis' zero less the tolerance: an azimuth window at its elevation sync of the same revolution,
an elevation window one period after its azimuth sync.
"""
from __future__ import annotations

import pytest

from firmware_model import Board
from firmware_model.sync_spec import build_sync_spec
from protocol import BaseStationInfo, PulseFlags, Sweep, broadcast
from tests.helpers.firmware import (HALF, LASER, PERIOD_15HZ as PERIOD, STATION_SHIFT, T0, WIDTH, free_running_edges,
                                    messages, ps, quiet_config, revolution_edges, run, station_pulses,
                                    sync_pair, tdm_edges, tick)
from tests.helpers.native_core import compiler, native_board

TOL = 14_400          # 200 us in ticks at 72 MHz
BOOT = 72_000
KINDS = ["python", pytest.param("native", marks=pytest.mark.skipif(compiler() is None, reason="no host C compiler"))]


def make_board(kind: str, config=None, sensors: int = 4) -> Board:
    kw = dict(sensor_count=sensors, device_id=0, seed=1, nominal_rotor_hz=15.0, trace=True)
    config = config or quiet_config()
    return Board(config, **kw) if kind == "python" else native_board(config, **kw)


def stations_of(b: Board) -> list:
    """(locked, cycle, misses) of each station, from either firmware."""
    fw = b.firmware
    if hasattr(fw, "stations"):
        return [(bool(st.locked), st.cycle, st.misses) for st in fw.stations]
    state = fw.state()
    return [(bool(state[f"locked{k}"]), state[f"cycle{k}"], state[f"misses{k}"]) for k in range(4)]


def sweeps_with_close(b: Board, packets) -> list[tuple[Sweep, int]]:
    """Each Sweep with the ps its window closed at (the frame trace)."""
    close = {t.seq: t.window_close_ps for t in b.take_frame_trace()}
    return [(m, close[m.seq]) for m in messages(packets) if isinstance(m, Sweep)]


def check_time_division(kind: str, order: tuple[int, ...], revs: int) -> None:
    """The rotors turn 0.1 % slower than the board's nominal 15 Hz, so a window end from the station's
    own measured period (the rule) and one from the nominal half period (the fallback) are 2,400 apart."""
    n = len(order)
    period = PERIOD + 4_800
    b = make_board(kind)
    got = sweeps_with_close(b, run(b, tdm_edges(revs, order, period=period), T0 + (revs + 1) * period))
    for slot, station in enumerate(order):
        mine = [(m, c) for m, c in got if m.base_station == station]
        # it locks at its third sync: azimuth of its first revolution, elevation, azimuth n revolutions later
        revolutions = range(slot + n, revs, n)
        assert [(m.sync_tick, m.axis) for m, _ in mine] == [(tick(T0 + r * period + a * (period // 2)), a)
                                                            for r in revolutions for a in (0, 1)]
        assert [m.sweep_index for m, _ in mine] == list(range(2 * len(revolutions)))
        for m, closed in mine:
            assert m.period_ticks == period  # ticks per rotor revolution, not per cycle of n
            assert all(p.flags == PulseFlags.SEEN and p.rise == LASER[s] + 7 * m.axis + STATION_SHIFT * station
                       and p.fall == p.rise + WIDTH for s, p in enumerate(m.pulses))
            # azimuth: at its elevation sync (n periods after its last); elevation: one period after its
            # azimuth sync (the next slot's azimuth sync): both half a period after the window's own sync
            start = m.sync_tick + BOOT - 3
            assert closed == ps(start + period // 2 + 3 - TOL)
        assert stations_of(b)[station][:2] == (True, n)
    assert {m.base_station for m, _ in got} == set(order)


@pytest.mark.parametrize("kind", KINDS)
def test_two_stations_in_time_division(kind):
    check_time_division(kind, (0, 1), 12)


@pytest.mark.parametrize("kind", KINDS)
def test_four_stations_in_time_division_in_any_slot_order(kind):
    check_time_division(kind, (1, 3, 0, 2), 22)


@pytest.mark.parametrize("kind", KINDS)
def test_free_running_stations_overlap_and_see_each_others_pulses(kind):
    """Station 1 a quarter revolution after station 0, 2,400 cycles (0.05 %) slower. Every window of one
    holds the other's laser pulses of the same sensor (MULTIPLE); its own come first and, as wide,
    are kept. Worked out for revolution r, A = T0 + r PERIOD: station 0's azimuth window [A, A + 2.4M),
    station 1's azimuth pulses at A + 1.8M + 2,400 r .. ; station 1's azimuth window [A + 1.2M, A + 3.6M),
    station 0's elevation pulses at A + 3.0M ..; and so on around the revolution."""
    periods = {0: PERIOD, 1: PERIOD + 2_400}
    b = make_board(kind)
    got = sweeps_with_close(b, run(b, free_running_edges(8, periods, {0: 0, 1: PERIOD // 4}), T0 + 9 * PERIOD))
    for station, period in periods.items():
        mine = [(m, c) for m, c in got if m.base_station == station]
        phase = 0 if station == 0 else PERIOD // 4
        revolutions = range(1, 8)  # locked at the azimuth sync of revolution 1 (the third), cycle 1
        assert [(m.sync_tick, m.axis) for m, _ in mine] == [(tick(T0 + phase + r * period + a * (period // 2)), a)
                                                            for r in revolutions for a in (0, 1)]
        assert [m.sweep_index for m, _ in mine] == list(range(14))
        for i, (m, closed) in enumerate(mine):
            assert m.period_ticks == period
            # station 1's last elevation window would hold station 0's revolution 8, which never comes
            last = station == 1 and i == len(mine) - 1
            flags = PulseFlags.SEEN | (0 if last else PulseFlags.MULTIPLE)
            assert all(p.flags == flags and p.rise == LASER[s] + 7 * m.axis + STATION_SHIFT * station
                       for s, p in enumerate(m.pulses))
            start = m.sync_tick + BOOT - 3
            assert closed == ps(start + period // 2 + 3 - TOL)  # the other axis' zero, half its period later
        assert stations_of(b)[station][:2] == (True, 1)
    # the two stations' windows really were open together: station 1's azimuth window opened before
    # station 0's closed
    az0 = [c for m, c in got if m.base_station == 0 and m.axis == 0]
    az1 = [m.sync_tick for m, _ in got if m.base_station == 1 and m.axis == 0]
    assert all(ps(t + BOOT - 3) < c for t, c in zip(az1, az0))


@pytest.mark.parametrize("kind", KINDS)
def test_a_station_that_goes_dark_unlocks_and_the_other_keeps_its_lock(kind):
    """Two stations in time division; station 1 (revolutions 1, 3, 5) is dark from revolution 7 on. Its
    last sync is its elevation sync of revolution 5; it expects its azimuth sync 2 periods after that of
    revolution 5, misses it at its timeout (revolution 7's azimuth + 2 x 14,400 + the longest sync
    pair), coasts, misses revolution 7's elevation and revolution 9's azimuth: the third miss unlocks it."""
    b = make_board(kind)
    span = build_sync_spec(72_000_000).span  # the longest sync pair the decoder waits for, in ticks
    items = tdm_edges(16, (0, 1), stop={1: 7})
    third_miss = T0 + 9 * PERIOD + 3 + 2 * TOL + span  # the cycle MR3 matches (TC = cycle - BOOT)
    packets = run(b, items, third_miss - 2_000)
    assert stations_of(b)[1] == (True, 2, 2)
    packets += run(b, items, third_miss + 50_000)
    assert stations_of(b)[1][0] is False
    packets += run(b, items, T0 + 17 * PERIOD)
    sweeps = [m for m in messages(packets) if isinstance(m, Sweep)]
    assert [(m.sync_tick, m.axis) for m in sweeps if m.base_station == 0] == [
        (tick(T0 + r * PERIOD + a * HALF), a) for r in range(2, 16, 2) for a in (0, 1)]
    assert [m.sweep_index for m in sweeps if m.base_station == 0] == list(range(14))
    assert all(m.period_ticks == PERIOD for m in sweeps)
    assert [(m.sync_tick, m.axis) for m in sweeps if m.base_station == 1] == [
        (tick(T0 + r * PERIOD + a * HALF), a) for r in (3, 5) for a in (0, 1)]
    # station 0 still locked; its edges end with revolution 14, so by T0 + 17 PERIOD it has missed its
    # syncs of revolution 16 (2 periods on: azimuth, elevation) and waits for revolution 18's
    assert stations_of(b)[0] == (True, 2, 2)


@pytest.mark.parametrize("kind", KINDS)
def test_another_stations_sync_at_the_expected_time_is_not_taken_for_it(kind):
    """Station 0 alone (cycle 1) is locked; at its azimuth sync k = 6 comes station 1's sync instead. It
    is not station 0's: station 0 misses that sync (its window and index 4 are skipped) and keeps its
    lock at the elevation sync k = 7; station 1 starts acquiring; nothing is rejected."""
    start = T0 + 6 * HALF
    foreign = sync_pair(start, 0, range(4), station=1) + station_pulses(start, 0, 1, range(4))
    b = make_board(kind)
    sweeps = [m for m in messages(run(b, revolution_edges(6, skip={6}, extra=foreign), T0 + 12 * HALF))
              if isinstance(m, Sweep)]
    assert {m.base_station for m in sweeps} == {0}
    # locked at k = 2; the windows of k = 2..10 but 6 closed (k = 11's closes after the run)
    assert [(m.sweep_index, m.axis) for m in sweeps] == [(0, 0), (1, 1), (2, 0), (3, 1), (5, 1), (6, 0), (7, 1),
                                                         (8, 0)]
    assert all(p.rise == LASER[s] + 7 * m.axis for m in sweeps for s, p in enumerate(m.pulses))
    assert stations_of(b)[0] == (True, 1, 0) and stations_of(b)[1] == (False, 0, 0)
    fw = b.firmware
    assert (fw.state()["syncs_rejected"] if kind == "native" else fw.syncs_rejected) == 0


@pytest.mark.parametrize("kind", KINDS)
def test_each_stations_broadcast_reaches_the_host_as_its_own_record(kind):
    """Two stations in time division, each sending its own calibration, one bit per sync of its own:
    each record arrives as a BaseStationInfo carrying that station's id and values."""
    payloads = {0: broadcast.encode_payload(0, 15.0, (0.01, 0.0, 0.0), (0.0, 0.0, -0.02), 0.0005, -0.001),
                1: broadcast.encode_payload(1, 15.0, (-0.04, 0.0, 0.0), (0.0, 0.0, 0.03), -0.002, 0.0015)}
    bits = {k: broadcast.frame_bits(p) for k, p in payloads.items()}
    revs = 2 * (len(bits[0]) // 2 + 2)
    b = make_board(kind, quiet_config(status_interval_ms=0), sensors=1)
    packets = run(b, tdm_edges(revs, (0, 1), sensors=range(1), bits=bits), T0 + (revs + 1) * PERIOD,
                  step_cycles=7_200_000)
    infos = [m for m in messages(packets) if isinstance(m, BaseStationInfo)]
    assert [(i.base_station, i.r1_offset_um, i.r2_offset_um, i.r1_tilt_urad, i.r2_tilt_urad) for i in infos] == [
        (0, (10_000, 0, 0), (0, 0, -20_000), 500, -1000), (1, (-40_000, 0, 0), (0, 0, 30_000), -2000, 1500)]
    sweeps = [m for m in messages(packets) if isinstance(m, Sweep)]
    assert {m.base_station for m in sweeps} == {0, 1}


@pytest.mark.parametrize("kind", KINDS)
def test_a_cycle_learned_across_lost_syncs_is_learned_again(kind):
    """One station (cycle 1) whose syncs k = 2, 3 are lost during acquisition: azimuth k = 0, elevation
    k = 1, azimuth k = 4 look like a station of cycle 2 (elevation -> azimuth 3 half periods), so it locks
    at k = 4 with c = 2 and takes k = 5 (2 periods after k = 1). Its azimuth k = 6 comes one period after
    k = 4, m = 1 < c periods: too early for cycle 2, so the lock is dropped and learned again from k = 6:
    k = 6, 7, 8 lock it with c = 1 and every sync from k = 8 on is taken."""
    b = make_board(kind)
    sweeps = [m for m in messages(run(b, revolution_edges(8, skip={2, 3}), T0 + 16 * HALF)) if isinstance(m, Sweep)]
    assert [m.sync_tick for m in sweeps] == [tick(T0 + k * HALF) for k in (4, 5, 8, 9, 10, 11, 12, 13, 14)]
    assert [m.sweep_index for m in sweeps] == list(range(9))
    assert all(m.period_ticks == PERIOD for m in sweeps)
    assert stations_of(b)[0] == (True, 1, 0)
