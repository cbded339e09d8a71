"""Rotations, quaternions (w-first, w >= 0) and sweep-plane bearings in the base-station frame."""
from __future__ import annotations

import math

import numpy as np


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
