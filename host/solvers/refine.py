"""Gauss–Newton on the angle residuals of every seen sensor, with the plane model: the angle
Jacobian, and the refinement of M poses at once (one pose at a time: host.solvers.scalar).

Parameters: the object origin p (base frame) and a small rotation vector δθ in the base frame,
R ← exp(δθ) R. Residual = measured angle − predicted angle (measurement.predict_angles), one per
seen (sensor, axis). The covariance of (p, δθ) is σ² (JᵀJ)⁻¹ at the solution: the Cramér–Rao
bound when σ is the angle noise, and what the solver attains once it has converged.
"""
from __future__ import annotations

import math

import numpy as np

from host.measurement import ANGLE_RESOLUTION, IDEAL, Calibration, predict_angles, wrap


def _cross_rows(u, g):
    ux, uy, uz = u[..., 0], u[..., 1], u[..., 2]
    gx, gy, gz = g[..., 0], g[..., 1], g[..., 2]
    return np.stack([uy * gz - uz * gy, uz * gx - ux * gz, ux * gy - uy * gx], axis=-1)


def angle_jacobian(rotation, position, points, calibration: Calibration = IDEAL):
    """Predicted (azimuth (N,), elevation (N,)) and their Jacobians (N, 6) w.r.t. (p, δθ)."""
    u = points @ rotation.T
    q = u + position
    out = []
    for axis in (0, 1):
        angle, g = predict_angles(q, axis, calibration, gradient=True)
        out.append(angle)
        out.append(np.concatenate([g, _cross_rows(u, g)], axis=1))
    return out


def _batch_angles(R, p, points, model, jacobian=True):
    """For M poses given as components (R: 9 arrays (M,), p: 3 arrays (M,)), per axis the
    predicted angle (N, M) and, with jacobian, the six Jacobian columns (N, M) over (p, δθ),
    None where a column is identically zero. Sensors along the first axis, poses along the
    second: every operation is on contiguous arrays of N·M numbers."""
    s = [c[:, None] for c in points.T]                                  # 3 × (N, 1)
    u = [R[3 * i] * s[0] + R[3 * i + 1] * s[1] + R[3 * i + 2] * s[2] for i in range(3)]
    q = [u[i] + p[i] for i in range(3)]
    out = []
    for axis in (0, 1):
        o = model.o0 if axis == 0 else model.o1
        t = model.t0 if axis == 0 else model.t1
        a, b, c = (q[0], q[1], q[2]) if axis == 0 else (q[2], q[1], q[0])
        if o != (0.0, 0.0, 0.0):
            a, b, c = ((a - o[0], b - o[1], c - o[2]) if axis == 0 else (a - o[2], b - o[1], c - o[0]))
        gibs = model.g0 if axis == 0 else model.g1
        ph = model.ph0 if axis == 0 else model.ph1
        angle = np.arctan2(b, a) + (ph if gibs is None else 0.0)
        if t != 0.0:
            rho2 = a * a + b * b
            rho = np.sqrt(rho2)
            w = c * t / rho
            angle = angle + np.arcsin(w)
        factor = None
        if gibs is not None:
            # the plane angle φ so far: measured = φ + phase + gs sin φ + gc cos φ
            sin, cos = np.sin(angle), np.cos(angle)
            factor = 1.0 + gibs[0] * cos - gibs[1] * sin
            angle = angle + ph + gibs[0] * sin + gibs[1] * cos
        if not jacobian:
            out.append((angle, None))
            continue
        if t == 0.0:
            i = 1.0 / (a * a + b * b)
            ga, gb, gc = -b * i, a * i, None
        else:
            k = 1.0 / np.sqrt(1.0 - w * w)
            ga = -b / rho2 - w * k * a / rho2
            gb = a / rho2 - w * k * b / rho2
            gc = t * k / rho
        if factor is not None:
            ga, gb, gc = ga * factor, gb * factor, None if gc is None else gc * factor
        g = [ga, gb, gc] if axis == 0 else [gc, gb, ga]
        # Rotation columns u × g, skipping the zero gradient component.
        ux, uy, uz = u
        gx, gy, gz = g
        if gz is None:          # ideal azimuth: g = (gx, gy, 0)
            rot = [-uz * gy, uz * gx, ux * gy - uy * gx]
        elif gx is None:        # ideal elevation: g = (0, gy, gz)
            rot = [uy * gz - uz * gy, -ux * gz, ux * gy]
        else:
            rot = [uy * gz - uz * gy, uz * gx - ux * gz, ux * gy - uy * gx]
        out.append((angle, g + rot))
    return out


