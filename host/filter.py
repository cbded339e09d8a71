"""Per-object tracking: the tracker's policy around one error-state EKF per hypothesis
(host/ekf.py), updated on every single sweep.

Measurement: the angles of one sweep (one axis), each sensor crossed at its own time — the fan
reaches sensor i at sync + angle_i / ω_rotor, up to half a revolution (33 ms at 15 Hz) after the
sync — so each angle is predicted from the state moved to that sensor's time (``times_s``).

Outliers (reflections) are gated per sensor by their Mahalanobis distance. With three sensors
the P3P ambiguity is carried as hypotheses, one filter per physically valid candidate, scored by
their innovation likelihood; a sequential probability ratio test drops one only when the evidence
is clear, hypotheses merge only once they coincide within their own uncertainty, a still track
carries each P3P branch of its own angles, and ``ambiguous`` stays True while more than one lives.

Per pulse: ``update_crossing`` takes one angle of one sensor at its own time, a scalar update of
the same measurement model (the Crazyflie's sweep-angle one); a track still starts from a pair
of whole sweeps (``update``), and is declared lost after as many rejected angles as
``max_rejected`` whole sweeps hold.

Several base stations: the state is in the room frame, and each sweep is predicted through the
pose and calibration of the station that made it (``stations``, ``calibrations``; ``update``'s
``station``). A wrong P3P branch of one station's angles predicts another station's angles wrongly,
so its innovations are gated and its score grows by gate² per angle: it is pruned at that
station's first sweep; and no twin is spawned while another station's angles are being used.

Compiled: where host/native is built (and DUALSWEEP_PURE_PYTHON is not set) each hypothesis' state
lives in a buffer its C updates — one call per sweep for all hypotheses, one per crossing and
hypothesis — and the policy here stays in Python for both. The numpy path (host/ekf.py and
_update_one, _update_crossing_one here) is the reference: the same flags and hypotheses, poses to
rounding (tests/host/test_native_ekf.py). ``update_unchecked`` and ``update_crossing_unchecked`` are
``update`` and ``update_crossing`` without the input checks, for the host pipeline, whose inputs are
checked already (the same results and state); ``update_buffered`` is ``update_unchecked`` of a sweep
the caller wrote into the tracker's C buffers (``sweep_buffers``). Compiled, the estimates' arrays are
views of rows of 64-pose blocks, each row written once, and the pruning's choice is made by the C
(ekf_prune) on the same tests, except where a score is NaN.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntFlag

import numpy as np

from host import native
from host.ekf import EYE12, Hypothesis, log_det, process_noise
from host.geometry import quaternion_of
from host.measurement import ANGLE_RESOLUTION, IDEAL, IDENTITY, Calibration, StationPose, predict_angles
from host.native import hypothesis as nh
from host.solvers import PoseError, constellation_arrays, pose_distance, scalar, solve_pose


# rad: the paper prototype's measured angle noise, 400 ticks of its board (the library default; the
# host pipeline sets each tracker's from the board's own resolution and HostConfig.angle_noise_ticks).
PAPER_NOISE = 400 * ANGLE_RESOLUTION
_MAX_NOISE_VAR = 0.01 ** 2   # 10 mrad: beyond this the angles carry no usable pose
_NOISE_WINDOW = 256          # second differences kept for the noise estimate
_NIS_HIGH = 1.5              # running mean of NIS above which the process noise opens (x3 per sweep)
_Q_DECAY = 0.8               # per-sweep factor by which it closes again below that
_MAX_HYPOTHESES = 2          # alive after start-up (P3P gives up to four at the start)
_MERGE_D2 = 0.1              # squared Mahalanobis distance (over both covariances) below which two are one
_SPAWN_D2 = 9.0              # a branch nearer than 3 sd to a hypothesis is already carried by it
_SPAWN_SPEED = 0.05          # m/s (and ω × radius): below it, still: motion barely tells the branches apart
_MERGE_AGE = 30              # sweeps (1 s) before hypotheses may merge: until then P holds the start's spread
_OTHERS_DECIDE_S = 1.0       # another station's angles used this recently decide the branch: no twins
_EYE13 = np.eye(13)
_POSE_BLOCK = 64             # pose buffers allocated at a time (_pose_buffer)
_SWEEP_OUT_SIZE = nh.SW_POSE_OF + 1     # the outputs read in one call (ekf.h's EKF_SWEEP_OUT_SIZE)
_CROSSING_OUT_SIZE = nh.CR_POSE_OF + 1  # ... (EKF_CROSSING_OUT_SIZE)
_new = object.__new__
# the fields of a PoseEstimate in the C's pose buffer (host/native/ekf.h's EKF_PO_*)
_PO_POS, _PO_R, _PO_Q = slice(nh.PO_POS, nh.PO_R), slice(nh.PO_R, nh.PO_Q), slice(nh.PO_Q, nh.PO_VEL)
_PO_VEL, _PO_OMEGA, _PO_COV = slice(nh.PO_VEL, nh.PO_OMEGA), slice(nh.PO_OMEGA, nh.PO_COV), slice(nh.PO_COV, nh.PO_LAST_POS)


class TrackFlags(IntFlag):
    """Bits of PoseEstimate.flags."""

    INITIALISING = 0x01   # the first estimate of a (re)started track: no motion history yet
    GATED_OUTLIER = 0x02  # at least one angle of this sweep was rejected by the outlier gate
    COASTING = 0x04       # no angle of this sweep was used: the pose is a prediction only
    AMBIGUOUS = 0x08      # several P3P hypotheses still fit; the best-scoring one is reported
    REINITIALISED = 0x10  # the track was lost (too many rejected sweeps) and restarted


# plain ints for the per-sweep flag arithmetic: IntFlag's | is slow
_AMBIGUOUS, _GATED, _COASTING = int(TrackFlags.AMBIGUOUS), int(TrackFlags.GATED_OUTLIER), int(TrackFlags.COASTING)


@dataclass(frozen=True, eq=False)
class PoseEstimate:
    """The tracker's pose at ``time_s``: position (3,), rotation (3,3) object→room, velocity (3,),
    angular_velocity (3,) room frame, covariance 6×6 over (position, room-frame rotation vector).
    The room frame is base station 0's when no station poses are given."""

    time_s: float
    position: np.ndarray
    rotation: np.ndarray
    quaternion: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray
    covariance: np.ndarray
    rms_residual: float
    ambiguous: bool
    flags: int


