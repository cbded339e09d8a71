"""Several base stations: a seed gives the same edges; the listed form of one station at the identity is
the one-station form to the picosecond; a locked station keeps station 0's zeros within its residual."""
import dataclasses
import math
import tomllib
from importlib import resources

import numpy as np

from emulator import World, WorldConfig

from tests.helpers.world import preset_table


def _preset(name: str, **room) -> WorldConfig:
    table = tomllib.loads((resources.files("emulator") / "presets" / f"{name}.toml").read_text())
    table["room"] = {**table.get("room", {}), **room}
    if room.get("sharing") == "free-running":   # own rates and starts, as free-running stations have
        for k, st in enumerate(table["base_stations"]):
            st["rotor_rate_hz"], st["first_sync_s"] = 15.0 + 0.04 * k, 0.001 + 0.013 * k
    return WorldConfig.from_table(table)


def _run(cfg, seed, until=int(2.0e12)):
    world = World(cfg, seed)
    edges = [e for step in range(1, 11) for e in world.advance(until * step // 10)]
    return edges, world.take_crossings()


def _key(crossings):
    return [(c.time_ps, c.station, c.object_id, c.sensor, c.axis, c.angle_rad, tuple(c.position), c.lit)
            for c in crossings]


def test_same_seed_same_edges_in_both_sharing_modes():
    for cfg in (_preset("two-stations"), _preset("two-stations", sharing="free-running")):
        edges, crossings = _run(cfg, 3)
        again, crossings_again = _run(cfg, 3)
        other, _ = _run(cfg, 4)
        assert len(edges) > 100 and edges == again and _key(crossings) == _key(crossings_again)
        assert edges != other
        assert {c.station for c in crossings if c.lit} == {0, 1}


def test_one_listed_station_at_the_identity_is_the_one_station_form():
    old = preset_table("paper")
    new = dict(old)
    new["base_stations"] = [{**new.pop("base_station"), "position_m": [0.0, 0.0, 0.0],
                             "orientation": [1.0, 0.0, 0.0, 0.0]}]
    a, b = WorldConfig.from_table(old), WorldConfig.from_table(new)
    assert b.base_station.is_identity and len(b.base_stations) == 1
    edges_a, cross_a = _run(a, 1, int(3e12))
    edges_b, cross_b = _run(b, 1, int(3e12))
    assert edges_a == edges_b and len(edges_a) > 1000
    assert _key(cross_a) == _key(cross_b)


def test_a_locked_station_follows_station_0s_zeros_within_its_own_phase_residual():
    cfg = _preset("two-stations")
    world = World(cfg, 2)
    t0 = 1e12 / 15
    residual = cfg.station_imperfections(1).phase_residual_rad * t0 / (2 * math.pi)     # ps, std
    diff = np.concatenate([world.stations[1].timeline.chunk(c).zero[0][:-1] - world.stations[0].timeline.chunk(c).zero[0][:-1]
                           for c in range(8)])
    assert abs(diff.std() / residual - 1) < 0.1          # 512 revolutions: the std within 10 %
    assert abs(diff.mean()) < 5 * residual / math.sqrt(len(diff))
    # free running at the same nominal rate, the drift of each takes them apart by far more
    free = World(dataclasses.replace(cfg, sharing=type(cfg.sharing).FREE_RUNNING), 2)
    apart = np.concatenate([free.stations[1].timeline.chunk(c).zero[0][:-1] - free.stations[0].timeline.chunk(c).zero[0][:-1]
                            for c in range(8)])
    assert np.ptp(apart) > 20 * residual
