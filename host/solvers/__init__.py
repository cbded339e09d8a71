"""Pose from sweep angles: closed-form P3P for every candidate, Gauss–Newton on all angles, the
ambiguity decided by a previous pose or by extra sensors, and the paper's method as a reference.

Conventions (docs/architecture.md, docs/host.md): rotation R is object→base, position p is the
object origin in the base frame, a sensor at s (object frame) is at R s + p. Covariances are 6×6
over (p, δθ): position in metres, then a small rotation vector δθ in the base frame
(R_true = exp([δθ]×) R), radians.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from host.geometry import bearings, quaternion_from_rotation, rotation_angle, rotation_vector
from host.measurement import ANGLE_RESOLUTION, IDEAL, Calibration, wrap
from host.solvers.p3p import p3p, p3p_batch
from host.solvers.paper import paper_pose
from host.solvers.refine import _residuals, angle_jacobian, refine_batch
from host.solvers.refine import refine as gauss_newton   # keeps host.solvers.refine the module
from protocol.constellation import Constellation

METHODS = ("auto", "p3p", "refine", "paper")


class PoseError(ValueError):
    """No pose can be solved from these angles (too few sensors seen, or no valid solution)."""


@dataclass(frozen=True, eq=False)
class Candidate:
    """One solution: object→base rotation (3,3), position (3,) and its rms angle residual (rad)."""

    rotation: np.ndarray
    position: np.ndarray
    rms_residual: float

    @property
    def quaternion(self) -> np.ndarray:
        """Orientation as (w, x, y, z), w >= 0."""
        return quaternion_from_rotation(self.rotation)


@dataclass(frozen=True, eq=False)
class PoseSolution:
    """A solved pose; ``candidates`` holds every physically valid solution, best (this one) first."""

    rotation: np.ndarray
    position: np.ndarray
    candidates: tuple[Candidate, ...]
    covariance: np.ndarray | None   # 6x6 over (position, base-frame rotation vector), or None
    rms_residual: float             # radians, over every seen angle
    ambiguous: bool                 # True when nothing decided between several valid candidates
    method: str = field(default="auto")

    @property
    def quaternion(self) -> np.ndarray:
        """Orientation as (w, x, y, z), w >= 0."""
        return quaternion_from_rotation(self.rotation)


def constellation_arrays(constellation) -> tuple[np.ndarray, np.ndarray | None]:
    """(positions (N,3), normals (N,3) or None) of a Constellation or an (N, 3) array of positions."""
    if isinstance(constellation, Constellation):
        return np.asarray(constellation.positions, float), np.asarray(constellation.normals, float)
    points = np.asarray(constellation, float)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 3:
        raise ValueError(f"constellation must be a protocol.Constellation or an (N, 3) array with "
                         f"N >= 3, got shape {points.shape}")
    return points, None


def _pose_of(previous):
    if previous is None:
        return None
    if hasattr(previous, "rotation") and hasattr(previous, "position"):
        return np.asarray(previous.rotation, float), np.asarray(previous.position, float)
    R, p = previous
    return np.asarray(R, float), np.asarray(p, float)


def pose_distance(a, b, length: float) -> float:
    """A distance between poses (R, p): metres of position plus rotation angle times ``length``."""
    return float(np.linalg.norm(a[1] - b[1])) + length * rotation_angle(a[0], b[0])


def faces_base(rotation, position, points, normals, seen) -> bool:
    """True when every seen sensor's normal points towards the base station: (R n) · (0 − q) > 0."""
    if normals is None:
        return True
    # (R n) · (R s + p) = n · s + (Rᵀ p) · n: one small product instead of two matrix products.
    rp = position @ rotation
    d = np.einsum("ij,ij->i", normals, points) + normals @ rp
    return bool((d[seen] < 0.0).all())


def _bearing(az: float, el: float) -> list[float]:
    """geometry.bearings for one sensor, in plain floats."""
    sa, se = math.sin(az), math.sin(el)
    d = (math.cos(az) * se, sa * se, sa * math.cos(el))
    n = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    return [d[0] / n, d[1] / n, d[2] / n]


def _radius(points) -> float:
    return float(np.max(np.linalg.norm(points - points.mean(axis=0), axis=1)))


