"""The run loop's step: 20 ms while a host may still send its board something, long once every host is
quiet, and the results the same whatever the steps' lengths."""
from __future__ import annotations

import dataclasses

import pytest

import dualsweep.run as run_module
from dualsweep.rig import load_rig, with_object_count
from dualsweep.run import QUIET_STEP_PS, STEP_PS, RigRun, RunOptions


def _run(monkeypatch, rig, seconds: float, quiet_step_ps: int, workers: int = 1):
    """The summary (wall-clock fields dropped), every record and the steps' ends of one run."""
    monkeypatch.setattr(run_module, "QUIET_STEP_PS", quiet_step_ps)
    run = RigRun(rig, RunOptions(duration_s=seconds), workers=workers)
    ends = []
    run.listeners.append(lambda records: ends.append(run.now_ps))
    try:
        summary = dataclasses.asdict(run.run())
    finally:
        run.close()
    for key in ("realtime_factor", "host_processing_p50_s"):
        summary.pop(key)
    records = [dataclasses.asdict(r) for r in run.evaluator.records]
    return summary, records, ends


@pytest.mark.parametrize("preset, objects, workers", [("paper", 1, 1), ("two-stations", 3, 1), ("paper", 4, 2)])
def test_the_results_do_not_depend_on_the_quiet_step(monkeypatch, preset, objects, workers):
    rig = load_rig(preset=preset)
    if objects > 1:
        rig = with_object_count(rig, objects)
    every_20_ms = _run(monkeypatch, rig, 4.0, STEP_PS)
    assert every_20_ms[2] == list(range(STEP_PS, 4 * 10**12 + 1, STEP_PS))
    for quiet_step_ps in (QUIET_STEP_PS, 730 * 10**9):  # 0.73 s: steps that end off the 20 ms grid
        summary, records, ends = _run(monkeypatch, rig, 4.0, quiet_step_ps, workers)
        assert len(ends) < len(every_20_ms[2]) / 5
        assert summary == every_20_ms[0]
        assert records == every_20_ms[1]   # the same poses, scored in the same order


def test_a_host_waiting_for_a_reply_keeps_the_short_step(monkeypatch):
    # The ARM image answers the GetInfo sent at t = 0 with a Nack (its UART is not on yet) and the host
    # retries half a second later: until the DeviceInfo comes the loop steps 20 ms, so the retry reaches
    # the board when it would with 20 ms steps throughout.
    pytest.importorskip("unicorn")
    rig = load_rig(preset="ideal")
    rig = dataclasses.replace(rig, board=dataclasses.replace(rig.board, firmware="arm"))
    summary, records, ends = _run(monkeypatch, rig, 1.5, QUIET_STEP_PS)
    lengths = [b - a for a, b in zip([0] + ends, ends)]
    short = lengths.index(QUIET_STEP_PS)   # the first long step
    assert set(lengths[:short]) == {STEP_PS} and ends[short - 1] > 0.5e12   # past the retry
    assert set(lengths[short:-1]) == {QUIET_STEP_PS}
    assert (summary, records) == _run(monkeypatch, rig, 1.5, STEP_PS)[:2]


def test_a_paced_run_keeps_the_short_step():
    run = RigRun(load_rig(preset="ideal"), RunOptions(duration_s=0.5, realtime=True))
    ends = []
    run.listeners.append(lambda records: ends.append(run.now_ps))
    run.run()
    assert ends == list(range(STEP_PS, 500 * 10**9 + 1, STEP_PS))
