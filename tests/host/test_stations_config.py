"""[[host.stations]] and the stations file: validated with errors naming the key and what is
allowed; and `--stations FILE` on track, replay and run."""
from __future__ import annotations

import dataclasses
import json
import math
import tomllib

import numpy as np
import pytest

import protocol
from dualsweep.cli import main
from dualsweep.rig import preset_text, rig_from_table
from host.config import HostConfig, StationConfig, load_stations
from host.measurement import Calibration, StationPose
from host.recording import Recorder
from protocol import PulseFlags, SensorPulse, Sweep

S = 1 / math.sqrt(2)
GOOD = """\
# surveyed: station 0 at the room's origin, station 1 turned 90 degrees about z
[[host.stations]]
id = 0
position_m = [0.0, 0.0, 0.0]
orientation = [1.0, 0.0, 0.0, 0.0]

[[host.stations]]
id = 1
position_m = [1.0, 3.0, 0.0]
orientation = [0.7071068, 0.0, 0.0, -0.7071068]
[host.stations.calibration]
gib_sin = [1e-4, 0.0]
"""


def station_table(sid=0, position=(0.0, 0.0, 0.0), orientation=(1.0, 0.0, 0.0, 0.0), **extra):
    return {"id": sid, "position_m": list(position), "orientation": list(orientation), **extra}


def test_stations_are_read_in_order_with_their_calibration(tmp_path):
    path = tmp_path / "stations.toml"
    path.write_text(GOOD)
    stations = load_stations(path)
    assert [s.id for s in stations] == [0, 1]
    assert stations[0].pose.is_identity and stations[0].calibration is None
    assert stations[1].calibration == Calibration(gib_sin=(1e-4, 0.0))
    # station 1's +x is the room's -y (a turn of -90° about z), its origin at (1, 3, 0)
    assert np.allclose(stations[1].pose.rotation @ [1, 0, 0], [0, -1, 0], atol=1e-6)
    assert np.allclose(stations[1].pose.to_room([0, 0, 0]), [1, 3, 0])
    config = HostConfig(stations=stations)
    assert HostConfig.from_table(config.to_table()) == config
    assert config.station_calibration(1) == Calibration(gib_sin=(1e-4, 0.0)) and config.station_calibration(0) is None


def test_no_stations_is_station_0_at_the_identity():
    poses = HostConfig().station_poses()
    assert list(poses) == [0] and poses[0].is_identity
    assert "stations" not in HostConfig().to_table()
    assert HostConfig(calibration=Calibration(tilt=(0.001, 0))).station_calibration(0).tilt == (0.001, 0.0)


@pytest.mark.parametrize("stations, words", [
    ([station_table(0), station_table(0)], ["host.stations[1].id = 0", "duplicate", "unique"]),
    ([station_table(4)], ["host.stations[0].id = 4", "[0, 3]"]),
    ([station_table(-1)], ["host.stations[0].id = -1", "[0, 3]"]),
    ([station_table(1, orientation=(1.0, 0.0, 0.0, 0.2))], ["host.stations[0].orientation", "unit quaternion",
                                                            "its norm is 1.0198"]),
    ([station_table(1, orientation=(0.0, 0.0, 0.0, 0.0))], ["host.stations[0].orientation", "unit quaternion"]),
    ([station_table(1, orientation=(1.0, 0.0, 0.0))], ["host.stations[0].orientation", "list of 4 numbers"]),
    ([{"id": 1, "position_m": [0, 0, 0]}], ["host.stations[0].orientation is missing", "unit quaternion"]),
    ([station_table(1, position=(0.0, float("nan"), 0.0))], ["host.stations[0].position_m", "list of 3 numbers"]),
    ([station_table(1, look_at_m=[0, 0, 0])], ["host.stations[0]", "'look_at_m'", "orientation, position_m"]),
    ([station_table(1, calibration={"tilt": [0.0, 0.7]})], ["host.stations[0].calibration.tilt", "[-0.5, 0.5]"]),
    ([station_table(k) for k in range(4)] + [station_table(0)], ["host.stations", "1 to 4"]),
    ("station", ["host.stations", "array of tables"]),
])
def test_bad_stations_name_the_key_and_what_is_allowed(stations, words):
    with pytest.raises(ValueError) as info:
        HostConfig.from_table({"stations": stations})
    for word in words:
        assert word in str(info.value), str(info.value)


