"""The sync pulse-pair code as the firmware's compile-time tables: integer tick windows.

A sync is two flood pulses P1, P2 on a sensor (protocol/sync_code.py, docs/architecture.md "Base station
timing and sync encoding"): P1's width gives the axis, the spacing of the two rising edges gives the
base station, P2's width carries one data bit. The firmware accepts each nominal value within the
base station's stated tolerance, widened by the timer's own quantisation.
"""
from __future__ import annotations

from dataclasses import dataclass

from protocol import sync_code as base_station


@dataclass(frozen=True)
class SyncSpec:
    """Inclusive tick windows: P1 width by axis, spacing by station, P2 width by bit; the pair's longest span."""

    p1_width: tuple[tuple[int, int], ...]   # index = axis
    spacing: tuple[tuple[int, int], ...]    # index = base station id
    p2_width: tuple[tuple[int, int], ...]   # index = data bit
    span: int                               # longest P1 rise -> P2 fall
    p1_nominal: tuple[int, ...]             # P1's nominal width by axis (the timing reference)

    @staticmethod
    def _find(windows: tuple[tuple[int, int], ...], value: int) -> int:
        for i, (lo, hi) in enumerate(windows):
            if lo <= value <= hi:
                return i
        return -1

    def find_p1(self, width: int) -> int:
        """The axis whose P1 width window holds ``width``, or -1: a pulse that can be no sync's P1."""
        return self._find(self.p1_width, width)

    def classify(self, w1: int, gap: int, w2: int) -> tuple[int, int, int] | None:
        """(axis, station, bit) of a pulse pair, or None when any of the three is out of every window."""
        axis = self._find(self.p1_width, w1)
        if axis < 0:  # most pairs are two laser pulses: no need to look further
            return None
        station = self._find(self.spacing, gap)
        bit = self._find(self.p2_width, w2)
        if station < 0 or bit < 0:
            return None
        return axis, station, bit


def _window(nominal_s: float, tolerance_s: float, tick_hz: int) -> tuple[int, int]:
    # floor / ceil in integer nanoseconds so the table is exact and platform independent
    lo_ns, hi_ns = round((nominal_s - tolerance_s) * 1e9), round((nominal_s + tolerance_s) * 1e9)
    return max(1, lo_ns * tick_hz // 10**9 - 1), -(-hi_ns * tick_hz // 10**9) + 1


def build_sync_spec(tick_hz: int) -> SyncSpec:
    """The tables for a timer running at ``tick_hz`` (nominal), from the base station's code."""
    wt, st = base_station.WIDTH_TOLERANCE_S, base_station.SPACING_TOLERANCE_S
    p1 = tuple(_window(base_station.P1_WIDTH_S[a], wt, tick_hz) for a in (base_station.AZIMUTH, base_station.ELEVATION))
    spacing = tuple(_window(s, st, tick_hz) for s in base_station.STATION_SPACING_S)
    p2 = tuple(_window(base_station.P2_WIDTH_S[b], wt, tick_hz) for b in (0, 1))
    span = max(hi for _, hi in spacing) + max(hi for _, hi in p2)
    nominal = tuple(round(base_station.P1_WIDTH_S[a] * 10**9) * tick_hz // 10**9
                    for a in (base_station.AZIMUTH, base_station.ELEVATION))
    return SyncSpec(p1, spacing, p2, span, nominal)
