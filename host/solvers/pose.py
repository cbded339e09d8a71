"""One pose from one frame of sweep angles: closed-form P3P for every candidate, Gauss–Newton on all
angles, the ambiguity decided by a previous pose or by extra sensors, and the paper's method as a
reference. Conventions: host/solvers/__init__.py."""
from __future__ import annotations

import enum
import itertools
import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from host.geometry import quaternion_from_rotation, rotation_angle
from host.measurement import ANGLE_RESOLUTION, IDEAL, Calibration
from host.solvers import scalar
from host.solvers.p3p import RIGID_TOLERANCE, P3PResult, p3p_floats_near
from host.solvers.paper import paper_pose
from host.solvers.prepared import prepared

METHODS = ("auto", "p3p", "refine", "paper")
# A complex P3P root pair is tried as a pose when its real part misfits the triangle by at most
# this many σ of angle (the near-double roots noise makes complex misfit by ~1 σ).
NEAR_MISFIT = 10.0
# An rms residual below this many σ is an exact fit to rounding (exact synthetic data).
_EXACT = 1e-6


class PoseFailure(enum.Enum):
    """Why no pose was found."""

    TOO_FEW_ANGLES = "too few angles"      # fewer sensors or angles seen than the method needs
    NO_REAL_ROOT = "no real root"          # P3P has no real solution with positive ranges
    NONE_RIGID = "none rigid"              # every real root gave a pose that is not a rigid motion
    NONE_FACING = "none facing"            # every rigid pose turns a seen sensor away from the base
    REFINEMENT = "refinement failed"       # every start was lost by Gauss–Newton


class PoseError(ValueError):
    """No pose can be solved from these angles; ``reason`` (a PoseFailure) says why."""

    def __init__(self, message: str, reason: PoseFailure):
        super().__init__(message)
        self.reason = reason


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
    """A solved pose; ``candidates`` holds every physically valid solution, best (this one) first;
    ``covariance`` is 6×6 over (position, base-frame rotation vector), or None. Those two are
    built when first read (most callers need neither)."""

    rotation: np.ndarray
    position: np.ndarray
    rms_residual: float             # radians, over every seen angle
    ambiguous: bool                 # True when nothing decided between several valid candidates
    method: str = field(default="auto")
    others: tuple = field(default=(), repr=False)         # the other candidates: (R 9-tuple, p, rms)
    normal: tuple | None = field(default=None, repr=False)   # packed JᵀJ at the pose, or None
    sigma: float = field(default=ANGLE_RESOLUTION, repr=False)

    @cached_property
    def candidates(self) -> tuple[Candidate, ...]:
        """Every physically valid solution, best (this one) first."""
        best = Candidate(self.rotation, self.position, self.rms_residual)
        return (best,) + tuple(Candidate(np.array(R).reshape(3, 3), np.array(p), rms)
                               for R, p, rms in self.others)

    @cached_property
    def covariance(self) -> np.ndarray | None:
        """σ² (JᵀJ)⁻¹ at the pose (6×6), or None when it does not exist."""
        if self.normal is None:
            return None
        try:
            return scalar.covariance(self.normal, self.sigma)
        except np.linalg.LinAlgError:
            return None

    @property
    def quaternion(self) -> np.ndarray:
        """Orientation as (w, x, y, z), w >= 0."""
        return quaternion_from_rotation(self.rotation)


def _pose_of(previous):
    """previous (a pose with .rotation and .position, or (R, p)) as (R 9-tuple, p 3-tuple), or None."""
    if previous is None:
        return None
    if hasattr(previous, "rotation") and hasattr(previous, "position"):
        R, p = previous.rotation, previous.position
    else:
        R, p = previous
    return tuple(np.asarray(R, float).ravel().tolist()), tuple(np.asarray(p, float).tolist())


def pose_distance(a, b, length: float) -> float:
    """A distance between poses (R, p): metres of position plus rotation angle times ``length``."""
    return float(np.linalg.norm(a[1] - b[1])) + length * rotation_angle(a[0], b[0])


