"""Constants laid out at full size: a value repeated along one axis, made once for the largest size asked.

numpy's elementwise loops over a broadcast axis of a few elements (a row of 3 coordinates, 4
harmonics) cost several times the arithmetic of the same operation between arrays of one shape.
A constant used against many arrays of changing size along that axis (a batch's per-revolution
values against ever fewer sensor columns, a trajectory's per-axis values against each call's times)
is repeated once for the largest size and sliced for smaller ones. The values are the same, so every
elementwise result keeps its bits.
"""
from __future__ import annotations

import numpy as np


class Tiled:
    """`value` (size 1 along `axis`) repeated along `axis`: tiled(n) is value broadcast to n there, as a
    contiguous array (or a slice of one). Read-only: callers never write into it."""

    def __init__(self, value: np.ndarray, axis: int, keep: int = 1 << 16):
        """`value`: any array with size 1 along `axis` (the others as the results need them); sizes
        above `keep` get a broadcast view instead (the same values, without holding a large copy)."""
        self.value, self.axis, self.keep = np.asarray(value, float), axis, keep
        if self.value.shape[axis] != 1:
            raise ValueError(f"Tiled: value of shape {self.value.shape} must have size 1 along axis {axis}")
        self._full: np.ndarray | None = None

    def __call__(self, n: int) -> np.ndarray:
        """The value repeated n times along the axis."""
        full = self._full
        if full is None or full.shape[self.axis] < n:
            shape = list(self.value.shape)
            shape[self.axis] = n
            if n > self.keep:
                return np.broadcast_to(self.value, tuple(shape))
            full = self._full = np.ascontiguousarray(np.broadcast_to(self.value, tuple(shape)))
            full.flags.writeable = False
        if full.shape[self.axis] == n:
            return full
        return full[(slice(None),) * self.axis + (slice(0, n),)]
