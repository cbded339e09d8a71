"""[[base_stations]] and [room]: poses read by hand, the one-station form kept, bad input named."""
import copy
import dataclasses
import math

import numpy as np
import pytest

from emulator import WorldConfig
from emulator import trajectory as tr
from emulator.config import Sharing
from emulator.trajectory_config import read_trajectory
from protocol.config_reader import ConfigError, Reader

from tests.helpers.world import preset_table


def _table(stations, sharing=None):
    table = preset_table("ideal")
    del table["base_station"]
    table["base_stations"] = stations
    if sharing is not None:
        table["room"] = {"sharing": sharing}
    return table


def _error(table) -> str:
    with pytest.raises(ConfigError) as info:
        WorldConfig.from_table(table)
    return str(info.value)


def test_one_station_form_is_one_station_at_the_identity():
    cfg = WorldConfig.from_table(preset_table("paper"))
    assert cfg.base_stations == (cfg.base_station,)
    assert cfg.base_station.position_m == (0.0, 0.0, 0.0) and cfg.base_station.orientation == (1.0, 0.0, 0.0, 0.0)
    assert cfg.base_station.is_identity and np.array_equal(cfg.base_station.rotation, np.eye(3))
    assert cfg.sharing is Sharing.TIME_DIVISION and cfg.rotor_rate_hz == 15.0
    assert cfg.station_imperfections(0) is cfg.imperfections


def test_look_at_gives_the_rotation_worked_out_by_hand():
    # From (0, 0, 1) looking at (5, 0, 1): station +y is room +x, +z stays room +z, so x = y cross z =
    # room -y: a turn of -90 degrees about z, quaternion (cos 45, 0, 0, -sin 45).
    # From (-2, -2, 2.5) at (0, 0, 0.5): +y = (1, 1, -1)/sqrt 3, +z = (1, 1, 2)/sqrt 6 (room z less its
    # +y part), x = y cross z = (1, -1, 0)/sqrt 2.
    cfg = WorldConfig.from_table(_table([
        {"station_id": 0, "position_m": [0.0, 0.0, 1.0], "look_at_m": [5.0, 0.0, 1.0]},
        {"station_id": 3, "position_m": [-2.0, -2.0, 2.5], "look_at_m": [0.0, 0.0, 0.5]}]))
    a, b = cfg.base_stations
    s = math.sqrt(0.5)
    assert a.orientation == pytest.approx((s, 0.0, 0.0, -s), abs=1e-15)
    assert np.allclose(a.rotation, [[0, 1, 0], [-1, 0, 0], [0, 0, 1]], atol=1e-15)
    expected = np.stack([np.array([1, -1, 0]) / math.sqrt(2), np.array([1, 1, -1]) / math.sqrt(3),
                         np.array([1, 1, 2]) / math.sqrt(6)], -1)
    assert np.allclose(b.rotation, expected, atol=1e-14)
    assert b.station_id == 3 and b.position_m == (-2.0, -2.0, 2.5)
    assert cfg.base_station is a and cfg.rotor_rate_hz == 15.0


def test_orientation_quaternion_is_normalised_and_sign_fixed():
    cfg = WorldConfig.from_table(_table([{"position_m": [0, 0, 0], "orientation": [-0.70711, 0.0, 0.0, -0.70711]}]))
    q = cfg.base_station.orientation
    assert q == pytest.approx((math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)), abs=1e-12) and q[0] > 0
    assert cfg.base_station.station_id == 0  # the slot when not given


def test_locked_stations_take_station_0s_rate_and_start_and_own_imperfections():
    cfg = WorldConfig.from_table(_table([
        {"station_id": 1, "position_m": [0, 0, 0], "look_at_m": [0, 1, 0], "rotor_rate_hz": 20.0, "first_sync_s": 0.25},
        {"station_id": 0, "position_m": [1, 0, 0], "look_at_m": [0, 1, 0], "imperfections": {"wobble_rad": 1e-4}}]))
    a, b = cfg.base_stations
    assert (b.rotor_rate_hz, b.first_sync_s) == (20.0, 0.25)
    assert cfg.station_imperfections(1).wobble_rad == 1e-4 and cfg.station_imperfections(0).wobble_rad == 0.0
    free = WorldConfig.from_table(_table([
        {"position_m": [0, 0, 0], "look_at_m": [0, 1, 0], "rotor_rate_hz": 20.0},
        {"position_m": [1, 0, 0], "look_at_m": [0, 1, 0], "rotor_rate_hz": 21.5, "first_sync_s": 0.01}], "free-running"))
    assert free.sharing is Sharing.FREE_RUNNING
    assert [(s.rotor_rate_hz, s.first_sync_s) for s in free.base_stations] == [(20.0, 0.001), (21.5, 0.01)]


ST = {"position_m": [0.0, 0.0, 0.0], "look_at_m": [0.0, 1.0, 0.0]}


def _st(**kw):
    return {**copy.deepcopy(ST), **kw}


