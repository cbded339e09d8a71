"""A base station's timeline follows its recurrences to the bit: each revolution's period is T0 (1 +
drift + speed residual), drift and residual first-order recurrences on the timeline's own normals,
and each zero passing the last one plus the period, carried as an integer and a fraction of a
picosecond. Written out here one revolution at a time, as the model states them (docs/architecture.md),
independently of the timeline's vectorised form."""
import math

import numpy as np
import pytest

from emulator.timeline import HARMONICS, STREAM_BASE, Timeline
from tests.helpers.world import world_config


def _by_recurrence(bs, imp, seed: int, K: int, chunks: int):
    rng = np.random.default_rng([seed, STREAM_BASE])
    rng.uniform(0, 2 * np.pi, 2)   # the wobble phases come first
    T0 = 1e12 / bs.rotor_rate_hz
    decay = math.exp(-T0 * 1e-12 / imp.drift_time_constant_s)
    rho = imp.speed_residual_correlation
    drift = speed = 0.0
    zi, zf = round(bs.first_sync_s * 1e12), 0.0
    periods, zeros = [], []
    for _ in range(chunks):
        g = rng.standard_normal((K, 5 + 4 * HARMONICS))
        for g_drift, g_speed in g[:, :2].tolist():
            drift = decay * drift + imp.drift_ppm * 1e-6 * math.sqrt(1 - decay ** 2) * g_drift
            speed = rho * speed + imp.speed_residual_ppm * 1e-6 * math.sqrt(1 - rho ** 2) * g_speed
            zeros.append((zi, zf))
            p = T0 * (1 + drift + speed)
            periods.append(p)
            zf += p
            zi += math.floor(zf)
            zf -= math.floor(zf)
    return periods, zeros


@pytest.mark.parametrize("preset", ["paper", "ideal"])
def test_periods_and_zero_passings_follow_the_recurrences_to_the_bit(preset):
    cfg = world_config(preset)
    bs, imp, seed, K = cfg.base_stations[0], cfg.station_imperfections(0), 17, 64
    timeline = Timeline(bs, imp, seed, K)
    periods, zeros = _by_recurrence(bs, imp, seed, K, 6)
    for c in range(5):
        ch = timeline.chunk(c)
        mine = slice(c * K, (c + 1) * K)
        assert ch.period[0].tobytes() == np.array(periods[mine]).tobytes()
        assert ch.origin == zeros[c * K][0]
        assert ch.next_origin == zeros[(c + 1) * K][0]
        want = [(zi - ch.origin) + zf for zi, zf in zeros[c * K:(c + 1) * K + 1]]
        assert ch.zero[0].tobytes() == np.array(want).tobytes()
    if preset == "paper":   # drift and residual on: the periods do move (else the check would be of T0 alone)
        assert np.ptp(periods) > 1e-6 * 1e12 / bs.rotor_rate_hz
