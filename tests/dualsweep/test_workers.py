"""`dualsweep run --workers N`: objects spread over processes give the same poses and summary as one
process (the one-process run is the reference: a separate code path, every object in one world), and
a worker's failure reaches the caller as itself."""
import dataclasses
import json
import subprocess
import sys

import pytest

from dualsweep.rig import load_rig, with_object_count
from dualsweep.run import RigRun, RunOptions
from dualsweep.workers import split


@pytest.mark.parametrize("count, workers, sizes", [
    (10, 3, [4, 3, 3]),   # the first runs take the remainder
    (2, 5, [1, 1]),       # never more workers than objects, none empty
    (1, 1, [1]),
    (7, 7, [1] * 7),
])
def test_split_gives_contiguous_runs_covering_every_object(count, workers, sizes):
    runs = split(count, workers)
    assert [len(r) for r in runs] == sizes
    assert [i for r in runs for i in r] == list(range(count))


def _records(preset: str, objects: int, workers: int, seconds: float):
    rig = with_object_count(load_rig(preset=preset), objects)
    run = RigRun(rig, RunOptions(duration_s=seconds), workers=workers)
    try:
        summary = run.run()
    finally:
        run.close()
    return run.evaluator.records, dataclasses.replace(summary, realtime_factor=0.0, host_processing_p50_s=0.0)


@pytest.mark.parametrize("preset", ["paper", "two-stations", "low-latency"])
def test_workers_give_the_same_poses_and_summary_as_one_process(preset):
    one, one_summary = _records(preset, 5, 1, 2.0)
    many, many_summary = _records(preset, 5, 3, 2.0)
    assert len(one) > 50
    assert {r.object_id for r in one} == set(range(5))
    # every scored pose in the same order, and the summary, to the bit (repr: NaN fields equal as text)
    assert [repr(r) for r in many] == [repr(r) for r in one]
    assert json.dumps(many_summary.as_dict(), sort_keys=True) == json.dumps(one_summary.as_dict(), sort_keys=True)


def test_a_worker_failure_is_raised_as_itself():
    rig = with_object_count(load_rig(preset="paper"), 2)
    rig = dataclasses.replace(rig, board=dataclasses.replace(rig.board, firmware=__file__))  # not an ELF image
    from firmware_model.arm import ImageError
    with pytest.raises(ImageError) as info:
        RigRun(rig, RunOptions(duration_s=0.1), workers=2)
    assert any("worker process" in note for note in getattr(info.value, "__notes__", []))


def test_pty_with_workers_is_refused_by_name():
    proc = subprocess.run([sys.executable, "-m", "dualsweep", "run", "--pty", "--workers", "2", "--objects", "2"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "--pty" in proc.stderr and "--workers 1" in proc.stderr
