"""Producers that make batches of chunks give, to the bit, what producers making one chunk at a time give.

A batch puts consecutive chunks' revolutions row after row so one numpy call covers many of them; each
row keeps its own chunk's origin, draws and solver stopping rule, and the crossings are handed over in
the order chunk-at-a-time producers add them. The reference is the same world with batches of one chunk
(the producers' original way), for rigs of several objects (batches with objects side by side), time
division (a locked station's timeline kept for a whole batch) and long enough runs for the largest
batches. Emulated durations are chosen so that batches of 1, 2, 4 and 8 chunks all occur."""
import dataclasses
import pickle
import tomllib
from importlib import resources

import pytest

import emulator.world as world_module
from emulator import World, WorldConfig
from tests.helpers.world import advance_all, crossing_key, mixed_rig

CHUNK_S = 64 / 15.0                  # a chunk of 64 revolutions at 15 Hz
END_PS = int((7 * CHUNK_S + 3) * 1e12)    # into the fourth batch: chunks 0, 1-2, 3-6, 7-14


def _world(cfg: WorldConfig, seed: int, sensor_revs: int, monkeypatch) -> World:
    monkeypatch.setattr(world_module, "BATCH_SENSOR_REVS", sensor_revs)
    return World(cfg, seed)


@pytest.mark.parametrize("preset", ["paper", "two-stations"])
def test_batches_of_chunks_give_the_edges_and_crossings_of_one_chunk_at_a_time(preset, monkeypatch):
    cfg = mixed_rig(preset, count=3)
    one = _world(cfg, 3, 1, monkeypatch)
    assert one._batch_max == 1
    steps = list(range(500_000_000_000, END_PS, 500_000_000_000)) + [END_PS]
    ref_edges, ref_crossings = advance_all(one, steps)
    assert {e.object_id for e in ref_edges} == {0, 1, 2}
    assert {c.station for c in ref_crossings} == set(range(len(cfg.base_stations)))
    assert any(not c.lit for c in ref_crossings) and ref_crossings[-1].time_ps > END_PS - 2e12

    batched = _world(cfg, 3, 10**6, monkeypatch)
    assert batched._batch_max >= 8 and [batched._batch_size(c) for c in (0, 1, 3, 7)] == [1, 2, 4, 8]
    # stepped differently too: 20 ms steps, then one step over several batches
    edges, crossings = advance_all(batched, list(range(20_000_000_000, 6 * 10**12, 20_000_000_000)) + [END_PS])
    assert edges == ref_edges
    assert [crossing_key(c) for c in crossings] == [crossing_key(c) for c in ref_crossings]


def test_free_running_stations_make_one_chunk_at_a_time(monkeypatch):
    """A free-running station's chunks interleave with station 0's one by one: no batches then, and the
    world gives what it gives with batches asked for (there are none)."""
    table = tomllib.loads((resources.files("emulator") / "presets" / "two-stations.toml").read_text())
    table["room"] = {**table.get("room", {}), "sharing": "free-running"}
    for k, st in enumerate(table["base_stations"]):
        st["rotor_rate_hz"], st["first_sync_s"] = 15.0 + 0.04 * k, 0.001 + 0.013 * k
    cfg = WorldConfig.from_table(table)
    world = _world(cfg, 4, 10**6, monkeypatch)
    assert world._batch_max == 1
    edges, crossings = advance_all(world, [10**13])
    assert {c.station for c in crossings} == {0, 1} and len(edges) > 1000


def test_a_short_run_makes_little_light_ahead(monkeypatch):
    """Batches grow from one chunk: a run of a few seconds computes the first two chunks, as before."""
    world = _world(mixed_rig("paper", count=3), 1, 10**6, monkeypatch)
    world.advance(int(3e12))
    # chunks 0 and 1 (the next production time is chunk 1's origin) and the draws chunk 1 needs: as one
    # chunk at a time; a first batch of 8 chunks would have drawn 9
    assert world.timeline._next_raw == 3


def test_no_objects_with_batches_give_nothing(monkeypatch):
    cfg = dataclasses.replace(mixed_rig("two-stations", count=3), objects=())
    world = _world(cfg, 1, 10**6, monkeypatch)
    assert world.advance(END_PS) == [] and world.take_crossings() == []


def test_crossings_stay_frozen_dataclasses_that_travel_between_processes():
    world = World(mixed_rig("paper", count=3), 2)
    world.advance(int(2e12))
    crossings = world.take_crossings()
    assert len(crossings) > 100
    c = crossings[0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.lit = False
    back = pickle.loads(pickle.dumps(crossings))
    assert [crossing_key(b) for b in back] == [crossing_key(x) for x in crossings]
    moved = dataclasses.replace(c, station=3)
    assert moved.station == 3 and moved.time_ps == c.time_ps and c.station == 0
    assert [f.name for f in dataclasses.fields(c)] == ["time_ps", "object_id", "sensor", "axis", "angle_rad",
                                                        "position", "lit", "station"]