def _best_triple(points, complete):
    """Indices of the complete triple with the largest object-frame triangle (best conditioned)."""
    idx = np.flatnonzero(complete).tolist()
    if len(idx) == 3:
        return idx
    pts = points.tolist()
    best, best_area = None, -1.0
    for tri in itertools.combinations(idx, 3):
        a, b, c = (pts[i] for i in tri)
        u = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
        v = (c[0] - a[0], c[1] - a[1], c[2] - a[2])
        area = ((u[1] * v[2] - u[2] * v[1]) ** 2 + (u[2] * v[0] - u[0] * v[2]) ** 2
                + (u[0] * v[1] - u[1] * v[0]) ** 2)
        if area > best_area:
            best, best_area = list(tri), area
    return best


def _check_angles(azimuth, elevation, n):
    az = np.asarray(azimuth, float)
    el = np.asarray(elevation, float)
    if az.shape != (n,) or el.shape != (n,):
        raise ValueError(f"azimuth and elevation must each have shape ({n},) for a {n}-sensor "
                         f"constellation, got {az.shape} and {el.shape}")
    return az, el


def solve_pose(azimuth, elevation, constellation, *, previous=None, method: str = "auto",
               calibration: Calibration | None = None, sigma: float = ANGLE_RESOLUTION,
               rng: np.random.Generator | None = None) -> PoseSolution:
    """Pose of one object from its sensors' azimuth and elevation (N,) in radians, NaN = not seen.

    method: "auto" (P3P candidates, each refined by Gauss–Newton on every seen angle), "p3p" (the
    closed-form candidates only), "refine" (Gauss–Newton from ``previous``), "paper" (the seed's
    Newton iteration, from random ranges drawn from ``rng``). ``previous`` (a pose with .rotation
    and .position, or (R, p)) orders the candidates by closeness; otherwise they go by residual.
    ``sigma`` is the angle noise (rad) behind ``covariance`` = σ² (JᵀJ)⁻¹; its default is one timer
    tick of the paper's board, 1.309 µrad. Raises PoseError when no pose can be found.
    """
    if method not in METHODS:
        raise ValueError(f"method is {method!r}; allowed: {', '.join(METHODS)}")
    if not sigma > 0:
        raise ValueError(f"sigma is {sigma!r}; must be > 0 radians")
    cal = IDEAL if calibration is None else calibration
    points, normals = constellation_arrays(constellation)
    az, el = _check_angles(azimuth, elevation, len(points))
    fin_az, fin_el = np.isfinite(az), np.isfinite(el)
    seen = fin_az | fin_el
    complete = fin_az & fin_el
    n_angles = int(fin_az.sum() + fin_el.sum())
    prev = _pose_of(previous)
    length = _radius(points) if prev is not None else 0.0

    if method == "paper":
        if np.count_nonzero(complete) < 3:
            raise PoseError(f"the paper's method needs 3 sensors seen on both axes, got {np.count_nonzero(complete)}")
        use = np.flatnonzero(complete)
        R, p, _, _ = paper_pose(az[use], el[use], points[use],
                                rng if rng is not None else np.random.default_rng())
        r, _ = _residuals(R, p, points, az, el, cal)
        rms = float(np.sqrt(np.mean(r * r)))
        cand = Candidate(R, p, rms)
        return PoseSolution(R, p, (cand,), None, rms, False, "paper")

    if method == "refine":
        if prev is None:
            raise ValueError('method="refine" needs a previous pose to start from')
        if n_angles < 6:
            raise PoseError("Gauss–Newton needs at least 6 seen angles for the 6 unknowns")
        R, p, rms, h_inv = gauss_newton(prev[0], prev[1], points, az, el, cal, sigma=sigma)
        cov = sigma * sigma * 0.5 * (h_inv + h_inv.T)
        return PoseSolution(R, p, (Candidate(R, p, rms),), cov, rms, False, "refine")

    if np.count_nonzero(complete) < 3:
        raise PoseError(f"P3P needs at least 3 sensors seen on both axes, got {np.count_nonzero(complete)}")
    tri = _best_triple(points, complete)
    # Bearings from the ideal two-plane intersection; offsets and tilt are left to the refinement.
    y = [_bearing(az[i] - cal.phase[0], el[i] - cal.phase[1]) for i in tri]
    raw = p3p(y, points[tri])
    exact = n_angles == 6 and cal.is_ideal      # 3 sensors, 6 angles, 6 unknowns: P3P is the answer
    scored = []
    for R, p in raw:
        if faces_base(R, p, points, normals, seen):
            if cal.is_ideal:
                cost = _ideal_cost(R, p, points, az, el)
            else:
                r, _ = _residuals(R, p, points, az, el, cal)
                cost = float(r @ r)
            scored.append([cost, R, p])
    if not scored:
        raise PoseError(f"no physically valid pose: {len(raw)} P3P solution(s), none with every seen "
                        f"sensor facing the base station")
    scored.sort(key=lambda c: c[0])
    if method == "p3p" or exact:
        cands = [Candidate(R, p, math.sqrt(c / n_angles)) for c, R, p in scored]
        h_inv = None
    else:
        cands, h_inv = _refine_candidates(scored, points, normals, seen, az, el, cal, sigma, n_angles)

    # Candidates the residuals rule out stay behind; a previous pose orders the rest.
    best_rms = cands[0].rms_residual
    plausible = [c for c in cands if not _decided(best_rms, c.rms_residual, n_angles, sigma)]
    ruled_out = [c for c in cands if c not in plausible]
    if prev is not None:
        plausible.sort(key=lambda c: pose_distance((c.rotation, c.position), prev, length))
    if plausible[0] is not cands[0]:
        h_inv = None    # the covariance at hand belongs to another candidate; recomputed below
    cands = plausible + ruled_out
    ambiguous = False
    if len(plausible) > 1:
        if prev is not None:
            d1, d2 = (pose_distance((c.rotation, c.position), prev, length) for c in plausible[:2])
            ambiguous = not d1 < 0.5 * d2
        else:
            ambiguous = True
    best = cands[0]
    if h_inv is None:
        _, J = _residuals(best.rotation, best.position, points, az, el, cal)
        h_inv = _inverse(J.T @ J)
    cov = None if h_inv is None else sigma * sigma * 0.5 * (h_inv + h_inv.T)
    return PoseSolution(best.rotation, best.position, tuple(cands), cov,
                        best.rms_residual, ambiguous, "p3p" if method == "p3p" else "auto")


