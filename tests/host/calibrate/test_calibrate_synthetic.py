"""Calibration against synthetic observations from the independent forward model in synthetic.py:
the truth recovered to rounding without noise, the spread over noise seeds matching the bound, and
bad recordings refused by name."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from protocol import Constellation

from host.calibrate import CalibrationDataError, calibrate
from host.calibrate.problem import CAL_NAMES, StationCalibration, measured_angles

from tests.host.calibrate import synthetic as syn

QUAD = Constellation.load("quad")
ROTOR_TERMS = ("offset_r2_y", "tilt_az", "tilt_el", "gib_sin_az", "gib_sin_el", "gib_cos_az", "gib_cos_el")


def _in_station0(motion, to0, p1):
    def pose(t):
        R, p = motion(t)
        return to0 @ R, to0 @ (p - p1)
    return pose


def _held(st: syn.Station, *, known=True) -> StationCalibration:
    """What the station's broadcast says: its axis points, and (known) its other terms too."""
    if not known:
        return StationCalibration(tuple(st.offset_r1), tuple(st.offset_r2))
    return StationCalibration(tuple(st.offset_r1), tuple(st.offset_r2), st.tilt, st.phase, st.gib_sin, st.gib_cos)


def _true_vector(st: syn.Station) -> np.ndarray:
    return np.array([st.offset_r2[1], *st.tilt, *st.phase, *st.gib_sin, *st.gib_cos])


def _rotation_error(a, b) -> float:
    return Rotation.from_matrix(a @ b.T).magnitude()


def test_forward_models_agree():
    """The plane model the solver uses and the test's Newton solution of the plane equation agree."""
    stations, _, _ = syn.two_stations()
    rng = np.random.default_rng(3)
    for st in stations:
        cal = _held(st)
        for _ in range(20):
            q = np.array([0.0, 3.0, 0.0]) + rng.normal(size=3)
            room = st.position + st.rotation @ q
            for axis in (0, 1):
                want = syn.measured(st, room, axis)
                got = measured_angles(q[None], axis, cal)[0] % (2 * np.pi)
                assert got == pytest.approx(want, abs=1e-13)


def test_noise_free_poses_recovered_to_rounding():
    stations, to0, p1 = syn.two_stations()
    rng = np.random.default_rng(1)
    pose = _in_station0(syn.cubic_motion(rng, 8.0), to0, p1)
    obs = syn.observe(stations, pose, QUAD.positions, 8.0)
    result = calibrate(obs, QUAD, [_held(s) for s in stations])
    ref, other = result.stations
    assert np.array_equal(ref.position, np.zeros(3)) and np.array_equal(ref.rotation, np.eye(3))
    assert np.abs(other.position - stations[1].position).max() < 1e-9
    assert _rotation_error(other.rotation, stations[1].rotation) < 1e-10
    assert max(other.residual_rms) < 1e-10


def test_noise_free_rotor_terms_recovered():
    """Started from the broadcast's axis points alone, the rotor terms come back to rounding too."""
    stations, to0, p1 = syn.two_stations()
    rng = np.random.default_rng(2)
    pose = _in_station0(syn.cubic_motion(rng, 8.0, extent=0.9), to0, p1)
    obs = syn.observe(stations, pose, QUAD.positions, 8.0)
    known_phase = [StationCalibration(tuple(s.offset_r1), tuple(s.offset_r2), phase=s.phase) for s in stations]
    result = calibrate(obs, QUAD, known_phase, free=ROTOR_TERMS)
    for est, st in zip(result.stations, stations):
        err = est.calibration.vector() - _true_vector(st)
        assert np.abs(err).max() < 1e-8, dict(zip(CAL_NAMES, err))
    assert np.abs(result.stations[1].position - stations[1].position).max() < 1e-8


def test_three_stations_placed_through_each_other():
    """Three stations: every one placed, each from a station already placed."""
    p = [np.array([-2.4, -2.4, 2.5]), np.array([2.4, -2.4, 2.4]), np.array([2.4, 2.4, 2.6])]
    R = [syn.look_at(x, [0, 0, 1.0]) for x in p]
    to0 = R[0].T
    stations = [syn.Station(to0 @ r, to0 @ (x - p[0])) for r, x in zip(R, p)]
    rng = np.random.default_rng(4)
    pose = _in_station0(syn.cubic_motion(rng, 9.0), to0, p[0])
    obs = syn.observe(stations, pose, QUAD.positions, 9.0)
    result = calibrate(obs, QUAD, [_held(s) for s in stations])
    for est, st in zip(result.stations, stations):
        assert np.abs(est.position - st.position).max() < 1e-9
        assert _rotation_error(est.rotation, st.rotation) < 1e-10


