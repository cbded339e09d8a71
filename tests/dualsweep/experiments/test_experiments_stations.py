"""`dualsweep experiment stations`: the rigs it builds and what the two ways of sharing a room give.

Expected counts from the timing alone: a station sweeps each axis once per revolution of its turn, so
in time division N stations at 15 Hz give each 2 x 15 / N Sweeps a second; free-running, each gets
2 x its own rate, and the other station's two crossings per revolution land in its windows.
"""
from __future__ import annotations

import pytest

from dualsweep.experiments import stations
from dualsweep.rig import rig_from_table


def test_the_first_n_stations_and_their_survey():
    for n in (1, 2, 4):
        rig = rig_from_table(stations.rig_table("four-stations", n, constellation="paper-triangle"))
        assert [b.station_id for b in rig.world.base_stations] == [s.id for s in rig.host.stations] == list(range(n))
        assert all(o.constellation.name == "paper-triangle" for o in rig.world.objects)
    free = rig_from_table(stations.rig_table("four-stations", 4, sharing="free-running"))
    assert [b.rotor_rate_hz for b in free.world.base_stations] == list(stations.FREE_RATES_HZ)


@pytest.fixture(scope="module")
def sharing():
    return {(r["stations"], r["sharing"]): r for r in stations.sharing_rows(duration_s=2.0)}


@pytest.mark.parametrize("n", [2, 4])
def test_time_division_gives_each_station_its_turns_and_no_foreign_pulses(sharing, n):
    row = sharing[(n, "time-division")]
    assert sorted(row["per_station"]) == list(range(n))
    for figures in row["per_station"].values():
        # the first revolution goes to acquiring the lock: allow a turn or two fewer
        assert 2 * 15 * 2.0 / n - 2 * n <= figures["sweeps"] <= 2 * 15 * 2.0 / n
        assert figures["multiple_fraction"] < 0.05   # wall reflections only (1 % of pulses in the paper's room)
    assert row["within_10cm_fraction"] > 0.95


def test_free_running_stations_put_their_pulses_in_each_others_windows(sharing):
    row = sharing[(2, "free-running")]
    for figures in row["per_station"].values():
        assert 2 * 15 * 2.0 - 6 <= figures["sweeps"] <= 2 * 15.04 * 2.0 + 1
        assert figures["multiple_fraction"] > 0.9


def test_the_tables_name_every_row():
    coverage = [{"preset": "two-stations", "shares": [0.9, 0.5]}]
    accuracy = [{"constellation": "quad", "stations": 1, "poses": 0, "pose_rate_hz": 0.0, "position_rmse_m": float("nan"),
                 "orientation_rmse_rad": float("nan"), "ambiguous_fraction": float("nan"), "multi_station_poses": 0,
                 "decided_fraction": float("nan")}]
    text = stations.markdown(coverage, accuracy, [], "cmd")
    assert "| two-stations | 90.0 % | 50.0 % |  |  |" in text
    assert "| quad | 1 | 0 | 0.0 | nan | nan | nan % | — |" in text
