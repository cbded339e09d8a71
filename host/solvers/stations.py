"""One pose in the room frame from the angles of several base stations at once: P3P in each
station's own frame for the starts, then Gauss–Newton on every station's angles together.

Station k's angles are predicted from the room pose moved into its frame (measurement.StationPose):
R' = Rₖᵀ R, p' = Rₖᵀ (p − tₖ). A room-frame step (dp, δθ) is the station-frame step (Rₖᵀ dp,
Rₖᵀ δθ), so each station's normal equations, built in its frame by scalar.normal_equations, enter
the room's as Tᵀ H T and Tᵀ g with T = diag(Rₖᵀ, Rₖᵀ). Three sensors seen by one station fit
every P3P branch exactly; a second station's angles fit only the true one, which is what decides
the ambiguity (docs/host.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from host.measurement import ANGLE_RESOLUTION, IDEAL, IDENTITY, Calibration, StationPose
from host.solvers import scalar
from host.solvers.pose import PoseError, PoseFailure, PoseSolution, _decided, solve_pose
from host.solvers.prepared import prepared


@dataclass(frozen=True, eq=False)
class StationAngles:
    """One station's angles of one revolution: azimuth and elevation (N,), NaN = not seen."""

    station: int
    azimuth: np.ndarray
    elevation: np.ndarray
    pose: StationPose = IDENTITY
    calibration: Calibration = IDEAL


@dataclass(frozen=True)
class _Previous:
    """A previous pose handed to solve_pose (its .ambiguous says whether it decides)."""

    rotation: np.ndarray
    position: np.ndarray
    ambiguous: bool


def solve_pose_stations(views, constellation, *, previous=None, sigma: float = ANGLE_RESOLUTION) -> PoseSolution:
    """The room-frame pose that fits every station's angles in ``views`` (StationAngles); the
    covariance is over (room position, room rotation vector). One view is solve_pose in that
    station's frame, moved into the room (at the identity pose: exactly solve_pose). Raises
    PoseError when no pose can be found."""
    views = [v for v in views if np.isfinite(v.azimuth).any() or np.isfinite(v.elevation).any()]
    if not views:
        raise PoseError("no station saw any sensor", PoseFailure.TOO_FEW_ANGLES)
    if len(views) == 1:
        return _one_station(views[0], constellation, previous, sigma)
    prep = prepared(constellation)
    problems = [_problem(v, prep) for v in views]
    n_angles = sum(k for *_, k in problems)
    if n_angles < 6:
        raise PoseError(f"Gauss–Newton needs at least 6 seen angles for the 6 unknowns, got {n_angles}",
                        PoseFailure.TOO_FEW_ANGLES)
    prev = None
    if previous is not None:
        prev = (np.asarray(previous.rotation if hasattr(previous, "rotation") else previous[0], float),
                np.asarray(previous.position if hasattr(previous, "position") else previous[1], float))
    prev_decides = prev is not None and not getattr(previous, "ambiguous", False)
    # Starts: every P3P candidate of every station that saw three sensors on both axes, and the previous pose.
    starts, first_error = [], None
    for v in views:
        try:
            sol = _one_station(v, constellation, previous, sigma)
        except PoseError as exc:
            first_error = first_error or exc
            continue
        starts += [(c.rotation, c.position) for c in sol.candidates]
    if prev is not None:
        starts.append(prev)
    if not starts:
        raise first_error or PoseError("no station saw 3 sensors on both axes and no previous pose was given",
                                       PoseFailure.TOO_FEW_ANGLES)
    done = []    # (R, p, rms, H)
    for R0, p0 in starts:
        try:
            R, p, rms, H = _gauss_newton(R0, p0, problems, sigma)
        except (ValueError, np.linalg.LinAlgError):
            continue
        if not all(prep.faces(*_in_station(R, p, pose), seen) for pose, _, _, seen, _ in problems):
            continue
        if any(_same(R, p, Rc, pc, Hc, sigma) for Rc, pc, _, Hc in done):
            continue
        done.append((R, p, rms, H))
    if not done:
        raise PoseError("no physically valid pose after refinement on every station's angles",
                        PoseFailure.REFINEMENT)
    done.sort(key=lambda c: c[2])
    best_rms = done[0][2]
    plausible = [c for c in done if not _decided(best_rms, c[2], n_angles, sigma)]
    ruled_out = [c for c in done if not any(c is q for q in plausible)]
    length = prep.radius
    if prev is not None:
        plausible.sort(key=lambda c: _distance(c[0], c[1], prev, length))
    ambiguous = False
    if len(plausible) > 1:
        if prev_decides:
            d1, d2 = (_distance(c[0], c[1], prev, length) for c in plausible[:2])
            ambiguous = not d1 < 0.5 * d2
        else:
            ambiguous = True
    cands = plausible + ruled_out
    R, p, rms, H = cands[0]
    others = tuple((tuple(Rc.ravel().tolist()), tuple(pc.tolist()), rc) for Rc, pc, rc, _ in cands[1:])
    return PoseSolution(R, p, rms, ambiguous, "auto", others=others, normal=tuple(H[_TRIL].tolist()), sigma=sigma)


_TRIL = np.tril_indices(6)


