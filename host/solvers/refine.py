"""Gauss–Newton on the angle residuals of every seen sensor, with the plane model.

Parameters: the object origin p (base frame) and a small rotation vector δθ in the base frame,
R ← exp(δθ) R. Residual = measured angle − predicted angle (measurement.predict_angles), one per
seen (sensor, axis). The covariance of (p, δθ) is σ² (JᵀJ)⁻¹ at the solution: the Cramér–Rao
bound when σ is the angle noise, and what the solver attains once it has converged.
"""
from __future__ import annotations

import math

import numpy as np

from host.geometry import rotation_from_vector, rotations_from_vectors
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


def _residuals(rotation, position, points, azimuth, elevation, calibration):
    """Stacked residuals (K,) and Jacobian (K, 6) over the finite measurements."""
    if calibration.is_ideal:
        return _ideal_residuals(rotation, position, points, azimuth, elevation)
    az_p, j_az, el_p, j_el = angle_jacobian(rotation, position, points, calibration)
    r = np.concatenate([wrap(azimuth - az_p), wrap(elevation - el_p)])
    J = np.concatenate([j_az, j_el])
    seen = np.isfinite(r)
    if seen.all():
        return r, J
    return r[seen], J[seen]


def _ideal_residuals(R, p, points, azimuth, elevation):
    # The ideal plane model in plain floats: for a handful of sensors this is 3x faster than numpy
    # on (N,)-sized arrays, and it is the inner loop of every solve.
    # d az = (z × q)·dq / ρ², d el = −(x × q)·dq / ρ², dq = dp + δθ × u with u = R s, so the
    # rotation columns are u × (k × q) = k (u·q) − q (u·k) (BAC-CAB).
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
    px, py, pz = p.tolist()
    res, rows, res_el, rows_el = [], [], [], []
    atan2 = math.atan2
    for (sx, sy, sz), a, e in zip(points.tolist(), azimuth.tolist(), elevation.tolist()):
        ux = r00 * sx + r01 * sy + r02 * sz
        uy = r10 * sx + r11 * sy + r12 * sz
        uz = r20 * sx + r21 * sy + r22 * sz
        X, Y, Z = ux + px, uy + py, uz + pz
        uq = ux * X + uy * Y + uz * Z
        if a == a:   # not NaN
            i = 1.0 / (X * X + Y * Y)
            rows.append((-Y * i, X * i, 0.0, -uz * X * i, -uz * Y * i, (uq - uz * Z) * i))
            res.append(a - atan2(Y, X))
        if e == e:
            i = 1.0 / (Y * Y + Z * Z)
            rows_el.append((0.0, Z * i, -Y * i, (ux * X - uq) * i, ux * Y * i, ux * Z * i))
            res_el.append(e - atan2(Y, Z))
    r = np.array(res + res_el)
    # Wrap only when needed: both angles live in (0, π) inside the scan volume.
    if np.any(np.abs(r) > math.pi):
        r = wrap(r)
    return r, np.array(rows + rows_el).reshape(-1, 6)


def refine(rotation, position, points, azimuth, elevation, calibration: Calibration = IDEAL,
           *, sigma: float = ANGLE_RESOLUTION, max_iterations: int = 12):
    """Least-squares pose from a start near it: (rotation, position, rms_residual, (JᵀJ)⁻¹).

    Each iteration linearises at the current pose; when the next Gauss–Newton step would lower
    the cost by less than 10⁻² of one noise variance (max of σ² and the fit's own residual
    variance), i.e. it is under 10 % of a standard deviation, that step is taken without another
    linearisation and the iteration stops: convergence is quadratic, so what is left is ~1 % of
    a standard deviation or less. A step that raises the cost is halved, up to 5 times.
    """
    R = np.asarray(rotation, float)
    p = np.asarray(position, float)
    r, J = _residuals(R, p, points, azimuth, elevation, calibration)
    k = len(r)
    if k < 6:
        raise ValueError(f"refine needs at least 6 seen angles for 6 unknowns, got {k}")
    cost = float(r @ r)
    H_inv = None
    halvings = 0
    for _ in range(max_iterations):
        try:
            H_inv = np.linalg.inv(J.T @ J)
        except np.linalg.LinAlgError:
            break
        g = J.T @ r
        delta = H_inv @ g
        decrease = float(g @ delta)
        if not decrease > 1e-2 * max(sigma * sigma, cost / max(k - 6, 1)):
            if decrease > 0.0:
                # Take this last small step without paying for another linearisation.
                R = rotation_from_vector(delta[3:]) @ R
                p = p + delta[:3]
            break
        while True:
            R_new = rotation_from_vector(delta[3:]) @ R
            p_new = p + delta[:3]
            r_new, J_new = _residuals(R_new, p_new, points, azimuth, elevation, calibration)
            cost_new = float(r_new @ r_new)
            if cost_new <= cost or halvings >= 5:
                break
            halvings += 1
            delta = 0.5 * delta
        if cost_new > cost:
            break   # no step along the Gauss–Newton direction lowers the cost: at the minimum
        R, p, r, J, cost = R_new, p_new, r_new, J_new, cost_new
    if H_inv is None:
        raise ValueError("refine: the Jacobian is singular (degenerate geometry)")
    return R, p, math.sqrt(cost / k), H_inv


