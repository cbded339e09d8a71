"""Several base stations in the live view, without a browser: the scene's stations and their fields of
view checked by name, poses naming their station, and per sensor which stations saw it lately."""
from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from host.view import ViewServer, scene_for, scene_stations
from host.view.scene import normalise_scene
from protocol.constellation import Constellation

QUAD = Constellation.load("quad")
TWO_STATIONS = [{"id": 0, "position": [-1.0, -1.0, 1.0]},
                {"id": 1, "position": [1.0, 2.0, 1.0], "quaternion": [0, 0, 0, 1]}]


@pytest.fixture
def server():
    srv = ViewServer(port=0).start()
    yield srv
    srv.stop()


def pose(oid, t, station=None, seen=(True,) * 4, stations=None, position=(0.0, 0.5, 1.0)):
    out = {"id": oid, "time_s": t, "position": list(position), "quaternion": [1, 0, 0, 0], "seen": list(seen)}
    if station is not None:
        out["station"] = station
    if stations is not None:
        out["stations"] = stations
    return out


def latest(server, oid):
    return next(o for o in server.snapshot()["objects"] if o["id"] == oid)


def test_stations_are_served_with_their_field_of_view():
    scene = normalise_scene(scene_for({0: QUAD}, base_stations=[
        {"id": 2, "name": "corner", "position": (1, 2, 3), "quaternion": (0, 0, 0, 2),
         "fan_half_angle_rad": math.radians(45), "reach_m": 2},
        {"id": 0}]))
    corner, plain = scene["base_stations"]
    assert corner == {"id": 2, "name": "corner", "position": [1.0, 2.0, 3.0], "quaternion": [0.0, 0.0, 0.0, 1.0],
                      "fan_half_angle_rad": pytest.approx(math.pi / 4), "reach_m": 2.0}
    assert plain["name"] == "base station 0" and plain["fan_half_angle_rad"] == pytest.approx(math.pi / 3)
    assert plain["position"] == [0.0, 0.0, 0.0] and plain["quaternion"] == [1.0, 0.0, 0.0, 0.0]
    # A fan of a full right angle either side is the widest there is; an empty list shows no station.
    wide = normalise_scene({"objects": [], "base_stations": [{"id": 0, "fan_half_angle_rad": math.pi / 2}]})
    assert wide["base_stations"][0]["fan_half_angle_rad"] == math.pi / 2
    assert normalise_scene({"objects": [], "base_stations": []})["base_stations"] == []


@pytest.mark.parametrize("stations, message", [
    ({"id": 0}, r"scene.base_stations = \{'id': 0\}: must be a list of base stations"),
    ([{"id": 0, "fov": 1}], r"scene.base_stations\[0\]: unknown key\(s\) \['fov'\].*allowed: fan_half_angle_rad, "
                            r"id, name, position, quaternion, reach_m"),
    ([{"position": [0, 0, 0]}], r"scene.base_stations\[0\]: .*missing key\(s\) \['id'\]"),
    ([{"id": 0}, {"id": 0}], r"scene.base_stations\[1\].id = 0: used twice; base station ids must be unique"),
    ([{"id": -1}], r"scene.base_stations\[0\].id = -1: must be an integer >= 0"),
    ([{"id": 0}, {"id": 1, "quaternion": [0, 0, 0, 0]}], r"scene.base_stations\[1\].quaternion .* must not be zero"),
    ([{"id": 0, "position": [0, 1]}], r"scene.base_stations\[0\].position .* must be 3 finite numbers"),
    ([{"id": 0, "fan_half_angle_rad": 0}], r"fan_half_angle_rad = 0: must be a number of radians in \(0, pi/2\]"),
    ([{"id": 0, "fan_half_angle_rad": 1.6}], r"fan_half_angle_rad = 1.6: must be a number of radians in \(0, pi/2\]"),
    ([{"id": 0, "fan_half_angle_rad": math.nan}], r"fan_half_angle_rad = nan: must be"),
    ([{"id": 0, "fan_half_angle_rad": "60"}], r"fan_half_angle_rad = '60': must be"),
    ([{"id": 0, "fan_half_angle_rad": True}], r"fan_half_angle_rad = True: must be"),
    ([{"id": 0, "reach_m": 0}], r"scene.base_stations\[0\].reach_m = 0: must be a number of metres in \(0, 1000\]"),
    ([{"id": 0, "reach_m": math.inf}], r"reach_m = inf: must be a number of metres"),
])
def test_bad_stations_are_refused_by_name(server, stations, message):
    with pytest.raises(ValueError, match=message):
        server.set_scene(scene_for({0: QUAD}, base_stations=stations))