class PoseTracker:
    """Tracks one object from its sweeps; ``update`` takes every single sweep (one axis).

    sigma: the angle noise in radians; set it to the system's (the default is the paper
    prototype's measured 400 × 1.309 µrad: too large a value only smooths more, too small a
    one gates good angles as outliers). With adaptive_noise the tracker estimates the noise
    online from the angles while the object is still, never going below ``sigma``; accel_noise, angular_accel_noise: white-noise
    spectral densities of the constant-velocity model while manoeuvring, (m/s²)²/Hz and
    (rad/s²)²/Hz; the tracker scales both down to ``quiet_ratio`` of that while the innovations say
    the object is still, and back up within a sweep or two when it moves (adaptive process noise:
    heavy smoothing at rest, no lag in motion); gate: per-sensor outlier gate in standard
    deviations of the innovation; max_rejected: consecutive fully-rejected sweeps before the track
    is restarted; max_pair_gap_s: the azimuth and elevation sweeps that start a track must be this
    close; prune_score: the sequential test's threshold, −2 ln of the likelihood ratio (30: a
    hypothesis is dropped once e¹⁵ ≈ 3·10⁶ times less likely than the best); initial: an optional
    known starting pose (R, p) that decides the P3P ambiguity; stations: each base station's pose
    in the room frame by station id (default: station 0 at the identity, the room being its frame);
    calibrations: each station's calibration by id (``calibration`` is station 0's); common_share:
    the share of the angle noise variance common to all sensors of one sweep (the rotor's wobble
    and speed ripple), which ``update_crossing`` models as one error per sweep (``update`` does not).
    """

    def __init__(self, constellation, *, calibration: Calibration | None = None,
                 sigma: float = PAPER_NOISE, accel_noise: float = 10.0,
                 angular_accel_noise: float = 100.0, quiet_ratio: float = 1e-12,
                 gate: float = 5.0, max_rejected: int = 4,
                 max_pair_gap_s: float = 0.1, prune_score: float = 30.0, initial=None,
                 adaptive_noise: bool = False, stations: dict[int, StationPose] | None = None,
                 calibrations: dict[int, Calibration] | None = None, common_share: float = 0.0):
        self.points, self.normals = constellation_arrays(constellation)
        self.constellation = constellation
        self._length = float(np.max(np.linalg.norm(self.points - self.points.mean(axis=0), axis=1)))
        self.stations = {0: IDENTITY} if stations is None else dict(stations)
        if not self.stations:
            raise ValueError("PoseTracker stations is empty; give at least one station's pose")
        cals = dict(calibrations or {})
        if calibration is not None:
            cals[0] = calibration
        self.calibrations = {k: cals.get(k) or IDEAL for k in self.stations}
        self.calibration = self.calibrations.get(0, IDEAL)
        self._model = scalar.plane_model(self.calibration)
        self._models = {k: scalar.plane_model(c) for k, c in self.calibrations.items()}
        self._poses = {k: None if pose.is_identity else (pose.rotation_tuple, pose.position)
                       for k, pose in self.stations.items()}
        self.last_used: dict[int, float] = {}   # station -> time of its last sweep with an angle used
        self._pts = [tuple(s) for s in self.points.tolist()]
        for name, value in (("sigma", sigma), ("accel_noise", accel_noise),
                            ("angular_accel_noise", angular_accel_noise), ("gate", gate),
                            ("max_pair_gap_s", max_pair_gap_s), ("prune_score", prune_score)):
            if not (isinstance(value, (int, float)) and value > 0 and math.isfinite(value)):
                raise ValueError(f"PoseTracker {name} is {value!r}; must be a finite number > 0")
        self.sigma_floor = float(sigma)
        self.noise_var = float(sigma) ** 2
        self.adaptive_noise = adaptive_noise
        self.q_acc, self.q_ang = float(accel_noise), float(angular_accel_noise)
        if not 0 < quiet_ratio <= 1:
            raise ValueError(f"PoseTracker quiet_ratio is {quiet_ratio!r}; must be in (0, 1]")
        self.quiet_ratio = float(quiet_ratio)
        if not (isinstance(common_share, (int, float)) and 0.0 <= common_share < 1.0):
            raise ValueError(f"PoseTracker common_share is {common_share!r}; must be in [0, 1)")
        self.common_share = float(common_share)
        self.q_scale = 1.0
        self._nis = 1.0
        self.gate2 = float(gate) ** 2
        self.max_rejected = int(max_rejected)
        self.max_pair_gap_s = float(max_pair_gap_s)
        self.prune_score = float(prune_score)
        self._initial = None if initial is None else (np.asarray(initial[0], float),
                                                      np.asarray(initial[1], float))
        self._hyps: list[Hypothesis] = []
        self._reported = 0
        self._last: dict[int, tuple[np.ndarray, np.ndarray, float]] = {}
        self._rejected = 0
        self._last_pose = None
        self._last_dt = 0.0
        self._history: dict[int, list] = {}
        self._second_diffs: list[float] = []
        self._gated_crossings = 0   # consecutive gated single-crossing updates
        self._sweep_nis: list[float] = []   # update_crossing: the current sweep's normalised innovations ...
        self._sweep_key = None              # ... and its (station, axis)
        self._lost = False          # update_crossing lost the track: the next start says REINITIALISED
        self._native = None
        lib = native.library()
        if lib is not None and len(self.points) <= lib.lib.EKF_MAX_SENSORS:
            self._setup_native(lib)

    @property
    def initialised(self) -> bool:
        """True once a track exists."""
        return bool(self._hyps)

    @property
    def sigma(self) -> float:
        """The angle noise in use (radians): the online estimate, never below the floor."""
        return math.sqrt(self.noise_var)

    def reset(self) -> None:
        """Forget the track (the next azimuth + elevation pair starts a new one)."""
        self._hyps = []
        self._last = {}
        self._rejected = self._gated_crossings = 0
        self._lost = False
        self.last_used = {}

    def stations_used(self, time_s: float, window_s: float) -> tuple[int, ...]:
        """The stations (ascending) whose angles the track used within ``window_s`` before ``time_s``."""
        return tuple(sorted(k for k, t in self.last_used.items() if time_s - t <= window_s))

    def update(self, axis: int, angles, time_s: float, times_s=None, station: int = 0) -> PoseEstimate | None:
        """Feed one sweep: ``angles`` (N,) measured angles in radians (NaN = not seen) of rotor
        ``axis`` (0 azimuth, 1 elevation) of base station ``station``; ``time_s`` the sweep's time
        in seconds on the board's clock; ``times_s`` (N,) optionally when each sensor was crossed
        (measurement.sweep_times), otherwise all at ``time_s``. Returns the pose, or None until a
        track has started."""
        self._check_axis_station(axis, station)
        n = len(self.points)
        z = np.asarray(angles, float)
        if z.shape != (n,):
            raise ValueError(f"angles must have shape ({n},) for this {n}-sensor constellation, got {z.shape}")
        t0 = float(time_s)
        if times_s is not None:
            times = np.asarray(times_s, float)
            if times.shape != (n,):
                raise ValueError(f"times_s must have shape ({n},), got {times.shape}")
        nat = self._native
        if nat is not None and self._hyps and not self.adaptive_noise:
            return self._update_native(axis, z, None if times_s is None else times, t0, station, n)
        if nat is not None:
            # The C reads the angles and times where they are and keeps each sensor's time in tl.
            ffi, lib = nat.ffi, nat.lib
            zp = ffi.from_buffer("double[]", np.ascontiguousarray(z))
            tp = ffi.NULL if times_s is None else ffi.from_buffer("double[]", np.ascontiguousarray(times))
            seen = lib.ekf_sweep_times(zp, tp, n, t0, self._tl, self._t_ref)
            t_ref = self._t_ref[0]
            tl = None
        else:
            tl = [t0] * n if times_s is None else [t if math.isfinite(t) else t0 for t in times.tolist()]
            zl = z.tolist()
            seen = [i for i, a in enumerate(zl) if math.isfinite(a)]
            t_ref = max(tl[i] for i in seen) if seen else t0
        self._last[station, axis] = (z, tl, t_ref)
        if self.adaptive_noise:
            self._learn_noise((station, axis), z, t0)

        if not self._hyps:
            est = self._try_start(station, axis, t_ref)
            if est is not None and self._lost:
                self._lost = False
                est = _replace_flags(est, est.flags | TrackFlags.REINITIALISED)
            return est

        accepted_any, gated_any, rms = False, False, float("nan")
        if nat is not None:
            # One call: the prediction and _update_one of every hypothesis, as below.
            t_state, best, (accepted_any, gated_any, rms), nis = self._sweep_native(station, axis, zp, n, seen, t_ref)
            if accepted_any:
                self._adapt(nis, None, None, None)
                self.last_used[station] = t_ref
        else:
            self._last_dt = max(t_ref - self._hyps[0].t, 0.0)
            for h in self._hyps:
                h.predict(t_ref, self.q_scale * self.q_acc, self.q_scale * self.q_ang)
            # A sweep older than the state (free-running stations: another station's sweep, whose
            # window closed later, came first) is measured where the motion model puts it back then.
            t_state = self._hyps[0].t
            if seen:
                best = self._best_index()
                dts = [t - t_state for t in tl]
                results = [self._update_one(h, station, axis, zl, dts, seen) for h in self._hyps]
                accepted_any, gated_any, rms = results[best]
                if accepted_any:
                    self.last_used[station] = t_ref
        return self._finish_sweep(station, axis, seen, t_ref, t_state, accepted_any, gated_any, rms)

    def update_unchecked(self, axis: int, angles, time_s: float, times_s, station: int = 0) -> PoseEstimate | None:
        """``update`` for a caller whose inputs are already checked: ``axis`` 0 or 1, ``station`` one of
        the tracker's, ``angles`` and ``times_s`` N floats each (lists or float64 arrays), ``time_s`` a
        float (the host pipeline's sweeps). The same result and state as ``update``, without the checks."""
        buffers = self.sweep_buffers()
        if buffers is None:
            return self.update(axis, angles, time_s, times_s=times_s, station=station)
        # The C reads the sweep from the tracker's own buffers: no arrays to make per sweep. The angles
        # are kept as given for a restart (_try_start makes them an array).
        n = len(angles)
        z_c, t_c = buffers
        z_c[0:n] = angles
        t_c[0:n] = times_s
        return self._update_native(axis, angles, t_c, time_s, station, n, z_c)

    def sweep_buffers(self):
        """The C buffers (angles, times: N doubles each) ``update_buffered`` reads the next sweep from, or
        None where it cannot take one now (no compiled code, no track yet, or adaptive noise): then ``update``."""
        if self._native is None or not self._hyps or self.adaptive_noise:
            return None
        return self._z_c, self._times_c

    def update_buffered(self, axis: int, time_s: float, station: int = 0) -> PoseEstimate | None:
        """``update_unchecked`` of the sweep whose N angles and times the caller has just written into
        ``sweep_buffers()`` (which must not have been None): the same result and state, with no list or
        array made per sweep. The host pipeline's steady path fills them from a Sweep frame's bytes."""
        nat = self._native
        hyps, tu, out = self._hyps, self._tune(), self._sweep_out
        ptrs, count = self._pointers(hyps), len(hyps)
        key = station, axis
        kept = self._z_kept.get(key)
        if kept is None:    # this axis' latest angles, which the C copies out of the scratch buffer
            kept = self._z_kept[key] = self._kept_buffer()
        pose, pose_p = self._pose_buffer()
        n = len(self._pts)
        code = nat.lib.ekf_tracker_update_keep(ptrs, count, self._points_p, self._model_p[key], axis, self._z_c,
                                               self._times_c, n, time_s, tu, out, pose_p, kept[1])
        # _update_native's reads of the outputs, in one call
        (t_state, best, accepted, gated, rms, nis, self.q_scale, self.noise_var, self._last_dt, seen, t_ref,
         pose_ok, pose_of) = nat.ffi.unpack(out, _SWEEP_OUT_SIZE)
        if code:
            nh.raise_for(code)
        self._last[key] = (kept[0], None, t_ref)
        if seen:
            self._reported = int(best)   # as _best_index, which update calls only with angles
            if accepted:
                self._adapt(nis, None, None, None)
                self.last_used[station] = t_ref
                if count == 1 and pose_ok and (axis != 1 or n != 3):
                    # _finish_sweep's common case: accepted, one hypothesis, no twins to look for
                    self._rejected = 0
                    self._reported = 0
                    return self._pose_estimate(pose, max(t_ref, t_state), rms, _GATED if gated else 0)
        return self._finish_sweep(station, axis, int(seen), t_ref, t_state, bool(accepted), bool(gated),
                                  rms if accepted else math.nan, pose if pose_ok else None, hyps[int(pose_of)])

    def _update_native(self, axis, z, times, t0, station, n, z_c=None):
        """update with a track and fixed noise, in one call to the C: the sweep's times, the prediction,
        _update_one of every hypothesis and the pose of the best."""
        ffi, lib = self._native.ffi, self._native.lib
        hyps, tu, out = self._hyps, self._tune(), self._sweep_out
        ptrs = self._pointers(hyps)
        pose, pose_p = self._pose_buffer()
        if z_c is None:     # update's arrays; else (update_unchecked) z_c and times are the C buffers
            z_c = ffi.from_buffer("double[]", np.ascontiguousarray(z))
            times = ffi.NULL if times is None else ffi.from_buffer("double[]", np.ascontiguousarray(times))
        code = lib.ekf_tracker_update(ptrs, len(hyps), self._points_p, self._model_p[station, axis], axis, z_c,
                                      times, n, t0, tu, out, pose_p)
        self.q_scale, self.noise_var, self._last_dt = out[nh.SW_Q_SCALE], out[nh.SW_NOISE_VAR], out[nh.SW_LAST_DT]
        if code:
            nh.raise_for(code)
        seen, t_ref = int(out[nh.SW_N_SEEN]), out[nh.SW_T_REF]
        self._last[station, axis] = (z, None, t_ref)
        accepted = False
        if seen:
            self._reported = int(out[nh.SW_BEST])   # as _best_index, which update calls only with angles
            accepted = bool(out[nh.SW_ACCEPTED])
            if accepted:
                self._adapt(out[nh.SW_NIS], None, None, None)
                self.last_used[station] = t_ref
        return self._finish_sweep(station, axis, seen, t_ref, out[nh.SW_T_STATE], accepted,
                                  bool(out[nh.SW_GATED]), out[nh.SW_RMS] if accepted else math.nan,
                                  pose if out[nh.SW_POSE_OK] else None, hyps[int(out[nh.SW_POSE_OF])])

    def _finish_sweep(self, station, axis, seen, t_ref, t_state, accepted_any, gated_any, rms, pose=None,
                      pose_of=None):
        """update's policy after the hypotheses' updates: flags, loss and restart, pruning, twins, the
        estimate. ``pose``: the C's pose out of hypothesis ``pose_of`` after its update, if it wrote one."""
        flags = 0
        hyps = self._hyps
        if gated_any:
            flags |= _GATED
        if not accepted_any:
            flags |= _COASTING
            if seen:
                self._rejected += 1
                if self._rejected >= self.max_rejected:
                    # Lost: restart from the latest pair, the last good pose deciding the ambiguity.
                    self._hyps = []
                    self._rejected = 0
                    est = self._try_start(station, axis, t_ref)
                    if est is None:
                        return None
                    return _replace_flags(est, est.flags | TrackFlags.REINITIALISED)
        else:
            self._rejected = 0
        if len(self._hyps) > 1:     # (_prune returns at once otherwise: the call is saved per sweep)
            self._prune()
        if axis == 1 and len(self.points) == 3 and len(self._hyps) < _MAX_HYPOTHESES:
            self._spawn_twins(station, t_ref)
        return self._estimate(max(t_ref, t_state), rms, flags, pose, pose_of)

    def update_crossing(self, station: int, axis: int, sensor: int, angle: float,
                        time_s: float) -> PoseEstimate | None:
        """Feed one crossing: the measured ``angle`` (rad) of one ``sensor`` on rotor ``axis`` of
        base station ``station`` at ``time_s`` (board clock, s) — one scalar EKF update, as the
        Crazyflie's sweep-angle measurement model. Returns the pose, or None while no track exists
        (a track starts from whole sweeps: ``update``)."""
        self._check_axis_station(axis, station)
        n = len(self.points)
        if not (isinstance(sensor, int) and 0 <= sensor < n):
            raise ValueError(f"sensor is {sensor!r}; allowed 0..{n - 1} for this {n}-sensor constellation")
        angle, t = float(angle), float(time_s)
        if not math.isfinite(angle) or not math.isfinite(t):
            raise ValueError(f"crossing angle {angle!r} rad at {t!r} s: both must be finite")
        return self.update_crossing_unchecked(station, axis, sensor, angle, t)

    def update_crossing_unchecked(self, station: int, axis: int, sensor: int, angle: float,
                                  t: float) -> PoseEstimate | None:
        """``update_crossing`` for a caller whose inputs are already checked: ``station`` one of the
        tracker's, ``axis`` 0 or 1, ``sensor`` an int in 0..N-1, ``angle`` and ``t`` finite floats
        (the host pipeline's crossings). The same result and state, without the checks."""
        if not self._hyps:
            return None
        n = len(self.points)
        flags = 0
        hyps = self._hyps
        # One angle cannot tell a reflection from the object starting to move: the second gated
        # crossing in a row opens the process noise (update's "most sensors off at once").
        escape = self._gated_crossings >= 1
        # The process noise follows the mean NIS of a whole sweep, as with update: one angle's χ²(1)
        # is too noisy a test, and the decay per update would run n times faster.
        new_sweep = (station, axis) != self._sweep_key or len(self._sweep_nis) >= n
        pose = pose_of = None
        if self._native is not None:
            accepted, gated, rms, t_state, pose, pose_of = self._crossing_native(station, axis, sensor, angle, t,
                                                                                 escape, new_sweep)
            if accepted and pose is not None and len(hyps) == 1 and (axis != 1 or n != 3):
                # what follows in the common case: the angle used, one hypothesis, no twins to look for
                self.last_used[station] = t
                self._rejected = 0
                self._gated_crossings = 0
                self._reported = 0
                return self._pose_estimate(pose, max(t, t_state), rms, _GATED if gated else 0)
            results, best = [(accepted, gated, rms)], 0
        else:
            self._last_dt = max(t - self._hyps[0].t, 0.0)
            for h in self._hyps:
                h.predict(t, self.q_scale * self.q_acc, self.q_scale * self.q_ang)
            t_state = self._hyps[0].t   # later than t: a crossing older than the state (see update)
            zl = [math.nan] * n
            zl[sensor] = angle
            dts = [t - t_state] * n
            best = self._best_index()
            if new_sweep:
                if self._sweep_nis:
                    self._adapt(sum(self._sweep_nis) / len(self._sweep_nis), None, None, None)
                self._sweep_nis, self._sweep_key = [], (station, axis)
                for h in self._hyps:   # a new sweep: a new draw of the rotor's common angle error
                    h.b, h.Pxb, h.Pbb = 0.0, np.zeros(12), self.common_share * self.noise_var
            results = [self._update_crossing_one(h, station, axis, zl, dts, sensor, escape) for h in self._hyps]
        accepted, gated, rms = results[best]
        if gated:
            flags |= _GATED
        if accepted:
            self.last_used[station] = t
            self._rejected = 0
            self._gated_crossings = 0
        else:
            flags |= _COASTING
            self._gated_crossings += 1
            self._rejected += 1
            if self._rejected >= self.max_rejected * n:
                # Lost (as many rejected angles as max_rejected whole sweeps hold): the next
                # azimuth + elevation pair of sweeps starts it again.
                self._hyps = []
                self._rejected = self._gated_crossings = 0
                self._lost = True
                return None
        if len(self._hyps) > 1:     # (_prune returns at once otherwise: the call is saved per sweep)
            self._prune()
        if axis == 1 and n == 3 and len(self._hyps) < _MAX_HYPOTHESES:
            self._spawn_twins(station, t)
        return self._estimate(max(t, t_state), rms, flags, pose, pose_of)

    def _crossing_native(self, station, axis, sensor, angle, t, escape, new_sweep):
        """update_crossing's prediction, new-sweep reset and _update_crossing_one of every hypothesis in
        one call to the C: (accepted, gated, rms) of the best, t_state, the pose buffer (None: no
        quaternion) and the hypothesis it is of."""
        q_predict = self.q_scale      # the prediction runs before the new sweep's adaptation
        pbb = -1.0                    # C: no new sweep
        if new_sweep:
            if self._sweep_nis:
                self._adapt(sum(self._sweep_nis) / len(self._sweep_nis), None, None, None)
            self._sweep_nis, self._sweep_key = [], (station, axis)
            pbb = self.common_share * self.noise_var
        nat = self._native
        hyps, tu, out = self._hyps, self._tune(), self._crossing_out
        ptrs, count = self._pointers(hyps), len(hyps)
        tu[nh.TU_ESCAPE] = escape
        pose, pose_p = self._pose_buffer()
        code = nat.lib.ekf_tracker_crossing(ptrs, count, self._points_p, self._model_p[station, axis], axis, angle,
                                            sensor, t, q_predict, pbb, tu, out, pose_p)
        # the outputs, read in one call
        (t_state, best, accepted, gated, rms, d2, self.q_scale, self.noise_var, self._last_dt, pose_ok,
         pose_of) = nat.ffi.unpack(out, _CROSSING_OUT_SIZE)
        if code:
            nh.raise_for(code)
        self._reported = int(best)      # as _best_index
        accepted = bool(accepted)
        if accepted:
            self._sweep_nis.append(d2)
        return (accepted, bool(gated), rms if accepted else math.nan, t_state, pose if pose_ok else None,
                hyps[int(pose_of)])

    # -- internals ---------------------------------------------------------------------------

    def _check_axis_station(self, axis: int, station: int) -> None:
        if axis not in (0, 1):
            raise ValueError(f"axis is {axis!r}; allowed 0 (azimuth) or 1 (elevation)")
        if station not in self.stations:
            raise ValueError(f"station is {station!r}; this tracker knows the poses of stations "
                             f"{sorted(self.stations)}")

    def _learn_noise(self, key, z, t: float) -> None:
        """Angle noise from second differences of each sensor's angle over three consecutive
        sweeps of one axis of one station (key: (station, axis)): model-free and exact for a
        still object, so it is applied only then; the median over the recent ones, robust to
        reflections."""
        hist = self._history.setdefault(key, [])
        hist.append((t, z))
        del hist[:-3]
        if len(hist) < 3:
            return
        (t0, z0), (t1, z1), (t2, z2) = hist
        if not (t2 > t1 > t0) or abs((t2 - t1) - (t1 - t0)) > 0.1 * (t2 - t1):
            return      # a sweep is missing: the differences would mix in motion
        d = z2 - 2.0 * z1 + z0
        d = d[np.isfinite(d)]
        if not len(d):
            return
        self._second_diffs.extend((d * d).tolist())
        del self._second_diffs[:-_NOISE_WINDOW]
        # Motion adds to the differences: learn only while the track says the object is still.
        if len(self._second_diffs) >= 8 and self._hyps and self._still():
            # Var(z2 − 2 z1 + z0) = 6 σ²; the median of χ²(1) is 0.4549.
            est = float(np.median(self._second_diffs)) / (6.0 * 0.4549)
            self.noise_var = min(max(self.sigma_floor ** 2, est), _MAX_NOISE_VAR)

    def _still(self) -> bool:
        h = self._hyps[self._reported]
        return (self.q_scale < 1e-3 and math.hypot(*h.v) < 0.02 and math.hypot(*h.w) < 0.02)

    def _try_start(self, station: int, axis: int, t_ref: float) -> PoseEstimate | None:
        other = (station, 1 - axis)
        if other not in self._last:
            return None
        z_other, _, t_other = self._last[other]
        if abs(t_ref - t_other) > self.max_pair_gap_s:
            return None
        # copies: update_unchecked keeps what it was given, update_buffered its own buffers
        az, el = np.array(self._last[station, 0][0], float), np.array(self._last[station, 1][0], float)
        prev = self._initial if self._initial is not None else self._previous_pose()
        pose = self.stations[station]
        moved = not pose.is_identity
        if moved and prev is not None:
            prev = pose.pose_to_station(*prev)      # the P3P works in the station's frame
        try:
            sol = solve_pose(az, el, self.constellation, previous=prev,
                             calibration=self.calibrations[station], sigma=self.sigma)
        except PoseError:
            return None
        self._initial = None
        gap = abs(t_ref - t_other)
        # Several hypotheses only when nothing decided: not extra sensors, and not a previous
        # pose clearly (within 0.7 of the distance to the next candidate) nearer one of them.
        cands = sol.candidates
        if not sol.ambiguous:
            cands = cands[:1]
        elif prev is not None and len(cands) > 1:
            d = [pose_distance((c.rotation, c.position), prev, self._length) for c in cands[:2]]
            if d[0] < 0.7 * d[1]:
                cands = cands[:1]
        self._hyps = []
        for c in cands:
            P = np.zeros((12, 12))
            cov = sol.covariance if sol.covariance is not None else np.eye(6) * 1e-4
            R_c, p_c = c.rotation, c.position
            if moved:
                R_c, p_c = pose.pose_to_room(R_c, p_c)
                cov = pose.covariance_to_room(cov)
            scale = max(1.0, (sol.rms_residual / self.sigma) ** 2)
            P[np.ix_(np.r_[0:3, 6:9], np.r_[0:3, 6:9])] = cov * scale
            # The two sweeps of the pair are up to half a revolution apart: allow for motion.
            P[0:3, 0:3] += np.eye(3) * (1.0 * gap) ** 2 + np.eye(3) * 1e-8
            P[6:9, 6:9] += np.eye(3) * (3.0 * gap) ** 2 + np.eye(3) * 1e-8
            P[3:6, 3:6] = np.eye(3) * 1.0 ** 2       # 1 m/s
            P[9:12, 9:12] = np.eye(3) * 3.0 ** 2     # 3 rad/s
            self._hyps.append(self._hypothesis(R_c, p_c, P, t_ref))
        self._reported = 0
        self._rejected = 0
        self.last_used = {station: t_ref}
        self.q_scale, self._nis = 1.0, 1.0
        n_res = np.count_nonzero(np.isfinite(az)) + np.count_nonzero(np.isfinite(el))
        if self.adaptive_noise and n_res > 6:
            # Extra sensors: the fit's residual estimates the angle noise (K − 6 degrees of freedom).
            self.noise_var = max(self.noise_var, sol.rms_residual ** 2 * n_res / (n_res - 6))
        return self._estimate(t_ref, sol.rms_residual, TrackFlags.INITIALISING)

    def _update_one(self, h: Hypothesis, station, axis, z, dts, seen):
        nu, H = h.measure(self._pts, seen, axis, self._models[station], dts, z, self._poses[station])
        HP = H @ h.P
        d2, ok = self._gate(nu, HP, H)
        is_best = h is self._hyps[self._reported]
        if (len(ok) - sum(ok)) * 2 > len(ok) and is_best:
            # Most sensors off at once is not a reflection (those come one sensor at a time): the
            # object started to move (open the process noise fully), or, if it already was
            # open, the angle noise is larger than believed (raise it); then gate again.
            if self.q_scale < 1.0:
                self.q_scale = 1.0
                h.P = h.P + process_noise(self._last_dt, self.q_acc, self.q_ang)
            elif self.adaptive_noise:
                self.noise_var = min(self.noise_var * 9.0, _MAX_NOISE_VAR)
            HP = H @ h.P
            d2, ok = self._gate(nu, HP, H)
        h.age += 1
        n_ok = sum(ok)
        gated = n_ok < len(ok)
        scored = len(self._hyps) > 1
        if scored:
            # −2 ln of the innovation likelihood, every hypothesis on the same angles; a gated
            # angle counts as gate² (a heavy-tailed likelihood: one reflection decides nothing).
            h.score += self.gate2 * (len(ok) - n_ok)
        if not n_ok:
            return False, gated, float("nan")
        if gated:
            H, nu, HP = H[ok], nu[ok], HP[ok]
        S = HP @ H.T + self.noise_var * np.eye(len(nu))
        # P symmetric: P Hᵀ = (H P)ᵀ; one solve gives the gain and S⁻¹ ν.
        X = np.linalg.solve(S, np.column_stack((HP, nu)))
        K = X[:, :12].T
        dx = K @ nu
        if scored:
            h.score += float(nu @ X[:, 12]) + log_det(S) - len(nu) * math.log(self.noise_var)
        h.inject(dx)
        # Joseph form, (I − K H) P (I − K H)ᵀ + K R Kᵀ: stays positive definite under rounding.
        A = EYE12 - K @ H
        P = A @ h.P @ A.T
        P += (self.noise_var * K) @ K.T
        P += P.T
        P *= 0.5
        h.P = P
        post = nu - H @ dx
        if is_best:
            self._adapt(sum(d for d, o in zip(d2, ok) if o) / n_ok, post, H, h.P)
        return True, gated, math.sqrt(float(post @ post) / len(post))

    def _update_crossing_one(self, h: Hypothesis, station, axis, z, dts, sensor, escape):
        """One angle into one hypothesis, with the sweep's common angle error b as a 13th state:
        z = h(x) + b + v, Var b = common_share · σ², Var v = (1 − common_share) · σ². Over a whole
        sweep this is the batch update with the sweep's correlated noise, and no single angle
        drags the weakly observed range with the rotor's error all sensors share."""
        nu, H = h.measure(self._pts, [sensor], axis, self._models[station], dts, z, self._poses[station])
        var_w = (1.0 - self.common_share) * self.noise_var
        is_best = h is self._hyps[self._reported]
        Hr = H[0]
        for attempt in (0, 1):
            innovation = float(nu[0]) - h.b
            PH = h.P @ Hr + h.Pxb                 # P Hᵀ + Pxb: the state's covariance with this angle
            HPb = float(Hr @ h.Pxb) + h.Pbb       # ... and the bias'
            S = float(Hr @ PH) + HPb + var_w
            d2 = innovation * innovation / S
            if d2 <= self.gate2 or attempt or not (escape and is_best):
                break
            # the second angle in a row off: the object started to move (update's escape)
            if self.q_scale < 1.0:
                self.q_scale = 1.0
                h.P = h.P + process_noise(self._last_dt, self.q_acc, self.q_ang)
            elif self.adaptive_noise:
                self.noise_var = min(self.noise_var * 9.0, _MAX_NOISE_VAR)
                var_w = (1.0 - self.common_share) * self.noise_var
            else:
                break
        h.age += 1
        scored = len(self._hyps) > 1
        if d2 > self.gate2:
            if scored:
                h.score += self.gate2
            return False, True, float("nan")
        if scored:
            h.score += d2 + math.log(S) - math.log(var_w)
        K = np.append(PH, HPb) / S                # the gain of (x, b)
        dx = K * innovation
        h.inject(dx[:12])
        h.b += float(dx[12])
        # Joseph form over the augmented (x, b): (I − K Hₐ) Pₐ (I − K Hₐ)ᵀ + K R Kᵀ, Hₐ = [H, 1].
        Pa = np.empty((13, 13))
        Pa[:12, :12], Pa[:12, 12], Pa[12, :12], Pa[12, 12] = h.P, h.Pxb, h.Pxb, h.Pbb
        A = _EYE13 - np.outer(K, np.append(Hr, 1.0))
        Pa = A @ Pa @ A.T
        Pa += var_w * np.outer(K, K)
        Pa += Pa.T
        Pa *= 0.5
        h.P, h.Pxb, h.Pbb = Pa[:12, :12].copy(), Pa[:12, 12].copy(), float(Pa[12, 12])
        if is_best:
            self._sweep_nis.append(d2)
        post = innovation - float(Hr @ dx[:12]) - float(dx[12])
        return True, False, abs(post)

    # -- the compiled kernels (host/native): the same updates as _update_one and _update_crossing_one --

    def _setup_native(self, lib) -> None:
        """Buffers the C reads: the sensor points, each (station, axis)'s model, scratch and outputs."""
        ffi = lib.ffi
        self._native = lib
        self._points_c = np.ascontiguousarray(self.points, float)
        self._points_p = ffi.from_buffer("double[]", self._points_c)
        self._model_c = {(k, axis): nh.model_block(lib, (axis, self._models[k]), self._poses[k])
                         for k in self.stations for axis in (0, 1)}
        self._model_p = {key: ffi.from_buffer("double[]", m) for key, m in self._model_c.items()}
        self._tl = ffi.new("double[]", len(self.points))
        self._z_c = ffi.new("double[]", len(self.points))      # update_unchecked's angles and times
        self._times_c = ffi.new("double[]", len(self.points))
        self._t_ref = ffi.new("double[1]")
        self._tuning = ffi.new("double[]", lib.lib.EKF_TUNING_SIZE)
        self._sweep_out = ffi.new("double[]", lib.lib.EKF_SWEEP_OUT_SIZE)
        self._crossing_out = ffi.new("double[]", lib.lib.EKF_CROSSING_OUT_SIZE)
        self._hyp_ptrs = ffi.new("double *[]", 8)
        self._z_kept = {}
        self._prune_keep = ffi.new("int[]", lib.lib.EKF_MAX_HYPS)
        self._new_pose_block()
        self._tuning[nh.TU_MAX_NOISE_VAR] = _MAX_NOISE_VAR

    def _tune(self):
        """The tracker's settings into the C's tuning block, as they are now (each call reads them)."""
        tu = self._tuning
        # slices where the slots are adjacent (ekf.h: NOISE_VAR, GATE2, Q_SCALE, ADAPTIVE; Q_ACC, Q_ANG): fewer calls
        tu[nh.TU_NOISE_VAR:nh.TU_ADAPTIVE + 1] = [self.noise_var, self.gate2, self.q_scale, bool(self.adaptive_noise)]
        tu[nh.TU_Q_ACC:nh.TU_Q_ANG + 1] = [self.q_acc, self.q_ang]
        tu[nh.TU_COMMON] = self.common_share
        return tu

    def _hypothesis(self, R, p, P, t):
        """A new hypothesis: its state in the C's buffer when the native code runs."""
        if self._native is not None:
            return nh.NativeHypothesis(self._native, R, p, P, t)
        return Hypothesis(R, p, P, t)

    def _sweep_native(self, station, axis, zp, n, seen, t_ref):
        """update's prediction and _update_one of every hypothesis in one call: (t_state, the best
        hypothesis' index, its (accepted, gated, rms), its mean NIS)."""
        hyps, tu, out = self._hyps, self._tune(), self._sweep_out
        ptrs = self._pointers(hyps)
        code = self._native.lib.ekf_tracker_sweep(ptrs, len(hyps), self._points_p, self._model_p[station, axis],
                                                  axis, zp, self._tl, n, seen, t_ref, tu, out)
        self.q_scale, self.noise_var, self._last_dt = out[nh.SW_Q_SCALE], out[nh.SW_NOISE_VAR], out[nh.SW_LAST_DT]
        if code:
            nh.raise_for(code)
        best = int(out[nh.SW_BEST])
        if seen:
            self._reported = best   # as _best_index, which update calls only with angles to use
        accepted = bool(out[nh.SW_ACCEPTED])
        return (out[nh.SW_T_STATE], best, (accepted, bool(out[nh.SW_GATED]), out[nh.SW_RMS] if accepted else math.nan),
                out[nh.SW_NIS])

    def _gate(self, nu, HP, H):
        """Normalised squared innovations ν²/S_ii (list) and which pass the gate (list of bools)."""
        var, gate2 = self.noise_var, self.gate2
        d2 = [n * n / (s + var) for n, s in zip(nu.tolist(), np.einsum("ij,ij->i", HP, H).tolist())]
        return d2, [d <= gate2 for d in d2]

    def _adapt(self, nis: float, post, H, P) -> None:
        """Adaptive process noise: it follows the normalised innovations (NIS)."""
        self._nis = 0.8 * self._nis + 0.2 * nis
        if self._nis > _NIS_HIGH:
            self.q_scale = min(1.0, self.q_scale * 3.0)
        else:
            self.q_scale = max(self.quiet_ratio, self.q_scale * _Q_DECAY)

    def _spawn_twins(self, station: int, t: float) -> None:
        """A still object's angles fit every P3P branch of them equally, for ever: the evidence
        cannot decide, so each branch of the best hypothesis' own predicted angles (of this
        sweep's station) that it does not already carry becomes a hypothesis, as likely as it.
        (Moving, a branch predicts the wrong angles as the pose changes, so motion, not this,
        decides; and another station's angles decide, so no twin while they are in use.)"""
        h = self._hyps[0]
        if (h.age < _MERGE_AGE or self.q_scale > 1e-3 or math.hypot(*h.v) > _SPAWN_SPEED
                or math.hypot(*h.w) * self._length > _SPAWN_SPEED):
            return
        if any(k != station and t - u <= _OTHERS_DECIDE_S for k, u in self.last_used.items()):
            return
        pose, cal = self.stations[station], self.calibrations[station]
        R, p = np.array(h.R).reshape(3, 3), np.array(h.p)
        world = self.points @ R.T + p
        if not pose.is_identity:
            world = pose.to_station(world)
        try:
            sol = solve_pose(predict_angles(world, 0, cal),
                             predict_angles(world, 1, cal), self.constellation,
                             method="p3p", calibration=cal)
        except PoseError:
            return
        for c in sol.candidates:
            if len(self._hyps) >= _MAX_HYPOTHESES:
                return
            R_c, p_c = (c.rotation, c.position) if pose.is_identity else pose.pose_to_room(c.rotation, c.position)
            twin = self._hypothesis(R_c, p_c, h.P.copy(), h.t)
            twin.v, twin.w, twin.score, twin.age = h.v, h.w, h.score, h.age
            if not any(_close(twin, k, _SPAWN_D2) for k in self._hyps):
                self._hyps.append(twin)

    def _best_index(self) -> int:
        """The hypothesis to report: the most likely one (lowest score)."""
        hyps = self._hyps
        if len(hyps) == 2:      # min(range(2), key=score): the second only if strictly lower
            self._reported = 1 if hyps[1].score < hyps[0].score else 0
        elif len(hyps) > 2:
            scores = [h.score for h in hyps]
            self._reported = min(range(len(hyps)), key=scores.__getitem__)
        else:
            self._reported = 0
        return self._reported

    def _prune(self) -> None:
        """Sequential probability ratio test: a hypothesis whose likelihood ratio to the best has
        fallen below e^(−prune_score/2) is dropped; hypotheses that have converged onto one
        another (closer than their own uncertainty, once that is no longer the start's) merge."""
        hyps = self._hyps
        if len(hyps) < 2:
            return
        age = hyps[0].age
        # The merge test costs a 12×12 solve per pair: every fourth sweep is soon enough, but
        # always before the cap, so that a duplicate never displaces a distinct hypothesis.
        merge = age >= _MERGE_AGE and (age % 4 == 0 or len(hyps) > _MAX_HYPOTHESES)
        cap = _MAX_HYPOTHESES if age >= _MERGE_AGE else len(hyps)  # the cost is per hypothesis: keep the most likely
        kept = self._prune_native(hyps, merge, cap) if self._native is not None else None
        self._hyps = kept if kept is not None else self._prune_python(hyps, merge, cap)
        self._reported = 0

    def _prune_python(self, hyps: list, merge: bool, cap: int) -> list:
        """_prune's choice: by score (stable), less the hypotheses prune_score or more above the best and,
        with ``merge``, those _close to one kept before them; the first ``cap`` of the rest."""
        scores = [h.score for h in hyps]    # read once (sorting by index compares the same keys)
        best = min(scores)
        kept: list[Hypothesis] = []
        prune_score = self.prune_score
        for i in sorted(range(len(hyps)), key=scores.__getitem__):
            h = hyps[i]
            if scores[i] - best >= prune_score or (merge and any(_close(h, k) for k in kept)):
                continue
            kept.append(h)
        del kept[cap:]
        return kept

    def _pointers(self, hyps: list):
        """The C's array of ``hyps``' state buffers (grown as needed; one hypothesis, the common case, set
        without a loop)."""
        ptrs = self._hyp_ptrs
        if len(hyps) == 1:
            ptrs[0] = hyps[0].ptr
            return ptrs
        if len(hyps) == 2:  # a pose and its twin: the next most common
            ptrs[0], ptrs[1] = hyps[0].ptr, hyps[1].ptr
            return ptrs
        if len(hyps) > len(ptrs):
            ptrs = self._hyp_ptrs = self._native.ffi.new("double *[]", 2 * len(hyps))
        for k, h in enumerate(hyps):
            ptrs[k] = h.ptr
        return ptrs

    def _prune_native(self, hyps: list, merge: bool, cap: int) -> list | None:
        """_prune_python's choice made by the C on the state buffers (ekf_prune); None where the C leaves it
        to the Python: a NaN score (sorted() orders those its own way) or more hypotheses than it takes."""
        nat, keep = self._native, self._prune_keep
        if len(hyps) > len(keep):
            return None
        ptrs = self._pointers(hyps)
        m = nat.lib.ekf_prune(ptrs, len(hyps), self.prune_score, merge, _MERGE_D2, cap, keep)
        return None if m < 0 else [hyps[keep[k]] for k in range(m)]

    def _estimate(self, t, rms, flags, pose=None, pose_of=None) -> PoseEstimate:
        """The estimate of the best hypothesis. ``pose``: the C's pose buffer, already filled from hypothesis
        ``pose_of`` after its update (its state unchanged since): used where that is the best one."""
        h = self._hyps[self._best_index()]
        if self._native is not None:
            if pose is None or h is not pose_of:
                pose, pose_p = self._pose_buffer()
                code = self._native.lib.ekf_pose_out(h.ptr, pose_p)
                if code:
                    nh.raise_for(code)
            return self._pose_estimate(pose, t, rms, flags)
        ambiguous = len(self._hyps) > 1
        if ambiguous:
            flags = int(flags) | _AMBIGUOUS
        R, p = np.array(h.R).reshape(3, 3), np.array(h.p)
        self._last_pose = (R, p)
        return PoseEstimate(t, p.copy(), R.copy(), quaternion_of(h.R), np.array(h.v),
                            np.array(h.w), h.pose_covariance(), rms, ambiguous, int(flags))

    def _previous_pose(self):
        """The last estimate's (R, p), None before the first."""
        o = self._last_pose
        if isinstance(o, np.ndarray):     # the C's pose buffer, its copy of (p, R)
            return o[nh.PO_LAST_R:nh.PO_LAST_R + 9].reshape(3, 3), o[nh.PO_LAST_POS:nh.PO_LAST_R]
        return o

    def _pose_estimate(self, o, t, rms, flags) -> PoseEstimate:
        """_estimate out of the buffer ekf_pose_out filled, each field a view of it (the same numbers)."""
        ambiguous = len(self._hyps) > 1
        if ambiguous:
            flags = int(flags) | _AMBIGUOUS
        self._last_pose = o     # (R, p) taken out of it when a restart asks (_previous_pose)
        k = self._pose_next     # o is that row of the block: the C's next pose goes into the next row
        self._pose_next = k + 1
        position, rotation, quaternion, velocity, omega, covariance = self._pose_fields
        # Built as PoseEstimate's __init__ would (the same fields, in order), without its frozen setattrs:
        # the estimate is made once per sweep or crossing, and the generated __init__ costs twice this.
        estimate = _new(PoseEstimate)
        estimate.__dict__.update(time_s=t, position=position[k], rotation=rotation[k], quaternion=quaternion[k],
                                 velocity=velocity[k], angular_velocity=omega[k], covariance=covariance[k],
                                 rms_residual=rms, ambiguous=ambiguous, flags=int(flags))
        return estimate

    def _pose_buffer(self):
        """The row of the pose block the C writes the next pose into, and its pointer. A row is handed to
        one estimate (_pose_estimate moves on to the next) and never written again: the estimate's arrays
        are views of it. Blocks of _POSE_BLOCK rows: one allocation per that many poses, not one per pose."""
        k = self._pose_next
        if k == _POSE_BLOCK:
            self._new_pose_block()
            k = 0
        return self._pose_rows[k], self._pose_ptrs[k]

    def _new_pose_block(self) -> None:
        size = self._native.lib.EKF_POSE_OUT_SIZE
        block = np.empty((_POSE_BLOCK, size))
        base = self._native.ffi.from_buffer("double[]", block)
        self._pose_block_p = base   # keeps the block's buffer alive for the row pointers
        self._pose_rows = list(block)
        self._pose_ptrs = [base + k * size for k in range(_POSE_BLOCK)]
        # Each PoseEstimate field, across the rows: one index per field and pose, no slicing or reshaping.
        self._pose_fields = (block[:, _PO_POS], block[:, _PO_R].reshape(_POSE_BLOCK, 3, 3), block[:, _PO_Q],
                             block[:, _PO_VEL], block[:, _PO_OMEGA], block[:, _PO_COV].reshape(_POSE_BLOCK, 6, 6))
        self._pose_next = 0

    def _kept_buffer(self):
        """A buffer for one (station, axis)' latest angles (update_buffered's copy): the array and its pointer."""
        z = np.full(len(self._pts), np.nan)
        return z, self._native.ffi.from_buffer("double[]", z)


