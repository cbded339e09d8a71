"""The once-per-revolution ("gib") terms of a rotor: measured = φ + phase + gib_sin sin φ + gib_cos cos φ,
in predict_angles, its gradient, the plane a measured angle stands for, and every solver path."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import protocol
from host.config import HostConfig
from host.ekf import Hypothesis
from host.measurement import Calibration, StationPose, plane, predict_angles
from host.pipeline import HostPipeline
from host.solvers import scalar, solve_pose, solve_poses
from protocol import PulseFlags, SensorPulse, Sweep

GIB = Calibration(gib_sin=(2e-3, -1e-3), gib_cos=(-1.5e-3, 2.5e-3))
FULL = Calibration(offset_r1=(0.004, -0.003, 0.002), offset_r2=(0.001, 0.002, -0.035), tilt=(0.004, -0.006),
                   phase=(0.002, -0.001), gib_sin=(2e-3, -1e-3), gib_cos=(-1.5e-3, 2.5e-3))
POINTS = np.array([[0.3, 1.5, 0.2], [-0.8, 2.0, -0.5], [1.1, 0.7, 0.9], [0.05, 3.0, -1.2]])


def by_hand(points, axis, gs, gc, phase=0.0):
    """The ideal rotor's plane angle atan2(y, x) or atan2(y, z), plus the gib terms."""
    p = np.asarray(points)
    a = np.arctan2(p[:, 1], p[:, 0]) if axis == 0 else np.arctan2(p[:, 1], p[:, 2])
    return a + phase + gs * np.sin(a) + gc * np.cos(a)


@pytest.mark.parametrize("axis", [0, 1])
def test_predicted_angle_adds_the_gib_terms_of_the_plane_angle(axis):
    cal = dataclasses.replace(GIB, phase=(0.01, -0.02))
    expected = by_hand(POINTS, axis, GIB.gib_sin[axis], GIB.gib_cos[axis], cal.phase[axis])
    assert np.allclose(predict_angles(POINTS, axis, cal), expected, atol=1e-15)
    assert not np.allclose(predict_angles(POINTS, axis), expected, atol=1e-4)   # the terms matter


@pytest.mark.parametrize("axis", [0, 1])
@pytest.mark.parametrize("station", [None, StationPose((1.0, -2.0, 2.5), (0.9, 0.1, -0.3, 0.2))])
def test_gradient_matches_finite_differences(axis, station):
    points = POINTS if station is None else station.to_room(POINTS)
    angle, g = predict_angles(points, axis, FULL, gradient=True, station=station)
    assert np.allclose(angle, predict_angles(points, axis, FULL, station=station))
    e = 1e-6
    for j in range(3):
        d = np.zeros(3)
        d[j] = e
        fd = (predict_angles(points + d, axis, FULL, station=station)
              - predict_angles(points - d, axis, FULL, station=station)) / (2 * e)
        assert np.allclose(g[:, j], fd, atol=1e-7), (j, g[:, j], fd)


@pytest.mark.parametrize("axis", [0, 1])
def test_the_plane_of_a_measured_angle_holds_the_point(axis):
    for p, angle in zip(POINTS, predict_angles(POINTS, axis, FULL)):
        n, d = plane(axis, angle, FULL)
        assert abs(n @ p - d) < 1e-12
        assert np.linalg.norm(n) == pytest.approx(1.0)


def test_the_float_paths_agree_with_predict_angles():
    """scalar.residuals, the normal equations and the EKF's measurement carry the gib terms too."""
    R = np.eye(3)
    p = np.zeros(3)
    az, el = predict_angles(POINTS, 0, FULL), predict_angles(POINTS, 1, FULL)
    obs = [(x, y, z, a, b) for (x, y, z), a, b in zip(POINTS.tolist(), az.tolist(), el.tolist())]
    model = scalar.plane_model(FULL)
    assert np.abs(scalar.residuals(tuple(R.ravel()), tuple(p), obs, model)).max() < 1e-14
    H, g, c, k = scalar.normal_equations(tuple(R.ravel()), tuple(p), obs, model)
    J = np.concatenate([predict_angles(POINTS, axis, FULL, gradient=True)[1] for axis in (0, 1)])
    assert np.allclose(scalar.unpack(H)[:3, :3], J.T @ J, rtol=1e-12) and c < 1e-26 and k == 8
    h = Hypothesis(R, p, np.eye(12), 0.0)
    pts = [tuple(s) for s in POINTS.tolist()]
    for axis, z in ((0, az), (1, el)):
        nu, Hm = h.measure(pts, range(4), axis, model, [0.0] * 4, z.tolist())
        assert np.abs(nu).max() < 1e-14
        assert np.allclose(Hm[:, :3], predict_angles(POINTS, axis, FULL, gradient=True)[1], rtol=1e-12)


