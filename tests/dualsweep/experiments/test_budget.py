"""The end-to-end budgets: latency stages add up, and the ideal chain sits at the quantisation bound."""
from __future__ import annotations

import numpy as np

from dualsweep.experiments import budget


def test_ideal_chain_is_within_the_quantisation_bound():
    """The issue's goal: RMSE within 1.1x of the CRLB for quantisation noise alone, on and off axis.
    Below 0.4x would mean the bound (or the scoring) is wrong: the centre of two captures cannot
    halve the tick/sqrt(12) noise of each."""
    for row in budget.quantisation_rows(objects=16):
        assert 0.4 < row["ratio"] < 1.1, row


def test_faster_link_settings_cut_only_their_own_stage(monkeypatch):
    monkeypatch.setattr(budget, "LATENCY_SETTINGS", ((115200, 16, "per_sweep"), (921600, 1, "per_sweep")))
    slow, fast = budget.latency_rows(duration_s=2.0)
    # 61 bytes x 10 bits: 5.29 ms at 115385 baud (the divider's actual rate); 8x less at 921600.
    assert abs(slow["uart"] - 61 * 10 / 115384.6) < 0.2e-3
    assert fast["uart"] < slow["uart"] / 6
    assert slow["usb_bridge"] <= 16e-3 and fast["usb_bridge"] <= 1e-3
    assert abs(slow["sweep_wait"] - fast["sweep_wait"]) < 1e-4  # the rotor, not the link
    assert fast["p50_s"] < slow["p50_s"]


def test_per_pulse_waits_for_no_window_and_sends_small_frames(monkeypatch):
    monkeypatch.setattr(budget, "LATENCY_SETTINGS", ((921600, 1, "per_sweep"), (921600, 1, "per_pulse")))
    sweep, pulse = budget.latency_rows(duration_s=2.0)
    # a Crossing is 25 bytes on the wire: 250 bits at 923077 baud (DL 3, 5/8 at 72 MHz) = 0.271 ms
    assert abs(pulse["uart"] - 25 * 10 / (72e6 / 78)) < 0.05e-3
    # per pulse the "wait" is the pulse's second half (crossing → falling-edge capture): microseconds
    assert 0.0 < pulse["sweep_wait"] < 0.05e-3 and sweep["sweep_wait"] > 10e-3
    assert pulse["p50_s"] < 3e-3                     # the goal
    # the triangle's 3 sensors on 2 axes at 15 Hz: 90 poses a second against one per sweep (30)
    assert 80 < pulse["pose_rate_hz"] <= 90 and 25 < sweep["pose_rate_hz"] <= 30


def test_along_track_lag_of_a_pose_behind_the_truth():
    class World:   # moving along +x at 2 m/s
        def pose_at(self, object_id, time_ps):
            return None, np.array([2.0 * time_ps * 1e-12, 0.0, 0.0])

    class Record:
        object_id, time_s = 0, 1.0
        true_position = (2.0, 0.0, 0.0)
        position = (2.0 - 0.006, 0.001, 0.0)   # 6 mm behind (and 1 mm aside): 3 ms at 2 m/s
    assert abs(budget.along_track_lag_s([Record()], World()) - 3e-3) < 1e-9