@pytest.mark.parametrize("table, words", [
    (_table([_st(station_id=1), _st(station_id=1)]), ["base_stations[1].station_id = 1", "unique", "base_stations[0]"]),
    (_table([_st(), _st(rotor_rate_hz=16.0)]), ["base_stations[1].rotor_rate_hz = 16.0", "must equal",
                                                 "base_stations[0].rotor_rate_hz = 15", "free-running"]),
    (_table([_st(), _st(first_sync_s=0.002)]), ["base_stations[1].first_sync_s = 0.002", "locked", "base_stations[0]"]),
    (_table([_st(station_id=i % 4) for i in range(5)]), ["base_stations", "1 to 4", "got 5"]),
    (_table([]), ["base_stations", "1 to 4", "got 0"]),
    (_table([_st(station_id=4)]), ["base_stations[0].station_id = 4", "[0, 3]"]),
    (_table([{"position_m": [0, 0, 0], "orientation": [1.0, 0.5, 0.0, 0.0]}]),
     ["base_stations[0].orientation = [1.0, 0.5, 0.0, 0.0]", "unit quaternion", "1.11803"]),
    (_table([{"position_m": [0, 0, 0], "orientation": [1.0, 0.0, 0.0]}]), ["base_stations[0].orientation", "4 numbers"]),
    (_table([{"position_m": [0, 0, 0]}]), ["base_stations[0]", "exactly one of look_at_m", "orientation"]),
    (_table([_st(orientation=[1, 0, 0, 0])]), ["base_stations[0]", "exactly one of", "not both"]),
    (_table([{"position_m": [0, 0, 1], "look_at_m": [0, 0, 1]}]), ["base_stations[0].look_at_m = [0, 0, 1]", "own position"]),
    (_table([{"position_m": [0, 0, 3], "look_at_m": [0, 0, 1]}]), ["base_stations[0].look_at_m", "straight above or below"]),
    (_table([{"look_at_m": [0, 1, 0]}]), ["base_stations[0].position_m = None", "list of 3 numbers"]),
    (_table([_st(imperfections={"wobble_rad": 1.0})]), ["base_stations[0].imperfections.wobble_rad = 1.0", "[0, 0.01]"]),
    (_table([_st(colour="red")]), ["base_stations[0]", "unknown key 'colour'", "look_at_m"]),
    (_table([_st()], "round-robin"), ["room.sharing = 'round-robin'", "'time-division', 'free-running'"]),
    ({**_table([_st()]), "base_station": {}}, ["[base_station] and [[base_stations]]", "not both"]),
    ({**_table([_st()]), "base_stations": {"station_id": 0}}, ["base_stations", "array of tables"]),
])
def test_bad_station_config_names_the_key_value_and_what_is_allowed(table, words):
    message = _error(table)
    for word in words:
        assert word in message, (word, message)


def test_unequal_rates_are_fine_free_running_and_first_sync_too():
    WorldConfig.from_table(_table([_st(), _st(station_id=1, rotor_rate_hz=16.0, first_sync_s=0.2)], "free-running"))


def test_orientation_up_keeps_object_z_along_room_z():
    static = read_trajectory(Reader({"type": "static", "position_m": [1.0, 2.0, 1.0], "orientation": "up"}, "t"))
    assert static.orientation == (1.0, 0.0, 0.0, 0.0)
    rot, _ = tr.build(static, np.random.default_rng(0)).pose(np.array([0.0, 3.0]))
    assert np.array_equal(rot, np.broadcast_to(np.eye(3), (2, 3, 3)))
    table = {"type": "random", "center_m": [0.0, 0.0, 1.0], "extent_m": [1.0, 1.0, 0.3], "max_tilt_rad": 0.3,
             "orientation": "up"}
    rnd = tr.build(read_trajectory(Reader(table, "t")), np.random.default_rng(1))
    rot, p = rnd.pose(np.linspace(0.0, 60.0, 601))
    tilt = np.arccos(np.clip(rot[:, 2, 2], -1, 1))              # object +z against room +z
    assert tilt.max() <= 0.3 + 1e-12 and tilt.max() > 0.05      # wanders about "up", within the bound
    still = tr.build(read_trajectory(Reader({**table, "max_tilt_rad": 0.0}, "t")), np.random.default_rng(1))
    assert np.allclose(still.pose(np.array([7.0]))[0][0], np.eye(3), atol=1e-15)
    with pytest.raises(ConfigError, match="'sideways'.*\"face-base\", \"up\" or a quaternion"):
        read_trajectory(Reader({"type": "static", "orientation": "sideways"}, "t"))


def test_base_station_and_base_stations_stay_one_truth():
    one = WorldConfig.from_table(preset_table("paper"))
    other = dataclasses.replace(one.base_station, station_id=2)
    moved = dataclasses.replace(one, base_station=other)        # a one-station world, a new station
    assert moved.base_stations == (other,) and moved.base_station == other
    assert dataclasses.replace(one, objects=()).base_stations == one.base_stations
    two = WorldConfig.from_table(_table([_st(), _st(station_id=1)]))
    assert dataclasses.replace(two, objects=()).base_stations == two.base_stations
    with pytest.raises(ValueError, match="base_stations\\[0\\] with 2 stations"):
        dataclasses.replace(two, base_station=other)
    assert WorldConfig(base_stations=two.base_stations).base_station == two.base_stations[0]
