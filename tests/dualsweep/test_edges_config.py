"""`dualsweep edges` writes a standard VCD and a CSV with ground truth; `dualsweep config` prints presets."""
import csv
import re

from dualsweep.cli import main
from dualsweep.rig import load_rig


def _parse_vcd(text):
    """A strict little reader of the IEEE 1364 section 18 subset we write: header, then #time / value lines."""
    head, _, body = text.partition("$enddefinitions $end")
    assert "$timescale 1 ps $end" in head
    ids = dict(re.findall(r"\$var wire 1 (\S+) (\S+) \$end", head))
    assert head.count("$scope") == head.count("$upscope")
    lines = body.split()
    assert lines[:2] == ["#0", "$dumpvars"]
    end = lines.index("$end")
    assert sorted(lines[2:end]) == sorted("0" + code for code in ids)
    changes, time, last_time, level = [], 0, -1, {code: "0" for code in ids}
    for token in lines[end + 1:]:
        if token.startswith("#"):
            time = int(token[1:])
            assert time > last_time
            last_time = time
        else:
            value, code = token[0], token[1:]
            assert value in "01" and code in ids and level[code] != value   # a change is a change
            level[code] = value
            changes.append((time, ids[code], value))
    return ids, changes


def test_edges_to_vcd_and_csv(tmp_path, capsys):
    vcd, out = tmp_path / "e.vcd", tmp_path / "e.csv"
    assert main(["edges", "--preset", "ideal", "--duration", "0.5", "--vcd", str(vcd), "--csv", str(out)]) == 0
    ids, changes = _parse_vcd(vcd.read_text())
    assert sorted(ids.values()) == ["sensor0", "sensor1", "sensor2", "sensor3"]   # the ideal preset's quad
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == len(changes) > 100
    for row, (time, _, value) in zip(rows, changes):
        assert int(row["time_ps"]) == time and row["level"] == value
        assert row["time_s"] == f"{time // 10**12}.{time % 10**12:012d}"
    laser = [r for r in rows if r["axis"] != ""]
    assert laser and len(laser) < len(rows)        # sync edges carry no crossing
    for r in laser:
        assert abs(int(r["time_ps"]) - round(float(r["crossing_time_s"]) * 1e12)) < 1e8   # its own pulse
        assert 0 < float(r["true_angle_rad"]) < 3.2
    assert "edges from 4 sensors" in capsys.readouterr().err


def test_edges_rejects_bad_input(tmp_path, capsys):
    assert main(["edges", "--preset", "nonesuch", "--duration", "1"]) == 2
    assert "nonesuch" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("[laser]\npower_w = -1\n")
    assert main(["edges", "--config", str(bad), "--duration", "1"]) == 2
    assert "laser.power_w = -1" in capsys.readouterr().err


def test_config_prints_a_rig_that_loads(tmp_path, capsys):
    assert main(["config", "--list"]) == 0
    assert capsys.readouterr().out.split() == ["four-stations", "ideal", "low-latency", "paper", "two-stations"]
    assert main(["config", "--preset", "paper"]) == 0
    path = tmp_path / "rig.toml"
    path.write_text(capsys.readouterr().out)
    rig = load_rig(path=path)
    assert rig.world.imperfections.wobble_jitter_rad > 0 and rig.world.objects[0].constellation.size == 3


def test_ctrl_c_leaves_complete_files(tmp_path):
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path
    vcd, out = tmp_path / "e.vcd", tmp_path / "e.csv"
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.Popen([sys.executable, "-m", "dualsweep", "edges", "--preset", "paper", "--duration", "1e5",
                             "--vcd", str(vcd), "--csv", str(out)], cwd=root, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while (not out.exists() or out.stat().st_size < 20000) and time.monotonic() < deadline:
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err
    ids, changes = _parse_vcd(vcd.read_text())
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == len(changes) > 100
    assert [int(r["time_ps"]) for r in rows] == [t for t, _, _ in changes]


def test_edges_csv_names_the_station_of_each_laser_crossing(tmp_path):
    out = tmp_path / "e.csv"
    assert main(["edges", "--preset", "two-stations", "--duration", "0.6", "--csv", str(out)]) == 0
    laser = [r for r in csv.DictReader(out.open()) if r["axis"] != ""]
    # time division: station 0 sweeps in even revolutions, station 1 in odd ones (15 Hz, first at 1 ms)
    assert {r["station"] for r in laser} == {"0", "1"}
    for r in laser:
        revolution = int((float(r["crossing_time_s"]) - 0.001) * 15)
        assert int(r["station"]) == revolution % 2