def _one_station(view: StationAngles, constellation, previous, sigma) -> PoseSolution:
    """solve_pose in the view's station frame, the result (candidates, covariance) in the room's."""
    pose = view.pose
    if pose.is_identity:
        return solve_pose(view.azimuth, view.elevation, constellation, previous=previous,
                          calibration=view.calibration, sigma=sigma)
    prev = None
    if previous is not None:
        R0, p0 = ((previous.rotation, previous.position) if hasattr(previous, "rotation") else previous)
        prev = _Previous(*pose.pose_to_station(R0, p0), bool(getattr(previous, "ambiguous", False)))
    sol = solve_pose(view.azimuth, view.elevation, constellation, previous=prev,
                     calibration=view.calibration, sigma=sigma)
    R, p = pose.pose_to_room(sol.rotation, sol.position)
    others = []
    for c in sol.candidates[1:]:
        Rc, pc = pose.pose_to_room(c.rotation, c.position)
        others.append((tuple(Rc.ravel().tolist()), tuple(pc.tolist()), c.rms_residual))
    normal = None
    if sol.normal is not None:
        # JᵀJ over room (dp, δθ): Tᵀ H T with T = diag(Rₖᵀ, Rₖᵀ).
        T = _station_jacobian(pose)
        normal = tuple((T.T @ scalar.unpack(sol.normal) @ T)[_TRIL].tolist())
    return PoseSolution(R, p, sol.rms_residual, sol.ambiguous, sol.method, others=tuple(others),
                        normal=normal, sigma=sigma)


def _station_jacobian(pose: StationPose) -> np.ndarray:
    """d (station-frame dp, δθ) / d (room-frame dp, δθ): diag(Rₖᵀ, Rₖᵀ)."""
    T = np.zeros((6, 6))
    T[:3, :3] = T[3:, 3:] = pose.rotation.T
    return T


def _problem(view: StationAngles, prep):
    """(pose, plane model, obs, seen indices, number of angles) of one station's view."""
    obs, seen, k = [], [], 0
    for i, (s, a, e) in enumerate(zip(prep.pts, np.asarray(view.azimuth, float).tolist(),
                                      np.asarray(view.elevation, float).tolist())):
        fa, fe = math.isfinite(a), math.isfinite(e)
        if fa or fe:
            seen.append(i)
            obs.append((s[0], s[1], s[2], a if fa else None, e if fe else None))
            k += fa + fe
    return view.pose, scalar.plane_model(view.calibration), obs, seen, k


def _in_station(R, p, pose: StationPose):
    """A room pose (R (3,3), p (3,)) as float tuples in the station's frame."""
    if pose.is_identity:
        return tuple(R.ravel().tolist()), tuple(p.tolist())
    Rs, ps = pose.pose_to_station(R, p)
    return tuple(Rs.ravel().tolist()), tuple(ps.tolist())


def _normal(R, p, problems):
    """Room-frame normal equations (H 6×6, g (6,), rᵀr, number of residuals) over every station."""
    H, g, c, k = np.zeros((6, 6)), np.zeros(6), 0.0, 0
    for pose, model, obs, _, _ in problems:
        Hs, gs, cs, ks = scalar.normal_equations(*_in_station(R, p, pose), obs, model)
        Hs, gs = scalar.unpack(Hs), np.array(gs)
        if not pose.is_identity:
            T = _station_jacobian(pose)
            Hs, gs = T.T @ Hs @ T, T.T @ gs
        H += Hs
        g += gs
        c += cs
        k += ks
    return H, g, c, k


def _step(R, p, delta):
    Rn = np.array(scalar.rotation_from_vector(*delta[3:].tolist())).reshape(3, 3) @ R
    return Rn, p + delta[:3]


def _gauss_newton(R, p, problems, sigma, max_iterations: int = 12):
    """Least squares over every station's angles from (R, p), as scalar.gauss_newton:
    (R, p, rms, JᵀJ at the last linearisation)."""
    R, p = np.asarray(R, float), np.asarray(p, float)
    H, g, c, k = _normal(R, p, problems)
    floor = sigma * sigma
    H_last, halvings = None, 0
    for _ in range(max_iterations):
        delta = np.linalg.solve(H, g)
        H_last = H
        decrease = float(g @ delta)
        if not decrease > 1e-2 * max(floor, c / max(k - 6, 1)):
            if decrease > 0.0:
                R, p = _step(R, p, delta)
            break
        while True:
            R_new, p_new = _step(R, p, delta)
            H_new, g_new, c_new, _ = _normal(R_new, p_new, problems)
            if c_new <= c or halvings >= 5:
                break
            halvings += 1
            delta = 0.5 * delta
        if c_new > c:
            break
        R, p, H, g, c = R_new, p_new, H_new, g_new, c_new
    if H_last is None:
        raise ValueError("the Jacobian is singular (degenerate geometry)")
    return R, p, math.sqrt(c / k), H_last


def _same(R, p, Rc, pc, H, sigma) -> bool:
    """(R, p) lies within one σ of (Rc, pc) in the metric JᵀJ/σ²: one minimum reached twice."""
    w = scalar.rotation_vector(tuple((R @ Rc.T).ravel().tolist()))
    d = np.concatenate([p - pc, w])
    return float(d @ H @ d) < sigma * sigma


def _distance(R, p, prev, length: float) -> float:
    """pose_distance: metres of position plus rotation angle times ``length``."""
    return float(np.linalg.norm(p - prev[1])) + length * scalar.rotation_angle(
        tuple(R.ravel().tolist()), tuple(np.asarray(prev[0]).ravel().tolist()))
