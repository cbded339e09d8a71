"""Synthetic scenes for the accuracy experiments: true poses, the angles they produce, and their bound.

Everything here is written from docs/architecture.md alone (azimuth = atan2(y, x), elevation =
atan2(y, z)), independently of host/, so that comparing against the host also checks its measurement
model.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# One timer tick of a 72 MHz counter over one 15 Hz revolution: the paper's angular resolution.
PAPER_RESOLUTION_RAD = 2.0 * np.pi / (72e6 / 15.0)


@dataclass(frozen=True)
class Direction:
    """A line of sight from the base station, given by the sweep-plane angles it is measured at."""

    name: str
    azimuth: float    # rad
    elevation: float  # rad

    def unit_vector(self) -> np.ndarray:
        """Unit bearing of the direction (architecture.md: d ∝ (cos az sin el, sin az sin el, sin az cos el))."""
        az, el = self.azimuth, self.elevation
        d = np.array([np.cos(az) * np.sin(el), np.sin(az) * np.sin(el), np.sin(az) * np.cos(el)])
        return d / np.linalg.norm(d)


def facing_pose(direction: Direction, range_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Pose (R object→base, p) with the object origin at ``range_m`` along ``direction``, object +z
    facing the base station and object +x horizontal (to the right as seen from the base)."""
    d = direction.unit_vector()
    z_obj = -d
    x_obj = np.cross(d, [0.0, 0.0, 1.0])
    if np.linalg.norm(x_obj) < 1e-9:
        raise ValueError(f"direction {direction.name!r} is vertical: no horizontal axis to roll to")
    x_obj /= np.linalg.norm(x_obj)
    y_obj = np.cross(z_obj, x_obj)
    return np.column_stack([x_obj, y_obj, z_obj]), range_m * d


def sensor_points(rotation: np.ndarray, position: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """Sensor positions in the base frame, (..., N, 3), for poses (..., 3, 3) and (..., 3)."""
    return np.einsum("...ij,nj->...ni", rotation, positions) + position[..., None, :]


def sweep_angles(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth atan2(y, x) and elevation atan2(y, z) of base-frame points (..., 3)."""
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    return np.arctan2(y, x), np.arctan2(y, z)


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _pose_jacobians(rotation: np.ndarray, position: np.ndarray, positions: np.ndarray):
    """Per sensor: d(point)/d(pose) (N, 3, 6) for the perturbation p + dp, exp([w]x) R, and the points."""
    points = sensor_points(rotation, position, positions)
    lever = points - position  # R s_i
    dpoint = np.stack([np.hstack([np.eye(3), -_skew(q)]) for q in lever])
    return dpoint, points


def angle_jacobian(rotation: np.ndarray, position: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """d(azimuths, elevations)/d(pose), (2N, 6): all azimuths first; pose perturbation (dp, w) acts as
    p + dp and exp([w]x) R (rotation vector in the base frame)."""
    dpoint, points = _pose_jacobians(rotation, position, positions)
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    zero = np.zeros_like(x)
    daz = np.stack([-y, x, zero], axis=1) / (x * x + y * y)[:, None]
    delev = np.stack([zero, z, -y], axis=1) / (y * y + z * z)[:, None]
    return np.concatenate([np.einsum("nj,njk->nk", daz, dpoint), np.einsum("nj,njk->nk", delev, dpoint)])


def pose_crlb(rotation: np.ndarray, position: np.ndarray, positions: np.ndarray, sigma: float) -> np.ndarray:
    """Cramér–Rao bound (6×6, ordered as angle_jacobian's pose) for i.i.d. angle noise ``sigma``."""
    jac = angle_jacobian(rotation, position, positions)
    return sigma * sigma * np.linalg.inv(jac.T @ jac)


def sensor_range_sigma(rotation: np.ndarray, position: np.ndarray, positions: np.ndarray,
                       covariance: np.ndarray) -> np.ndarray:
    """Standard deviation (N,) of each sensor's range |R s_i + p| under a pose covariance (delta method)."""
    dpoint, points = _pose_jacobians(rotation, position, positions)
    unit = points / np.linalg.norm(points, axis=1, keepdims=True)
    grad = np.einsum("nj,njk->nk", unit, dpoint)
    return np.sqrt(np.einsum("nk,kl,nl->n", grad, covariance, grad))