def _distance(R, p, prev, length: float) -> float:
    """pose_distance in floats, poses as (R 9-tuple, p 3-tuple)."""
    q = prev[1]
    return (math.sqrt((p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 + (p[2] - q[2]) ** 2)
            + length * scalar.rotation_angle(R, prev[0]))


def _check_angles(azimuth, elevation, n):
    az = np.asarray(azimuth, float)
    el = np.asarray(elevation, float)
    if az.shape != (n,) or el.shape != (n,):
        raise ValueError(f"azimuth and elevation must each have shape ({n},) for a {n}-sensor "
                         f"constellation, got {az.shape} and {el.shape}")
    return az, el


def _array_pose(R, p):
    return np.array(R).reshape(3, 3), np.array(p)


def solve_pose(azimuth, elevation, constellation, *, previous=None, method: str = "auto",
               calibration: Calibration | None = None, sigma: float = ANGLE_RESOLUTION,
               rng: np.random.Generator | None = None) -> PoseSolution:
    """Pose of one object from its sensors' azimuth and elevation (N,) in radians, NaN = not seen.

    method: "auto" (P3P candidates, each refined by Gauss–Newton on every seen angle), "p3p" (the
    closed-form candidates only), "refine" (Gauss–Newton from ``previous``), "paper" (the seed's
    Newton iteration, from random ranges drawn from ``rng``). ``previous`` (a pose with .rotation
    and .position, or (R, p)) orders the candidates by closeness; otherwise they go by residual.
    A previous pose that was itself ambiguous (``.ambiguous`` true) orders them but decides nothing;
    without one, candidates the data cannot tell apart go by how squarely their sensors face the base.
    ``sigma`` is the angle noise (rad) behind ``covariance`` = σ² (JᵀJ)⁻¹; its default is one timer
    tick of the paper's board, 1.309 µrad. Raises PoseError when no pose can be found.
    """
    if method not in METHODS:
        raise ValueError(f"method is {method!r}; allowed: {', '.join(METHODS)}")
    if not sigma > 0:
        raise ValueError(f"sigma is {sigma!r}; must be > 0 radians")
    cal = IDEAL if calibration is None else calibration
    model = scalar.plane_model(cal)
    prep = prepared(constellation)
    az, el = _check_angles(azimuth, elevation, len(prep.pts))
    azl, ell = az.tolist(), el.tolist()
    isfinite = math.isfinite
    obs, seen, complete = [], [], []
    for i, (s, a, e) in enumerate(zip(prep.pts, azl, ell)):
        fa, fe = isfinite(a), isfinite(e)
        complete.append(fa and fe)
        if fa or fe:
            seen.append(i)
            obs.append((s[0], s[1], s[2], a if fa else None, e if fe else None))
    obs = scalar.Observations(obs)      # packed once for the C's calls below
    n_angles = sum(complete) + len(seen)
    n_complete = sum(complete)
    prev = _pose_of(previous)
    # Closeness to an undecided pick (a solution fed back) would only repeat that pick's arbitrary choice.
    prev_decides = not getattr(previous, "ambiguous", False)

    if method == "paper":
        if n_complete < 3:
            raise PoseError(f"the paper's method needs 3 sensors seen on both axes, got {n_complete}",
                            PoseFailure.TOO_FEW_ANGLES)
        use = np.flatnonzero(complete)
        R, p, _, _ = paper_pose(az[use], el[use], prep.points[use],
                                rng if rng is not None else np.random.default_rng())
        rms = math.sqrt(sum(d * d for d in scalar.residuals(tuple(R.ravel().tolist()), tuple(p.tolist()),
                                                           obs, model)) / n_angles)
        return PoseSolution(R, p, rms, False, "paper")

    if method == "refine":
        if prev is None:
            raise ValueError('method="refine" needs a previous pose to start from')
        if n_angles < 6:
            raise PoseError(f"Gauss–Newton needs at least 6 seen angles for the 6 unknowns, got {n_angles}",
                            PoseFailure.TOO_FEW_ANGLES)
        R, p, rms, H = scalar.gauss_newton(prev[0], prev[1], obs, model, sigma)
        R, p = _array_pose(R, p)
        return PoseSolution(R, p, rms, not prev_decides, "refine", normal=H, sigma=sigma)

    if n_complete < 3:
        raise PoseError(f"P3P needs at least 3 sensors seen on both axes, got {n_complete}",
                        PoseFailure.TOO_FEW_ANGLES)
    complete = tuple(complete)
    i, j, k = prep.best_triple(complete)
    frame = prep.frames[complete]
    if model.ideal:
        raw, near, dropped = p3p_floats_near(scalar.bearing(azl[i], ell[i]), scalar.bearing(azl[j], ell[j]),
                                    scalar.bearing(azl[k], ell[k]), prep.pts[i], prep.pts[j],
                                    prep.pts[k], frame, tolerance=NEAR_MISFIT * sigma)
    else:
        raw, near, dropped = _calibrated_p3p((i, j, k), azl, ell, model, prep, frame)
    exact = n_angles == 6 and cal.is_ideal      # 3 sensors, 6 angles, 6 unknowns: P3P is the answer
    valid = [(R, t) for R, t in raw if prep.faces(R, t, seen)]
    near = [(R, t) for R, t in near if prep.faces(R, t, seen)] if method != "p3p" else []
    if method == "p3p" or exact:
        scored = sorted(((scalar.cost(R, t, obs, model), R, t) for R, t in valid), key=lambda c: c[0])
        cands = [(R, t, math.sqrt(c / n_angles), None) for c, R, t in scored]
        systems = _near_systems(near, [c for c, _, _ in scored], obs, model, sigma, n_angles)
        if systems:
            # The near-double-root poses are no exact fits: refine them, beside the exact ones.
            systems += [(scalar.normal_equations(R, t, obs, model), R, t, False) for _, R, t in scored]
    else:
        # Every candidate is refined or judged by one Gauss–Newton step: its normal equations
        # are needed anyway, and their rᵀr is the cost that orders the candidates.
        cands = []
        systems = [(scalar.normal_equations(R, t, obs, model), R, t, False) for R, t in valid]
        systems += _near_systems(near, [s[0][2] for s in systems], obs, model, sigma, n_angles)
    if not cands and not systems:
        raise _no_pose(len(raw), len(near), dropped, (i, j, k))
    if systems:
        systems.sort(key=lambda s: s[0][2])
        cands = _refine_candidates(systems, prep, seen, obs, model, sigma, n_angles)

    # Candidates the residuals rule out stay behind; a previous pose orders the rest.
    best_rms = cands[0][2]
    plausible = [c for c in cands if not _decided(best_rms, c[2], n_angles, sigma)]
    ruled_out = [c for c in cands if not any(c is q for q in plausible)]
    H = cands[0][3]
    if prev is not None:
        length = prep.radius
        plausible.sort(key=lambda c: _distance(c[0], c[1], prev, length))
    elif len(plausible) > 1:
        # Nothing decides (with 3 sensors every candidate fits the six angles exactly, and its
        # residual order is rounding): the one whose photodiodes face the base most squarely
        # first, as they are mounted to; it is still reported ambiguous.
        plausible.sort(key=lambda c: -prep.squareness(c[0], c[1], seen))
    if plausible[0] is not cands[0]:
        H = None    # the normal equations at hand belong to another candidate; recomputed below
    cands = plausible + ruled_out
    ambiguous = False
    if len(plausible) > 1:
        if prev is not None and prev_decides:
            d1, d2 = (_distance(c[0], c[1], prev, length) for c in plausible[:2])
            ambiguous = not d1 < 0.5 * d2
        else:
            ambiguous = True
    R, t, rms, _ = cands[0]
    if H is None:
        H = scalar.normal_equations(R, t, obs, model)[0]
    R, t = _array_pose(R, t)
    return PoseSolution(R, t, rms, ambiguous, "p3p" if method == "p3p" else "auto",
                        others=tuple(c[:3] for c in cands[1:]), normal=H, sigma=sigma)


def _no_pose(n_rigid: int, n_near: int, dropped: int, triple) -> PoseError:
    """The PoseError for a P3P on ``triple`` that left no candidate."""
    where = f"P3P on sensors {', '.join(map(str, triple))}"
    if n_rigid or n_near:
        return PoseError(f"no physically valid pose (none facing): {where} gave {n_rigid + n_near} "
                         f"pose(s), none with every seen sensor facing the base station", PoseFailure.NONE_FACING)
    if dropped:
        return PoseError(f"no physically valid pose (none rigid): {where} gave {dropped} root(s) whose "
                         f"pose is not a rigid motion (sides off by more than {RIGID_TOLERANCE:g})",
                         PoseFailure.NONE_RIGID)
    return PoseError(f"no physically valid pose (no real root): {where} has no real solution with "
                     f"positive ranges", PoseFailure.NO_REAL_ROOT)


def _decided(rms_best: float, rms_other: float, n_angles: int, sigma: float) -> bool:
    """Likelihood-ratio test at 5 σ, σ no smaller than the best fit's own residual: is the other
    candidate ruled out by the data?"""
    s = max(sigma, rms_best)
    return (rms_other ** 2 - rms_best ** 2) * n_angles > 25.0 * s * s


def _calibrated_p3p(triple, azl, ell, model, prep, frame):
    """P3P with displaced rotor axes. A sensor lies on the line where its two fan planes meet,
    which passes near the origin but not through it, so its bearing from the origin depends on
    its range. P3P on the lines' directions first; then, for each solution, P3P again on the
    bearings of the lines' points at that solution's ranges, keeping every solution of those
    (the branches lie within centimetres, so each one's ranges suit all; near a double root two
    branches swap). Returns a P3PResult as p3p_floats_near."""
    lines = [scalar.fan_line(azl[i], ell[i], model) for i in triple]
    pts = [prep.pts[i] for i in triple]
    out = ([], [])
    first = p3p_floats_near(*(u for _, u in lines), *pts, frame)
    dropped = first.dropped
    for R, t in itertools.chain(first.real, first.near):
        ys = []
        for (sx, sy, sz), line in zip(pts, lines):
            q = (R[0] * sx + R[1] * sy + R[2] * sz + t[0], R[3] * sx + R[4] * sy + R[5] * sz + t[1],
                 R[6] * sx + R[7] * sy + R[8] * sz + t[2])
            ys.append(scalar.line_bearing(line, math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2)))
        again = p3p_floats_near(*ys, *pts, frame)
        dropped += again.dropped
        for group, sols in zip(out, again[:2]):
            for Rn, tn in sols:
                tol = 1e-6 * (1.0 + abs(tn[1]))     # far below the branches' millimetres
                if not any(math.dist(tn, tk) + prep.radius * scalar.rotation_angle(Rn, Rk) < tol
                           for Rk, tk in group):
                    group.append((Rn, tn))
    return P3PResult(*out, dropped)