def _batch_normal(R, p, points, meas, w, model):
    """Weighted residuals per axis ((N, M) each) and the normal equations of M poses: JᵀJ as a
    6×6 nested list and Jᵀr as 6 arrays (M,). w: per axis the weights (N, M), 1 where seen and
    0 where not, or None when all are seen."""
    axes = _batch_angles(R, p, points, model)
    H = [[None] * 6 for _ in range(6)]
    g = [None] * 6
    res = []
    for (angle, cols), m, wk in zip(axes, meas, w):
        r = m - angle
        if np.abs(r).max(initial=0.0) > math.pi:   # wrapping is slow; rarely needed in (0, π)
            r = wrap(r)
        if wk is not None:     # None: every angle of this axis seen
            r *= wk
            cols = [None if c is None else c * wk for c in cols]
        res.append(r)
        for i in range(6):
            if cols[i] is None:
                continue
            gi = np.einsum("nm,nm->m", cols[i], r)
            g[i] = gi if g[i] is None else g[i] + gi
            for j in range(i + 1):
                if cols[j] is None:
                    continue
                hij = np.einsum("nm,nm->m", cols[i], cols[j])
                H[i][j] = hij if H[i][j] is None else H[i][j] + hij
    zero = np.zeros(meas[0].shape[1])
    H = [[H[max(i, j)][min(i, j)] if H[max(i, j)][min(i, j)] is not None else zero for j in range(6)]
         for i in range(6)]
    return res, H, [zero if v is None else v for v in g]


def _solve_spd(h, b):
    """Solve H x = b for M symmetric positive definite 6×6 systems, H as a nested list of (M,)
    arrays and b as a list of (M,) arrays: Cholesky on the components."""
    n = len(h)
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        d = h[j][j] - sum(L[j][k] * L[j][k] for k in range(j)) if j else h[j][j]
        L[j][j] = np.sqrt(np.maximum(d, 1e-300))
        inv = 1.0 / L[j][j]
        for i in range(j + 1, n):
            v = h[i][j] - sum(L[i][k] * L[j][k] for k in range(j)) if j else h[i][j]
            L[i][j] = v * inv
    y = [None] * n
    for i in range(n):
        v = b[i] - sum(L[i][k] * y[k] for k in range(i)) if i else b[i]
        y[i] = v / L[i][i]
    x = [None] * n
    for i in reversed(range(n)):
        v = y[i] - sum(L[k][i] * x[k] for k in range(i + 1, n)) if i < n - 1 else y[i]
        x[i] = v / L[i][i]
    return x


def _rotate(R, v):
    """Components of exp([v]×) R for M poses, R and v as component lists of (M,) arrays."""
    x, y, z = v
    t2 = x * x + y * y + z * z
    t = np.sqrt(t2)
    small = t2 < 1e-12
    safe_t = np.where(small, 1.0, t)
    a = np.where(small, 1.0 - t2 / 6.0, np.sin(safe_t) / safe_t)
    b = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(safe_t)) / np.where(small, 1.0, t2))
    bxy, bxz, byz, ax, ay, az = b * x * y, b * x * z, b * y * z, a * x, a * y, a * z
    E = (1.0 - b * (y * y + z * z), bxy - az, bxz + ay,
         bxy + az, 1.0 - b * (x * x + z * z), byz - ax,
         bxz - ay, byz + ax, 1.0 - b * (x * x + y * y))
    return [E[3 * i] * R[j] + E[3 * i + 1] * R[3 + j] + E[3 * i + 2] * R[6 + j]
            for i in range(3) for j in range(3)]


