"""Both rotors of a station in one pass: each rotor's rows are what that rotor alone gives.

The world solves R1's and R2's crossings side by side and makes both rotors' light rows at once. The
helpers that treat both rotors at once must give each element the bits of the one-rotor function
(plane_angle, normal, central_ray, Chunk.time_of_angle); and the crossing times found must be the
physics: the time at which the moving sensor lies in the fan's half-plane, found here by an
independent root finder (Brent's method on n(a) . q(t(a)) with the trajectory built on its own)."""
import tomllib
from importlib import resources

import numpy as np
import pytest
from scipy.optimize import brentq

from emulator import World, WorldConfig, optics, trajectory
from emulator.timeline import ChunkBatch
from tests.helpers.world import mixed_rig

TILTS = (0.001, -0.0015)


def _points(rng, n=400):
    """Points round the rotor, with the degenerate ones: on the rotor axis, on the fan's own plane at
    angle 0 (the wrap), just below and above it."""
    q = rng.normal(size=(n, 3)) * [1.0, 1.0, 0.5] + [0.0, 1.0, 0.0]
    q[0] = [0.0, 0.0, 0.3]          # on R1's axis: rho = 0
    q[1] = [0.3, 0.0, 0.0]          # on R2's axis
    q[2] = [1.0, 0.0, 0.0]          # angle 0 exactly (R1)
    q[3] = [1.0, -1e-15, 0.0]       # just below the wrap: 2 pi - tiny
    q[4] = [0.0, 0.0, 0.0]          # at the axis point itself
    return q


def test_plane_angles_of_both_rotors_are_each_rotors_plane_angle_to_the_bit():
    q = _points(np.random.default_rng(3)).reshape(2, 20, 10, 3)
    both = optics.plane_angles(q, TILTS)
    for k in (0, 1):
        alone = optics.plane_angle(q[k], k, TILTS[k])
        assert both[k].tobytes() == alone.tobytes()
    assert np.all((both >= 0) & (both < 2 * np.pi))


def test_plane_angles_put_the_point_in_the_fan_half_plane():
    q = _points(np.random.default_rng(4))[6:].reshape(2, -1, 3)   # away from the axes (angle defined)
    a = optics.plane_angles(q, TILTS)
    for k in (0, 1):
        n = optics.normal(a[k], k, TILTS[k])
        u = optics.central_ray(a[k], k)
        assert np.max(np.abs(np.sum(n * q[k], -1)) / np.linalg.norm(q[k], axis=-1)) < 1e-12
        assert np.all(np.sum(u * q[k], -1) > 0)


def test_normals_and_along_rays_of_both_rotors_are_each_rotors_to_the_bit():
    rng = np.random.default_rng(5)
    a = rng.uniform(0, 2 * np.pi, (2, 7, 3))
    q = rng.normal(size=(2, 7, 3, 3))
    normals = optics.normals(a, TILTS)
    along = optics.along_rays(a, q)
    for k in (0, 1):
        assert normals[k].tobytes() == optics.normal(a[k], k, TILTS[k]).tobytes()
        assert along[k].tobytes() == np.sum(optics.central_ray(a[k], k) * q[k], -1).tobytes()
        assert (optics.fan_elevation_of(along[k], q[k]).tobytes()
                == optics.fan_elevation(a[k], q[k], k).tobytes())


def _paper(**objects) -> WorldConfig:
    table = tomllib.loads((resources.files("emulator") / "presets" / "paper.toml").read_text())
    table["objects"][0].update(objects)
    return WorldConfig.from_table(table)


@pytest.mark.parametrize("chunks", [1, 3])
def test_both_rotors_chunk_gives_each_rotors_times_and_rates_to_the_bit(chunks):
    world = World(_paper(), 7)
    batch = ChunkBatch([world.timeline.chunk(c) for c in range(chunks)])
    rng = np.random.default_rng(8)
    a = rng.uniform(0, 2 * np.pi, (2 * chunks * batch.K, 3))
    n = chunks * batch.K
    both = batch.both_rotors()
    t, rate = both.time_of_angle(0, a), both.angle_rate(0, a)
    for k, rows in ((0, slice(0, n)), (1, slice(n, 2 * n))):
        assert t[rows].tobytes() == batch.time_of_angle(k, a[rows]).tobytes()
        assert rate[rows].tobytes() == batch.angle_rate(k, a[rows]).tobytes()


