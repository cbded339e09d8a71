"""The board's crystal: emulated picoseconds to PCLK cycle counts and back, exactly, in integers.

The frequency is constant within each one-second segment (the board's ppm error plus a slow sinusoidal
drift sampled at the segment's middle), so both directions are exact integer maps and monotone.
"""
from __future__ import annotations

import math

SEGMENT_PS = 10**12  # one second


class Crystal:
    """PCLK of one board: ``cycle_at(t)`` counts cycle edges in (0, t]; ``edge_ps(c)`` is when edge c comes."""

    def __init__(self, pclk_hz: int, error_ppm: float, drift_ppm: float, drift_period_s: float,
                 drift_phase: float) -> None:
        self.pclk_hz = pclk_hz
        self.error_ppm = error_ppm
        self._drift = (drift_ppm, drift_period_s, drift_phase)
        self._counts = []   # cycles in segment k
        self._starts = [0]  # cycles before segment k
        self._k = 0         # segment of the last lookup, and its constants
        self._grow(1)
        self._load(0)

    def segment_hz(self, k: int) -> int:
        """Cycles in one-second segment ``k`` (= its frequency in Hz)."""
        amplitude, period, phase = self._drift
        ppm = self.error_ppm + amplitude * math.sin(2 * math.pi * (k + 0.5) / period + phase)
        return round(self.pclk_hz * (1 + ppm * 1e-6))

    def frequency_hz(self, time_ps: int) -> int:
        """The actual PCLK frequency at ``time_ps`` (evaluation only)."""
        k = time_ps // SEGMENT_PS
        self._grow(k + 1)
        return self._counts[k]

    def _grow(self, n: int) -> None:
        while len(self._counts) < n:
            count = self.segment_hz(len(self._counts))
            self._counts.append(count)
            self._starts.append(self._starts[-1] + count)

    def _load(self, k: int) -> None:
        self._grow(k + 1)
        self._k, self._t0, self._c0, self._n = k, k * SEGMENT_PS, self._starts[k], self._counts[k]
        self._t1, self._c1 = self._t0 + SEGMENT_PS, self._c0 + self._n

    def cycle_at(self, time_ps: int) -> int:
        """Number of PCLK edges in (0, time_ps]."""
        if not self._t0 <= time_ps < self._t1:
            self._load(time_ps // SEGMENT_PS)
        return self._c0 + (time_ps - self._t0) * self._n // SEGMENT_PS

    def cycles_at(self, times_ps: list[int]) -> list[int]:
        """cycle_at of each of ``times_ps`` (ascending), fast when they share one segment."""
        if times_ps and self._t0 <= times_ps[0] and times_ps[-1] < self._t1:
            t0, c0, n = self._t0, self._c0, self._n
            return [c0 + (t - t0) * n // SEGMENT_PS for t in times_ps]
        return [self.cycle_at(t) for t in times_ps]

    def edge_ps(self, cycle: int) -> int:
        """Time of PCLK edge number ``cycle`` (the first time at which cycle_at reaches it)."""
        if not self._c0 <= cycle < self._c1:
            k = self._k
            while cycle >= self._starts[k + 1]:
                k += 1
                self._grow(k + 2)
            while cycle < self._starts[k]:
                k -= 1
            self._load(k)
        return self._t0 + -(-(cycle - self._c0) * SEGMENT_PS // self._n)

    def spaced_edges_ps(self, first: int, step: int, scale: int, count: int) -> list[int]:
        """edge_ps(ceil((first + i * step) / scale)) for i = 1..count: evenly spaced times in 1/scale cycles
        (the UART's stop bits), one pass when they share a segment."""
        if self._c0 <= -(-(first + step) // scale) and -(-(first + count * step) // scale) < self._c1:
            t0, c0, n = self._t0, self._c0, self._n
            # edge_ps(c) = t0 + ceil((c - c0) * SEG / n) with c = ceil(x / scale), both as negated floors
            return [t0 - (c0 + (-first - i * step) // scale) * SEGMENT_PS // n for i in range(1, count + 1)]
        return [self.edge_ps(-(-(first + i * step) // scale)) for i in range(1, count + 1)]