@pytest.mark.parametrize("bad, message", [
    (pose(0, 1.0, station=2), r"pose.station = 2: not a base station of the scene; scene base station ids: 0, 1"),
    (pose(0, 1.0, station=-1), r"pose.station = -1: must be an integer >= 0"),
    (pose(0, 1.0, station=True), r"pose.station = True: must be an integer >= 0"),
    (pose(0, 1.0, station=0, stations=[0, 5]), r"pose.stations\[1\] = 5: not a base station of the scene"),
    (pose(0, 1.0, station=0, stations="01"), r"pose.stations = '01': must be a list of base station ids"),
    (pose(0, 1.0, station=0, stations=1), r"pose.stations = 1: must be a list of base station ids"),
])
def test_bad_station_fields_are_refused_by_name_and_change_nothing(server, bad, message):
    server.set_scene(scene_for({0: QUAD}, base_stations=TWO_STATIONS))
    with pytest.raises(ValueError, match=message):
        server.publish([pose(0, 0.5, station=0), bad])
    assert server.snapshot()["objects"] == []


def test_without_station_fields_a_pose_is_served_as_before(server):
    server.set_scene(scene_for({0: QUAD}))
    server.publish([pose(0, 1.0)])
    obj = latest(server, 0)
    assert obj["station"] is None and obj["stations"] is None
    assert obj["seen_by"] == [[], [], [], []]      # no station named: no sensor is said to be seen by one


def test_stations_used_are_served_ascending_once_each(server):
    server.set_scene(scene_for({0: QUAD}, base_stations=TWO_STATIONS))
    server.publish([pose(0, 1.0, station=1, stations=(1, 0, 1))])
    obj = latest(server, 0)
    assert obj["station"] == 1 and obj["stations"] == [0, 1]
    server.publish([pose(0, 1.1, station=0, stations=[])])
    assert latest(server, 0)["stations"] == []


def test_seen_by_accumulates_per_sensor_per_station_over_the_window(server):
    """Each pose carries one station's sweep; the latest pose's seen_by says, per sensor, which stations
    saw it within 0.5 s of that pose's time, whatever the browser received in between."""
    server.set_scene(scene_for({0: QUAD, 1: QUAD}, base_stations=TWO_STATIONS))
    # Times exact in binary so the window's inclusive edge is tested exactly.
    server.publish([pose(0, 1.0, 0, (True, True, False, False))])
    server.publish([pose(0, 1.25, 1, (False, True, True, False))])
    assert latest(server, 0)["seen_by"] == [[0], [0, 1], [1], []]
    # Object 1 is another board: its sensors' stations are its own.
    server.publish([pose(1, 1.25, 1, (False, False, False, True))])
    assert latest(server, 1)["seen_by"] == [[], [], [], [1]]
    assert latest(server, 0)["seen_by"] == [[0], [0, 1], [1], []]
    # 1.5 s: station 0's sweep at 1.0 is exactly 0.5 s old, still in; it saw nothing new.
    server.publish([pose(0, 1.5, 0, (False, False, False, False))])
    assert latest(server, 0)["seen_by"] == [[0], [0, 1], [1], []]
    # 1.625 s: 1.0 is out; station 1's 1.25 is in. A pose naming no station adds nothing.
    server.publish([pose(0, 1.625, None, (True, True, True, True))])
    assert latest(server, 0)["seen_by"] == [[], [1], [1], []]
    # 1.75 s: station 0 sees sensor 3; station 1's 1.25 is exactly 0.5 s old, still in.
    server.publish([pose(0, 1.75, 0, (False, False, False, True))])
    assert latest(server, 0)["seen_by"] == [[], [1], [1], [0]]
    # 2.5 s, nothing seen: everything older than 2.0 s is forgotten.
    server.publish([pose(0, 2.5, 1, (False,) * 4)])
    assert latest(server, 0)["seen_by"] == [[], [], [], []]


