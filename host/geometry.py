"""Rotations, quaternions (w-first, w >= 0) and sweep-plane bearings in the base-station frame."""
from __future__ import annotations

import math

import numpy as np


def rotation_from_vector(v) -> np.ndarray:
    """Rotation matrix exp([v]x) of a rotation vector v (axis times angle, radians)."""
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    t2 = x * x + y * y + z * z
    if t2 < 1e-12:
        # Second-order series: exact to rounding for the small corrections the solvers apply.
        a, b = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0
    else:
        t = math.sqrt(t2)
        a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
    return np.array([
        [1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y],
        [b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x],
        [b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)],
    ])


def rotations_from_vectors(v: np.ndarray) -> np.ndarray:
    """Vectorised rotation_from_vector: (..., 3) rotation vectors to (..., 3, 3) matrices."""
    v = np.asarray(v, float)
    t2 = np.einsum("...i,...i->...", v, v)
    t = np.sqrt(t2)
    small = t2 < 1e-12
    safe_t = np.where(small, 1.0, t)
    a = np.where(small, 1.0 - t2 / 6.0, np.sin(safe_t) / safe_t)
    b = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(safe_t)) / np.where(small, 1.0, t2))
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    out = np.empty(v.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1.0 - b * (y * y + z * z)
    out[..., 0, 1] = b * x * y - a * z
    out[..., 0, 2] = b * x * z + a * y
    out[..., 1, 0] = b * x * y + a * z
    out[..., 1, 1] = 1.0 - b * (x * x + z * z)
    out[..., 1, 2] = b * y * z - a * x
    out[..., 2, 0] = b * x * z - a * y
    out[..., 2, 1] = b * y * z + a * x
    out[..., 2, 2] = 1.0 - b * (x * x + y * y)
    return out


def quaternion_from_rotation(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 of a rotation matrix (Shepperd's stable branch choice)."""
    return quaternion_of(np.asarray(rotation, float).ravel().tolist())


def quaternion_of(R) -> np.ndarray:
    """quaternion_from_rotation of a rotation given as 9 floats, row-major."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    trace = r00 + r11 + r22
    # The largest of (trace, r00, r11, r22) picks the branch; the first one on ties, as argmax.
    k, big = 0, trace
    for i, d in ((1, r00), (2, r11), (3, r22)):
        if d > big:
            k, big = i, d
    if k == 0:
        s = 2.0 * math.sqrt(max(1.0 + trace, 0.0))
        q = (0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s)
    elif k == 1:
        s = 2.0 * math.sqrt(max(1.0 + r00 - r11 - r22, 0.0))
        q = ((r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s)
    elif k == 2:
        s = 2.0 * math.sqrt(max(1.0 + r11 - r00 - r22, 0.0))
        q = ((r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s)
    else:
        s = 2.0 * math.sqrt(max(1.0 + r22 - r00 - r11, 0.0))
        q = ((r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[0] < 0:
        n = -n
    return np.array((q[0] / n, q[1] / n, q[2] / n, q[3] / n))


def rotation_from_quaternion(q) -> np.ndarray:
    """Rotation matrix of a quaternion (w, x, y, z); normalised first."""
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle in radians of the rotation taking a to b (both 3x3)."""
    c = (np.trace(a.T @ b) - 1.0) / 2.0
    return math.acos(min(1.0, max(-1.0, c)))


def sweep_angles_of_points(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ideal sweep-plane angles (azimuth = atan2(y, x), elevation = atan2(y, z)) of base-frame points (..., 3)."""
    p = np.asarray(points, float)
    return np.arctan2(p[..., 1], p[..., 0]), np.arctan2(p[..., 1], p[..., 2])


def bearings(azimuth, elevation) -> np.ndarray:
    """Unit bearings (..., 3) of ideal sweep-plane angles: the line where the two fan planes meet, y > 0.

    d ∝ (cos az · sin el, sin az · sin el, sin az · cos el) (docs/architecture.md).
    """
    az = np.asarray(azimuth, float)
    el = np.asarray(elevation, float)
    sa, se = np.sin(az), np.sin(el)
    d = np.stack([np.cos(az) * se, sa * se, sa * np.cos(el)], axis=-1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def spherical_directions(azimuth, elevation) -> np.ndarray:
    """Unit vectors of the paper's eqs. 3-5, reading (az, el) as spherical (θ, β): right only at az = 90°."""
    th = np.asarray(azimuth, float)
    be = np.asarray(elevation, float)
    sb = np.sin(be)
    return np.stack([sb * np.cos(th), sb * np.sin(th), np.cos(be)], axis=-1)


def rotation_vector(rotation: np.ndarray) -> np.ndarray:
    """Rotation vector (axis times angle, |v| <= π) of a rotation matrix: the inverse of rotation_from_vector."""
    r = np.asarray(rotation, float)
    w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    s = 0.5 * np.linalg.norm(w)
    c = 0.5 * (r[0, 0] + r[1, 1] + r[2, 2] - 1.0)
    angle = math.atan2(s, c)
    if s < 1e-8 and c > 0:
        return 0.5 * w * (1.0 + angle * angle / 6.0)
    if angle > math.pi - 1e-6:
        # Near π the antisymmetric part vanishes; take the axis from the symmetric part.
        k = int(np.argmax(np.diag(r)))
        axis = (r[:, k] + np.eye(3)[k]) / math.sqrt(2.0 * (1.0 + r[k, k]))
        return axis * angle
    return w * (angle / (2.0 * s))
