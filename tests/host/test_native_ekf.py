"""The compiled EKF (host/native) against the numpy reference (host/ekf.py, host/filter.py): the same
tracks on long, varied runs — every pose, flag, hypothesis count, gate, loss and restart.

C cannot sum in numpy's BLAS order, so poses agree to rounding, not bit for bit: within 1e-9 m and
1e-9 rad, or, where the pose is itself uncertain to decimetres and radians (the first sweeps of a
track, whose start-up covariance is huge, and a track restarted from bad angles), within 1e-5 of its
own standard deviation. There the update's S is ill-conditioned and the numpy path alone, its solve
done as inv(S) @ B instead, moves by as much (1.7e-6 rad at 0.49 rad sd in the lost-track run below;
1e-8 rad on a triangle's start). Flags, hypothesis counts and which sweeps give a pose are exact.
The truth is the geometry (tests.helpers.synth), never either implementation's output.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import protocol
from host import native
from host.config import HostConfig
from host.filter import PoseTracker, TrackFlags
from host.measurement import ANGLE_RESOLUTION, IDENTITY, Calibration, StationPose, predict_angles
from host.native import hypothesis as nh
from host.pipeline import HostPipeline
from host.solvers import scalar
from protocol import Crossing, PulseFlags, SweepStart
from protocol.constellation import Constellation
from tests.helpers.scripted_board import PERIOD, PULSE_TICKS, TICK_HZ, device_info
from tests.helpers.synth import facing, rot, sweeps

pytestmark = pytest.mark.skipif(native._ekf is None, reason="host.native._ekf is not built (no C compiler)")

QUAD = Constellation.load("quad")
TRIANGLE = Constellation.load("paper-triangle")
NOISE = 400 * ANGLE_RESOLUTION
ABS_TOL = 1e-9       # m, rad
REL_TOL = 1e-5       # of the pose's own standard deviation


def _tracker(monkeypatch, pure: bool, constellation, **options) -> PoseTracker:
    if pure:
        monkeypatch.setenv(native.PURE_PYTHON_VARIABLE, "1")
    else:
        monkeypatch.delenv(native.PURE_PYTHON_VARIABLE, raising=False)
    tracker = PoseTracker(constellation, **options)
    assert (tracker._native is None) == pure
    return tracker


def _noisy(sweep_list, rng, noise=NOISE, outliers=0.05):
    """Noise on every angle and a reflection-sized jump (10 mrad) on some."""
    out = []
    for axis, t, angles, times in sweep_list:
        z = angles + rng.normal(size=len(angles)) * noise
        if rng.random() < outliers:
            z[rng.integers(len(z))] += 0.01
        out.append((axis, t, z, times))
    return out


def _feed_sweeps(tracker, sweep_list, station_of=lambda k: 0):
    """[(estimate or None, hypothesis count)] of each sweep."""
    out = []
    for k, (axis, t, z, times) in enumerate(sweep_list):
        est = tracker.update(axis, z, t, times, station=station_of(k))
        out.append((est, len(tracker._hyps)))
    return out


def _rotation_error(R1, R2) -> float:
    # the angle of R1ᵀ R2 from its skew part: accurate for tiny angles, unlike acos of the trace
    return math.hypot(*scalar.rotation_vector(tuple((R1.T @ R2).ravel().tolist())))


def assert_same_track(native_out, pure_out):
    """Poses within tolerance; flags, ambiguity, hypothesis counts and None-ness exact."""
    assert len(native_out) == len(pure_out)
    worst_p = worst_r = 0.0
    for k, ((a, na), (b, nb)) in enumerate(zip(native_out, pure_out)):
        assert (a is None) == (b is None), f"sweep {k}: a pose from one path only"
        assert na == nb, f"sweep {k}: {na} hypotheses (C) vs {nb} (numpy)"
        if a is None:
            continue
        assert a.flags == b.flags, f"sweep {k}: flags {TrackFlags(a.flags)!r} vs {TrackFlags(b.flags)!r}"
        assert a.ambiguous == b.ambiguous and a.time_s == b.time_s
        sd_p = math.sqrt(max(np.max(np.diag(b.covariance)[:3]), 0.0))
        sd_r = math.sqrt(max(np.max(np.diag(b.covariance)[3:]), 0.0))
        dp = float(np.max(np.abs(a.position - b.position)))
        dr = _rotation_error(a.rotation, b.rotation)
        assert dp <= max(ABS_TOL, REL_TOL * sd_p), f"sweep {k}: positions differ by {dp:.3g} m (sd {sd_p:.3g})"
        assert dr <= max(ABS_TOL, REL_TOL * sd_r), f"sweep {k}: rotations differ by {dr:.3g} rad (sd {sd_r:.3g})"
        # the quaternion is the rotation's (half the angle: the same bound); the rest to rounding as well
        assert np.max(np.abs(a.quaternion - b.quaternion)) <= max(ABS_TOL, REL_TOL * sd_r)
        assert np.max(np.abs(a.velocity - b.velocity)) <= 1e-4 * np.max(np.abs(b.velocity)) + 1e-9
        assert np.max(np.abs(a.covariance - b.covariance)) <= 1e-4 * np.max(np.abs(b.covariance))
        assert (math.isnan(a.rms_residual) and math.isnan(b.rms_residual)) or \
            a.rms_residual == pytest.approx(b.rms_residual, rel=1e-4, abs=1e-12)
        worst_p, worst_r = max(worst_p, dp), max(worst_r, dr)
    return worst_p, worst_r


def _both(monkeypatch, constellation, feed, **options):
    outs = []
    for pure in (False, True):
        outs.append(feed(_tracker(monkeypatch, pure, constellation, sigma=NOISE, **options)))
    return outs


P0 = np.array([0.5, 2.0, 0.3])
R0 = facing(P0, (0.2, 0.1, 0.0))


def _circle(radius=0.3, hz=0.5, spin=0.0):
    w = 2 * math.pi * hz
    return lambda t: (rot([spin * t, 0.3 * math.sin(w * t), 0.0]) @ R0,
                      P0 + np.array([radius * math.cos(w * t), 0.0, radius * math.sin(w * t)]))


def _still_then_walk(t_move=8.0, speed=0.5):
    # still (the process noise closes), then a walk: the "most sensors off" escape opens it again
    return lambda t: (R0, P0 + (np.array([speed, 0.0, -0.5 * speed]) * max(t - t_move, 0.0)))


TRACKS = {
    "quad still, reflections": (QUAD, lambda t: (R0, P0), {}),
    "quad circle": (QUAD, _circle(), {}),
    "quad fast rotation (6 rad/s)": (QUAD, _circle(radius=0.1, hz=1.0, spin=6.0), {}),
    "quad still then walking": (QUAD, _still_then_walk(), {}),
    "quad still, adaptive noise": (QUAD, lambda t: (R0, P0), {"adaptive_noise": True}),
    "triangle still: hypotheses and twins": (TRIANGLE, lambda t: (R0, P0), {}),
    "triangle circle": (TRIANGLE, _circle(), {}),
}


@pytest.mark.parametrize("name", list(TRACKS))
def test_sweep_tracks_agree(monkeypatch, name):
    constellation, trajectory, options = TRACKS[name]
    sweep_list = _noisy(sweeps(trajectory, constellation.positions, 30.0), np.random.default_rng(7))
    a, b = _both(monkeypatch, constellation, lambda tr: _feed_sweeps(tr, sweep_list), **options)
    assert_same_track(a, b)
    flags = [e.flags for e, _ in b if e is not None]
    # the run exercised what it is named for (on the reference path)
    assert any(f & TrackFlags.GATED_OUTLIER for f in flags)
    if constellation is TRIANGLE and "still" in name:
        assert max(n for _, n in b) >= 2 and any(f & TrackFlags.AMBIGUOUS for f in flags)


def test_lost_and_reinitialised_tracks_agree(monkeypatch):
    """Runs of wrong angles (a bumped board) lose the track; it restarts: the same sweeps, both paths."""
    rng = np.random.default_rng(11)
    sweep_list = _noisy(sweeps(_circle(), QUAD.positions, 20.0), rng)
    for start in (150, 330, 420):
        for k in range(start, start + 6):
            axis, t, z, times = sweep_list[k]
            sweep_list[k] = (axis, t, z + 0.05 * (1 + rng.random(len(z))), times)
    a, b = _both(monkeypatch, QUAD, lambda tr: _feed_sweeps(tr, sweep_list))
    assert_same_track(a, b)
    assert sum(1 for e, _ in b if e is not None and e.flags & TrackFlags.REINITIALISED) == 3
    assert any(e is not None and e.flags & TrackFlags.COASTING for e, _ in b)


def test_two_calibrated_stations_agree(monkeypatch):
    """Two stations, one turned and moved, each with offsets, tilt, phase and gib terms."""
    station1 = StationPose(position=(1.5, 0.2, 0.4), orientation=(math.cos(0.3), 0.0, 0.0, math.sin(0.3)))
    cal0 = Calibration(offset_r1=(0.001, -0.002, 0.0), offset_r2=(0.0, 0.001, 0.002), tilt=(0.01, -0.02),
                       phase=(0.001, -0.002), gib_sin=(0.002, 0.0), gib_cos=(0.0, -0.003))
    cal1 = Calibration(tilt=(-0.015, 0.005), phase=(-0.0005, 0.0015), gib_sin=(0.0, 0.001), gib_cos=(0.002, 0.0))
    trajectory = _circle()

    def station_sweeps(station, pose, cal, t0):
        # each crossing time by fixed point on the calibrated plane model (measurement.predict_angles,
        # itself tested against the geometry in test_measurement)
        out = []
        omega = 2 * math.pi * 15.0
        for k in range(int(20.0 * 15)):
            for axis in (0, 1):
                t_sync = t0 + k / 15.0 + axis * 0.5 / 15.0
                angles, times = [], []
                for sp in QUAD.positions:
                    t = t_sync + 0.25 / 15.0
                    for _ in range(40):
                        R, p = trajectory(t)
                        a = float(predict_angles((R @ sp + p)[None], axis, cal, station=pose)[0])
                        t = t_sync + (a % (2 * math.pi)) / omega
                    angles.append(a)
                    times.append(t)
                out.append((station, (axis, t_sync, np.array(angles), np.array(times))))
        return out

    tagged = sorted(station_sweeps(0, IDENTITY, cal0, 0.0) + station_sweeps(1, station1, cal1, 1 / 60.0),
                    key=lambda s: s[1][1])
    sweep_list = _noisy([s for _, s in tagged], np.random.default_rng(5))
    stations = {0: IDENTITY, 1: station1}
    a, b = _both(monkeypatch, QUAD, lambda tr: _feed_sweeps(tr, sweep_list, lambda k: tagged[k][0]),
                 stations=stations, calibrations={0: cal0, 1: cal1})
    assert_same_track(a, b)
    truth = trajectory(sweep_list[-1][1])[1]
    last = [e for e, _ in b if e is not None][-1]
    assert np.linalg.norm(last.position - truth) < 0.05     # the reference follows the truth (cm)


def _feed_crossings(tracker, sweep_list):
    """Whole sweeps until a track exists, then one crossing at a time in time order."""
    out = []
    for axis, t, z, times in sweep_list:
        if not tracker.initialised:
            out.append((tracker.update(axis, z, t, times), len(tracker._hyps)))
            continue
        for i in np.argsort(times):
            out.append((tracker.update_crossing(0, axis, int(i), float(z[i]), float(times[i])), len(tracker._hyps)))
    return out


@pytest.mark.parametrize("case", ["quad circle", "triangle still"])
@pytest.mark.parametrize("adaptive", [False, True], ids=["fixed noise", "adaptive noise"])
def test_per_crossing_tracks_agree(monkeypatch, case, adaptive):
    """update_crossing's 13-state update: gating, the escape, loss and the restart from whole sweeps."""
    constellation, trajectory = (QUAD, _circle()) if case == "quad circle" else (TRIANGLE, lambda t: (R0, P0))
    rng = np.random.default_rng(3)
    sweep_list = _noisy(sweeps(trajectory, constellation.positions, 20.0), rng)
    for k in range(250, 255):       # long enough wrong to lose the track, then right again for its restart
        axis, t, z, times = sweep_list[k]
        sweep_list[k] = (axis, t, z + 0.2 * rng.choice([-1.0, 1.0], len(z)), times)
    a, b = _both(monkeypatch, constellation, lambda tr: _feed_crossings(tr, sweep_list), common_share=0.3,
                 adaptive_noise=adaptive)
    assert_same_track(a, b)
    flags = [e.flags for e, _ in b if e is not None]
    assert any(f & TrackFlags.GATED_OUTLIER for f in flags)
    if not adaptive:    # (adaptive, the escape raises the noise instead and the track holds)
        assert any(e is None for e, _ in b[2:])                               # the track was lost ...
        assert any(f & TrackFlags.REINITIALISED for f in flags)             # ... and restarted
        assert np.linalg.norm(b[-1][0].position - trajectory(sweep_list[-1][1])[1]) < 0.05   # on the truth


