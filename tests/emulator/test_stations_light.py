"""Several base stations: each station's light where its pose and turn put it, worked out by hand.

Three stations at hand-made poses see one still sensor: its crossing angles are atan2 in each
station's frame; under time division station k (listed k-th of N) flashes and sweeps only in the
revolutions r = k mod N, with its own P1 -> P2 spacing and its own broadcast bits in order; free
running, two stations at different rates overlap on the sensor and the front end makes one pulse of
them; occluders are in the room; the frame change leaves the light alone.
"""
import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from emulator import World, WorldConfig
from emulator.config import ObjectConfig, Sphere
from emulator.trajectory_config import Static
from protocol import broadcast
from protocol import sync_code as sync
from protocol.constellation import Constellation

from tests.helpers.world import preset_table, pulses

T0 = 1e12 / 15          # ps per revolution at 15 Hz
FIRST = 1e9             # first_sync_s = 0.001
P = np.array([0.3, 0.2, 1.1])   # the sensor, room frame
C30, S30 = math.cos(math.radians(30)), math.sin(math.radians(30))
# (station id, position, quaternion [w, x, y, z] station -> room), and the sensor in that station's
# frame worked out by hand from P - position and the station's axes in room coordinates.
STATIONS = [
    # +y along room +x (a -90 degree turn about z): axes x = (0, -1, 0), y = (1, 0, 0), z = (0, 0, 1)
    (2, (-2.0, 0.0, 1.0), [math.sqrt(0.5), 0.0, 0.0, -math.sqrt(0.5)], (-0.2, 2.3, 0.1)),
    (0, (0.0, -2.0, 1.0), [1.0, 0.0, 0.0, 0.0], (0.3, 2.2, 0.1)),
    # pitched 30 degrees down (-30 about x): y = (0, cos 30, -sin 30), z = (0, sin 30, cos 30)
    (3, (0.0, -2.0, 2.0), [math.cos(math.radians(15)), -math.sin(math.radians(15)), 0.0, 0.0],
     (0.3, 2.2 * C30 + 0.9 * S30, 2.2 * S30 - 0.9 * C30)),
]


def _angles(q):
    return math.atan2(q[1], q[0]), math.atan2(q[1], q[2])


def _config(stations, sharing="time-division", preset="ideal", objects=(), **overrides) -> WorldConfig:
    table = preset_table(preset)
    del table["base_station"]
    table.pop("objects")
    table["room"] = {"sharing": sharing}
    table["base_stations"] = stations
    for key, value in overrides.items():
        table[key] = {**table.get(key, {}), **value}
    return dataclasses.replace(WorldConfig.from_table(table), objects=tuple(objects))


def _sensor_object(normal=(-1.0, -1.0, 0.2)):
    """Three sensors (sensor 0 at P), all facing `normal`, identity pose."""
    positions = np.array([P, P + [0.05, 0.0, 0.0], P + [0.0, 0.0, 0.05]])
    normals = np.tile(np.asarray(normal) / np.linalg.norm(normal), (3, 1))
    return ObjectConfig(Constellation("t", positions, normals), Static((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)))


def _three_stations(**kw):
    return _config([{"station_id": sid, "position_m": list(pos), "orientation": q} for sid, pos, q, _ in STATIONS],
                   objects=[_sensor_object()], **kw)


