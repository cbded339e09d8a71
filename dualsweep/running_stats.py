"""Statistics of a run kept in bounded memory, so that a run of any length can be scored.

Quantiles are exact (numpy's own percentile over every value) up to ``exact_limit`` values — more than a
day of the paper rig's poses and several hours of its laser crossings — and beyond that come from a
histogram with bins 0.1 % wide, so a quantile is then within 0.1 % of the exact one. A decimated sample
keeps every k-th item, k doubling as the run grows, for plots that do not need every point.
"""
from __future__ import annotations

import math
from array import array

import numpy as np

EXACT_LIMIT = 1 << 20          # 8 MiB of float64 per quantile estimator before it turns to a histogram
BIN_RATIO = 1.001              # log-spaced bins: 0.1 % relative resolution
_LOG_RATIO = math.log(BIN_RATIO)


class Quantiles:
    """Percentiles of a stream of finite non-negative numbers (durations), exact until exact_limit values."""

    def __init__(self, exact_limit: int = EXACT_LIMIT) -> None:
        self.exact_limit = exact_limit
        self._values: array | None = array("d")
        self._bins: dict[int, int] = {}  # after the switch: log-bin index -> count
        self._zeros = 0
        self.count = 0

    def add(self, value: float) -> None:
        """Take one value."""
        self.count += 1
        if self._values is not None:
            self._values.append(value)
            if len(self._values) > self.exact_limit:
                for v in self._values:
                    self._bin(v)
                self._values = None
        else:
            self._bin(value)

    def extend(self, values: list[float]) -> None:
        """Take several values; the same state as adding them one by one, in order."""
        self.count += len(values)
        if self._values is not None:
            self._values.extend(values)
            if len(self._values) > self.exact_limit:
                for v in self._values:
                    self._bin(v)
                self._values = None
        else:
            for v in values:
                self._bin(v)

    def _bin(self, value: float) -> None:
        if value <= 0.0:
            self._zeros += 1  # a duration cannot be negative; zero has no logarithm
            return
        index = math.floor(math.log(value) / _LOG_RATIO)
        self._bins[index] = self._bins.get(index, 0) + 1

    def percentile(self, q: float) -> float:
        """The q-th percentile (0..100), NaN when empty; numpy's linear method while exact."""
        if not self.count:
            return math.nan
        if self._values is not None:
            return linear_percentile(np.frombuffer(self._values, float), q)
        rank = q / 100 * (self.count - 1)
        seen = self._zeros
        if rank < seen:
            return 0.0
        for index in sorted(self._bins):
            n = self._bins[index]
            if rank < seen + n:  # inside this bin: interpolate between its edges
                low = BIN_RATIO ** index
                return low + (rank - seen + 0.5) / n * (low * BIN_RATIO - low)
            seen += n
        return BIN_RATIO ** (max(self._bins) + 1)

    def median(self) -> float:
        """The 50th percentile."""
        return self.percentile(50)


def linear_percentile(values: np.ndarray, q: float) -> float:
    """numpy's ``percentile(values, q)`` (method 'linear'), to the bit, for a non-empty 1-D array. Its own
    steps, because numpy's partition step calls ``np.unique``, whose first call imports numpy.ma (~25 ms,
    a quarter of a 10 s run's loop)."""
    ordered = np.sort(values)   # NaNs last, as numpy's partition leaves them
    n = len(ordered)
    if math.isnan(ordered[-1]):
        return math.nan
    virtual = (n - 1) * (q / 100)
    if virtual >= n - 1:
        return float(ordered[-1])
    if virtual < 0:
        return float(ordered[0])
    below = math.floor(virtual)
    gamma = virtual - below
    low, high = float(ordered[below]), float(ordered[below + 1])
    diff = high - low
    # numpy's _lerp: from the nearer end, so a gamma near 1 gives high exactly
    return high - diff * (1 - gamma) if gamma >= 0.5 else low + diff * gamma


class DecimatedSample:
    """At most ``capacity`` items of a stream, evenly spread: every k-th, k doubling whenever it fills up."""

    def __init__(self, capacity: int = 20_000) -> None:
        self.capacity = capacity
        self.items: list = []
        self.step = 1
        self._seen = 0

    def add(self, item) -> None:
        """Offer one item."""
        if self._seen % self.step == 0:
            self.items.append(item)
            if len(self.items) > self.capacity:
                self.items = self.items[::2]
                self.step *= 2
        self._seen += 1