def _close(a: Hypothesis, b: Hypothesis, limit: float | None = None) -> bool:
    """The two hypotheses are one: their whole states (pose and its rates) differ by a squared
    Mahalanobis distance, over both covariances, below ``limit`` (_MERGE_D2). The rates matter: where two P3P branches cross, the poses meet but the
    motions differ, and each hypothesis goes on along its own branch."""
    if isinstance(a, nh.NativeHypothesis):
        # the same test in C, on the two state buffers
        return bool(a._lib.ekf_close(a.ptr, b.ptr, _MERGE_D2 if limit is None else limit))
    Rb = b.R
    d = np.array([a.p[0] - b.p[0], a.p[1] - b.p[1], a.p[2] - b.p[2],
                  a.v[0] - b.v[0], a.v[1] - b.v[1], a.v[2] - b.v[2]]
                 + list(scalar.rotation_vector(scalar.matmul3(
                     a.R, (Rb[0], Rb[3], Rb[6], Rb[1], Rb[4], Rb[7], Rb[2], Rb[5], Rb[8]))))
                 + [a.w[0] - b.w[0], a.w[1] - b.w[1], a.w[2] - b.w[2]])
    limit = _MERGE_D2 if limit is None else limit
    C = a.P + b.P
    # dᵀ C⁻¹ d ≥ |d|² / λmax(C) ≥ |d|² / trace(C): most pairs are ruled out without a solve.
    if float(d @ d) > limit * float(C.trace()):
        return False
    try:
        return float(d @ np.linalg.solve(C, d)) < limit
    except np.linalg.LinAlgError:
        return False


def _replace_flags(est: PoseEstimate, flags: int) -> PoseEstimate:
    from dataclasses import replace
    return replace(est, flags=int(flags))
