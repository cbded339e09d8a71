"""The world's faster paths give what the straightforward ones give, to the bit: a world of some of a
rig's objects (as the run spreads objects over processes) gives those objects' edges and crossings
exactly as the full world does, and `poses_at` (the evaluator's batched truth) is `pose_at` at each time."""
import dataclasses
import math
import tomllib
from importlib import resources

import numpy as np
import pytest

from emulator import World, WorldConfig
from emulator import trajectory_config as tc

DURATION_PS = int(10e12)  # past two chunks of 64 revolutions: later chunks are produced as the run goes


def _config(preset: str, objects: int, **room) -> WorldConfig:
    """The preset with `objects` objects spread apart, each moving differently (a Lissajous or a circle)."""
    table = tomllib.loads((resources.files("emulator") / "presets" / f"{preset}.toml").read_text())
    table["room"] = {**table.get("room", {}), **room}
    if room.get("sharing") == "free-running":   # own rates and starts, as free-running stations have
        for k, st in enumerate(table["base_stations"]):
            st["rotor_rate_hz"], st["first_sync_s"] = 15.0 + 0.04 * k, 0.001 + 0.013 * k
    template = table["objects"][0]
    table["objects"] = []
    for i in range(objects):
        centre = [-0.3 + 0.2 * i, 1.2 + 0.1 * i, 0.1 * (i % 2)]
        traj = ({"type": "lissajous", "center_m": centre, "amplitude_m": [0.1, 0.05, 0.05],
                 "frequency_hz": [0.2 + 0.03 * i, 0.13, 0.3]} if i % 2 == 0 else
                {"type": "circle", "center_m": centre, "radius_m": 0.1, "period_s": 3.0 + i})
        table["objects"].append({**template, "trajectory": traj})
    return WorldConfig.from_table(table)


def _run(world: World, steps: int = 40):
    edges, crossings = [], []
    for k in range(1, steps + 1):
        edges += world.advance(DURATION_PS * k // steps)
        crossings += world.take_crossings()
    return edges, crossings


def _crossing_key(c):
    return (c.time_ps, c.object_id, c.sensor, c.axis, c.station, c.lit,
            np.float64(c.angle_rad).tobytes(), np.asarray(c.position).tobytes())


@pytest.mark.parametrize("preset, room", [("paper", {}), ("two-stations", {}),
                                          ("two-stations", {"sharing": "free-running"})])
def test_a_world_of_some_objects_gives_their_edges_and_crossings_exactly(preset, room):
    cfg = _config(preset, 4, **room)
    full_edges, full_crossings = _run(World(cfg, 7))
    assert {e.object_id for e in full_edges} == {0, 1, 2, 3} and len(full_edges) > 4000
    assert len({c.object_id for c in full_crossings if c.time_ps > 9e12}) == 4
    for ids in ([2], [1, 3], [3, 0]):
        sub = dataclasses.replace(cfg, objects=tuple(cfg.objects[i] for i in ids))
        edges, crossings = _run(World(sub, 7, object_ids=ids))
        wanted = set(ids)
        assert edges == [e for e in full_edges if e.object_id in wanted]
        assert ([_crossing_key(c) for c in crossings]
                == [_crossing_key(c) for c in full_crossings if c.object_id in wanted])


def test_object_ids_must_be_one_distinct_non_negative_integer_per_object():
    cfg = _config("paper", 2)
    for bad in ([0], [0, 0], [-1, 2], [0, 1.5], [True, 2]):
        with pytest.raises(ValueError, match="object_ids"):
            World(cfg, 1, object_ids=bad)
    world = World(cfg, 1, object_ids=[5, 9])
    assert [o.object_id for o in world.objects] == [5, 9]
    with pytest.raises(KeyError, match="object_id 0: this world has objects \\[5, 9\\]"):
        world.pose_at(0, 0)


_Q = tuple(np.array([0.9, 0.1, -0.3, 0.2]) / math.sqrt(0.95))
TRAJECTORIES = [
    tc.Static((0.1, 2.0, 0.3)), tc.Static((0.1, 2.0, 0.3), _Q),
    tc.Circle((0, 2, 0), 0.3, 4.0), tc.Circle((0, 2, 0), 0.3, 4.0, (1, 1, 0), 0.5, _Q),
    tc.Lissajous((0, 2, 0), (0.1, 0.1, 0.05), (0.2, 0.13, 0.3)),
    tc.RandomMotion((0, 2, 0), (0.2, 0.2, 0.1), 0.5, 1.0), tc.RandomMotion((0, 2, 0), (0.2, 0.2, 0.1), 0.5, 1.0, 0.4, _Q),
    tc.Waypoints((0, 1, 2.5, 4), ((0, 2, 0), (0.1, 2, 0), (0.2, 2.1, 0), (0, 2, 0.1)), ("face-base",) * 4, True),
    tc.Waypoints((0, 1, 2.5), ((0, 2, 0), (0.1, 2, 0), (0.2, 2.1, 0)), (_Q, (1.0, 0, 0, 0), _Q), False),
]


@pytest.mark.parametrize("trajectory", TRAJECTORIES, ids=lambda t: type(t).__name__)
def test_poses_at_many_times_is_pose_at_each_time_to_the_bit(trajectory):
    base = _config("paper", 1)
    cfg = dataclasses.replace(base, objects=(dataclasses.replace(base.objects[0], trajectory=trajectory),))
    world = World(cfg, 3)
    rng = np.random.default_rng(11)
    for n in (1, 2, 7, 300):
        times = [int(t) for t in np.sort(rng.integers(0, 10**13, n))] + [0, 2**62]  # the start; far beyond 2^53 ps
        rot, p = world.poses_at(0, times)
        assert rot.shape == (n + 2, 3, 3) and p.shape == (n + 2, 3)
        for i, t in enumerate(times):
            r1, p1 = world.pose_at(0, t)
            assert rot[i].tobytes() == r1.tobytes() and p[i].tobytes() == p1.tobytes()
    rot, p = world.poses_at(0, [])
    assert rot.shape == (0, 3, 3) and p.shape == (0, 3)
