"""`dualsweep calibrate` on a raw recording: synthetic sweeps (the independent forward model of
tests/host/calibrate/synthetic.py, quantised to timer ticks) framed as a board sends them, the
stations' TOML written and read back, and bad recordings refused with a message naming what is missing."""
from __future__ import annotations

import math
import tomllib

import numpy as np
from scipy.spatial.transform import Rotation

import protocol
from protocol import Constellation, DeviceInfo, SensorPulse, Sweep

from dualsweep.cli import main
from host.recording import Recorder
from tests.host.calibrate import synthetic as syn
from dualsweep.commands.track import constellation_table

TICK_HZ = 72_000_000
PERIOD_TICKS = 4_800_000
HALF_WIDTH = 600  # ticks either side of the pulse centre
QUAD = Constellation.load("quad")


def _sweeps(obs, device=0):
    """The observations as the Sweeps a board would send (ticks rounded; phase of the sync exact)."""
    out = []
    for n, sid in enumerate(np.unique(obs.sweep)):
        rows = np.flatnonzero(obs.sweep == sid)
        k, axis = int(obs.station[rows[0]]), int(obs.axis[rows[0]])
        r0 = rows[0]
        start_s = obs.time[r0] - obs.angle[r0] / (2 * math.pi) * obs.period_s
        pulses = [SensorPulse()] * QUAD.size
        for r in rows:
            centre = obs.angle[r] / (2 * math.pi) * PERIOD_TICKS
            pulses[obs.sensor[r]] = SensorPulse(round(centre - HALF_WIDTH), round(centre + HALF_WIDTH), 1)
        out.append(Sweep(axis, n, round(start_s * TICK_HZ), PERIOD_TICKS, tuple(pulses), base_station=k,
                         seq=n & 0xFFFF, device=device))
    return out


def _record(path, messages, constellation=QUAD):
    with Recorder(path, {"constellation": constellation_table(constellation)}) as rec:
        info = DeviceInfo((1, 0, 0), TICK_HZ, 0, 15000, 115200, (0,) * QUAD.size)
        rec.rx(protocol.encode(info), 1)
        for i, m in enumerate(messages):
            rec.rx(protocol.encode(m), 2 + i)


def test_calibrate_recording_to_toml(tmp_path, capsys):
    stations, to0, p1 = syn.two_stations(calibrated=False)
    motion = syn.cubic_motion(np.random.default_rng(21), 6.0, extent=0.8)

    def pose(t):
        R, p = motion(t)
        return to0 @ R, to0 @ (p - p1)
    obs = syn.observe(stations, pose, QUAD.positions, 6.0)
    rec = tmp_path / "walk.raw"
    _record(rec, _sweeps(obs))
    out = tmp_path / "stations.toml"
    assert main(["calibrate", str(rec), "--out", str(out)]) == 0
    table = tomllib.loads(out.read_text())["host"]["stations"]
    assert [s["id"] for s in table] == [0, 1]
    assert table[0]["position_m"] == [0.0, 0.0, 0.0] and table[0]["orientation"] == [1.0, 0.0, 0.0, 0.0]
    # half-tick rounding of the pulse centres is the only noise: far below a millimetre at 4.8 m
    assert np.abs(np.array(table[1]["position_m"]) - stations[1].position).max() < 1e-4
    w, x, y, z = table[1]["orientation"]
    err = Rotation.from_quat([x, y, z, w]) * Rotation.from_matrix(stations[1].rotation).inv()
    assert err.magnitude() < 2e-5
    assert set(table[1]["calibration"]) == {"offset_r1", "offset_r2", "tilt", "phase", "gib_sin", "gib_cos"}
    text = out.read_text()
    assert "1-sigma" in text and "residual rms" in text
    err = capsys.readouterr().err
    assert "station 1: at [" in err
    assert "station 0's broadcast calibration is not in the recording" in err