def _decided(rms_best: float, rms_other: float, n_angles: int, sigma: float) -> bool:
    """Likelihood-ratio test at 5 σ, σ no smaller than the best fit's own residual: is the other
    candidate ruled out by the data?"""
    s = max(sigma, rms_best)
    return (rms_other ** 2 - rms_best ** 2) * n_angles > 25.0 * s * s


def _refine_candidates(scored, points, normals, seen, az, el, cal, sigma, n_angles):
    """Refine the best-scoring candidate, and the others unless one predicted Gauss–Newton step
    already rules them out (those stay unrefined, with their P3P residual).
    Returns the candidates best first and (JᵀJ)⁻¹ of the first (None if it was not refined)."""
    done = []   # (candidate, (JᵀJ)⁻¹ or None)
    for cost, R, p in scored:
        if done:
            # A runner-up is first judged by the cost one Gauss–Newton step predicts for it, with
            # a margin of 4 in cost; it is refined fully only if that does not rule it out.
            r, J = _residuals(R, p, points, az, el, cal)
            g = J.T @ r
            try:
                predicted = max(float(r @ r - g @ np.linalg.solve(J.T @ J, g)), 0.0)
            except np.linalg.LinAlgError:
                predicted = 0.0
            if _decided(done[0][0].rms_residual, math.sqrt(predicted / n_angles) / 2.0, n_angles, sigma):
                done.append((Candidate(R, p, math.sqrt(cost / n_angles)), None))
                continue
        R, p, rms, h_inv = gauss_newton(R, p, points, az, el, cal, sigma=sigma)
        if not faces_base(R, p, points, normals, seen):
            continue
        if any(h is not None and _same_minimum(c, R, p, h, sigma) for c, h in done):
            continue    # two starts that converged to one minimum are one solution
        done.append((Candidate(R, p, rms), h_inv))
        done.sort(key=lambda ch: ch[0].rms_residual)
    if not done:
        raise PoseError("no physically valid pose after refinement")
    return [c for c, _ in done], done[0][1]


