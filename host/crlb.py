"""The Cramér–Rao bound of a pose from sweep angles: the physical limit any unbiased solver meets.

With independent Gaussian angle noise σ on every seen angle, the Fisher information of the
6-DoF pose (p, δθ) is F = JᵀJ / σ², J the Jacobian of the predicted angles (the same plane
model the solver uses, host.measurement.predict_angles); the bound on the covariance is F⁻¹.
"""
from __future__ import annotations

import math

import numpy as np

from host.measurement import IDEAL, Calibration
from host.solvers import constellation_arrays
from host.solvers.refine import angle_jacobian


def position_crlb(rotation, position, constellation, sigma: float,
                  calibration: Calibration | None = None, seen=None) -> np.ndarray:
    """Cramér–Rao covariance (6×6) over (position, base-frame rotation vector) for angle noise
    ``sigma`` (rad); ``seen`` (N,) or (2, N) booleans limit it to the angles actually measured."""
    if not sigma > 0:
        raise ValueError(f"sigma is {sigma!r}; must be > 0 radians")
    points, _ = constellation_arrays(constellation)
    cal = IDEAL if calibration is None else calibration
    _, j_az, _, j_el = angle_jacobian(np.asarray(rotation, float), np.asarray(position, float),
                                      points, cal)
    J = np.concatenate([j_az, j_el])
    if seen is not None:
        mask = np.broadcast_to(np.asarray(seen, bool), (2, len(points))).reshape(-1)
        J = J[mask]
    if len(J) < 6:
        raise ValueError(f"the pose needs at least 6 seen angles, got {len(J)}")
    return sigma * sigma * np.linalg.inv(J.T @ J)


def position_rmse_bound(covariance: np.ndarray) -> float:
    """The lowest position RMSE (metres) an unbiased estimator can reach: sqrt(trace of the position block)."""
    return math.sqrt(float(np.trace(np.asarray(covariance)[:3, :3])))
