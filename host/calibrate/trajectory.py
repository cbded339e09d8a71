"""The object's trajectory between the stations' turns: a uniform cubic B-spline of its position and
of its rotation vector (relative to a fixed mean orientation), evaluated at each angle's own time.

Under time division a station sweeps the object only every few revolutions, and the object moves in
between; a spline with one control pose per revolution cycle follows a hand's motion to micrometres
(the error is of order h^4 times the fourth derivative) and reproduces any cubic motion exactly.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation


def basis(tau: np.ndarray) -> np.ndarray:
    """The four uniform cubic B-spline weights (M, 4) at local parameters tau in [0, 1)."""
    t2, t3 = tau * tau, tau * tau * tau
    return np.stack([(1 - tau) ** 3, 3 * t3 - 6 * t2 + 4, -3 * t3 + 3 * t2 + 3 * tau + 1, t3], -1) / 6.0


@dataclass(frozen=True)
class Spline:
    """Knots every ``spacing_s`` from ``start_s``; ``count`` control poses (segments + 3)."""

    start_s: float
    spacing_s: float
    count: int

    @classmethod
    def covering(cls, times: np.ndarray, spacing_s: float) -> Spline:
        """The spline whose segments cover every time in ``times``."""
        start, end = float(np.min(times)), float(np.max(times))
        segments = max(1, int(np.floor((end - start) / spacing_s)) + 1)
        return cls(start, spacing_s, segments + 3)

    def weights(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For each time (M,): the first of its four control poses (M,) and their weights (M, 4)."""
        u = (np.asarray(times, float) - self.start_s) / self.spacing_s
        first = np.clip(np.floor(u).astype(int), 0, self.count - 4)
        return first, basis(u - first)

    def control_times(self) -> np.ndarray:
        """Where each control pose has its largest weight (count,), s: a start value's time."""
        return self.start_s + (np.arange(self.count) - 1.0) * self.spacing_s


def evaluate(control: np.ndarray, first: np.ndarray, w: np.ndarray, base: Rotation):
    """Rotations (Rotation of M) and positions (M, 3) at the times given by (first, w);
    ``control`` (count, 6) is position then rotation vector (room frame, applied after ``base``)."""
    idx = first[:, None] + np.arange(4)
    values = np.einsum("mk,mkc->mc", w, control[idx])
    return Rotation.from_rotvec(values[:, 3:]) * base, values[:, :3]
