"""Base-station poses in the room: room_point = R @ station_point + t, R from a quaternion or a look-at."""
from __future__ import annotations

import math

import numpy as np


def quaternion_to_matrix(q) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion [w, x, y, z]."""
    w, x, y, z = (float(v) for v in q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def matrix_to_quaternion(m: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion [w, x, y, z] (w >= 0) of a rotation matrix (Shepperd's method, stable everywhere)."""
    m = np.asarray(m, float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > max(m[0, 0], m[1, 1], m[2, 2]):
        s = 2 * math.sqrt(1 + tr)
        q = (s / 4, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s)
    elif m[0, 0] >= m[1, 1] and m[0, 0] >= m[2, 2]:
        s = 2 * math.sqrt(1 + m[0, 0] - m[1, 1] - m[2, 2])
        q = ((m[2, 1] - m[1, 2]) / s, s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s)
    elif m[1, 1] >= m[2, 2]:
        s = 2 * math.sqrt(1 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s)
    else:
        s = 2 * math.sqrt(1 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4)
    n = math.sqrt(sum(v * v for v in q)) * (1 if q[0] >= 0 else -1)
    return tuple(float(v / n) for v in q)


def look_at_matrix(position, target) -> np.ndarray:
    """Station -> room rotation with station +y towards `target` and station +z as near room +z as can be.

    Raises ValueError when the target is the position itself or straight above or below it (then
    no direction is "as near room +z" and the roll is undefined)."""
    y = np.asarray(target, float) - np.asarray(position, float)
    norm = np.linalg.norm(y)
    if norm < 1e-9:
        raise ValueError("is the station's own position")
    y /= norm
    z = np.array([0.0, 0.0, 1.0]) - y[2] * y
    if np.linalg.norm(z) < 1e-6:
        raise ValueError("is straight above or below the station (its roll would be undefined)")
    z /= np.linalg.norm(z)
    return np.stack([np.cross(y, z), y, z], -1)
