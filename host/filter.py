"""Per-object tracking: an error-state extended Kalman filter updated on every single sweep.

State: position p and velocity v (base frame), orientation R (object→base) with its error as a
small base-frame rotation vector δθ, and angular velocity ω (base frame); 12 error states.
Motion model: constant velocity and constant angular velocity driven by white acceleration noise.
Measurement: the angles of one sweep (one axis), each sensor crossed at its own time — the fan
reaches sensor i at sync + angle_i / ω_rotor, up to half a revolution (33 ms at 15 Hz) after the
sync — so each angle is predicted from the state moved to that sensor's time (``times_s``).

Outliers (reflections) are gated per sensor by their Mahalanobis distance. With three sensors
the P3P ambiguity is carried as hypotheses, one filter per physically valid candidate, scored
by their innovations; a hypothesis far behind the best is dropped, and ``ambiguous`` stays True
while more than one is alive.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntFlag

import numpy as np

from host.geometry import (quaternion_from_rotation, rotation_from_vector, rotation_vector,
                           rotations_from_vectors)
from host.measurement import IDEAL, Calibration, predict_angles, wrap
from host.solvers import PoseError, constellation_arrays, pose_distance, solve_pose
from host.solvers.refine import _cross_rows


PAPER_NOISE = 400 * 2.0 * math.pi * 15.0 / 72e6   # rad: the prototype's measured angle noise
_MAX_NOISE_VAR = 0.01 ** 2   # 10 mrad: beyond this the angles carry no usable pose
_NOISE_WINDOW = 256          # second differences kept for the noise estimate
_NIS_HIGH = 1.5              # running mean of NIS above which the process noise opens (x3 per sweep)
_Q_DECAY = 0.8               # per-sweep factor by which it closes again below that
_SWITCH_MARGIN = 10.0        # score (Σ capped NIS) by which another hypothesis must lead to be reported


class TrackFlags(IntFlag):
    """Bits of PoseEstimate.flags."""

    INITIALISING = 0x01   # the first estimate of a (re)started track: no motion history yet
    GATED_OUTLIER = 0x02  # at least one angle of this sweep was rejected by the outlier gate
    COASTING = 0x04       # no angle of this sweep was used: the pose is a prediction only
    AMBIGUOUS = 0x08      # several P3P hypotheses still fit; the best-scoring one is reported
    REINITIALISED = 0x10  # the track was lost (too many rejected sweeps) and restarted


@dataclass(frozen=True, eq=False)
class PoseEstimate:
    """The tracker's pose at ``time_s``: position (3,), rotation (3,3) object→base, velocity (3,),
    angular_velocity (3,) base frame, covariance 6×6 over (position, base-frame rotation vector)."""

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


class _Hypothesis:
    """One EKF: nominal state and 12×12 error covariance, with its cumulative innovation score."""

    __slots__ = ("p", "v", "R", "w", "P", "t", "score")

    def __init__(self, R, p, P, t):
        self.p, self.v = np.array(p, float), np.zeros(3)
        self.R, self.w = np.array(R, float), np.zeros(3)
        self.P, self.t, self.score = P, t, 0.0

    def predict(self, t: float, q_acc: float, q_ang: float) -> None:
        dt = t - self.t
        if dt <= 0.0:
            return
        self.p = self.p + self.v * dt
        self.R = rotation_from_vector(self.w * dt) @ self.R
        F = np.eye(12)
        F[0:3, 3:6] = F[6:9, 9:12] = np.eye(3) * dt
        self.P = F @ self.P @ F.T + _process_noise(dt, q_acc, q_ang)
        self.t = t

    def measure(self, points, axis, cal, dts):
        """Predicted angles (K,) of the given sensors at offsets dts (K,) from self.t, and H (K, 12)."""
        p = self.p + self.v * dts[:, None]
        # Exact rotation to each sensor's time: ω dt is up to ~0.1 rad for a fast-turning object.
        rs = rotations_from_vectors(self.w[None, :] * dts[:, None]) @ self.R     # (K, 3, 3)
        u = np.matmul(rs, points[:, :, None])[..., 0]
        angle, g = predict_angles(u + p, axis, cal, gradient=True)
        gu = _cross_rows(u, g)
        H = np.concatenate([g, g * dts[:, None], gu, gu * dts[:, None]], axis=1)
        return angle, H

    def inject(self, dx) -> None:
        self.p = self.p + dx[0:3]
        self.v = self.v + dx[3:6]
        self.R = rotation_from_vector(dx[6:9]) @ self.R
        self.w = self.w + dx[9:12]

    def pose_covariance(self) -> np.ndarray:
        idx = np.r_[0:3, 6:9]
        return self.P[np.ix_(idx, idx)].copy()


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
    close; initial: an optional known starting pose (R, p) that decides the P3P ambiguity.
    """

    def __init__(self, constellation, *, calibration: Calibration | None = None,
                 sigma: float = PAPER_NOISE, accel_noise: float = 10.0,
                 angular_accel_noise: float = 100.0, quiet_ratio: float = 1e-12,
                 gate: float = 5.0, max_rejected: int = 4,
                 max_pair_gap_s: float = 0.1, prune_score: float = 30.0, initial=None,
                 adaptive_noise: bool = False):
        self.points, self.normals = constellation_arrays(constellation)
        self.constellation = constellation
        self._length = float(np.max(np.linalg.norm(self.points - self.points.mean(axis=0), axis=1)))
        self.calibration = IDEAL if calibration is None else calibration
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
        self.q_scale = 1.0
        self._nis = 1.0
        self.gate2 = float(gate) ** 2
        self.max_rejected = int(max_rejected)
        self.max_pair_gap_s = float(max_pair_gap_s)
        self.prune_score = float(prune_score)
        self._initial = None if initial is None else (np.asarray(initial[0], float),
                                                      np.asarray(initial[1], float))
        self._hyps: list[_Hypothesis] = []
        self._reported = 0
        self._last: dict[int, tuple[np.ndarray, np.ndarray, float]] = {}
        self._rejected = 0
        self._last_pose = None
        self._last_dt = 0.0
        self._history: dict[int, list] = {}
        self._second_diffs: list[float] = []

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
        self._rejected = 0

    def update(self, axis: int, angles, time_s: float, times_s=None) -> PoseEstimate | None:
        """Feed one sweep: ``angles`` (N,) measured angles in radians (NaN = not seen) of rotor
        ``axis`` (0 azimuth, 1 elevation); ``time_s`` the sweep's time in seconds on the board's
        clock; ``times_s`` (N,) optionally when each sensor was crossed (measurement.sweep_times),
        otherwise all at ``time_s``. Returns the pose, or None until a track has started."""
        if axis not in (0, 1):
            raise ValueError(f"axis is {axis!r}; allowed 0 (azimuth) or 1 (elevation)")
        n = len(self.points)
        z = np.asarray(angles, float)
        if z.shape != (n,):
            raise ValueError(f"angles must have shape ({n},) for this {n}-sensor constellation, got {z.shape}")
        if times_s is None:
            times = np.full(n, float(time_s))
        else:
            times = np.asarray(times_s, float)
            if times.shape != (n,):
                raise ValueError(f"times_s must have shape ({n},), got {times.shape}")
            times = np.where(np.isfinite(times), times, float(time_s))
        seen = np.isfinite(z)
        t_ref = float(np.max(times[seen])) if seen.any() else float(time_s)
        self._last[axis] = (z, times, t_ref)
        if self.adaptive_noise:
            self._learn_noise(axis, z, float(time_s))

        if not self._hyps:
            return self._try_start(axis, t_ref)

        flags = 0
        self._last_dt = max(t_ref - self._hyps[0].t, 0.0)
        accepted_any, gated_any, rms = False, False, float("nan")
        for h in self._hyps:
            h.predict(t_ref, self.q_scale * self.q_acc, self.q_scale * self.q_ang)
        if seen.any():
            results = [self._update_one(h, axis, z, times, seen, t_ref) for h in self._hyps]
            best = self._best_index()
            accepted_any, gated_any, rms = results[best]
        if gated_any:
            flags |= TrackFlags.GATED_OUTLIER
        if not accepted_any:
            flags |= TrackFlags.COASTING
            if seen.any():
                self._rejected += 1
                if self._rejected >= self.max_rejected:
                    # Lost: restart from the latest pair, the last good pose deciding the ambiguity.
                    self._hyps = []
                    self._rejected = 0
                    est = self._try_start(axis, t_ref)
                    if est is None:
                        return None
                    return _replace_flags(est, est.flags | TrackFlags.REINITIALISED)
        else:
            self._rejected = 0
        self._prune()
        return self._estimate(t_ref, rms, flags)

    # -- internals ---------------------------------------------------------------------------

    def _learn_noise(self, axis: int, z, t: float) -> None:
        """Angle noise from second differences of each sensor's angle over three consecutive
        sweeps of one axis: model-free and exact for a still object, so it is applied only then;
        the median over the recent ones, robust to reflections."""
        hist = self._history.setdefault(axis, [])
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
        return (self.q_scale < 1e-3 and float(np.linalg.norm(h.v)) < 0.02
                and float(np.linalg.norm(h.w)) < 0.02)

    def _try_start(self, axis: int, t_ref: float) -> PoseEstimate | None:
        other = 1 - axis
        if other not in self._last:
            return None
        z_other, _, t_other = self._last[other]
        if abs(t_ref - t_other) > self.max_pair_gap_s:
            return None
        az, el = (self._last[0][0], self._last[1][0])
        prev = self._initial if self._initial is not None else self._last_pose
        try:
            sol = solve_pose(az, el, self.constellation, previous=prev,
                             calibration=self.calibration, sigma=self.sigma)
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
            scale = max(1.0, (sol.rms_residual / self.sigma) ** 2)
            P[np.ix_(np.r_[0:3, 6:9], np.r_[0:3, 6:9])] = cov * scale
            # The two sweeps of the pair are up to half a revolution apart: allow for motion.
            P[0:3, 0:3] += np.eye(3) * (1.0 * gap) ** 2 + np.eye(3) * 1e-8
            P[6:9, 6:9] += np.eye(3) * (3.0 * gap) ** 2 + np.eye(3) * 1e-8
            P[3:6, 3:6] = np.eye(3) * 1.0 ** 2       # 1 m/s
            P[9:12, 9:12] = np.eye(3) * 3.0 ** 2     # 3 rad/s
            self._hyps.append(_Hypothesis(c.rotation, c.position, P, t_ref))
        self._reported = 0
        self._rejected = 0
        self.q_scale, self._nis = 1.0, 1.0
        n_res = np.count_nonzero(np.isfinite(az)) + np.count_nonzero(np.isfinite(el))
        if self.adaptive_noise and n_res > 6:
            # Extra sensors: the fit's residual estimates the angle noise (K − 6 degrees of freedom).
            self.noise_var = max(self.noise_var, sol.rms_residual ** 2 * n_res / (n_res - 6))
        return self._estimate(t_ref, sol.rms_residual, TrackFlags.INITIALISING)

    def _update_one(self, h: _Hypothesis, axis, z, times, seen, t_ref):
        idx = np.flatnonzero(seen)
        dts = times[idx] - t_ref
        pred, H = h.measure(self.points[idx], axis, self.calibration, dts)
        nu = wrap(z[idx] - pred)
        s_diag = np.sum((H @ h.P) * H, axis=1) + self.noise_var
        d2 = nu * nu / s_diag
        ok = d2 <= self.gate2
        is_best = h is self._hyps[self._best_index()]
        if np.count_nonzero(~ok) * 2 > len(ok) and is_best:
            # Most sensors off at once is not a reflection (those come one sensor at a time): the
            # object started to move (open the process noise fully), or, if it already was
            # open, the angle noise is larger than believed (raise it); then gate again.
            if self.q_scale < 1.0:
                self.q_scale = 1.0
                h.P = h.P + _process_noise(self._last_dt, self.q_acc, self.q_ang)
            elif self.adaptive_noise:
                self.noise_var = min(self.noise_var * 9.0, _MAX_NOISE_VAR)
            s_diag = np.sum((H @ h.P) * H, axis=1) + self.noise_var
            d2 = nu * nu / s_diag
            ok = d2 <= self.gate2
        # Every hypothesis is scored on the same angles, gated ones capped at the gate.
        h.score += float(np.sum(np.minimum(d2, self.gate2)))
        gated = bool(np.any(~ok))
        if not ok.any():
            return False, gated, float("nan")
        H, nu = H[ok], nu[ok]
        PHt = h.P @ H.T
        S = H @ PHt + np.eye(len(nu)) * self.noise_var
        K = np.linalg.solve(S, PHt.T).T
        dx = K @ nu
        h.inject(dx)
        I_KH = np.eye(12) - K @ H
        h.P = I_KH @ h.P @ I_KH.T + (K * self.noise_var) @ K.T
        h.P = 0.5 * (h.P + h.P.T)
        post = nu - H @ dx
        if is_best:
            self._adapt(float(np.mean(d2[ok])), post, H, h.P)
        return True, gated, float(np.sqrt(np.mean(post * post)))

    def _adapt(self, nis: float, post, H, P) -> None:
        """Adaptive process noise: it follows the normalised innovations (NIS)."""
        self._nis = 0.8 * self._nis + 0.2 * nis
        if self._nis > _NIS_HIGH:
            self.q_scale = min(1.0, self.q_scale * 3.0)
        else:
            self.q_scale = max(self.quiet_ratio, self.q_scale * _Q_DECAY)

    def _best_index(self) -> int:
        """The hypothesis to report: the reported one until another beats it by a clear margin."""
        scores = [h.score for h in self._hyps]
        best = int(np.argmin(scores))
        if self._reported < len(scores) and scores[self._reported] - scores[best] < _SWITCH_MARGIN:
            return self._reported
        self._reported = best
        return best

    def _prune(self) -> None:
        if len(self._hyps) < 2:
            return
        best = min(h.score for h in self._hyps)
        alive = [h for h in self._hyps if h.score - best < self.prune_score]
        # Hypotheses that have converged onto one another are one.
        reported = self._hyps[self._reported]
        kept: list[_Hypothesis] = []
        for h in sorted(alive, key=lambda h: (h is not reported, h.score)):
            if any(_close(h, k) for k in kept):
                continue
            kept.append(h)
        self._hyps = kept
        self._reported = 0 if kept[0] is reported else self._best_index_fresh()

    def _best_index_fresh(self) -> int:
        self._reported = int(np.argmin([h.score for h in self._hyps]))
        return self._reported

    def _estimate(self, t, rms, flags) -> PoseEstimate:
        h = self._hyps[self._best_index()]
        ambiguous = len(self._hyps) > 1
        if ambiguous:
            flags |= TrackFlags.AMBIGUOUS
        self._last_pose = (h.R.copy(), h.p.copy())
        return PoseEstimate(t, h.p.copy(), h.R.copy(), quaternion_from_rotation(h.R), h.v.copy(),
                            h.w.copy(), h.pose_covariance(), rms, ambiguous, int(flags))