def test_a_clock_that_restarts_forgets_what_was_seen_later(server):
    server.set_scene(scene_for({0: QUAD}, base_stations=TWO_STATIONS))
    server.publish([pose(0, 5.0, 0, (True, True, True, True)), pose(0, 5.1, 1, (True, False, False, False))])
    assert latest(server, 0)["seen_by"] == [[0, 1], [0], [0], [0]]
    server.publish([pose(0, 0.2, 1, (False, True, False, False))])   # the board restarted: time 0.2 s
    assert latest(server, 0)["seen_by"] == [[], [1], [], []]


def test_a_window_of_zero_keeps_only_the_latest_sweep():
    srv = ViewServer(port=0, seen_window_s=0.0)
    srv.set_scene(scene_for({0: QUAD}, base_stations=TWO_STATIONS))
    srv.publish([pose(0, 1.0, 0, (True,) * 4), pose(0, 1.01, 1, (False, True, False, False))])
    assert latest(srv, 0)["seen_by"] == [[], [1], [], []]
    with pytest.raises(ValueError, match=r"seen_window_s -1: must be a number of seconds >= 0"):
        ViewServer(seen_window_s=-1)


def test_a_new_scene_forgets_what_the_stations_saw(server):
    server.set_scene(scene_for({0: QUAD}, base_stations=TWO_STATIONS))
    server.publish([pose(0, 1.0, 0, (True,) * 4)])
    server.set_scene(scene_for({0: QUAD}, base_stations=TWO_STATIONS))
    server.publish([pose(0, 1.1, 1, (False, True, False, False))])
    assert latest(server, 0)["seen_by"] == [[], [1], [], []]


@dataclass
class SurveyedStation:      # what [[host.stations]] gives the host: id, position_m, orientation
    id: int
    position_m: tuple
    orientation: tuple


def test_scene_stations_from_the_hosts_surveyed_poses():
    c = math.sqrt(0.5)
    surveyed = [SurveyedStation(0, (-2.4, -2.4, 2.5), (c, 0.0, 0.0, c)),
                SurveyedStation(3, (2.4, 2.4, 2.5), (0.0, 0.0, 0.0, 1.0))]
    bases = normalise_scene(scene_for({0: QUAD}, base_stations=scene_stations(surveyed)))["base_stations"]
    assert [(b["id"], b["position"], b["name"]) for b in bases] == [
        (0, [-2.4, -2.4, 2.5], "base station 0"), (3, [2.4, 2.4, 2.5], "base station 3")]
    assert bases[0]["quaternion"] == pytest.approx([c, 0, 0, c], abs=1e-6)
    assert bases[1]["quaternion"] == [0.0, 0.0, 0.0, 1.0]
    # The same as TOML tables (a stations file read as dicts), with another fan.
    tables = [{"id": 1, "position_m": [0, 0, 2], "orientation": [1, 0, 0, 0]}]
    [table] = normalise_scene(scene_for({}, base_stations=scene_stations(tables, fan_half_angle_rad=0.5)))[
        "base_stations"]
    assert table["id"] == 1 and table["position"] == [0.0, 0.0, 2.0] and table["fan_half_angle_rad"] == 0.5
    # No surveyed stations: the host's room is station 0's frame, so one station at the identity.
    for none in (None, [], ()):
        [only] = normalise_scene(scene_for({}, base_stations=scene_stations(none)))["base_stations"]
        assert (only["id"], only["position"], only["quaternion"]) == (0, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"stations\[0\]: missing orientation; each station needs id, position_m"):
        scene_stations([{"id": 0, "position_m": [0, 0, 0]}])
