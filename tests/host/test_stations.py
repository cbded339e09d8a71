"""Several base stations: the host tracks in the room frame from every station's sweeps.

The sweeps are synthetic protocol frames built here from the geometry alone, independent of
host.measurement: each station's frame is built from its position and the point it looks at
(+y towards it, +z as near room +z as can be), a room point goes into the station frame as
Rᵀ (p − t), and the angles are atan2(y, x) (azimuth) and atan2(y, z) (elevation); each sensor's
crossing time is found by fixed-point iteration for a moving object. The stations share the room
by time division as the rig's "time-division" sharing: station k (k-th listed) sweeps in the
revolutions r with r mod N == k, its azimuth sync at the revolution's start and its elevation
sync half a revolution later.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import protocol
from host.config import HostConfig, StationConfig
from host.ekf import Hypothesis
from host.filter import PoseTracker, TrackFlags
from host.measurement import Calibration, StationPose
from host.pipeline import CalibrationSource, EventCode, HostPipeline
from host.solvers import scalar, solve_pose
from protocol import BaseStationInfo, PulseFlags, SensorPulse, Sweep
from tests.helpers.synth import rot as rotation

TICK_HZ = 72_000_000
PERIOD = 4_800_000                  # 15 Hz rotors
PULSE = 400
OMEGA = 2 * math.pi * TICK_HZ / PERIOD
TARGET = np.array([0.0, 0.0, 1.0])
CORNERS = {0: np.array([-2.4, -2.4, 2.5]), 1: np.array([2.4, 2.4, 2.5]),
           2: np.array([2.4, -2.4, 2.5]), 3: np.array([-2.4, 2.4, 2.5])}


def look_at(position, target=TARGET) -> np.ndarray:
    """Station → room rotation: columns are the station's x, y, z axes in the room frame."""
    y = np.asarray(target, float) - position
    y /= np.linalg.norm(y)
    x = np.cross(y, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    z = np.cross(x, y)
    return np.column_stack([x, y, z])


def quaternion(R) -> tuple:
    """w-first quaternion of a rotation (w > 0 for these look-at rotations: trace > -1)."""
    w = math.sqrt(max(1.0 + np.trace(R), 0.0)) / 2.0
    return (w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w))


@dataclasses.dataclass
class Station:
    id: int
    position: np.ndarray
    R: np.ndarray                     # station -> room
    angle_error: object = None        # f(axis, plane angle) -> measured angle, default: the plane angle

    def config(self, calibration=None) -> StationConfig:
        return StationConfig(self.id, StationPose(tuple(self.position), quaternion(self.R)), calibration)

    def angles(self, room_point, axis) -> float:
        x, y, z = self.R.T @ (np.asarray(room_point) - self.position)
        a = math.atan2(y, x) if axis == 0 else math.atan2(y, z)
        return a if self.angle_error is None else self.angle_error(axis, a)


def station(k, **kw) -> Station:
    return Station(k, CORNERS[k], look_at(CORNERS[k]), **kw)


def still(R, p):
    return lambda t: (R, p)


def wandering(t):
    """The object moved by hand through the middle of the room, sensors up (+z, towards the stations)."""
    p = np.array([0.6 * math.sin(0.5 * t), 0.5 * math.sin(0.37 * t + 1.0), 1.0 + 0.2 * math.sin(0.23 * t)])
    R = rotation([0.25 * math.sin(0.41 * t), 0.2 * math.sin(0.29 * t + 0.5), 0.0]) @ rotation([0, 0, 1.5 * math.sin(0.3 * t)])
    return R, p


