"""Preset low-latency: the paper's world unchanged, and only the link and the stream mode differ."""
from __future__ import annotations

import dataclasses
import tomllib
from types import SimpleNamespace

import numpy as np
import pytest

from dualsweep.evaluation import Evaluator
from dualsweep.rig import load_rig, preset_text
from dualsweep.run import RigRun, RunOptions
from emulator.world import World


def test_low_latency_is_the_paper_world_with_the_fast_link():
    paper, fast = load_rig(preset="paper"), load_rig(preset="low-latency")
    paper_table, fast_table = tomllib.loads(preset_text("paper")), tomllib.loads(preset_text("low-latency"))
    world = set(paper_table) - {"board", "host"}
    assert world and {k: fast_table[k] for k in world} == {k: paper_table[k] for k in world}
    assert set(fast_table) == set(paper_table)
    changed = {f.name for f in dataclasses.fields(paper.board)
               if getattr(paper.board, f.name) != getattr(fast.board, f.name)}
    assert changed == {"baud", "usb_latency_timer_ms", "stream"}
    assert (fast.board.baud, fast.board.usb_latency_timer_ms, fast.board.stream) == (921600, 1, "per_pulse")
    # the host asks for per_pulse, and models the rotor's angle error shared by a sweep's sensors
    assert dataclasses.replace(fast.host, stream=None, angle_noise_common=0.0) == paper.host
    assert fast.host.stream == "per_pulse" and fast.host.angle_noise_common == 0.95


def test_the_low_latency_baud_is_within_the_uart_tolerance():
    # UM10375: baud = PCLK / (16 (256 DLM + DLL) (1 + DIVADDVAL / MULVAL)); DLL 3, 5/8 at 72 MHz:
    # 72e6 / (16 · 3 · 13/8) = 72e6 / 78 = 923 076.9 baud, 0.160 % above 921 600 (tolerance 2 %)
    table = tomllib.loads(preset_text("low-latency"))
    assert table["board"]["baud"] == 921600
    divider = load_rig(preset="low-latency").board.uart_divider()   # what the board's UART really gives
    assert float(divider.actual_baud) == pytest.approx(72e6 / 78, rel=1e-12)
    assert divider.error == pytest.approx(72e6 / 78 / 921600 - 1) and abs(divider.error) < 0.02


def test_a_per_crossing_pose_is_scored_from_its_own_crossing():
    """Latency of a per-pulse pose runs from the crossing of the sensor that produced it, not from the
    sweep's first crossing; a whole sweep's pose keeps the sweep's first."""
    rig = load_rig(preset="paper")
    world = World(rig.world, rig.seed)
    world.advance(int(1.0e12))
    crossings = world.take_crossings()
    evaluator = Evaluator(world, 1)
    evaluator.add_crossings(crossings)
    sweep = sorted((c for c in crossings if c.axis == 1 and 5e11 < c.time_ps < 5.5e11), key=lambda c: c.time_ps)
    assert len(sweep) == 3
    last = sweep[-1]                             # the third sensor crossed, a few ms after the first
    assert last.time_ps - sweep[0].time_ps > 0
    arrival = last.time_ps + 900_000_000         # 0.9 ms later
    estimate = SimpleNamespace(time_s=(last.time_ps + 7_000) / 1e12, position=(0.0, 1.0, 0.0), rotation=np.eye(3),
                               quaternion=(1.0, 0.0, 0.0, 0.0), ambiguous=False, flags=0, rms_residual=0.0)

    def output(sensor):
        return SimpleNamespace(estimate=estimate, object_id=0, axis=1, seq=9, seen=(False, False, True),
                               calibrated=False, station=0, stations=(0,), sensor=sensor)
    record = evaluator.add_pose(output(last.sensor), arrival, 0.0, int(round(estimate.time_s * 1e9)) * 1000)
    assert record.latency_s == pytest.approx(0.9e-3) and record.sensor == last.sensor
    assert evaluator.latencies.percentile(50) == pytest.approx(0.9e-3)   # one crossing counted, not three
    whole = evaluator.add_pose(output(None), arrival, 0.0, int(round(estimate.time_s * 1e9)) * 1000)
    assert whole.latency_s == pytest.approx((arrival - sweep[0].time_ps) * 1e-12)


def test_the_low_latency_run_is_per_crossing_and_deterministic():
    def run():
        r = RigRun(load_rig(preset="low-latency"), RunOptions(duration_s=2.0))
        summary = r.run()
        return summary, r.evaluator.records
    (a, records), (b, _) = run(), run()
    wall = {"realtime_factor", "host_processing_p50_s"}
    assert {k: v for k, v in a.as_dict().items() if k not in wall} == {k: v for k, v in b.as_dict().items() if k not in wall}
    per_crossing = [r for r in records if r.sensor is not None]
    assert len(per_crossing) > 0.9 * len(records)
    assert a.latency_p50_s < 3e-3 and a.pose_rate_hz > 80   # 3 sensors x 2 axes x 15 Hz = 90
