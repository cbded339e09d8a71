"""solve_pose for M frames at once (numpy over frames): the frame-by-frame experiments' solver."""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from host.geometry import bearings
from host.measurement import ANGLE_RESOLUTION, IDEAL, Calibration, wrap
from host.solvers.p3p import p3p_batch_components
from host.solvers.prepared import constellation_arrays
from host.solvers.refine import predicted_cost_batch, refine_batch


def _pick(components, rows, which):
    """One candidate per row from components (M, 4): (len(rows), 3) or (len(rows), 3, 3)."""
    out = np.stack([c[rows, which] for c in components], axis=-1)
    return out.reshape(-1, 3, 3) if len(components) == 9 else out


def _sum_squares(d):
    """Σ over the last axis of wrapped differences squared, NaN (not seen) counting 0."""
    if (np.abs(d) > math.pi).any():    # wrapping is slow; rarely needed in (0, π)
        d = wrap(d)
    d = np.where(np.isnan(d), 0.0, d)
    return np.einsum("...n,...n->...", d, d)


def _runner_up(ambiguous, Rc, tc, second, R1, p1, rms1, H1, n_res, points, az, el, cal, sigma, iterations):
    """solve_pose's rule for the second candidate of the rows where ``ambiguous`` (updated in
    place, with R1, p1, rms1 where the runner-up wins): refined unless the cost one Gauss–Newton
    step predicts for it is ruled out (margin 2 in rms); one solution when it converges within
    1 σ (metric H1 = JᵀJ) of the best; otherwise the 5 σ likelihood-ratio test decides."""
    rows = np.flatnonzero(ambiguous)
    if not len(rows):
        return
    Rr, pr = _pick(Rc, rows, second[rows]), _pick(tc, rows, second[rows])
    predicted = predicted_cost_batch(Rr, pr, points, az[rows], el[rows], cal)
    k = n_res[rows]
    s = np.maximum(sigma, rms1[rows])
    need = (predicted / k / 4.0 - rms1[rows] ** 2) * k <= 25.0 * s * s
    ambiguous[rows[~need]] = False
    rows, k = rows[need], k[need]
    if not len(rows):
        return
    R2, p2, rms2 = refine_batch(Rr[need], pr[need], points, az[rows], el[rows], cal,
                                iterations=iterations, sigma=sigma)
    # Rotation vector of R2 R1ᵀ (only needed small: 'same' also asks for a turn under 90°).
    D = np.einsum("mij,mkj->mik", R2, R1[rows])
    w = np.stack([D[:, 2, 1] - D[:, 1, 2], D[:, 0, 2] - D[:, 2, 0], D[:, 1, 0] - D[:, 0, 1]], axis=1)
    sin = 0.5 * np.linalg.norm(w, axis=1)
    cos = 0.5 * (np.trace(D, axis1=1, axis2=2) - 1.0)
    f = np.where(sin > 1e-12, np.arctan2(sin, cos) / np.maximum(2.0 * sin, 1e-300), 0.5)
    d = np.concatenate([p2 - p1[rows], w * f[:, None]], axis=1)
    same = (np.einsum("mi,mij,mj->m", d, H1[rows], d) < sigma * sigma) & (cos > 0.0)
    swap = ~same & (rms2 < rms1[rows])
    R1[rows[swap]], p1[rows[swap]] = R2[swap], p2[swap]
    lo = np.where(swap, rms2, rms1[rows])
    hi = np.where(swap, rms1[rows], rms2)
    rms1[rows] = lo
    s = np.maximum(sigma, lo)
    ambiguous[rows] = ~same & ((hi ** 2 - lo ** 2) * k <= 25.0 * s * s)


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
        y = bearings(cal.plane_angle(0, np.where(ok[:, None], az[rows, tri], 1.0)),
                     cal.plane_angle(1, np.where(ok[:, None], el[rows, tri], 1.0)))
        Rc, tc, v4 = p3p_batch_components(y, points[tri])                  # components (M, 4)
        v4 &= ok[:, None]
        # Sensor positions and normals of every candidate, as (M, 4, N) components.
        Rn = [c[..., None] for c in Rc]
        q = [Rn[3 * i] * points[:, 0] + Rn[3 * i + 1] * points[:, 1] + Rn[3 * i + 2] * points[:, 2]
             + tc[i][..., None] for i in range(3)]
        if normals is not None:
            # Physical validity: every seen sensor faces the base station, (R n) · q < 0, with
            # (R n) · (R s + t) = n · s + (Rᵀ t) · n as in faces_base.
            rt = [(Rc[j] * tc[0] + Rc[3 + j] * tc[1] + Rc[6 + j] * tc[2])[..., None] for j in range(3)]
            facing = (np.einsum("ij,ij->i", normals, points)
                      + rt[0] * normals[:, 0] + rt[1] * normals[:, 1] + rt[2] * normals[:, 2]) < 0.0
            v4 &= np.all(facing | ~seen[:, None, :], axis=2)
        # Score the unrefined candidates on every seen angle (or by closeness to previous).
        score = _sum_squares(az[:, None, :] - np.arctan2(q[1], q[0]) - cal.phase[0]) \
            + _sum_squares(el[:, None, :] - np.arctan2(q[1], q[2]) - cal.phase[1])
        if previous is not None:
            prev_R, prev_p = (np.asarray(a, float) for a in previous)
            length = float(np.max(np.linalg.norm(points - points.mean(axis=0), axis=1)))
            pr = prev_R.reshape(-1, 9)
            cosang = (sum(Rc[c] * pr[:, c:c + 1] for c in range(9)) - 1.0) / 2.0
            dist = np.sqrt(sum((tc[i] - prev_p[:, i:i + 1]) ** 2 for i in range(3))) \
                + length * np.arccos(np.clip(cosang, -1, 1))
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
        R1, p1, rms1, H1 = refine_batch(_pick(Rc, idx, first), _pick(tc, idx, first), points, az, el, cal,
                                        iterations=iterations, sigma=sigma, normal=True)
        n_res = np.isfinite(az).sum(1) + np.isfinite(el).sum(1)
        ambiguous = n_valid > 1
        if previous is not None:
            d = np.sort(score, axis=1)
            ambiguous &= ~(d[:, 0] < 0.5 * d[:, 1])
        else:
            _runner_up(ambiguous, Rc, tc, second, R1, p1, rms1, H1, n_res, points, az, el, cal,
                       sigma, iterations)
    valid = (n_valid > 0) & np.all(np.isfinite(p1), axis=1) & np.isfinite(rms1)
    return PoseBatch(np.where(valid[:, None], p1, np.nan), np.where(valid[:, None, None], R1, np.nan),
                     np.where(valid, rms1, np.nan), ambiguous & valid, valid)
