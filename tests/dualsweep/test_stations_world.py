"""Several base stations through `dualsweep run`: the presets load, the host fragment is the rig's own
poses, the volume is covered, and the evaluation scores a pose against its own station's truth."""
from __future__ import annotations

import dataclasses
import math
import tomllib
from types import SimpleNamespace

import numpy as np
import pytest

from dualsweep.evaluation import Evaluator
from dualsweep.rig import load_rig, preset_names, preset_text
from dualsweep.run import RigRun, RunOptions
from emulator import World
from emulator.config import ObjectConfig
from emulator.coverage import room_grid, station_sees
from emulator.station_pose import quaternion_to_matrix
from emulator.trajectory_config import Static
from protocol.constellation import Constellation


@pytest.mark.parametrize("name, n", [("two-stations", 2), ("four-stations", 4)])
def test_presets_hang_the_stations_in_the_corners_looking_at_the_centre(name, n):
    assert name in preset_names()
    rig = load_rig(preset=name)
    stations = rig.world.base_stations
    assert [s.station_id for s in stations] == list(range(n)) and rig.world.sharing.value == "time-division"
    for s in stations:
        x, y, z = s.position_m
        assert abs(x) == abs(y) == 2.4 and z == 2.5            # a corner of the 5 x 5 m room, 2.5 m up
        forward = s.rotation @ [0.0, 1.0, 0.0]
        to_centre = np.array([0.0, 0.0, 1.0]) - s.position_m
        assert np.allclose(forward, to_centre / np.linalg.norm(to_centre), atol=1e-12)
        assert (s.rotation @ [1.0, 0.0, 0.0])[2] == pytest.approx(0.0, abs=1e-12)   # no roll: x stays level
    assert len({s.position_m for s in stations}) == n
    # The host fragment: a perfect survey, the rig's own poses
    host = tomllib.loads(preset_text(name))["host"]["stations"]
    assert [h["id"] for h in host] == list(range(n))
    for h, s in zip(host, stations):
        assert tuple(h["position_m"]) == s.position_m
        assert np.allclose(quaternion_to_matrix(h["orientation"]), s.rotation, atol=1e-11)


def test_the_presets_cover_the_room_with_two_stations_or_more():
    for name, at_least_two in (("two-stations", 0.5), ("four-stations", 0.75)):
        cfg = load_rig(preset=name).world
        points = room_grid((5.0, 5.0, 2.0), 0.2)
        seen = station_sees(cfg, points, np.broadcast_to([0.0, 0.0, 1.0], points.shape)).sum(1)
        assert np.mean(seen >= 1) > 0.85 and np.mean(seen >= 2) > at_least_two
        middle = room_grid((3.0, 3.0, 0.8), 0.2, 0.6)   # where the preset's object moves
        seen = station_sees(cfg, middle, np.broadcast_to([0.0, 0.0, 1.0], middle.shape)).sum(1)
        assert np.mean(seen >= 2) > 0.85


def test_coverage_agrees_with_the_light_the_world_makes():
    """station_sees against the world's own crossings and syncs for up-facing sensors on a coarse grid."""
    cfg = load_rig(preset="two-stations").world
    points = room_grid((5.0, 5.0, 2.0), 0.5)
    expected = station_sees(cfg, points, np.broadcast_to([0.0, 0.0, 1.0], points.shape))
    quiet = dataclasses.replace(cfg.imperfections, drop_probability=0.0, sync_drop_probability=0.0,
                                reflection_probability=0.0)
    obj = ObjectConfig(Constellation("grid", points, np.tile([0.0, 0.0, 1.0], (len(points), 1))),
                       Static((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)))
    world = World(dataclasses.replace(cfg, imperfections=quiet, objects=(obj,)), seed=1)
    world.advance(int(0.001e12 + 4 / 15 * 1e12))
    lit = np.zeros_like(expected)
    axes = {}
    for c in world.take_crossings():
        if c.lit:
            axes.setdefault((c.sensor, c.station), set()).add(c.axis)
    for (s, k), a in axes.items():
        lit[s, k] = a == {0, 1}
    # the world's lit fans (the amplitude the front end needs aside) include every point coverage accepts
    assert not np.any(expected & ~lit)
    assert expected.sum() > 0.4 * expected.size


def test_two_stations_run_end_to_end():
    run = RigRun(load_rig(preset="two-stations"), RunOptions(duration_s=3.0))
    summary = run.run()
    assert summary.frames_ok > 20 and summary.frames_bad == 0 and summary.poses > 0


def test_a_pose_is_scored_against_its_own_stations_crossings():
    rig = load_rig(preset="two-stations")
    world = World(rig.world, rig.seed)
    world.advance(int(1.0e12))
    crossings = world.take_crossings()
    evaluator = Evaluator(world, 1)
    evaluator.add_crossings(crossings)
    target = next(c for c in crossings if c.station == 1 and c.axis == 0 and c.time_ps > 5e11)
    window = world.rotor_period_ps // 8
    mine = [c.time_ps for c in crossings if c.station == 1 and c.axis == 0 and abs(c.time_ps - target.time_ps) <= window]
    others = [c.time_ps for c in crossings if c.station == 0 and c.axis == 0 and abs(c.time_ps - target.time_ps) <= window]
    assert not others                       # time division: station 0 is dark in station 1's turn
    arrival = target.time_ps + 30_000_000_000
    # board ticks of 1 ns: the pose's instant is tick_to_ps(round(time_s * 1e9))
    estimate = SimpleNamespace(time_s=target.time_ps / 1000 / 1e9, position=(0.0, 0.0, 1.0), rotation=np.eye(3),
                               quaternion=(1.0, 0.0, 0.0, 0.0), ambiguous=False, flags=0, rms_residual=0.0)
    output = SimpleNamespace(estimate=estimate, object_id=0, axis=0, seq=7, seen=(True, True, True),
                             calibrated=False, station=1, stations=(0, 1))
    record = evaluator.add_pose(output, arrival, 0.0, int(round(estimate.time_s * 1e9)) * 1000)
    assert record.latency_s == pytest.approx((arrival - min(mine)) * 1e-12)
    R_true, p_true = world.pose_at(0, target.time_ps // 1000 * 1000)
    assert record.range_m == pytest.approx(math.dist(p_true, rig.world.base_stations[1].position_m))
    assert (record.station, record.stations) == (1, (0, 1))