@pytest.mark.parametrize("chunks", [1, 2])
def test_rotor_rows_give_the_chunks_times_and_rates_to_the_bit(chunks):
    """RotorRows (the solver's per-batch constants) against Chunk's own formulas, at angles across the
    wrap (0, just under 2 pi, past it, negative), for every column count the solver's rounds use
    (objects drop out as they converge), alone and with the rate sharing the harmonics."""
    world = World(_paper(), 3)
    batch = ChunkBatch([world.timeline.chunk(c) for c in range(chunks)])
    both, rows = batch.both_rotors(), batch.rotor_rows()
    assert batch.rotor_rows() is rows   # made once per batch
    rng = np.random.default_rng(12)
    a = rng.uniform(-0.5, 2 * np.pi + 0.5, (2 * chunks * batch.K, 7))
    a[:, 0], a[:, 1], a[0, 2] = 0.0, np.nextafter(2 * np.pi, 0), -0.0
    for cols in (7, 3, 1):
        angle = np.ascontiguousarray(a[:, :cols])
        t, rate = rows.time_and_rate(angle)
        assert t.shape == rate.shape == angle.shape
        assert t.tobytes() == both.time_of_angle(0, angle).tobytes() == rows.time_of_angle(angle).tobytes()
        assert rate.tobytes() == both.angle_rate(0, angle).tobytes()
    # The imperfections are on: the harmonics move the times (else the check would be of z + T a / 2 pi alone).
    plain = both.zero[0][:-1, None] + both.period[0][:, None] / (2 * np.pi) * a
    assert np.max(np.abs(rows.time_of_angle(a) - plain)) > 1e3   # ps


def test_first_guess_positions_are_the_poses_positions_to_the_bit():
    """The crossing solver's first guess takes positions alone: the positions sensors_at gives, for
    every kind of trajectory of the mixed rig (moving, still, circling, random)."""
    world = World(mixed_rig("paper"), 4)
    t_s = np.linspace(0.0, 9.0, 129)
    for obj in world.objects:
        assert obj.positions_at(t_s).tobytes() == obj.sensors_at(t_s)[0].tobytes()
    assert len(world.objects) == 4


def test_moving_sensors_crossings_are_where_each_fan_contains_them():
    """Every crossing of the first chunk (64 revolutions of both rotors, 3 moving sensors) at the time
    Brent's method finds for n(a) . (q(t(a)) - c) = 0 in that revolution, to the picosecond."""
    cfg = _paper()
    world = World(cfg, 11)
    ch = world.timeline.chunk(0)
    world.advance(ch.next_origin)
    crossings = [c for c in world.take_crossings() if c.time_ps < ch.next_origin]
    traj = trajectory.build(cfg.objects[0].trajectory, np.random.default_rng(0))   # lissajous: no draws
    positions = cfg.objects[0].constellation.positions
    bs = cfg.base_stations[0]
    rotors = (bs.azimuth_rotor, bs.elevation_rotor)
    found = {}
    for c in crossings:
        found[(c.axis, c.sensor, int(np.searchsorted(ch.zero[c.axis], c.time_ps - ch.origin, side="right")) - 1)] = c
    assert len(found) == len(crossings)
    checked = 0
    for axis in (0, 1):
        rotor = rotors[axis]
        center, tilt = np.array(rotor.axis_offset_m), rotor.fan_tilt_rad
        for rev in range(ch.zero[axis].shape[0] - 1):
            def time_of(a):
                return ch.origin + float(ch.time_of_angle(axis, np.full(64, a))[rev])   # ps

            for sensor in range(len(positions)):
                def sensor_at(a):
                    rot, p = traj.pose(np.array([time_of(a) * 1e-12]))
                    return rot[0] @ positions[sensor] + p[0] - center

                def f(a):
                    return float(optics.normal(np.array(a), axis, tilt) @ sensor_at(a))

                a0 = float(optics.plane_angle(sensor_at(np.pi), axis, tilt))
                root = brentq(f, a0 - 0.1, a0 + 0.1, xtol=1e-15, rtol=4 * np.finfo(float).eps)
                assert optics.central_ray(np.array(root), axis) @ sensor_at(root) > 0
                if not 0 <= root < 2 * np.pi:
                    continue   # past this revolution's wrap: no crossing in it
                c = found[(axis, sensor, rev)]
                assert abs(c.time_ps - time_of(root)) <= 1.0, (axis, rev, sensor)
                checked += 1
    assert checked >= 0.95 * 2 * 64 * len(positions)


def test_a_long_run_keeps_no_rotor_rows_behind():
    """The rows one rotor leaves for the other are taken: a long run holds none past its step."""
    world = World(_paper(), 2)
    for k in range(1, 61):
        world.advance_columns(k * 10**12)
        world.take_crossings()
        assert len(world._rows) == 0