def _batch_residuals(R, p, points, meas, w, calibration, *, jacobian=True):
    """Residuals (M, 2N) (zero where unseen) and Jacobians laid out (M, 6, 2N) for M poses."""
    n = points.shape[0]
    if calibration.is_ideal:
        # Components as contiguous (M, N) arrays: q = R s + p written out.
        Rc = np.ascontiguousarray(R.reshape(-1, 9).T)[:, :, None]    # (9, M, 1)
        s = points.T                                                  # (3, N)
        u = [Rc[3 * i] * s[0] + Rc[3 * i + 1] * s[1] + Rc[3 * i + 2] * s[2] for i in range(3)]
        ux, uy, uz = u
        X, Y, Z = ux + p[:, 0:1], uy + p[:, 1:2], uz + p[:, 2:3]
        r = meas - np.concatenate([np.arctan2(Y, X), np.arctan2(Y, Z)], axis=1)
        if np.abs(r).max(initial=0.0) > math.pi:   # wrapping is slow; rarely needed in (0, π)
            r = wrap(r)
        r *= w
        if not jacobian:
            return r, None
        uq = ux * X + uy * Y + uz * Z
        ia = w[:, :n] / (X * X + Y * Y)
        ie = w[:, n:] / (Y * Y + Z * Z)
        J = np.zeros((len(R), 6, 2 * n))
        J[:, 0, :n] = -Y * ia
        J[:, 1, :n] = X * ia
        J[:, 3, :n] = -uz * X * ia
        J[:, 4, :n] = -uz * Y * ia
        J[:, 5, :n] = (uq - uz * Z) * ia
        J[:, 1, n:] = Z * ie
        J[:, 2, n:] = -Y * ie
        J[:, 3, n:] = (ux * X - uq) * ie
        J[:, 4, n:] = ux * Y * ie
        J[:, 5, n:] = ux * Z * ie
        return r, J
    u = np.matmul(points, np.swapaxes(R, 1, 2))                       # (M, N, 3)
    q = u + p[:, None, :]
    az_p, g_az = predict_angles(q, 0, calibration, gradient=True)
    el_p, g_el = predict_angles(q, 1, calibration, gradient=True)
    r = wrap(meas - np.concatenate([az_p, el_p], axis=1)) * w
    if not jacobian:
        return r, None
    g = np.concatenate([g_az, g_el], axis=1)
    J = np.concatenate([g, _cross_rows(np.concatenate([u, u], axis=1), g)], axis=2) * w[..., None]
    return r, np.swapaxes(J, 1, 2)


def _solve_spd(H, b):
    """Solve H x = b for M symmetric positive definite 6×6 systems: Cholesky on (M,) arrays."""
    n = H.shape[-1]
    h = [[H[:, i, j] for j in range(n)] for i in range(n)]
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
        v = b[:, i] - sum(L[i][k] * y[k] for k in range(i)) if i else b[:, i]
        y[i] = v / L[i][i]
    x = [None] * n
    for i in reversed(range(n)):
        v = y[i] - sum(L[k][i] * x[k] for k in range(i + 1, n)) if i < n - 1 else y[i]
        x[i] = v / L[i][i]
    return np.stack(x, axis=-1)


def refine_batch(rotations, positions, points, azimuth, elevation, calibration: Calibration = IDEAL,
                 *, iterations: int = 2, sigma: float = ANGLE_RESOLUTION, max_iterations: int = 6):
    """refine for M poses at once: (R (M,3,3), p (M,3), rms (M,)). Every row gets ``iterations``
    Gauss–Newton steps; rows whose last step was not yet small (the rule of ``refine``) get more,
    up to ``max_iterations``."""
    R = np.array(rotations, float)
    p = np.array(positions, float)
    meas = np.concatenate([azimuth, elevation], axis=1)            # (M, 2N)
    seen = np.isfinite(meas)
    meas = np.where(seen, meas, 0.0)
    w = seen.astype(float)
    k = seen.sum(axis=1)
    active = np.arange(len(R))
    for it in range(max_iterations):
        r, J = _batch_residuals(R[active], p[active], points, meas[active], w[active], calibration)
        H = np.matmul(J, np.swapaxes(J, 1, 2))
        b = np.matmul(J, r[..., None])[..., 0]
        # A whisper of damping keeps degenerate rows (they end up invalid) from failing the rest.
        H += np.eye(6) * (1e-15 * np.trace(H, axis1=1, axis2=2))[:, None, None]
        delta = _solve_spd(H, b)
        R[active] = np.matmul(rotations_from_vectors(delta[:, 3:]), R[active])
        p[active] = p[active] + delta[:, :3]
        if it + 1 >= iterations:
            cost = np.sum(r * r, axis=1)
            small = np.sum(b * delta, axis=1) < 1e-2 * np.maximum(sigma * sigma,
                                                                   cost / np.maximum(k[active] - 6, 1))
            active = active[~small]
            if not len(active):
                break
    r, _ = _batch_residuals(R, p, points, meas, w, calibration, jacobian=False)
    rms = np.sqrt(np.sum(r * r, axis=1) / np.maximum(k, 1))
    return R, p, rms
