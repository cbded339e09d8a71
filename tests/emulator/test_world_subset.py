"""A world of some of a rig's objects gives them exactly the edges and crossings the whole world gives them
(what `dualsweep run --workers` relies on), and refuses ids the config does not have."""
import pytest

from dualsweep.rig import load_rig, with_object_count
from emulator import World


@pytest.mark.parametrize("preset", ["paper", "two-stations"])
def test_a_subset_world_matches_the_whole_world_for_its_objects(preset):
    rig = with_object_count(load_rig(preset=preset), 5)
    whole, part = World(rig.world, rig.seed), World(rig.world, rig.seed, object_ids=[1, 3])
    edges, crossings, part_edges, part_crossings = [], [], [], []
    for until in (int(0.7e12), int(1.3e12), int(2.0e12)):   # steps of unequal length
        edges += [e for e in whole.advance(until) if e.object_id in (1, 3)]
        crossings += [c for c in whole.take_crossings() if c.object_id in (1, 3)]
        part_edges += part.advance(until)
        part_crossings += part.take_crossings()
    assert len(edges) > 1000 and {e.object_id for e in edges} == {1, 3}
    assert part_edges == edges
    assert [repr(c) for c in part_crossings] == [repr(c) for c in crossings]
    assert [o.object_id for o in part.objects] == [1, 3]
    R, p = part.pose_at(3, int(1e12))
    R_whole, p_whole = whole.pose_at(3, int(1e12))
    assert (R == R_whole).all() and (p == p_whole).all()


@pytest.mark.parametrize("ids", [[5], [-1], [0, 0]])
def test_object_ids_outside_the_config_are_refused_by_name(ids):
    rig = with_object_count(load_rig(preset="paper"), 2)
    with pytest.raises(ValueError, match=r"object_ids .*allowed distinct indices 0\.\.1"):
        World(rig.world, rig.seed, object_ids=ids)
