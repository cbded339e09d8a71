"""A run of any length is scored in bounded memory: the evaluator forgets crossings and frame traces no new pose
can name, keeps running figures, and its summary is the one computed from every record."""
from __future__ import annotations

import math

import numpy as np
import pytest

from dualsweep.evaluation import KEEP_PAST_PS
from dualsweep.rig import load_rig
from dualsweep.run import RigRun, RunOptions
from dualsweep.running_stats import DecimatedSample, Quantiles, linear_percentile


def test_what_the_evaluator_holds_does_not_grow_with_the_run():
    run = RigRun(load_rig(preset="paper"), RunOptions(duration_s=40.0, keep_records=False))
    held = []
    for end_s in (20, 40):
        while run.now_ps < end_s * 10**12:
            run.step(run.now_ps + 20 * 10**9)
        ev = run.evaluator
        held.append((sum(map(len, ev._crossings.values())), sum(map(len, ev._frames))))
    assert ev.records is None and ev.pose_count > 1000
    # 15 Hz, 2 axes, 3 sensors: 90 crossings and about 33 frames per second; kept: the last 10 s and a step
    assert held[1][0] <= 90 * (KEEP_PAST_PS / 1e12 + 1) and held[1][1] <= 40 * (KEEP_PAST_PS / 1e12 + 1)
    assert held[1] <= (held[0][0] + 90, held[0][1] + 40)


def test_the_running_summary_is_the_summary_of_every_record():
    rig = load_rig(preset="paper")
    kept = RigRun(rig, RunOptions(duration_s=5.0))
    streamed = RigRun(rig, RunOptions(duration_s=5.0, keep_records=False))
    a, b = kept.run(), streamed.run()
    wall = {"realtime_factor", "host_processing_p50_s"}
    assert {k: v for k, v in a.as_dict().items() if k not in wall} == \
        {k: v for k, v in b.as_dict().items() if k not in wall}
    records = kept.evaluator.records
    err = np.array([r.position_error_m for r in records])
    assert a.poses == len(records) and a.position_max_m == err.max()
    assert math.isclose(a.position_rmse_m, float(np.sqrt(np.mean(err ** 2))), rel_tol=1e-12)
    assert math.isclose(a.orientation_rmse_rad,
                        float(np.sqrt(np.mean([r.orientation_error_rad ** 2 for r in records]))), rel_tol=1e-12)
    assert a.ambiguous_fraction == np.mean([r.ambiguous for r in records])


@pytest.mark.parametrize("q", [0, 1, 50, 99, 100])
def test_quantiles_are_exact_then_within_their_bin_width(q):
    rng = np.random.default_rng(3)
    values = np.concatenate([rng.lognormal(-5, 0.5, 5000), np.zeros(7)])
    exact, binned = Quantiles(), Quantiles(exact_limit=100)
    for v in values:
        exact.add(float(v))
        binned.add(float(v))
    assert exact.percentile(q) == np.percentile(values, q)
    truth = np.percentile(values, q)
    assert abs(binned.percentile(q) - truth) <= 2e-3 * truth  # 0.1 % bins, linear interpolation vs inside one
    assert math.isnan(Quantiles().median())


@pytest.mark.parametrize("n", [1, 2, 3, 7, 100, 1001])
def test_the_percentile_is_numpys_to_the_bit(n):
    # numpy itself is the oracle: every q that makes the interpolation weight 0, 0.5, near 0 or 1, or odd
    rng = np.random.default_rng(n)
    for values in (rng.lognormal(-5, 1.0, n), np.round(rng.uniform(0, 3, n)), np.full(n, 0.25)):
        for q in [0, 100, 50, 25, 75, 12.5, 99.9, 0.1, 33.3, 66.7, 1e-9, 100 - 1e-9, *rng.uniform(0, 100, 20)]:
            assert linear_percentile(values, q) == np.percentile(values, q), (n, q)
    assert math.isnan(linear_percentile(np.array([1.0, math.nan, 2.0]), 10))


def test_the_decimated_sample_stays_small_and_spread():
    sample = DecimatedSample(capacity=100)
    for i in range(10_000):
        sample.add(i)
    assert len(sample.items) <= 100 and sample.items[0] == 0
    assert np.ptp(np.diff(sample.items)) == 0 and sample.items[-1] >= 10_000 - sample.step