def test_station_0_calibration_given_twice_is_refused():
    with pytest.raises(ValueError, match="host.calibration and host.stations"):
        HostConfig.from_table({"calibration": {"tilt": [0.001, 0.0]},
                               "stations": [station_table(0, calibration={"tilt": [0.002, 0.0]})]})


def test_a_rig_takes_host_stations():
    table = tomllib.loads(preset_text("paper"))
    table.setdefault("host", {})["stations"] = [station_table(0)]
    rig = rig_from_table(table, "test")
    assert rig.host.stations == (StationConfig(0, StationPose()),)


@pytest.mark.parametrize("content, words", [
    (GOOD.replace("id = 1", "id = 0"), ["stations.toml", "host.stations[1].id = 0", "duplicate"]),
    (GOOD.replace("-0.7071068", "-0.5"), ["stations.toml", "host.stations[1].orientation", "unit quaternion"]),
    (GOOD.replace("id = 1", "id = 7"), ["stations.toml", "host.stations[1].id = 7", "[0, 3]"]),
    ("[[hosts.stations]]\nid = 0\n", ["stations.toml", "no [[host.stations]]"]),
    ("[host]\ntiming = 'centre'\n", ["stations.toml", "no [[host.stations]]"]),
    ("[host]\nstations = []\n", ["stations.toml", "empty"]),
    ("[host]\ntiming = 'rising'\n" + GOOD, ["stations.toml", "host: unknown key 'timing'; allowed: stations"]),
    ("[[host.stations]\n", ["stations.toml", "not valid TOML"]),
    ("[[host.stations]]\nid = 0\n", ["stations.toml", "host.stations[0].position_m is missing"]),
])
def test_a_bad_stations_file_names_the_file_and_the_key(content, words, tmp_path):
    path = tmp_path / "stations.toml"
    path.write_text(content)
    with pytest.raises(ValueError) as info:
        load_stations(path)
    for word in words:
        assert word in str(info.value), str(info.value)
    with pytest.raises(ValueError, match="cannot read"):
        load_stations(tmp_path / "missing.toml")


# -- the commands ------------------------------------------------------------------------------------

PERIOD, TICK_HZ = 4_800_000, 72_000_000
TRUE_P = np.array([0.2, 1.8, -0.4])