def test_recording_without_sweeps_refused(tmp_path, capsys):
    rec = tmp_path / "empty.raw"
    _record(rec, [])
    assert main(["calibrate", str(rec)]) == 2
    assert "holds no Sweep" in capsys.readouterr().err


def test_several_boards_need_device(tmp_path, capsys):
    stations, to0, p1 = syn.two_stations(calibrated=False)
    obs = syn.observe(stations, lambda t: (to0, to0 @ (np.array([0, 0, 1.0]) - p1)), QUAD.positions, 0.5)
    rec = tmp_path / "two.raw"
    _record(rec, _sweeps(obs, 0) + _sweeps(obs, 3))
    assert main(["calibrate", str(rec)]) == 2
    assert "devices [0, 3]: pick one with --device" in capsys.readouterr().err


def test_static_recording_refused_by_name(tmp_path, capsys):
    stations, to0, p1 = syn.two_stations(calibrated=False)
    obs = syn.observe(stations, lambda t: (to0, to0 @ (np.array([0.2, 0, 1.0]) - p1)), QUAD.positions, 4.0)
    rec = tmp_path / "still.raw"
    _record(rec, _sweeps(obs))
    assert main(["calibrate", str(rec), "--constellation", "quad"]) == 1
    err = capsys.readouterr().err
    assert "the object hardly moved" in err and "move it through the room" in err


def test_wrong_constellation_refused(tmp_path, capsys):
    stations, to0, p1 = syn.two_stations(calibrated=False)
    obs = syn.observe(stations, lambda t: (to0, to0 @ (np.array([0.2, 0, 1.0]) - p1)), QUAD.positions, 0.5)
    rec = tmp_path / "q.raw"
    _record(rec, _sweeps(obs))
    assert main(["calibrate", str(rec), "--constellation", "paper-triangle"]) == 1
    assert "sweeps of 4 sensors but the constellation has 3" in capsys.readouterr().err


def test_reference_pose_puts_the_stations_in_the_surveyed_room(tmp_path):
    """--reference-pose: station 0 surveyed at its room pose, so both come out in the room's frame."""
    stations, to0, p1 = syn.two_stations(calibrated=False)
    motion = syn.cubic_motion(np.random.default_rng(22), 5.0, extent=0.8)

    def pose(t):
        R, p = motion(t)
        return to0 @ R, to0 @ (p - p1)
    obs = syn.observe(stations, pose, QUAD.positions, 5.0)
    rec, out = tmp_path / "walk.raw", tmp_path / "room.toml"
    _record(rec, _sweeps(obs))
    x, y, z, w = Rotation.from_matrix(to0.T).as_quat()
    survey = ",".join(repr(float(v)) for v in (*p1, w, x, y, z))
    assert main(["calibrate", str(rec), "--out", str(out), f"--reference-pose={survey}"]) == 0
    table = tomllib.loads(out.read_text())["host"]["stations"]
    assert np.abs(np.array(table[0]["position_m"]) - p1).max() < 1e-12
    # station 1 stands at (2.4, 2.4, 2.4) in the room, looking at (0, 0, 1)
    assert np.abs(np.array(table[1]["position_m"]) - [2.4, 2.4, 2.4]).max() < 1e-4
    w, x, y, z = table[1]["orientation"]
    truth = syn.look_at(np.array([2.4, 2.4, 2.4]), [0, 0, 1.0])
    assert (Rotation.from_quat([x, y, z, w]) * Rotation.from_matrix(truth).inv()).magnitude() < 2e-5


def test_reference_pose_must_be_a_pose(tmp_path, capsys):
    rec = tmp_path / "empty.raw"
    _record(rec, [])
    try:
        main(["calibrate", str(rec), "--reference-pose", "1,2,3,2,0,0,0"])
    except SystemExit as exc:
        assert exc.code == 2
    assert "7 comma-separated numbers x,y,z,w,qx,qy,qz" in capsys.readouterr().err