def test_same_seed_same_bytes(monkeypatch):
    """Deterministic: the C gives the same bits on the same input, run after run."""
    monkeypatch.delenv(native.PURE_PYTHON_VARIABLE, raising=False)
    sweep_list = _noisy(sweeps(_circle(), TRIANGLE.positions, 10.0), np.random.default_rng(1))
    runs = []
    for _ in range(2):
        tracker = PoseTracker(TRIANGLE, sigma=NOISE)
        runs.append(b"".join(e.position.tobytes() + e.rotation.tobytes() + e.covariance.tobytes()
                             for e, _ in _feed_sweeps(tracker, sweep_list) if e is not None))
    assert runs[0] == runs[1]


def test_pure_python_variable_turns_the_c_off(monkeypatch):
    monkeypatch.setenv(native.PURE_PYTHON_VARIABLE, "1")
    assert native.library() is None
    monkeypatch.setenv(native.PURE_PYTHON_VARIABLE, "0")
    assert native.library() is not None
    monkeypatch.delenv(native.PURE_PYTHON_VARIABLE)
    assert native.library() is not None


def test_degenerate_geometry_raises_as_the_reference(monkeypatch):
    """A sensor on the azimuth rotor's axis (x = y = 0): ZeroDivisionError from both paths, and a
    sensor where the tilted fan's asin leaves its domain: ValueError from both."""
    for pure in (False, True):
        tracker = _tracker(monkeypatch, pure, QUAD, sigma=NOISE)
        first = QUAD.positions[0]
        tracker._hyps = [tracker._hypothesis(np.eye(3), -first + np.array([0.0, 0.0, 1.0]), np.eye(12) * 1e-4, 0.0)]
        with pytest.raises(ZeroDivisionError):
            tracker.update(0, np.full(4, 0.5), 0.01)
        tilted = _tracker(monkeypatch, pure, QUAD, sigma=NOISE, calibration=Calibration(tilt=(0.4, 0.0)))
        # tan(0.4) · z / ρ > 1: a point almost on the axis, far along it
        tilted._hyps = [tilted._hypothesis(np.eye(3), -first + np.array([1e-3, 0.0, 1.0]), np.eye(12) * 1e-4, 0.0)]
        with pytest.raises(ValueError, match="math domain error"):
            tilted.update(0, np.full(4, 0.5), 0.01)