def test_time_division_puts_each_stations_syncs_and_lasers_in_its_own_revolutions():
    revs = 9
    world = World(_three_stations(), seed=1)
    edges = world.advance(int(FIRST + revs * T0 - 1e6))
    rise, fall = pulses(edges, 0, 0)
    centre, width = (rise + fall) / 2, fall - rise
    assert len(rise) == 6 * revs            # per revolution: two sync pairs and two laser pulses
    for r in range(revs):
        sid, _, _, q = STATIONS[r % 3]
        az, el = _angles(q)
        z = FIRST + r * T0
        spacing = sync.STATION_SPACING_S[sid] * 1e12
        got = slice(6 * r, 6 * r + 6)
        c, w, ri = centre[got], width[got], rise[got]
        assert abs(c[0] - (z + 30e6)) <= 2 and abs(w[0] - 60e6) < 1e3         # azimuth P1, 60 us
        assert abs(ri[1] - (z + spacing)) < 1e3                                # P2 at this station's spacing
        assert abs(c[2] - (z + T0 * az / (2 * math.pi))) <= 2                  # azimuth laser
        assert abs(c[3] - (z + T0 / 2 + 50e6)) <= 2 and abs(w[3] - 100e6) < 1e3 # elevation P1, 100 us
        assert abs(ri[4] - (z + T0 / 2 + spacing)) < 1e3
        assert abs(c[5] - (z + T0 / 2 + T0 * el / (2 * math.pi))) <= 2         # elevation laser
    crossings = [c for c in world.take_crossings() if c.sensor == 0]
    assert len(crossings) == 2 * revs and all(c.lit for c in crossings)
    for c in crossings:
        r = int((c.time_ps - FIRST) // T0)
        sid, _, _, q = STATIONS[r % 3]
        assert c.station == sid
        assert c.angle_rad == pytest.approx(_angles(q)[c.axis], abs=1e-12)
        assert np.allclose(c.position, P, atol=1e-15)


def test_each_station_sends_its_own_broadcast_record_bit_after_bit():
    stations = [{"station_id": 1, "position_m": [0.0, -2.0, 1.0], "orientation": [1.0, 0.0, 0.0, 0.0]},
                {"station_id": 3, "position_m": [-2.0, 0.0, 1.0], "look_at_m": [0.0, 0.0, 1.0],
                 "elevation_rotor": {"fan_tilt_rad": 0.002}}]
    world = World(_config(stations, objects=[_sensor_object()]), seed=1)
    revs = 48
    rise, fall = pulses(world.advance(int(FIRST + revs * T0 - 1e6)), 0, 0)
    bits = {1: [], 3: []}
    for i in range(len(rise) - 1):
        gap = (rise[i + 1] - rise[i]) * 1e-12
        sid = next((s for s in (1, 3) if abs(gap - sync.STATION_SPACING_S[s]) < 1e-6), None)
        if sid is not None and abs((fall[i] - rise[i]) * 1e-12 - 60e-6 * (1 + 2 / 3 * (len(bits[sid]) % 2))) < 2e-6:
            bits[sid].append(int(abs((fall[i + 1] - rise[i + 1]) * 1e-12 - sync.P2_WIDTH_S[1]) < 2e-6))
    for sid, tilt_el in ((1, 0.0), (3, 0.002)):
        record = broadcast.frame_bits(broadcast.encode_payload(sid, 15.0, (0, 0, 0), (0, 0, 0), 0.0, tilt_el))
        assert len(bits[sid]) == revs       # revs / 2 active revolutions, two syncs each
        assert bits[sid] == list(record[:revs])


def test_free_running_stations_overlap_and_the_front_end_makes_one_pulse_of_them():
    a = {"station_id": 0, "position_m": [0.0, -2.0, 1.0], "orientation": [1.0, 0.0, 0.0, 0.0]}
    b = {"station_id": 1, "position_m": [-2.0, 0.0, 1.0], "look_at_m": [0.0, 0.0, 1.0],
         "rotor_rate_hz": 15.1, "first_sync_s": 0.003}
    until = int(2.0e12)

    def sensor_pulses(stations):
        world = World(_config(stations, "free-running", objects=[_sensor_object()]), seed=1)
        r, f = pulses(world.advance(until), 0, 0)
        return list(zip(r.tolist(), f.tolist()))

    alone = sorted(sensor_pulses([a]) + sensor_pulses([b]))
    # The front end by hand: light above threshold from either station is one pulse from the first
    # rise to the last fall of the overlapping ones.
    expected = []
    for r, f in alone:
        if expected and r <= expected[-1][1] + 1:
            expected[-1] = (expected[-1][0], max(expected[-1][1], f))
        else:
            expected.append((r, f))
    both = sensor_pulses([a, b])
    merged = len(alone) - len(expected)
    assert merged >= 2                       # b's syncs drift 0.44 ms a revolution past a's: they meet
    assert len(both) == len(expected)
    assert np.max(np.abs(np.array(both) - np.array(expected))) <= 1
    widest_alone = max(f - r for r, f in alone)
    assert max(f - r for r, f in both) > widest_alone   # a merged pulse is wider than any one station's


def test_occluders_are_in_the_room_and_block_only_the_stations_behind_them():
    # A 4 cm ball halfway between station id 0 (at (0, -2, 1)) and the sensor: only its light is cut.
    ball = {"center_m": list((P + np.array([0.0, -2.0, 1.0])) / 2), "radius_m": 0.04}
    cfg = dataclasses.replace(_three_stations(), occluders=(Sphere(tuple(ball["center_m"]), ball["radius_m"]),))
    world = World(cfg, seed=1)
    world.advance(int(FIRST + 6 * T0))
    lit = {}
    for c in world.take_crossings():
        if c.sensor == 0:
            lit.setdefault(c.station, set()).add(c.lit)
    assert lit == {2: {True}, 0: {False}, 3: {True}}


def test_a_station_moved_with_its_object_sees_the_same_light():
    """Room frame = station frame moved: a station at (R, t) and an object at room pose (R R_s, R s + t)
    give the same edges as the one-station form with the object at (R_s, s), imperfections and all."""
    s, q_s = np.array([0.2, 1.2, 0.1]), [math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0]   # faces the station (-y)
    position, target = np.array([1.0, -2.0, 1.5]), np.array([0.5, 0.0, 1.2])
    # The look-at rotation by hand: y towards the target, z = room z less its y part, x = y cross z.
    y = (target - position) / np.linalg.norm(target - position)
    z = np.array([0.0, 0.0, 1.0]) - y[2] * y
    z /= np.linalg.norm(z)
    R = np.stack([np.cross(y, z), y, z], -1)
    room_rot = Rotation.from_matrix(R) * Rotation.from_quat([*q_s[1:], q_s[0]])
    xyzw = room_rot.as_quat()
    paper = preset_table("paper")
    quad = Constellation.load("quad")
    moved = _config([{"position_m": list(position), "look_at_m": list(target),
                      "azimuth_rotor": paper["base_station"]["azimuth_rotor"],
                      "elevation_rotor": paper["base_station"]["elevation_rotor"]}], preset="paper",
                    objects=[ObjectConfig(quad, Static(tuple(R @ s + position), (xyzw[3], *xyzw[:3])))])
    table = preset_table("paper")
    table.pop("objects")
    home = dataclasses.replace(WorldConfig.from_table(table), objects=(ObjectConfig(quad, Static(tuple(s), tuple(q_s))),))
    until = int(1.5e12)
    e_moved, e_home = World(moved, seed=4).advance(until), World(home, seed=4).advance(until)
    assert len(e_moved) == len(e_home) > 4 * 4 * 20
    assert [(e.sensor, e.rising) for e in e_moved] == [(e.sensor, e.rising) for e in e_home]
    assert max(abs(a.time_ps - b.time_ps) for a, b in zip(e_moved, e_home)) <= 1


def test_free_running_stations_of_very_different_rates_give_the_same_edges_whatever_the_steps():
    """1, 15 and 60 Hz stations (chunks of 64 s, 4.3 s and 1.1 s): every revolution of each is there,
    and advancing in uneven steps changes nothing."""
    stations = [{"station_id": 0, "position_m": [0.0, -2.0, 1.0], "orientation": [1.0, 0.0, 0.0, 0.0]},
                {"station_id": 1, "position_m": [-2.0, 0.0, 1.0], "look_at_m": [0.0, 0.0, 1.0],
                 "rotor_rate_hz": 60.0, "first_sync_s": 0.5},
                {"station_id": 2, "position_m": [0.5, -3.0, 1.2], "look_at_m": list(P),
                 "rotor_rate_hz": 1.0, "first_sync_s": 3.0}]
    cfg = _config(stations, "free-running", preset="paper", objects=[_sensor_object()])
    until = int(20e12)
    whole = World(cfg, 1)
    edges = whole.advance(until)
    stepped, again = World(cfg, 1), []
    t, rng = 0, np.random.default_rng(0)
    while t < until:
        t = min(until, t + int(rng.integers(1, 3e12)))
        again += stepped.advance(t)
    assert edges == again
    assert all(a.time_ps <= b.time_ps for a, b in zip(edges, edges[1:]))
    crossings = whole.take_crossings()
    # every revolution begun by 20 s, both rotors, 3 sensors (the drop probability aside)
    for sid, rate, start in ((0, 15.0, 0.001), (1, 60.0, 0.5), (2, 1.0, 3.0)):
        revs = math.ceil((20.0 - start) * rate - 0.5)   # the elevation crossing lies in the second half
        n = sum(1 for c in crossings if c.station == sid)
        assert abs(n - 2 * 3 * revs) <= 6, (sid, n, revs)