def _masks():
    # Where the dt³/3, dt²/2 and dt terms sit for the (p, v) and the (θ, ω) pairs.
    out = []
    for k in (0, 6):
        m = np.zeros((3, 12, 12))
        for j, (a, b) in enumerate((((0, 3), (0, 3)), ((0, 3), (3, 6)), ((3, 6), (3, 6)))):
            m[j, k + a[0]:k + a[1], k + b[0]:k + b[1]] = np.eye(3)
            m[j, k + b[0]:k + b[1], k + a[0]:k + a[1]] = np.eye(3)
        out.append(m)
    return out


_Q_MASKS = _masks()


def _process_noise(dt: float, q_acc: float, q_ang: float) -> np.ndarray:
    """Discrete process noise of constant velocity under white acceleration, over dt."""
    c = np.array([dt ** 3 / 3.0, dt ** 2 / 2.0, dt])
    return q_acc * np.tensordot(c, _Q_MASKS[0], 1) + q_ang * np.tensordot(c, _Q_MASKS[1], 1)


def _close(a: _Hypothesis, b: _Hypothesis) -> bool:
    d = np.concatenate([a.p - b.p, rotation_vector(a.R @ b.R.T)])
    idx = np.r_[0:3, 6:9]
    C = a.P[np.ix_(idx, idx)] + b.P[np.ix_(idx, idx)]
    try:
        return float(d @ np.linalg.solve(C, d)) < 1.0
    except np.linalg.LinAlgError:
        return False


def _replace_flags(est: PoseEstimate, flags: int) -> PoseEstimate:
    from dataclasses import replace
    return replace(est, flags=int(flags))
