"""World.take_crossing_times names the same crossings, in the same order, as take_crossings' objects."""
import numpy as np

from emulator import World

from tests.helpers.world import mixed_rig

NAMES = ("time_ps", "object_id", "station", "axis", "sensor")
STEP_PS = 37 * 10**9   # not a divisor of a revolution: steps end anywhere in a sweep


def _names(crossings) -> list[tuple]:
    return [tuple(getattr(c, k) for k in NAMES) for c in crossings]


def _rows(columns) -> list[tuple]:
    assert all(getattr(columns, k).dtype == np.int64 for k in NAMES)
    return list(zip(*(getattr(columns, k).tolist() for k in NAMES)))


def test_columns_name_the_crossings_the_objects_do_step_by_step():
    config = mixed_rig("two-stations")
    a, b = World(config, seed=5), World(config, seed=5)
    total, kinds = 0, set()
    for k in range(1, 60):
        a.advance(k * STEP_PS)
        b.advance(k * STEP_PS)
        want = _names(a.take_crossings())
        assert _rows(b.take_crossing_times()) == want
        total += len(want)
        kinds |= {(station, axis) for _, _, station, axis, _ in want}
    # 2.18 s at 15 Hz is 32.7 revolutions; the two stations take turns (time division), each turn both rotors
    # cross every sensor in view (3 + 4 + 4 + 3 of them): at most 33 x 2 x 14 = 924, a few out of view
    assert 800 < total <= 924
    assert kinds == {(0, 0), (0, 1), (1, 0), (1, 1)}


def test_crossings_looked_at_but_not_taken_come_first():
    config = mixed_rig("ideal", count=2)
    a, b = World(config, seed=1), World(config, seed=1)
    a.advance(10**12)
    b.advance(10**12)
    peeked = b.crossings           # collects them as objects, takes nothing
    assert peeked and _names(peeked) == _names(a.crossings)
    a.advance(2 * 10**12)
    b.advance(2 * 10**12)
    assert _rows(b.take_crossing_times()) == _names(a.take_crossings())
    assert b.crossings == []       # taken: none are handed out twice
    empty = b.take_crossing_times()
    assert all(len(getattr(empty, k)) == 0 for k in NAMES)