def sweep_frames(stations, sensors, trajectory, revolutions, *, noise_ticks=0.0, seed=0, first=1,
                 extra=None, free_running=None, blind=None):
    """(frames (encoded, DeviceInfo first), truth [(R, p)] per Sweep): time division, the k-th
    listed station in revolutions r with r mod N == k. extra(revolution) -> messages to add.
    free_running: instead every station sweeps every revolution, the k-th one's syncs that many
    revolutions (a fraction) later, and the sweeps reach the host as their windows close (half a
    revolution after their sync), so one station's sweep may come after a later one of another.
    blind(revolution, station id) -> True: that sweep sees no sensor (the object hidden from it)."""
    rng = np.random.default_rng(seed)
    n = len(stations)
    msgs = [protocol.DeviceInfo((1, 0, 0), TICK_HZ, 0, 15000, 115200, tuple(range(min(len(sensors), 4))))]
    truth, index = [], {s.id: 0 for s in stations}
    turns = ([(r, stations[r % n], 0) for r in range(first, first + revolutions)] if free_running is None else
             [(r, st, round(lag * PERIOD)) for r in range(first, first + revolutions)
              for st, lag in zip(stations, free_running)])
    pending = []
    for r, st, lag in turns:
        for axis in (0, 1):
            sync = r * PERIOD + axis * PERIOD // 2 + lag
            pulses = []
            for s in sensors:
                t = sync / TICK_HZ + 0.25 / 15.0
                for _ in range(50):
                    R, p = trajectory(t)
                    a = st.angles(R @ s + p, axis)
                    t_new = sync / TICK_HZ + a / OMEGA
                    if abs(t_new - t) < 1e-13:
                        break
                    t = t_new
                centre = round(a / (2 * math.pi) * PERIOD + rng.normal(0.0, noise_ticks) if noise_ticks else
                               a / (2 * math.pi) * PERIOD)
                hidden = blind is not None and blind(r, st.id)
                pulses.append(SensorPulse(0, 0, PulseFlags(0)) if hidden else
                              SensorPulse(centre - PULSE // 2, centre + PULSE // 2, PulseFlags.SEEN))
            pending.append((sync + PERIOD // 2, Sweep(axis, index[st.id], sync, PERIOD, tuple(pulses),
                                                       base_station=st.id)))
            index[st.id] += 1
            truth.append(trajectory(t))
        if free_running is None:
            msgs += [m for _, m in pending]
            pending = []
            if extra is not None:
                msgs += extra(r)
    msgs += [m for _, m in sorted(pending, key=lambda e: e[0])]
    frames = [protocol.encode(dataclasses.replace(m, seq=i & 0xFFFF)) for i, m in enumerate(msgs)]
    return frames, truth


def run(pipeline, frames):
    """Every PoseOutput of feeding the frames one by one (arrival: 1 ms apart)."""
    out = []
    for i, f in enumerate(frames):
        out += pipeline.feed(f, 100.0 + 1e-3 * i)
    return out


def rotation_error(A, B) -> float:
    return math.acos(min(1.0, max(-1.0, (np.trace(A.T @ B) - 1.0) / 2.0)))


@pytest.fixture
def triangle():
    return protocol.Constellation.load("paper-triangle")


@pytest.fixture
def quad():
    return protocol.Constellation.load("quad")


UP = rotation([0.1, -0.15, 0.0]) @ rotation([0, 0, 0.4])   # sensors up, a little tilted and turned
STILL_AT = np.array([0.3, -0.2, 0.9])


# -- the room frame --------------------------------------------------------------------------------

def test_station_pose_moves_room_points_into_the_station_frame():
    st = station(1)
    pose = st.config().pose
    p = np.array([0.3, -0.2, 0.9])
    # by hand: station 1 at (2.4, 2.4, 2.5) looking at (0, 0, 1): +y is along (-2.4, -2.4, -1.5)
    y = np.array([-2.4, -2.4, -1.5]) / math.sqrt(2.4 ** 2 * 2 + 1.5 ** 2)
    assert np.allclose(pose.rotation[:, 1], y)
    local = pose.to_station(p)
    assert local[1] == pytest.approx(float((p - CORNERS[1]) @ y))
    assert np.allclose(pose.to_room(local), p)
    R, q = pose.pose_to_station(UP, p)
    assert np.allclose(R, st.R.T @ UP) and np.allclose(pose.pose_to_room(R, q)[0], UP)


def test_two_stations_converge_to_the_room_pose(quad):
    stations = [station(0), station(1)]
    config = HostConfig(stations=tuple(s.config() for s in stations))
    frames, _ = sweep_frames(stations, quad.positions, still(UP, STILL_AT), 120)
    outs = run(HostPipeline(quad, config), frames)
    assert len(outs) > 200
    last = outs[-1]
    # quantisation alone (1.3 µrad at 3.5 m): micrometres
    assert np.linalg.norm(last.estimate.position - STILL_AT) < 1e-4
    assert rotation_error(last.estimate.rotation, UP) < 1e-3
    assert last.stations == (0, 1) and {o.station for o in outs} == {0, 1}
    assert not last.estimate.ambiguous


def test_stations_says_which_stations_the_estimate_used_lately(quad):
    """Station 1 loses sight of the object from revolution 60 on: within 2 revolution cycles (4
    revolutions) the poses say (0,) only, and the track goes on with station 0."""
    stations = [station(0), station(1)]
    config = HostConfig(stations=tuple(s.config() for s in stations))
    frames, _ = sweep_frames(stations, quad.positions, still(UP, STILL_AT), 120, blind=lambda r, k: k == 1 and r >= 60)
    outs = run(HostPipeline(quad, config), frames)
    cycle_s = 2 * PERIOD / TICK_HZ
    last_seen = max(o.time_s for o in outs if o.station == 1 and o.sweep_index < 60)
    for o in outs[10:]:
        expected = (0, 1) if o.time_s - last_seen <= 2 * cycle_s else (0,)
        assert o.stations == expected, (o.time_s, o.stations)
    assert outs[-1].stations == (0,) and np.linalg.norm(outs[-1].estimate.position - STILL_AT) < 1e-4
    assert outs[-1].estimate.flags & TrackFlags.COASTING == 0


def test_a_moving_object_is_tracked_in_the_room_frame(quad):
    stations = [station(0), station(1), station(2)]
    config = HostConfig(stations=tuple(s.config() for s in stations), angle_noise_ticks=50)
    frames, _ = sweep_frames(stations, quad.positions, wandering, 450, noise_ticks=50)
    outs = run(HostPipeline(quad, config), frames)
    errors = [np.linalg.norm(o.estimate.position - wandering(o.time_s)[1]) for o in outs[60:]]
    # 50 ticks (65 µrad) at ~3.5 m is 0.2 mm an angle, the range from a 10 cm object some 30 times
    # that; the object moves at up to 0.3 m/s
    assert np.median(errors) < 2e-3 and np.percentile(errors, 99) < 1e-2
    assert all(o.stations == (0, 1, 2) for o in outs[60:])
    # the same sweeps with station 0's pose alone (the others dropped): fusing is worth it
    alone = run(HostPipeline(quad, HostConfig(stations=(stations[0].config(),), angle_noise_ticks=50)), frames)
    alone_errors = [np.linalg.norm(o.estimate.position - wandering(o.time_s)[1]) for o in alone[20:]]
    assert all(o.stations == (0,) for o in alone) and np.median(errors) < 0.5 * np.median(alone_errors)


def test_free_running_stations_sweeps_out_of_order_are_fused(quad):
    """Free-running: both stations every revolution, station 1 half a revolution behind (its
    azimuth sweep with station 0's elevation sweep), each sweep reaching the host when its window
    closes: a sweep's crossings may be older than the one before it. No restart (board time goes
    back only between stations), and the pose follows the motion."""
    stations = [station(0), station(1)]
    config = HostConfig(stations=tuple(s.config() for s in stations), angle_noise_ticks=20)
    frames, _ = sweep_frames(stations, quad.positions, wandering, 300, noise_ticks=20, free_running=(0.0, 0.5))
    last_crossing = [m.sync_tick + max(p.rise for p in m.pulses)
                     for m in protocol.Decoder().feed(b"".join(frames)) if isinstance(m, Sweep)]
    assert sum(b < a for a, b in zip(last_crossing, last_crossing[1:])) > 100   # the out-of-order case, often
    pipeline = HostPipeline(quad, config)
    outs = run(pipeline, frames)
    assert pipeline.stats.board_resets == 0 and len(outs) > 1100
    errors = [np.linalg.norm(o.estimate.position - wandering(o.time_s)[1]) for o in outs[40:]]
    assert np.median(errors) < 5e-4 and np.percentile(errors, 99) < 2e-3


def test_a_station_moved_in_the_config_moves_the_poses_with_it(quad):
    """A wrong survey is not hidden: station 1 given 5 cm off shifts the fused pose (it is not
    the data that is wrong, the pose is), and alone it moves the pose by exactly those 5 cm."""
    stations = [station(1)]
    true = stations[0].config()
    moved = StationConfig(1, StationPose(tuple(CORNERS[1] + [0.05, 0, 0]), true.pose.orientation))
    frames, _ = sweep_frames(stations, quad.positions, still(UP, STILL_AT), 40)
    outs = run(HostPipeline(quad, HostConfig(stations=(moved,))), frames)
    assert np.allclose(outs[-1].estimate.position, STILL_AT + [0.05, 0, 0], atol=1e-4)


# -- the P3P ambiguity ---------------------------------------------------------------------------------

def branch_distance(triangle, st):
    """Position and rotation distance from the truth of the wrong P3P branch of one station's angles."""
    world = triangle.positions @ UP.T + STILL_AT
    az = np.array([st.angles(q, 0) for q in world])
    el = np.array([st.angles(q, 1) for q in world])
    sol = solve_pose(az, el, triangle)
    assert sol.ambiguous and len(sol.candidates) >= 2
    R, p = st.R.T @ UP, st.R.T @ (STILL_AT - st.position)
    wrong = [c for c in sol.candidates if rotation_error(c.rotation, R) > 1e-3]
    return min(rotation_error(c.rotation, R) for c in wrong), min(np.linalg.norm(c.position - p) for c in wrong)


def on_branch(outs, trajectory, constellation, stations):
    """Per pose: it is nearer the true pose than every other P3P branch of the exact angles its
    sweep's station would measure there (the branches, mapped into the room frame)."""
    by_id = {s.id: s for s in stations}
    length = 0.07
    out = []
    for o in outs:
        R, p = trajectory(o.time_s)
        st = by_id[o.station]
        world = constellation.positions @ R.T + p
        az = np.array([st.angles(q, 0) for q in world])
        el = np.array([st.angles(q, 1) for q in world])
        branches = [(st.R @ c.rotation, st.R @ c.position + st.position)
                    for c in solve_pose(az, el, constellation, method="p3p").candidates]
        dist = lambda a, b: np.linalg.norm(a[1] - b[1]) + length * rotation_error(a[0], b[0])
        true = min(range(len(branches)), key=lambda k: dist(branches[k], (R, p)))
        assert dist(branches[true], (R, p)) < 1e-6
        mine = min(range(len(branches)), key=lambda k: dist(branches[k], (o.estimate.rotation, o.estimate.position)))
        out.append(mine == true)
    return out


def test_one_station_alone_cannot_decide_a_still_triangle(triangle):
    st = station(0)
    wrong_angle, _ = branch_distance(triangle, st)
    assert wrong_angle > 0.2        # the branches are far apart: the test below can tell them
    frames, truth = sweep_frames([st], triangle.positions, still(UP, STILL_AT), 300)
    outs = run(HostPipeline(triangle, HostConfig(stations=(st.config(),))), frames)
    late = outs[len(outs) // 2:]
    assert late and all(o.estimate.ambiguous for o in late)   # both branches carried, said so


def test_two_stations_decide_the_triangle_over_a_long_run(triangle):
    stations = [station(0), station(1)]
    config = HostConfig(stations=tuple(s.config() for s in stations), angle_noise_ticks=50)
    # 2 s still (where one station never decides), then 90 s of hand motion
    first = still(*wandering(0.0))
    trajectory = lambda t: first(t) if t < 2.0 else wandering(t - 2.0)
    frames, _ = sweep_frames(stations, triangle.positions, trajectory, 1380, noise_ticks=50, seed=4)
    outs = run(HostPipeline(triangle, config), frames)
    assert len(outs) >= 2700
    steady = outs[8:]                       # from the second station's first sweeps on
    right = on_branch(steady, trajectory, triangle, stations)
    assert sum(right) >= 0.999 * len(steady), f"{len(steady) - sum(right)} of {len(steady)} off the true branch"
    assert sum(o.estimate.ambiguous for o in steady) <= 0.001 * len(steady)
    # station 0 alone on the same sweeps (station 1's dropped): undecided or wrong for a good share
    alone = run(HostPipeline(triangle, HostConfig(stations=(stations[0].config(),), angle_noise_ticks=50)), frames)[8:]
    undecided = [o.estimate.ambiguous or not r for o, r in zip(alone, on_branch(alone, trajectory, triangle, stations))]
    assert sum(undecided) > 0.05 * len(alone)


def test_frame_by_frame_two_stations_decide_what_one_cannot(triangle):
    stations = [station(0), station(1)]
    frames, _ = sweep_frames(stations, triangle.positions, still(UP, STILL_AT), 40)
    both = run(HostPipeline(triangle, HostConfig(filter=False, stations=tuple(s.config() for s in stations))), frames)
    assert len(both) == 40                          # one solve per revolution
    assert all(on_branch(both[1:], still(UP, STILL_AT), triangle, stations))
    for o in both[1:]:
        assert np.linalg.norm(o.estimate.position - STILL_AT) < 1e-4 and rotation_error(o.estimate.rotation, UP) < 1e-3
    assert not any(o.estimate.ambiguous for o in both[1:]) and all(o.stations == (0, 1) for o in both[1:])
    assert both[0].stations == (1,) and both[0].estimate.ambiguous   # the first revolution: station 1's only
    one = run(HostPipeline(triangle, HostConfig(filter=False, stations=(stations[0].config(),))), frames)
    assert one and all(o.estimate.ambiguous for o in one)


def test_frame_by_frame_pose_of_a_quad_from_two_stations(quad):
    stations = [station(0), station(3)]
    frames, _ = sweep_frames(stations, quad.positions, still(UP, STILL_AT), 20)
    outs = run(HostPipeline(quad, HostConfig(filter=False, stations=tuple(s.config() for s in stations))), frames)
    assert len(outs) == 20 and all(o.stations == (0, 3) for o in outs[1:])
    for o in outs:
        assert np.linalg.norm(o.estimate.position - STILL_AT) < 1e-4
        assert rotation_error(o.estimate.rotation, UP) < 1e-3
    # the covariance is the room frame's: the position is worst known along the stations' mean line of sight
    cov = outs[-1].estimate.covariance[:3, :3]
    assert np.all(np.linalg.eigvalsh(cov) > 0)


def test_one_station_solver_is_the_single_station_solver(quad):
    """[[host.stations]] with station 0 at the identity is exactly no [[host.stations]]."""
    st = Station(0, np.zeros(3), np.eye(3))
    p = np.array([0.55, 1.6, -0.35])
    R = rotation([1.2, 0, 0])
    frames, _ = sweep_frames([st], quad.positions, still(R, p), 30, noise_ticks=100)
    for filt in (True, False):
        plain = run(HostPipeline(quad, HostConfig(filter=filt, angle_noise_ticks=100)), frames)
        listed = run(HostPipeline(quad, HostConfig(filter=filt, angle_noise_ticks=100, stations=(st.config(),))), frames)
        assert [tuple(o.estimate.position) for o in plain] == [tuple(o.estimate.position) for o in listed]


# -- per-station calibration -------------------------------------------------------------------------

OFFSET = (0.0, 0.0, -0.035)                 # R2's axis 35 mm below R1's
TILT_R1 = 0.004


def calibrated_station(k) -> Station:
    """A station whose R2 axis is 35 mm off and whose R1 fan is tilted by 4 mrad: its angles solved
    here from the plane equations n(φ) · (p − o) = 0 by bisection, not by host.measurement."""
    st = station(k)

    def angles(room_point, axis):
        q = st.R.T @ (np.asarray(room_point) - st.position)
        if axis == 0:
            def f(phi):
                n = math.cos(TILT_R1) * np.array([-math.sin(phi), math.cos(phi), 0.0]) + math.sin(TILT_R1) * np.array([0, 0, 1.0])
                return n @ q
        else:
            def f(phi):
                return np.array([0.0, math.cos(phi), -math.sin(phi)]) @ (q - np.array(OFFSET))
        ideal = math.atan2(q[1], q[0]) if axis == 0 else math.atan2(q[1], q[2] - OFFSET[2])
        lo, hi = ideal - 0.05, ideal + 0.05
        assert f(lo) * f(hi) < 0
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if f(lo) * f(mid) <= 0 else (mid, hi)
        return 0.5 * (lo + hi)

    st.angles = angles
    return st


BROADCAST_1 = BaseStationInfo(1, 15000, (0, 0, 0), (0, 0, -35_000), 4_000, 0)
TRUE_1 = Calibration(offset_r2=OFFSET, tilt=(TILT_R1, 0.0))


def test_each_station_takes_its_own_broadcast(quad):
    stations = [station(0), calibrated_station(1)]
    config = HostConfig(stations=tuple(s.config() for s in stations))
    ideal_0 = BaseStationInfo(0, 15000, (0, 0, 0), (0, 0, 0), 0, 0)
    frames, _ = sweep_frames(stations, quad.positions, still(UP, STILL_AT), 120,
                             extra=lambda r: [ideal_0, BROADCAST_1] if r >= 60 else [])
    pipeline = HostPipeline(quad, config)
    outs = run(pipeline, frames)
    before = [o for o in outs if not o.calibrated]
    after = [o for o in outs if o.calibrated]
    assert before and after
    err = lambda o: np.linalg.norm(o.estimate.position - STILL_AT)
    assert err(before[-1]) > 1e-3          # station 1 as ideal is millimetres off
    assert err(after[-1]) < 1e-4
    assert pipeline.stats.station_calibration == {(0, 0): CalibrationSource.BROADCAST,
                                                  (0, 1): CalibrationSource.BROADCAST}
    received = [e for e in pipeline.take_events() if e.code == EventCode.CALIBRATION]
    assert len(received) == 2 and "base station 1 calibration received" in received[1].message


def test_a_configured_station_calibration_overrides_its_broadcast(quad):
    stations = [station(0), calibrated_station(1)]
    config = HostConfig(calibration=Calibration(),
                        stations=(stations[0].config(), stations[1].config(TRUE_1)))
    wrong = dataclasses.replace(BROADCAST_1, r2_offset_um=(0, 0, 0))
    frames, _ = sweep_frames(stations, quad.positions, still(UP, STILL_AT), 60, extra=lambda r: [wrong])
    pipeline = HostPipeline(quad, config)
    outs = run(pipeline, frames)
    assert all(o.calibrated for o in outs)
    assert max(np.linalg.norm(o.estimate.position - STILL_AT) for o in outs[10:]) < 1e-4
    events = pipeline.take_events()
    ignored = [e for e in events if e.code == EventCode.CALIBRATION_IGNORED]
    assert len(ignored) == 1 and "base station 1" in ignored[0].message and "[host.stations.calibration]" in ignored[0].message
    assert pipeline.stats.calibration == {0: CalibrationSource.CONFIG}


def test_a_station_without_a_pose_is_dropped_with_one_event(quad):
    stations = [station(0), station(1), station(2)]
    config = HostConfig(stations=(stations[0].config(), stations[1].config()))   # no pose for station 2
    frames, _ = sweep_frames(stations, quad.positions, still(UP, STILL_AT), 90)
    pipeline = HostPipeline(quad, config)
    outs = run(pipeline, frames)
    assert {o.station for o in outs} == {0, 1} and outs[-1].stations == (0, 1)
    assert np.linalg.norm(outs[-1].estimate.position - STILL_AT) < 1e-4
    dropped = [e for e in pipeline.take_events() if e.code == EventCode.SWEEP_DROPPED]
    assert len(dropped) == 1
    assert "base station 2" in dropped[0].message and "add [[host.stations]] or run dualsweep calibrate" in dropped[0].message
    assert pipeline.stats.sweeps_dropped == 60 and pipeline.stats.sweeps_by_station == {0: 60, 1: 60, 2: 60}


def test_without_stations_configured_station_1_is_dropped_and_station_0_tracked(quad):
    """No [[host.stations]]: station 0 at the identity (today's host); another station's sweeps
    have no pose and are dropped, its broadcast ignored."""
    st0 = Station(0, np.zeros(3), np.eye(3))
    stations = [st0, station(1)]
    p, R = np.array([0.55, 1.6, -0.35]), rotation([1.2, 0, 0])
    frames, _ = sweep_frames(stations, quad.positions, still(R, p), 40, extra=lambda r: [BROADCAST_1])
    pipeline = HostPipeline(quad)
    outs = run(pipeline, frames)
    assert outs and {o.station for o in outs} == {0} and all(o.stations == (0,) for o in outs)
    assert np.linalg.norm(outs[-1].estimate.position - p) < 1e-4
    codes = [e.code for e in pipeline.take_events()]
    assert codes.count(EventCode.SWEEP_DROPPED) == 1 and EventCode.CALIBRATION_IGNORED in codes


# -- the tracker's own API ------------------------------------------------------------------------------

def test_tracker_refuses_a_station_it_has_no_pose_for(quad):
    tracker = PoseTracker(quad, stations={0: StationPose(), 2: station(2).config().pose})
    with pytest.raises(ValueError, match=r"station is 1; .*stations \[0, 2\]"):
        tracker.update(0, np.full(4, 1.0), 0.0, station=1)


def test_the_ekf_measurement_is_the_station_frame_angle(quad):
    """Hypothesis.measure with a station pose: the innovation is z minus the angle computed here
    (room point into the station frame, atan2), and H's position columns its finite differences."""
    st = station(3)
    pose = st.config().pose
    h = Hypothesis(UP, STILL_AT, np.eye(12), 0.0)
    pts = [tuple(s) for s in quad.positions.tolist()]
    model = scalar.plane_model(Calibration())
    for axis in (0, 1):
        nu, H = h.measure(pts, range(4), axis, model, [0.0] * 4, [1.0] * 4, (pose.rotation_tuple, pose.position))
        world = quad.positions @ UP.T + STILL_AT
        expected = [1.0 - st.angles(q, axis) for q in world]
        assert np.allclose(nu, expected, atol=1e-12)
        e = 1e-6
        for j in range(3):
            d = np.eye(3)[j] * e
            fd = [(st.angles(q + d, axis) - st.angles(q - d, axis)) / (2 * e) for q in world]
            assert np.allclose(H[:, j], fd, atol=1e-6)