def test_native_hypothesis_reads_and_writes_as_the_python_one():
    lib = native._ekf     # the module itself: this test is about it, whatever the environment asks
    R = rot([0.1, -0.2, 0.3])
    P = np.diag(np.arange(1.0, 13.0)) * 1e-4
    h = nh.NativeHypothesis(lib, R, [1.0, 2.0, 3.0], P, 0.5)
    assert h.p == (1.0, 2.0, 3.0) and h.v == (0.0, 0.0, 0.0) and h.w == (0.0, 0.0, 0.0)
    assert h.R == tuple(R.ravel().tolist()) and h.t == 0.5 and h.score == 0.0 and h.age == 0
    assert np.array_equal(h.P, P) and h.P is not P
    h.v, h.w, h.score, h.age = (0.1, 0.2, 0.3), (1.0, 0.0, 0.0), 4.5, 7
    h.b, h.Pxb, h.Pbb = 0.25, np.arange(12.0), 3.0
    h.P = h.P + np.eye(12)
    assert h.v == (0.1, 0.2, 0.3) and h.w == (1.0, 0.0, 0.0) and h.score == 4.5 and h.age == 7
    assert h.b == 0.25 and h.Pbb == 3.0 and np.array_equal(h.Pxb, np.arange(12.0))
    assert np.array_equal(h.P, P + np.eye(12))
    # the pose covariance is the (p, θ) block, as the reference's
    assert np.array_equal(h.pose_covariance(), (P + np.eye(12))[np.ix_([0, 1, 2, 6, 7, 8], [0, 1, 2, 6, 7, 8])])
    # predict: the constant-velocity step, as written out by hand here
    h.predict(1.5, 0.0, 0.0)
    assert np.allclose(h.p, (1.1, 2.2, 3.3), rtol=0, atol=1e-15)
    assert np.allclose(np.array(h.R).reshape(3, 3), rot([1.0, 0.0, 0.0]) @ R, rtol=0, atol=1e-14)


