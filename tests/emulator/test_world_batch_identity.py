"""The world's batched paths give what one object, one sensor and one step at a time give, to the bit.

The world computes every object's light in one batch, every sensor's front end in one pass and hands
edges out from sorted blocks; none of that may change a single edge or crossing. Two independent
references: a world of one object (a batch of one: no neighbours to share arrays with) for every
object of a mixed rig, and the same world stepped in a very different way (tiny, huge, irregular steps,
steps ending exactly on an edge, edges taken as columns or as objects)."""
import dataclasses

import numpy as np
import pytest

from emulator import Edge, World
from tests.helpers.world import advance_all, crossing_key, mixed_rig

END_PS = int(12e12)  # past the first chunks of 64 revolutions (4.3 s each at 15 Hz): later ones are made as it runs


def _every_20_ms(end_ps=END_PS):
    return range(20_000_000_000, end_ps + 1, 20_000_000_000)


RIGS = [("paper", {}), ("two-stations", {}), ("two-stations", {"sharing": "free-running"})]


@pytest.mark.parametrize("preset, room", RIGS)
def test_each_object_alone_gives_what_it_gives_in_the_batch(preset, room):
    cfg = mixed_rig(preset, **room)
    edges, crossings = advance_all(World(cfg, 5), _every_20_ms())
    lit = [c for c in crossings if c.lit]
    assert {e.object_id for e in edges} == {0, 1, 2, 3}
    assert 0 < len(lit) < len(crossings)  # some light is shaded: the occluders and the body take part
    for k in range(4):
        alone = dataclasses.replace(cfg, objects=(cfg.objects[k],))
        e1, c1 = advance_all(World(alone, 5, object_ids=[k]), _every_20_ms())
        assert len(e1) > 100
        assert e1 == [e for e in edges if e.object_id == k]
        assert [crossing_key(c) for c in c1] == [crossing_key(c) for c in crossings if c.object_id == k]


@pytest.mark.parametrize("preset, room", RIGS)
def test_edges_and_crossings_do_not_depend_on_how_the_world_is_stepped(preset, room):
    cfg = mixed_rig(preset, **room)
    ref_edges, ref_crossings = advance_all(World(cfg, 9), _every_20_ms())
    assert ref_edges == sorted(ref_edges, key=lambda e: (e.time_ps, e.object_id, e.sensor))
    assert all(isinstance(e, Edge) and type(e.time_ps) is int and type(e.rising) is bool for e in ref_edges)

    # One huge step.
    edges, crossings = advance_all(World(cfg, 9), [END_PS])
    assert edges == ref_edges and [crossing_key(c) for c in crossings] == [crossing_key(c) for c in ref_crossings]

    # Irregular steps: 1 ps to 2 s, some ending exactly on an edge (which then belongs to the next
    # step) or one past it, and no-op steps; edges as Edge objects or as columns, turn about.
    rng = np.random.default_rng(4)
    ends, t = [], 0
    times = [e.time_ps for e in ref_edges]
    while t < END_PS:
        pick = rng.integers(5)
        if pick == 0:
            t = t + int(rng.integers(1, 2_000_000_000_000))
        elif pick == 1:
            t = t + 1
        elif pick == 2:
            later = [x for x in times[:: 37] if x > t]
            t = later[0] + int(rng.integers(2)) if later else END_PS
        else:
            t = t + int(rng.integers(1, 50_000_000_000))
        t = min(t, END_PS)
        ends.append(t)
        if rng.integers(4) == 0:
            ends.append(t)  # the same time again: nothing new
    world = World(cfg, 9)
    edges, crossings, before = [], [], 0
    for i, until in enumerate(ends):
        if i % 2:
            cols = world.advance_columns(until)
            step = [Edge(int(a), int(b), int(c), bool(d))
                    for a, b, c, d in zip(cols.time_ps, cols.object_id, cols.sensor, cols.rising)]
        else:
            step = world.advance(until)
        assert all(before <= e.time_ps < until for e in step)
        edges += step
        crossings += world.take_crossings()
        before = until
    assert edges == ref_edges
    assert [crossing_key(c) for c in crossings] == [crossing_key(c) for c in ref_crossings]


def test_a_short_run_is_the_start_of_a_long_one():
    """Light is produced no earlier than needed; what a short run hands out is what a long run hands out
    up to then (the light near a chunk's start, produced just before it, is not cut short)."""
    cfg = mixed_rig("paper")
    long_edges, long_crossings = advance_all(World(cfg, 2), _every_20_ms())
    for end in (4_290_000_000_000, 4_330_000_000_000, 8_600_000_000_000):   # around the second and third chunks' starts
        edges, crossings = advance_all(World(cfg, 2), list(_every_20_ms(end)) + [end])
        assert edges == [e for e in long_edges if e.time_ps < end]
        assert [crossing_key(c) for c in crossings] == [crossing_key(c) for c in long_crossings if c.time_ps < end]


def test_time_only_moves_forward():
    world = World(mixed_rig("paper"), 1)
    world.advance(10**12)
    with pytest.raises(ValueError, match="time only moves forward"):
        world.advance(10**12 - 1)
    assert world.advance(10**12) == [] and len(world.advance_columns(10**12).time_ps) == 0


def test_a_world_of_no_objects_runs_and_gives_nothing():
    cfg = dataclasses.replace(mixed_rig("two-stations"), objects=())
    world = World(cfg, 1)
    assert world.advance(END_PS) == [] and world.take_crossings() == []
    assert len(world.advance_columns(2 * END_PS).time_ps) == 0
