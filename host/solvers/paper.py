"""The paper's method (section III-C, eqs. 3–19), kept faithful as the reference to compare against.

It reads the measured (azimuth θ, elevation β) as spherical angles, unit vector
(sin β cos θ, sin β sin θ, cos β) (eqs. 3–5) — true only at azimuth 90°, since the hardware
measures plane angles (docs/host.md) — forms cos α_ij between sensor directions (eqs. 10–12),
and solves the law-of-cosines equations (13–15) for the ranges with Newton's method (17–18)
from random initial ranges, stopping at a tolerance or an iteration cap (19). With more than
three sensors it uses Gauss–Newton over all sensor pairs, as the paper suggests. The paper gives
sensor positions only; the pose is the best rigid fit (Kabsch) of the constellation to them.
"""
from __future__ import annotations

import numpy as np

from host.geometry import spherical_directions


def paper_ranges(azimuth, elevation, points, rng: np.random.Generator, *,
                 initial_range: tuple[float, float] = (0.1, 6.0), max_iterations: int = 100,
                 tolerance: float = 1e-14):
    """Ranges (N,) by the paper's Newton / Gauss–Newton iteration, and whether it met the tolerance."""
    u = spherical_directions(azimuth, elevation)
    n = len(u)
    i, j = np.triu_indices(n, 1)
    cos_a = np.einsum("ki,ki->k", u[i], u[j])                        # eqs. 10-12
    side2 = np.sum((points[i] - points[j]) ** 2, axis=1)
    ranges = rng.uniform(*initial_range, size=n)                      # "a set of random numbers"
    rows = np.arange(len(i))
    for _ in range(max_iterations):
        ri, rj = ranges[i], ranges[j]
        f = ri * ri + rj * rj - 2.0 * ri * rj * cos_a - side2         # eqs. 13-15
        if np.max(np.abs(f)) < tolerance:                             # eq. 19
            return ranges, True
        J = np.zeros((len(i), n))                                     # eq. 17
        J[rows, i] = 2.0 * ri - 2.0 * rj * cos_a
        J[rows, j] = 2.0 * rj - 2.0 * ri * cos_a
        try:
            if n == 3:
                step = np.linalg.solve(J, f)                          # eq. 18
            else:
                step = np.linalg.lstsq(J, f, rcond=None)[0]           # Gauss-Newton
        except np.linalg.LinAlgError:
            return ranges, False
        ranges = ranges - step
        if not np.all(np.isfinite(ranges)):
            return ranges, False
    return ranges, False


def rigid_fit(points, targets):
    """Rotation R and translation t minimising Σ |R x_i + t − y_i|² (Kabsch)."""
    cx, cy = points.mean(axis=0), targets.mean(axis=0)
    u, _, vt = np.linalg.svd((targets - cy).T @ (points - cx))
    d = np.sign(np.linalg.det(u @ vt))
    R = u @ np.diag([1.0, 1.0, d]) @ vt
    return R, cy - R @ cx


def paper_pose(azimuth, elevation, points, rng: np.random.Generator, **options):
    """(rotation, position, sensor positions (N,3), converged) by the paper's method."""
    ranges, converged = paper_ranges(azimuth, elevation, points, rng, **options)
    sensors = ranges[:, None] * spherical_directions(azimuth, elevation)
    R, t = rigid_fit(points, sensors)
    return R, t, sensors, converged
