"""The evaluator takes the world's crossings as objects or as columns into the same state."""
import numpy as np

from dualsweep.evaluation import KEEP_PAST_PS, Evaluator
from emulator import CrossingTimes, World
from emulator.world import Crossing

from tests.helpers.world import mixed_rig


def _crossing(t, o, station, axis, sensor):
    return Crossing(t, o, sensor, axis, 0.5, np.zeros(3), True, station)


def _state(ev):
    return dict(ev._crossings), dict(ev._sensor_crossings), ev._next_prune


def test_columns_and_objects_give_the_same_lists_and_pruning():
    world = World(mixed_rig("two-stations", count=2), seed=2)
    by_objects, by_columns = Evaluator(world, 2), Evaluator(world, 2)
    rng = np.random.default_rng(3)
    t = 0
    for step in range(40):   # past KEEP_PAST_PS, so old crossings are forgotten
        n = int(rng.integers(0, 30))
        times = t + np.cumsum(rng.integers(0, 10**11, n))   # gaps < KEEP_PAST_PS / 100
        rows = [(int(tt), int(rng.integers(0, 2)), int(rng.integers(0, 2)) * 3, int(rng.integers(0, 2)),
                 int(rng.integers(0, 4))) for tt in times]
        t = int(times[-1]) if n else t + 10**11
        by_objects.add_crossings([_crossing(*r) for r in rows])
        by_columns.add_crossing_times(CrossingTimes(*(np.array(c, np.int64).reshape(-1) for c in zip(*rows)))
                                      if rows else CrossingTimes(*(np.empty(0, np.int64) for _ in range(5))))
        assert _state(by_columns) == _state(by_objects)
    assert t > 2 * KEEP_PAST_PS
    # pruned whenever the newest has moved KEEP_PAST_PS / 100 on: nothing older than that and one gap more is kept
    kept = [times for times in by_columns._crossings.values() if times]
    assert kept and min(times[0] for times in kept) >= t - KEEP_PAST_PS - 2 * (KEEP_PAST_PS // 100)
    assert all(type(v) is int for times in kept for v in times)