def _same_minimum(cand: Candidate, R, p, h_inv, sigma: float) -> bool:
    """Whether (R, p) lies within one σ of cand in the metric JᵀJ/σ²: one minimum reached twice."""
    d = np.concatenate([p - cand.position, rotation_vector(R @ cand.rotation.T)])
    try:
        return float(d @ np.linalg.solve(h_inv, d)) < sigma * sigma
    except np.linalg.LinAlgError:
        return False


def _ideal_cost(R, p, points, az, el) -> float:
    """Sum of squared ideal-model angle residuals over the seen angles, in plain floats."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
    px, py, pz = p.tolist()
    cost = 0.0
    for (sx, sy, sz), a, e in zip(points.tolist(), az.tolist(), el.tolist()):
        X = r00 * sx + r01 * sy + r02 * sz + px
        Y = r10 * sx + r11 * sy + r12 * sz + py
        Z = r20 * sx + r21 * sy + r22 * sz + pz
        if a == a:
            d = (a - math.atan2(Y, X) + math.pi) % (2 * math.pi) - math.pi
            cost += d * d
        if e == e:
            d = (e - math.atan2(Y, Z) + math.pi) % (2 * math.pi) - math.pi
            cost += d * d
    return cost


def _inverse(H):
    try:
        return np.linalg.inv(H)
    except np.linalg.LinAlgError:
        return None


@dataclass(frozen=True, eq=False)
class PoseBatch:
    """solve_poses' result: positions (M,3), rotations (M,3,3), rms (M,), ambiguous (M,), valid (M,)."""

    positions: np.ndarray
    rotations: np.ndarray
    rms: np.ndarray
    ambiguous: np.ndarray
    valid: np.ndarray

    def __iter__(self):
        return iter((self.positions, self.rotations, self.rms, self.ambiguous, self.valid))