def _batch_inputs(rotations, positions, azimuth, elevation):
    """Components of M poses and the measured angles with their seen-weights (see _batch_normal),
    and the number of seen angles per row."""
    R = [np.array(c) for c in np.asarray(rotations, float).reshape(-1, 9).T]   # 9 × (M,)
    p = [np.array(c) for c in np.asarray(positions, float).T]                  # 3 × (M,)
    meas, w = [], []
    for angles in (azimuth, elevation):
        a = np.asarray(angles, float).T                                         # (N, M)
        seen = np.isfinite(a)
        meas.append(np.where(seen, a, 0.0))
        w.append(seen.astype(float))
    k = sum(wk.sum(axis=0) for wk in w)
    return R, p, meas, [None if wk.all() else wk for wk in w], k


def predicted_cost_batch(rotations, positions, points, azimuth, elevation,
                         calibration: Calibration = IDEAL) -> np.ndarray:
    """The cost rᵀr (M,) that one Gauss–Newton step from each pose predicts, rᵀr − (Jᵀr)ᵀ δ."""
    from host.solvers.scalar import plane_model

    R, p, meas, w, _ = _batch_inputs(rotations, positions, azimuth, elevation)
    r, H, b = _batch_normal(R, p, points, meas, w, plane_model(calibration))
    delta = _solve_spd(H, b)
    cost = sum(np.einsum("nm,nm->m", x, x) for x in r)
    return np.maximum(cost - sum(bi * di for bi, di in zip(b, delta)), 0.0)


def refine_batch(rotations, positions, points, azimuth, elevation, calibration: Calibration = IDEAL,
                 *, iterations: int = 2, sigma: float = ANGLE_RESOLUTION, max_iterations: int = 6,
                 normal: bool = False):
    """refine for M poses at once: (R (M,3,3), p (M,3), rms (M,)). Every row gets ``iterations``
    Gauss–Newton steps; rows whose last step was not yet small (the rule of ``refine``) get more,
    up to ``max_iterations``. normal=True adds JᵀJ (M,6,6) of each row's last linearisation."""
    from host.solvers.scalar import plane_model   # host.solvers imports this module first

    model = plane_model(calibration)
    R, p, meas, w, k = _batch_inputs(rotations, positions, azimuth, elevation)
    H_last = np.empty((len(k), 6, 6)) if normal else None
    active = None                       # None: every row; else the indices still iterating
    for it in range(max_iterations):
        sub = (lambda xs: xs) if active is None else (
            lambda xs: [None if x is None else x[..., active] for x in xs])
        Ra, pa = sub(R), sub(p)
        r, H, b = _batch_normal(Ra, pa, points, sub(meas), sub(w), model)
        if normal:
            H_last[slice(None) if active is None else active] = np.moveaxis(np.array(H), 2, 0)
        # A whisper of damping keeps degenerate rows (they end up invalid) from failing the rest.
        damp = 1e-15 * sum(H[i][i] for i in range(6))
        H = [[H[i][j] + damp if i == j else H[i][j] for j in range(6)] for i in range(6)]
        delta = _solve_spd(H, b)
        Ra = _rotate(Ra, delta[3:])
        pa = [pa[i] + delta[i] for i in range(3)]
        if active is None:
            R, p = Ra, pa
        else:
            for full, part in zip(R + p, Ra + pa):
                full[active] = part
        if it + 1 >= iterations:
            cost = sum(np.einsum("nm,nm->m", x, x) for x in r)
            kk = k if active is None else k[active]
            small = sum(bi * di for bi, di in zip(b, delta)) < 1e-2 * np.maximum(
                sigma * sigma, cost / np.maximum(kk - 6, 1))
            rows = np.arange(len(small)) if active is None else active
            active = rows[~small]
            if not len(active):
                break
    rms = np.sqrt(sum(np.einsum("nm,nm->m", rr, rr)
                      for rr in _batch_residuals(R, p, points, meas, w, model)) / np.maximum(k, 1))
    out = np.stack(R, axis=-1).reshape(-1, 3, 3), np.stack(p, axis=-1), rms
    return out + (H_last,) if normal else out


def _batch_residuals(R, p, points, meas, w, model):
    out = []
    for (angle, _), m, wk in zip(_batch_angles(R, p, points, model, jacobian=False), meas, w):
        r = m - angle
        if np.abs(r).max(initial=0.0) > math.pi:
            r = wrap(r)
        out.append(r if wk is None else r * wk)
    return out