def test_solvers_find_the_pose_through_the_gib_terms():
    quad = protocol.Constellation.load("quad")
    R = np.array([[1.0, 0, 0], [0, math.cos(1.2), -math.sin(1.2)], [0, math.sin(1.2), math.cos(1.2)]])
    t = np.array([0.55, 1.6, -0.35])
    world = quad.positions @ R.T + t
    az, el = predict_angles(world, 0, FULL), predict_angles(world, 1, FULL)
    sol = solve_pose(az, el, quad, calibration=FULL)
    assert np.linalg.norm(sol.position - t) < 1e-9 and sol.rms_residual < 0.1 * 1.309e-6   # under a tick
    batch = solve_poses(az[None], el[None], quad, calibration=FULL)
    assert np.linalg.norm(batch.positions[0] - t) < 1e-9
    wrong = solve_pose(az, el, quad, calibration=dataclasses.replace(FULL, gib_sin=(0, 0), gib_cos=(0, 0)))
    assert np.linalg.norm(wrong.position - t) > 1e-3     # a few mrad of angle is millimetres at 1.7 m


def test_gib_terms_are_validated():
    with pytest.raises(ValueError, match="gib_sin"):
        Calibration(gib_sin=(0.2, 0.0))
    with pytest.raises(ValueError, match="host.calibration.gib_cos"):
        HostConfig.from_table({"calibration": {"gib_cos": [0.0, 0.5]}})
    config = HostConfig.from_table({"calibration": {"gib_sin": [1e-4, -2e-4], "gib_cos": [3e-4, 0.0]}})
    assert config.calibration == Calibration(gib_sin=(1e-4, -2e-4), gib_cos=(3e-4, 0.0))
    assert HostConfig.from_table(config.to_table()) == config
    assert not config.calibration.is_ideal


def _stream(points, cal, revolutions=40):
    """An ideal board's frames (no noise) for a still object at base-frame ``points``, its angles
    measured through ``cal``'s gib terms."""
    period, tick_hz = 4_800_000, 72_000_000
    msgs = [protocol.DeviceInfo((1, 0, 0), tick_hz, 0, 15000, 115200, (0, 1, 2, 3))]
    for r in range(1, revolutions + 1):
        for axis in (0, 1):
            pulses = []
            for a in by_hand(points, axis, cal.gib_sin[axis], cal.gib_cos[axis]):
                centre = round(a / (2 * math.pi) * period)
                pulses.append(SensorPulse(centre - 200, centre + 200, PulseFlags.SEEN))
            msgs.append(Sweep(axis, 2 * r + axis, r * period + axis * period // 2, period, tuple(pulses)))
    return [protocol.encode(dataclasses.replace(m, seq=i)) for i, m in enumerate(msgs)]


@pytest.mark.parametrize("filt", [True, False])
def test_the_pipeline_tracks_through_configured_gib_terms(filt):
    quad = protocol.Constellation.load("quad")
    R = np.array([[1.0, 0, 0], [0, math.cos(1.2), -math.sin(1.2)], [0, math.sin(1.2), math.cos(1.2)]])
    t = np.array([0.55, 1.6, -0.35])
    frames = _stream(quad.positions @ R.T + t, GIB)
    out = []
    pipeline = HostPipeline(quad, HostConfig(filter=filt, calibration=GIB))
    for i, f in enumerate(frames):
        out += pipeline.feed(f, 1.0 + 0.01 * i)
    assert out and all(o.calibrated for o in out)
    assert np.linalg.norm(out[-1].estimate.position - t) < 1e-4
    plain = HostPipeline(quad, HostConfig(filter=filt))
    out = []
    for i, f in enumerate(frames):
        out += plain.feed(f, 1.0 + 0.01 * i)
    assert np.linalg.norm(out[-1].estimate.position - t) > 1e-3