def recording(path, stations):
    """A recording of a still quad at TRUE_P (rotated to face both stations) seen by ``stations``
    [(id, R station->room, t)] in time division, the angles from the geometry (atan2 in each
    station's frame)."""
    quad = protocol.Constellation.load("quad")
    c, s = math.cos(1.3), math.sin(1.3)
    R = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    world = quad.positions @ R.T + TRUE_P
    msgs = [protocol.DeviceInfo((1, 0, 0), TICK_HZ, 0, 15000, 115200, (0, 1, 2, 3))]
    for r in range(1, 61):
        sid, Rs, t = stations[r % len(stations)]
        local = (world - t) @ Rs
        for axis in (0, 1):
            angles = np.arctan2(local[:, 1], local[:, 0] if axis == 0 else local[:, 2])
            pulses = tuple(SensorPulse(round(a / (2 * math.pi) * PERIOD) - 200, round(a / (2 * math.pi) * PERIOD) + 200,
                                       PulseFlags.SEEN) for a in angles)
            msgs.append(Sweep(axis, r * 2 + axis, r * PERIOD + axis * PERIOD // 2, PERIOD, pulses, base_station=sid))
    with Recorder(path, {"format": "dualsweep raw link recording", "constellation": {
            "name": "quad", "positions": quad.positions.tolist(), "normals": quad.normals.tolist()}}) as rec:
        for i, m in enumerate(msgs):
            rec.rx(protocol.encode(dataclasses.replace(m, seq=i)), 1_000_000_000 + i * 10_000_000)


# station 1: 1 m to the right of station 0 and turned -10° about z (its view of the object is another one)
YAW = math.radians(-10)
R1 = np.array([[math.cos(YAW), -math.sin(YAW), 0], [math.sin(YAW), math.cos(YAW), 0], [0, 0, 1]])
STATIONS_FILE = f"""\
[[host.stations]]
id = 0
position_m = [0.0, 0.0, 0.0]
orientation = [1.0, 0.0, 0.0, 0.0]

[[host.stations]]
id = 1
position_m = [1.0, 0.0, 0.0]
orientation = [{math.cos(YAW / 2)!r}, 0.0, 0.0, {math.sin(YAW / 2)!r}]
"""


def test_replay_with_stations_fuses_both_and_without_drops_station_1(tmp_path, capsys):
    rec = tmp_path / "two.raw"
    recording(rec, [(0, np.eye(3), np.zeros(3)), (1, R1, np.array([1.0, 0.0, 0.0]))])
    (tmp_path / "stations.toml").write_text(STATIONS_FILE)
    out = tmp_path / "poses.jsonl"
    assert main(["replay", str(rec), "--stations", str(tmp_path / "stations.toml"), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "sweeps by base station: 0 60, 1 60" in err and "device 0 base station 1 calibration: none received" in err
    poses = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(poses) > 100 and poses[-1]["stations"] == [0, 1]
    assert np.linalg.norm(np.array(poses[-1]["position"]) - TRUE_P) < 1e-4
    capsys.readouterr()
    alone = tmp_path / "alone.jsonl"
    assert main(["replay", str(rec), "--out", str(alone)]) == 0
    err = capsys.readouterr().err
    assert "dropped sweeps of base station 1" in err and "add [[host.stations]] or run dualsweep calibrate" in err
    assert "sweeps by base station: 0 60, 1 60 (no pose: dropped)" in err
    poses = [json.loads(line) for line in alone.read_text().splitlines()]
    assert poses and all(p["stations"] == [0] for p in poses)


@pytest.mark.parametrize("command", [["track", "--port", "loop://", "--duration", "0.1"], ["run", "--duration", "0.1"],
                                     ["replay", "REC"]])
@pytest.mark.parametrize("content, words", [
    (STATIONS_FILE.replace("id = 1", "id = 0"), ["host.stations[1].id = 0", "duplicate"]),
    (STATIONS_FILE.replace("orientation = [1.0, 0.0, 0.0, 0.0]", "orientation = [2.0, 0.0, 0.0, 0.0]"),
     ["host.stations[0].orientation", "unit quaternion"]),
    ("nothing = 1\n", ["no [[host.stations]]"]),
])
def test_a_bad_stations_file_is_one_line_naming_file_and_key(command, content, words, tmp_path, capsys):
    path = tmp_path / "bad-stations.toml"
    path.write_text(content)
    if command[0] == "replay":
        recording(tmp_path / "r.raw", [(0, np.eye(3), np.zeros(3))])
        command = ["replay", str(tmp_path / "r.raw")]
    code = main([*command, "--stations", str(path)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0, err
    assert err.startswith(f"dualsweep {command[0]}: error: --stations {path}: ")
    for word in words:
        assert word in err, err


def test_run_with_station_0_at_the_identity_is_the_run_without_stations(tmp_path, capsys):
    """--stations replaces the rig's (none in the paper preset): station 0 at the identity is the
    one-station host, so every figure but the machine's timings is the same."""
    (tmp_path / "s.toml").write_text(STATIONS_FILE.split("\n\n")[0] + "\n")
    summaries = []
    for extra in ([], ["--stations", str(tmp_path / "s.toml")]):
        assert main(["run", "--preset", "paper", "--duration", "0.6", "--seed", "3", "--json", *extra]) == 0
        summary = json.loads(capsys.readouterr().out.replace("NaN", "null"))
        summaries.append({k: v for k, v in summary.items() if k not in ("host_processing_p50_s", "realtime_factor")})
    assert summaries[0] == summaries[1] and summaries[0]["poses"] > 10
    # and it is used: the same station surveyed 0.3 m off moves every pose by those 0.3 m
    (tmp_path / "s.toml").write_text(STATIONS_FILE.split("\n\n")[0].replace("[0.0, 0.0, 0.0]", "[0.3, 0.0, 0.0]") + "\n")
    assert main(["run", "--preset", "paper", "--duration", "0.6", "--seed", "3", "--json",
                 "--stations", str(tmp_path / "s.toml")]) == 0
    moved = json.loads(capsys.readouterr().out.replace("NaN", "null"))
    assert moved["position_rmse_m"] > 0.25 and summaries[0]["position_rmse_m"] < 0.1
