"""emulator.coverage against cases worked out by hand: in front and facing, behind, beyond a fan,
beyond the photodiode's field of view, too far for the light."""
import dataclasses
import math

import numpy as np

from emulator import WorldConfig
from emulator.coverage import room_grid, station_sees

from tests.helpers.world import preset_table


def _one_station(**station):
    table = preset_table("ideal")
    del table["base_station"]
    table["base_stations"] = [{"position_m": [0.0, 0.0, 0.0], "orientation": [1.0, 0.0, 0.0, 0.0], **station}]
    return WorldConfig.from_table(table)


def _sees(cfg, point, normal):
    return bool(station_sees(cfg, np.array([point], float), np.array([normal], float) / np.linalg.norm(normal))[0, 0])


def test_hand_cases_for_a_station_at_the_origin():
    cfg = _one_station()
    assert _sees(cfg, [0.0, 2.0, 0.0], [0.0, -1.0, 0.0])             # straight ahead, facing it
    assert not _sees(cfg, [0.0, -2.0, 0.0], [0.0, 1.0, 0.0])         # behind: neither fan's half-plane
    assert not _sees(cfg, [0.0, 2.0, 0.0], [0.0, 1.0, 0.0])          # facing away
    # 74 degrees and 76 degrees of incidence (the photodiode's field of view is 75 degrees)
    for deg, seen in ((74, True), (76, False)):
        a = math.radians(deg)
        assert _sees(cfg, [0.0, 1.0, 0.0], [math.sin(a), -math.cos(a), 0.0]) is seen
    # 59 and 61 degrees above the horizontal plane: outside R1's fan (60 degrees) at 61
    for deg, seen in ((59, True), (61, False)):
        a = math.radians(deg)
        q = np.array([0.0, math.cos(a), math.sin(a)])
        assert _sees(cfg, q, -q) is seen
    # the laser's amplitude: the ideal preset's pulse falls below 30 mV beyond about 6 m
    assert _sees(cfg, [0.0, 5.0, 0.0], [0.0, -1.0, 0.0]) and not _sees(cfg, [0.0, 7.0, 0.0], [0.0, -1.0, 0.0])


def test_a_moved_station_sees_what_it_saw_moved_with_it():
    # station at (1, 2, 3) turned -90 degrees about z: its +y is room +x
    s = math.sqrt(0.5)
    cfg = _one_station(position_m=[1.0, 2.0, 3.0], orientation=[s, 0.0, 0.0, -s])
    assert _sees(cfg, [3.0, 2.0, 3.0], [-1.0, 0.0, 0.0])             # 2 m along its +y, facing it
    assert not _sees(cfg, [1.0, 4.0, 3.0], [0.0, -1.0, 0.0])         # 2 m along its -x: beside it
    wide = dataclasses.replace(cfg, front_end=dataclasses.replace(cfg.front_end, fov_half_angle_rad=math.pi / 2))
    assert _sees(wide, [3.0, 2.0, 3.0], [-1.0, 0.0, 0.0])


def test_room_grid_is_the_cell_centres_of_the_box():
    g = room_grid((5.0, 5.0, 2.0), 0.5)
    assert g.shape == (10 * 10 * 4, 3)
    assert np.allclose(g.min(0), [-2.25, -2.25, 0.25]) and np.allclose(g.max(0), [2.25, 2.25, 1.75])