# -- the pipeline, per pulse: bytes in, PoseOutputs out -------------------------------------------

def _per_pulse_frames(constellation, revolutions, rng, velocity=(0.05, -0.03, 0.02), noise_ticks=150.0):
    """Per-pulse frames of a moving object, from the geometry (azimuth atan2(y, x), elevation
    atan2(y, z)), with timing noise and a reflection now and then."""
    rotation, position = facing(np.array([0.55, 1.6, -0.35])), np.array([0.55, 1.6, -0.35])
    v = np.asarray(velocity, float)
    messages = []
    for k in range(1, revolutions + 1):
        for axis in (0, 1):
            sync = k * PERIOD + (PERIOD // 2 if axis else 0)
            index = 2 * k + axis
            messages.append(SweepStart(axis, 0, index, sync, PERIOD))
            crossings = []
            for i, s in enumerate(constellation.positions):
                t = sync / TICK_HZ
                for _ in range(8):
                    point = rotation @ s + position + v * t
                    angle = math.atan2(point[1], point[0]) if axis == 0 else math.atan2(point[1], point[2])
                    t = (sync + angle / (2 * math.pi) * PERIOD) / TICK_HZ
                centre = round(t * TICK_HZ + rng.normal() * noise_ticks + (3e3 if rng.random() < 0.03 else 0)) - sync
                crossings.append((centre, i))
            for centre, i in sorted(crossings):
                messages.append(Crossing(i, axis, 0, int(PulseFlags.SEEN), index & 0xFFFF,
                                         centre - PULSE_TICKS // 2, PULSE_TICKS))
    frames = [protocol.encode(device_info(constellation.size))]
    for n, m in enumerate(messages):
        fields = {f: getattr(m, f) for f in m.__dataclass_fields__}
        frames.append(protocol.encode(m.__class__(**{**fields, "seq": (n + 1) & 0xFFFF})))
    return frames


@pytest.mark.parametrize("constellation", [QUAD, TRIANGLE], ids=["quad", "triangle"])
def test_per_pulse_pipeline_agrees(monkeypatch, constellation):
    frames = _per_pulse_frames(constellation, 150, np.random.default_rng(2))
    outs = []
    for pure in (False, True):
        if pure:
            monkeypatch.setenv(native.PURE_PYTHON_VARIABLE, "1")
        else:
            monkeypatch.delenv(native.PURE_PYTHON_VARIABLE, raising=False)
        pipeline = HostPipeline(constellation, HostConfig(stream="per_pulse"))
        out = []
        for n, frame in enumerate(frames):
            out += pipeline.feed(frame, 100.0 + n * 1e-3)
        outs.append(([(o.estimate, 0) for o in out], [(o.seq, o.sensor, o.axis, o.seen) for o in out],
                     pipeline.stats))
    (a, ka, sa), (b, kb, sb) = outs
    assert ka == kb
    assert_same_track(a, b)
    assert sa.crossings_used == sb.crossings_used > 100 * constellation.size
    assert any(e.flags & TrackFlags.GATED_OUTLIER for e, _ in b)


def test_one_pass_angles_and_times_are_sweep_angles_and_sweep_times():
    """The pipeline's per-sweep call gives the same numbers and errors as the two it replaces,
    over random pulses, every flag combination, IntFlag or int flags, both timings."""
    from host.measurement import sweep_angles, sweep_angles_times, sweep_times
    rng = np.random.default_rng(0)
    for k in range(1500):
        n = int(rng.integers(0, 8))
        pulses = tuple(protocol.SensorPulse(int(r), int(r + w), int(f) if k % 3 else PulseFlags(int(f)))
                       for r, w, f in zip(rng.integers(0, 4_800_000, n), rng.integers(0, 3000, n),
                                          rng.integers(0, 32, n)))
        sweep = protocol.Sweep(int(rng.integers(2)), k, int(rng.integers(0, 2 ** 40)),
                               int(rng.integers(1, 10_000_000)), pulses)
        tick_hz = float(rng.uniform(1e6, 1e8))
        for timing in ("centre", "rising"):
            angles, times = sweep_angles_times(sweep, tick_hz, timing=timing)
            assert np.array_equal(angles, sweep_angles(sweep, timing=timing), equal_nan=True)
            assert np.array_equal(times, sweep_times(sweep, tick_hz, timing=timing), equal_nan=True)
            assert angles.dtype == times.dtype == np.float64 and angles.shape == times.shape == (n,)
    empty = protocol.Sweep(0, 1, 5, 10, ())
    with pytest.raises(ValueError, match="period_ticks is 0"):
        sweep_angles_times(protocol.Sweep(0, 1, 5, 0, ()), 72e6)
    with pytest.raises(ValueError, match="timing is 'middle'; allowed: centre, rising"):
        sweep_angles_times(empty, 72e6, timing="middle")
    with pytest.raises(ValueError, match="tick_hz is 0.0; must be > 0"):
        sweep_angles_times(empty, 0.0)
