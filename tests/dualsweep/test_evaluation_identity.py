"""The evaluator's batched truth gives every PoseRecord and summary figure of the one-by-one path
(`Evaluator.score_one`, the pose's truth looked up alone, as before batching) to the bit, whenever the
records are read; and its vectorised pieces equal the scalar functions they stand for."""
import copy
import dataclasses
import math
import pickle

import numpy as np
import pytest

from dualsweep.evaluation import (FLUSH_POSES, Evaluator, PoseRecord, _norms, _quaternions, _rotation_angles,
                                  rotation_angle)
from dualsweep.rig import load_rig, with_object_count
from dualsweep.run import RigRun, RunOptions
from dualsweep.running_stats import Quantiles
from emulator.trajectory import quat_to_matrix, rotvec_to_matrix
from host.geometry import quaternion_from_rotation

WALL_CLOCK = ("realtime_factor", "host_processing_p50_s")


def _recorded_run(preset: str, objects: int, duration_s: float):
    """A run, and its evaluator's calls in order (to replay into fresh evaluators)."""
    rig = load_rig(preset=preset)
    if objects > 1:
        rig = with_object_count(rig, objects)
    run = RigRun(rig, RunOptions(duration_s=duration_s))
    calls = []
    for name in ("add_crossing_times", "add_frame_trace", "add_pose"):
        method = getattr(run.evaluator, name)
        setattr(run.evaluator, name, lambda *a, _m=method, _n=name: (calls.append((_n, a)), _m(*a))[1])
    run.run()
    return run, calls


def _replay(run, calls, pose_method: str, read_each: int = 0):
    """A fresh evaluator fed the same calls; poses through `pose_method`; every `read_each`-th record's
    truth read at once (a listener reading as the run goes), none if 0."""
    ev = Evaluator(run.world, len(run.world.objects))
    for name, args in calls:
        if name == "add_pose":
            record = getattr(ev, pose_method)(*args)
            if read_each and ev.pose_count % read_each == 0:
                assert record.position_error_m >= 0
        else:
            getattr(ev, name)(*args)
    summary = ev.summary(run.now_ps * 1e-12, 1.0, run.stats, run.devices, run.rig.seed).as_dict()
    return ev, {k: v for k, v in summary.items() if k not in WALL_CLOCK}


def _bits(record: PoseRecord) -> str:
    return repr([(f.name, getattr(record, f.name)) for f in dataclasses.fields(record)])  # repr tells -0.0 and nan


@pytest.mark.parametrize("preset, objects, duration_s", [
    ("paper", 1, 10.0),         # past the calibration's arrival (7.5 s): both calibrated and not
    ("two-stations", 1, 10.0),  # two stations' positions for the range
    ("low-latency", 1, 4.0),    # per-pulse poses: one sensor's crossing each
    ("ideal", 3, 4.0),          # several objects in one batch
])
def test_batched_truth_is_the_one_by_one_truth_to_the_bit(preset, objects, duration_s):
    run, calls = _recorded_run(preset, objects, duration_s)
    reference, ref_summary = _replay(run, calls, "score_one")
    assert reference.pose_count > FLUSH_POSES // 4 and not math.isnan(ref_summary["position_rmse_m"])
    for read_each in (0, 1, 7, 11):  # batches of 256 (vectorised), 1 and 7 (scalar), 11 (vectorised, small)
        batched, summary = _replay(run, calls, "add_pose", read_each)
        assert repr(summary) == repr(ref_summary)
        assert [_bits(r) for r in batched.records] == [_bits(r) for r in reference.records]
        assert batched.latencies.count == reference.latencies.count
        assert batched.last_error_m == reference.last_error_m


def test_a_waiting_record_reads_copies_and_pickles_whole():
    run, calls = _recorded_run("paper", 1, 3.0)
    ev = Evaluator(run.world, len(run.world.objects))
    pending = []
    for name, args in calls:
        if name == "add_pose":
            pending.append(getattr(ev, name)(*args))
        else:
            getattr(ev, name)(*args)
        if len(pending) == 3:
            break
    assert "position_error_m" not in pending[0].__dict__   # still waiting for its batch
    clone, restored = copy.copy(pending[1]), pickle.loads(pickle.dumps(pending[2]))
    assert _bits(clone) == _bits(pending[1]) and _bits(restored) == _bits(pending[2])
    assert all("_batch" not in r.__dict__ for r in pending + [clone, restored])
    assert pending[0] == copy.deepcopy(pending[0])
    with pytest.raises(AttributeError, match="no attribute 'nonsense'"):
        pending[0].nonsense


def _random_rotations(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    return quat_to_matrix(q / np.linalg.norm(q, axis=1, keepdims=True))


def test_vectorised_quaternions_are_the_host_quaternions_in_every_branch():
    rng = np.random.default_rng(2)
    axes = rng.normal(size=(3000, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    near_half_turn = rotvec_to_matrix(axes * (math.pi - rng.uniform(0, 1e-3, (3000, 1))))  # trace ~ -1: branches 1-3
    exact = np.stack([np.eye(3), np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])])
    for R in (_random_rotations(3000, 1), near_half_turn, exact):
        got = _quaternions(R)
        want = np.array([quaternion_from_rotation(r) for r in R])
        assert got.tobytes() == want.tobytes()


def test_vectorised_norms_and_angles_are_numpys_to_the_bit():
    rng = np.random.default_rng(4)
    v = rng.normal(size=(5000, 3)) * np.exp(rng.uniform(-30, 5, (5000, 1)))
    assert _norms(v).tobytes() == np.array([np.linalg.norm(x) for x in v]).tobytes()
    a, b = _random_rotations(2000, 5), _random_rotations(2000, 6)
    b[:500] = a[:500] + rng.normal(scale=1e-9, size=(500, 3, 3))  # small angles, where acos is clamped
    want = [rotation_angle(np.array(x), np.array(y)) for x, y in zip(a, b)]
    assert _rotation_angles(a, b) == want
    assert _rotation_angles(a[:1], a[:1]) == [0.0]


def test_quantiles_extend_is_adding_one_by_one_across_the_switch_to_bins():
    values = list(np.random.default_rng(8).exponential(1e-3, 300)) + [0.0, 0.0]
    one, many = Quantiles(exact_limit=100), Quantiles(exact_limit=100)
    for v in values:
        one.add(v)
    for part in (values[:60], values[60:61], values[61:250], [], values[250:]):
        many.extend(part)
    assert many.count == one.count == len(values)
    assert [many.percentile(q) for q in (0, 1, 50, 99, 100)] == [one.percentile(q) for q in (0, 1, 50, 99, 100)]
    few_one, few_many = Quantiles(), Quantiles()
    for v in values[:50]:
        few_one.add(v)
    few_many.extend(values[:50])
    assert few_many.percentile(37) == few_one.percentile(37) == float(np.percentile(values[:50], 37))