def solve_poses(azimuth, elevation, constellation, *, previous=None,
                calibration: Calibration | None = None, sigma: float = ANGLE_RESOLUTION,
                iterations: int = 2) -> PoseBatch:
    """solve_pose for M frames at once, azimuth and elevation (M, N): P3P on the best-spread triple
    of each frame, the best candidate (and the runner-up where needed) refined by at least
    ``iterations`` Gauss–Newton steps (more for rows not yet converged), chosen by ``previous``
    (rotations (M,3,3), positions (M,3)) or by residual. Unpacks as (positions, rotations, rms,
    ambiguous, valid); rows that cannot be solved have valid False."""
    cal = IDEAL if calibration is None else calibration
    points, normals = constellation_arrays(constellation)
    az = np.asarray(azimuth, float)
    el = np.asarray(elevation, float)
    n = len(points)
    if az.ndim != 2 or az.shape[1] != n or el.shape != az.shape:
        raise ValueError(f"azimuth and elevation must each have shape (M, {n}), got {az.shape} and {el.shape}")
    m = len(az)
    complete = np.isfinite(az) & np.isfinite(el)
    seen = np.isfinite(az) | np.isfinite(el)

    # Per frame, the complete triple with the largest object-frame area.
    triples = np.array(list(itertools.combinations(range(n), 3)))
    tp = points[triples]
    area = np.sum(np.cross(tp[:, 1] - tp[:, 0], tp[:, 2] - tp[:, 0]) ** 2, axis=1)
    usable = np.all(complete[:, triples], axis=2)
    pick = np.argmax(np.where(usable, area, -1.0), axis=1)
    ok = usable[np.arange(m), pick]
    tri = triples[pick]                                                     # (M, 3)
    rows = np.arange(m)[:, None]
    with np.errstate(all="ignore"):
        y = bearings(np.where(ok[:, None], az[rows, tri], 1.0) - cal.phase[0],
                     np.where(ok[:, None], el[rows, tri], 1.0) - cal.phase[1])
        R4, t4, v4 = p3p_batch(y, points[tri])                              # (M, 4, ...)
        v4 &= ok[:, None]
        # Sensor positions and normals of every candidate, as (M, 4, N) components.
        Rc = [R4[..., i, j][..., None] for i in range(3) for j in range(3)]
        q = [Rc[3 * i] * points[:, 0] + Rc[3 * i + 1] * points[:, 1] + Rc[3 * i + 2] * points[:, 2]
             + t4[..., i][..., None] for i in range(3)]
        if normals is not None:
            # Physical validity: every seen sensor faces the base station, (R n) · q < 0.
            facing = sum((Rc[3 * i] * normals[:, 0] + Rc[3 * i + 1] * normals[:, 1]
                          + Rc[3 * i + 2] * normals[:, 2]) * q[i] for i in range(3)) < 0.0
            v4 &= np.all(facing | ~seen[:, None, :], axis=2)
        # Score the unrefined candidates on every seen angle (or by closeness to previous).
        daz = wrap(az[:, None, :] - np.arctan2(q[1], q[0]) - cal.phase[0])
        del_ = wrap(el[:, None, :] - np.arctan2(q[1], q[2]) - cal.phase[1])
        score = np.nansum(daz ** 2, axis=2) + np.nansum(del_ ** 2, axis=2)
        if previous is not None:
            prev_R, prev_p = (np.asarray(a, float) for a in previous)
            length = float(np.max(np.linalg.norm(points - points.mean(axis=0), axis=1)))
            cosang = (np.einsum("mkij,mij->mk", R4, prev_R) - 1.0) / 2.0
            dist = np.linalg.norm(t4 - prev_p[:, None], axis=-1) + length * np.arccos(np.clip(cosang, -1, 1))
            # Candidates whose raw residual is ruled out (5 σ test, a factor 2 margin in rms) go last.
            n_res0 = (np.isfinite(az).sum(1) + np.isfinite(el).sum(1))[:, None]
            best = np.min(np.where(v4, score, np.inf), axis=1, keepdims=True)
            s_eff = np.maximum(sigma ** 2, best / n_res0)
            ruled = (score / 4.0 - best) > 25.0 * s_eff
            score = dist + np.where(ruled, 1e6, 0.0)
        score = np.where(v4, score, np.inf)
        order = np.argsort(score, axis=1)
        n_valid = v4.sum(axis=1)
        idx = np.arange(m)
        first, second = order[:, 0], order[:, 1]
        R1, p1, rms1 = refine_batch(R4[idx, first], t4[idx, first], points, az, el, cal,
                                    iterations=iterations, sigma=sigma)
        n_res = np.isfinite(az).sum(1) + np.isfinite(el).sum(1)
        ambiguous = n_valid > 1
        if previous is not None:
            d = np.sort(score, axis=1)
            ambiguous &= ~(d[:, 0] < 0.5 * d[:, 1])
        else:
            # As in solve_pose: refine the runner-up only where its raw residual does not already
            # rule it out by a wide margin, and let the better of the two win.
            raw2 = np.sqrt(np.where(ambiguous, np.take_along_axis(score, second[:, None], 1)[:, 0], 0.0)
                           / np.maximum(n_res, 1))
            s = np.maximum(sigma, rms1)
            need = ambiguous & (((raw2 / 1000.0) ** 2 - rms1 ** 2) * n_res <= 25.0 * s * s)
            ambiguous &= need
            rows = np.flatnonzero(need)
            if len(rows):
                R2, p2, rms2 = refine_batch(R4[rows, second[rows]], t4[rows, second[rows]], points,
                                            az[rows], el[rows], cal, iterations=iterations, sigma=sigma)
                swap = rms2 < rms1[rows]
                same = np.linalg.norm(p2 - p1[rows], axis=1) < 1e-9 * (1.0 + np.linalg.norm(p1[rows], axis=1))
                R1[rows[swap]], p1[rows[swap]] = R2[swap], p2[swap]
                lo = np.minimum(rms1[rows], rms2)
                hi = np.maximum(rms1[rows], rms2)
                rms1[rows] = lo
                s = np.maximum(sigma, lo)
                ambiguous[rows] = ~same & ((hi ** 2 - lo ** 2) * n_res[rows] <= 25.0 * s * s)
    valid = (n_valid > 0) & np.all(np.isfinite(p1), axis=1) & np.isfinite(rms1)
    return PoseBatch(np.where(valid[:, None], p1, np.nan), np.where(valid[:, None, None], R1, np.nan),
                     np.where(valid, rms1, np.nan), ambiguous & valid, valid)


__all__ = ["METHODS", "Candidate", "PoseBatch", "PoseError", "PoseSolution", "angle_jacobian",
           "constellation_arrays", "faces_base", "pose_distance", "solve_pose", "solve_poses"]