def _near_systems(near, real_costs, obs, model, sigma, n_angles):
    """[(normal equations, R, p, True)] of the near-double-root poses worth refining: those whose
    residual is not already ruled out (5 σ test, a margin of 2 in rms) against the best real P3P
    solution's (real_costs: their rᵀr)."""
    if not near:
        return []
    costs = [scalar.cost(R, t, obs, model) for R, t in near]
    best = min(real_costs + costs)
    best_rms = math.sqrt(best / n_angles)
    return [(scalar.normal_equations(R, t, obs, model), R, t, True) for (R, t), c in zip(near, costs)
            if not _decided(best_rms, math.sqrt(c / n_angles) / 2.0, n_angles, sigma)]


def _refine_candidates(systems, prep, seen, obs, model, sigma, n_angles):
    """Refine the best-scoring candidate, and the others unless one predicted Gauss–Newton step
    already rules them out (those stay unrefined, with their P3P residual). systems: [(normal
    equations at the candidate, R, p, whether it is a near-double-root pose)], by cost. Returns
    [(R, p, rms, JᵀJ or None if not refined)], best first."""
    done = []
    for system, R0, p0, near in systems:
        R, p = R0, p0
        H, g, c, _ = system
        if done:
            # A runner-up is first judged by the cost one Gauss–Newton step predicts for it, with
            # a margin of 4 in cost; it is refined fully only if that does not rule it out.
            delta = scalar.solve(H, g)
            predicted = 0.0 if delta is None else max(c - scalar.dot6(g, delta), 0.0)
            if _decided(done[0][2], math.sqrt(predicted / n_angles) / 2.0, n_angles, sigma):
                done.append((R, p, math.sqrt(c / n_angles), None))
                continue
        if near and c <= n_angles * (_EXACT * sigma) ** 2:
            # A near-double root that already fits the angles to rounding: it is a root of its
            # own (the data are exact), not a start. Gauss–Newton at the fold could only slide it
            # along the flat direction onto the neighbouring real root, and that metric would call
            # the two one minimum; so it stays as it is, and only its own copies (equal to
            # rounding) merge with it.
            if prep.faces(R, p, seen) and not any(
                    math.dist(p, pc) <= 1e-9 * (1.0 + math.hypot(*p)) for _, pc, _, _ in done):
                done.append((R, p, math.sqrt(c / n_angles), system[0]))
                done.sort(key=lambda c: c[2])
            continue
        try:
            R, p, rms, H = scalar.gauss_newton(R, p, obs, model, sigma, start=system)
        except ValueError:
            # A start at a degenerate geometry (a fold of the P3P, a sensor grazing a fan plane):
            # it is one candidate lost, not the whole solve; the others may still be sound.
            continue
        if near and math.dist(p, p0) > 0.01 * math.hypot(*p0):
            # Near a fold the normal equations are nearly singular, and Gauss–Newton can run off
            # to a far fit; the double root's own pose (within noise of the data) stays instead.
            R, p, rms, H = R0, p0, math.sqrt(c / n_angles), system[0]
        if not prep.faces(R, p, seen):
            continue
        if any(h is not None and _same_minimum(Rc, pc, h, R, p, sigma) for Rc, pc, _, h in done):
            continue    # two starts that converged to one minimum are one solution
        done.append((R, p, rms, H))
        done.sort(key=lambda c: c[2])
    if not done:
        raise PoseError("no physically valid pose after refinement: every start was lost by Gauss–Newton "
                        "or turned a seen sensor away from the base station", PoseFailure.REFINEMENT)
    return done


def _same_minimum(Rc, pc, H, R, p, sigma: float) -> bool:
    """Whether (R, p) lies within one σ of (Rc, pc) in the metric JᵀJ/σ² (H = JᵀJ at the latter):
    one minimum reached twice."""
    RcT = (Rc[0], Rc[3], Rc[6], Rc[1], Rc[4], Rc[7], Rc[2], Rc[5], Rc[8])
    d = (p[0] - pc[0], p[1] - pc[1], p[2] - pc[2]) + scalar.rotation_vector(scalar.matmul3(R, RcT))
    return scalar.quadratic_form(H, d) < sigma * sigma
