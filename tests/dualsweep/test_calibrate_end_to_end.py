"""`dualsweep calibrate` end to end: the two-stations room emulated for 60 s as the `ideal` preset's
world is (its imperfections off, its front end without hysteresis or band limit, its LED instant), the
host's received bytes recorded as `track --record` records them, calibrated, and station 1 compared
with the rig's truth (which only this test reads)."""
from __future__ import annotations

import tomllib

import numpy as np
from scipy.spatial.transform import Rotation

from dualsweep.cli import main
from dualsweep.commands.track import constellation_table
from dualsweep.rig import preset_text, rig_from_table
from dualsweep.run import RigRun, RunOptions
from host.recording import Recorder


def test_two_stations_ideal_within_the_goal(tmp_path):
    table = tomllib.loads(preset_text("two-stations"))
    ideal = tomllib.loads(preset_text("ideal"))
    table["imperfections"], table["front_end"] = ideal["imperfections"], ideal["front_end"]
    table["blinker"]["rise_time_s"] = ideal["blinker"]["rise_time_s"]
    rig = rig_from_table(table, "two-stations, the ideal world", 1)
    run = RigRun(rig, RunOptions(duration_s=60.0, keep_records=False))
    raw = tmp_path / "walk.raw"
    with Recorder(raw, {"constellation": constellation_table(run.world.objects[0].constellation)}) as rec:
        run.byte_listeners.append(lambda index, arrival_ps, data: rec.rx(data, arrival_ps // 1000))
        run.run()
    out = tmp_path / "stations.toml"
    assert main(["calibrate", str(raw), "--out", str(out)]) == 0
    est = tomllib.loads(out.read_text())["host"]["stations"]
    s0, s1 = rig.world.base_stations
    R_true = s0.rotation.T @ s1.rotation                      # station 1 in station 0's frame
    p_true = s0.rotation.T @ (np.array(s1.position_m) - np.array(s0.position_m))
    w, x, y, z = est[1]["orientation"]
    rot_err = (Rotation.from_quat([x, y, z, w]) * Rotation.from_matrix(R_true).inv()).magnitude()
    assert np.linalg.norm(np.array(est[1]["position_m"]) - p_true) < 1e-3      # the goal: 1 mm (0.005 measured)
    assert rot_err < 1e-4                                     # the goal: 0.1 mrad (0.0017 measured)
