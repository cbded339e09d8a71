"""Synthetic comparator edges of several base stations, for the firmware's multi-station tests.

Built from the sync code and the rotor timing alone (not from the emulator's world): each station's
syncs at its rotor's zeros (azimuth at R1's zero, elevation half a period later) with the data bits
of its own calibration broadcast, and each sensor's laser pulse where the fan reaches the sensor's
angle, which wanders slowly as an object moved by hand would. Time division: the stations take
turns by whole revolutions of one shared rotor timeline. Free-running: each station on its own rate
and phase, all always on. Some jitter on every edge, a few lost syncs and laser pulses and a few
reflections, all from a seeded generator; pulses that overlap on a sensor merge as the comparator
merges light.
"""
from __future__ import annotations

import math

import numpy as np

from emulator import Edge
from protocol import broadcast
from protocol import sync_code as code

PS = 10**12


def _broadcast_bits(station: int, rate_hz: float) -> list[int]:
    payload = broadcast.encode_payload(station, rate_hz, (0.002 * (station + 1), -0.001, 0.0),
                                       (0.0, 0.003, -0.035 + 0.01 * station), 0.0004 * station, -0.0007)
    return broadcast.frame_bits(payload)


def station_edges(*, sharing: str, stations: tuple[int, ...], duration_s: float, sensors: int, seed: int,
                  rates_hz: tuple[float, ...] | None = None, first_s: tuple[float, ...] | None = None,
                  dark: tuple[tuple[int, float, float], ...] = (), object_id: int = 0) -> list[Edge]:
    """The edges of one object's ``sensors`` over ``duration_s``; ``dark``: (station, from s, to s) it
    sends nothing. Time division uses rates_hz[0] and first_s[0] (station 0's timeline) for all."""
    rng = np.random.default_rng(seed)
    n = len(stations)
    rates = rates_hz or (15.0,) * n
    firsts = first_s or tuple(0.001 + 0.0123 * k for k in range(n))
    bits = {st: _broadcast_bits(st, rates[k]) for k, st in enumerate(stations)}
    sent = {st: 0 for st in stations}
    intervals: list[list[tuple[float, float]]] = [[] for _ in range(sensors)]

    def flash(t: float, width: float) -> None:
        for s in range(sensors):  # every sensor sees a sync, each a little apart
            start = t + rng.normal(0.0, 40e-9)
            intervals[s].append((start, start + width + rng.normal(0.0, 40e-9)))

    def sweep(k: int, station: int, axis: int, zero: float, period: float) -> None:
        st = stations[k]
        if any(d == st and a <= zero < b for d, a, b in dark):
            return
        if rng.random() > 0.004:  # a sync the sensors all miss, now and then
            bit = bits[st][sent[st] % len(bits[st])]
            w1 = code.P1_WIDTH_S[axis] + rng.normal(0.0, 0.5e-6)
            flash(zero, w1)
            flash(zero + code.STATION_SPACING_S[station] + rng.normal(0.0, 0.3e-6),
                  code.P2_WIDTH_S[bit] + rng.normal(0.0, 0.5e-6))
        sent[st] += 1
        for s in range(sensors):
            # the sensor's angle in [0.4, 2.7] rad, wandering over seconds
            angle = 1.2 + 0.11 * s + 0.25 * axis + 0.3 * math.sin(2 * math.pi * zero / (5.0 + s) + st + axis)
            if rng.random() < 0.02:
                continue  # occluded this sweep
            start = zero + angle / (2 * math.pi) * period + rng.normal(0.0, 40e-9)
            width = 8e-6 + 6e-6 * math.sin(angle) + rng.normal(0.0, 0.3e-6)
            intervals[s].append((start, start + width))
            if rng.random() < 0.01:  # a reflection: later and narrower
                late = start + rng.uniform(50e-6, 2e-3)
                intervals[s].append((late, late + 0.4 * width))

    if sharing == "time-division":
        period = 1.0 / rates[0]
        r = 0
        while (zero := firsts[0] + r * period) < duration_s:
            k = r % n
            zero += rng.normal(0.0, 0.2e-6)  # the station's phase-lock residual
            sweep(k, stations[k], 0, zero, period)
            sweep(k, stations[k], 1, zero + period / 2, period)
            r += 1
    elif sharing == "free-running":
        for k, st in enumerate(stations):
            period = 1.0 / rates[k]
            r = 0
            while (zero := firsts[k] + r * period) < duration_s:
                sweep(k, st, 0, zero, period)
                sweep(k, st, 1, zero + period / 2, period)
                r += 1
    else:
        raise ValueError(f"sharing = {sharing!r}: allowed are 'time-division', 'free-running'")
    edges = []
    for s, spans in enumerate(intervals):
        merged: list[list[float]] = []
        for a, b in sorted(spans):
            if merged and a <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], b)
            else:
                merged.append([a, b])
        for a, b in merged:
            if b < duration_s:
                rise, fall = round(a * PS), round(b * PS)
                if fall > rise:
                    edges += [Edge(rise, object_id, s, True), Edge(fall, object_id, s, False)]
    edges.sort(key=lambda e: (e.time_ps, e.sensor))
    return edges