def test_reference_other_than_the_first():
    """--reference 1: station 1 is the room frame; station 0's pose is the inverse of the truth's."""
    stations, to0, p1 = syn.two_stations(calibrated=False)
    rng = np.random.default_rng(5)
    pose = _in_station0(syn.cubic_motion(rng, 6.0), to0, p1)
    obs = syn.observe(stations, pose, QUAD.positions, 6.0)
    result = calibrate(obs, QUAD, [_held(s) for s in stations], reference=1)
    est = result.stations[0]
    R1, t1 = stations[1].rotation, stations[1].position
    assert np.abs(est.position - (-R1.T @ t1)).max() < 1e-9
    assert _rotation_error(est.rotation, R1.T) < 1e-10


def test_spread_over_noise_seeds_matches_the_bound():
    """White timing noise plus an error shared by every angle of a sweep (the rotor's, per revolution):
    over seeds, the errors' Mahalanobis distance under the reported covariance averages its dimension
    (within about 20 % in sigma)."""
    stations, to0, p1 = syn.two_stations()
    motion = _in_station0(syn.cubic_motion(np.random.default_rng(7), 3.0, extent=0.8), to0, p1)
    d2, norms = [], []
    for seed in range(10):
        rng = np.random.default_rng(100 + seed)
        obs = syn.observe(stations, motion, QUAD.positions, 3.0, rng=rng, white=3e-6, shared=2e-5)
        est = calibrate(obs, QUAD, [_held(s) for s in stations]).stations[1]
        e = np.concatenate([est.position - stations[1].position,
                            Rotation.from_matrix(est.rotation @ stations[1].rotation.T).as_rotvec()])
        cov = est.covariance[:6, :6]
        d2.append(e @ np.linalg.solve(cov, e))
        norms.append(est.noise_shared[0] / 2e-5)
    ratio = np.mean(d2) / 6.0
    assert 0.64 < ratio < 1.44, (ratio, d2)
    assert 0.8 < np.mean(norms) < 1.2   # the shared noise is estimated, not assumed


def test_static_object_refused():
    stations, to0, p1 = syn.two_stations(calibrated=False)
    still = _in_station0(lambda t: (np.eye(3), np.array([0.1, 0.0, 1.0])), to0, p1)
    obs = syn.observe(stations, still, QUAD.positions, 4.0)
    with pytest.raises(CalibrationDataError, match="hardly moved"):
        calibrate(obs, QUAD, [_held(s) for s in stations])


def test_collinear_motion_still_places_the_stations():
    """A straight line without turning: every sample is a whole 6-DoF pose of the (non-planar) quad in
    each station, so the relative pose is still determined; the rotor terms are not asked for."""
    stations, to0, p1 = syn.two_stations(calibrated=False)
    line = _in_station0(lambda t: (np.eye(3), np.array([-0.5 + 0.15 * t, 0.3 - 0.05 * t, 1.0])), to0, p1)
    obs = syn.observe(stations, line, QUAD.positions, 6.0)
    result = calibrate(obs, QUAD, [_held(s) for s in stations])
    assert np.abs(result.stations[1].position - stations[1].position).max() < 1e-9


def test_stations_never_together_refused():
    """Station 1 only sweeps after the object has left station 0's view: nothing ties them."""
    stations, to0, p1 = syn.two_stations(calibrated=False)
    rng = np.random.default_rng(8)
    pose = _in_station0(syn.cubic_motion(rng, 8.0), to0, p1)
    obs = syn.observe(stations, pose, QUAD.positions, 8.0)
    keep = ((obs.station == 0) & (obs.time < 3.9)) | ((obs.station == 1) & (obs.time > 4.1))
    with pytest.raises(CalibrationDataError, match="station.s. 1 never saw the object at the same time"):
        calibrate(obs.subset(keep), QUAD, [_held(s) for s in stations])


def test_too_few_samples_refused():
    stations, to0, p1 = syn.two_stations(calibrated=False)
    pose = _in_station0(syn.cubic_motion(np.random.default_rng(9), 1.0), to0, p1)
    obs = syn.observe(stations, pose, QUAD.positions, 1.0)
    with pytest.raises(CalibrationDataError, match=r"station 0 gave \d+ object poses \(at least 20"):
        calibrate(obs, QUAD, [_held(s) for s in stations])


def test_one_station_without_rotor_terms_refused():
    """One station is the room frame by itself: with no rotor term asked for there is nothing to do."""
    stations, to0, p1 = syn.two_stations(calibrated=False)
    pose = _in_station0(syn.cubic_motion(np.random.default_rng(10), 3.0), to0, p1)
    obs = syn.observe(stations[:1], pose, QUAD.positions, 3.0)
    with pytest.raises(CalibrationDataError, match="station 0 only: one station is the room frame"):
        calibrate(obs, QUAD, [_held(stations[0])])
