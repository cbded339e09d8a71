"""PoseWriter: JSON lines and CSV with the same fields, complete on disk line by line."""
import csv
import json

import numpy as np

from host.filter import PoseEstimate
from host.outputs import CSV_COLUMNS, PoseWriter
from host.pipeline import PoseOutput


def pose(velocity=(0.1, 0.0, -0.2), stations=(0,)) -> PoseOutput:
    cov = np.arange(36, dtype=float).reshape(6, 6)
    est = PoseEstimate(2.5, np.array([0.1, 1.5, -0.25]), np.eye(3), np.array([1.0, 0.0, 0.0, 0.0]),
                       np.array(velocity, float), np.zeros(3), cov, 1.5e-6, True, 9)
    return PoseOutput(4, 2.5, 1_797_000_000.25, 17, 33, 1, est, calibrated=True, station=stations[-1] if stations else 0,
                      stations=stations)


def test_json_line_has_every_field_in_si_units(tmp_path):
    with PoseWriter(tmp_path / "p.jsonl") as writer:
        writer.write([pose()])
        line = (tmp_path / "p.jsonl").read_text()  # on disk before close: line-buffered
    record = json.loads(line)
    assert record == {
        "time_s": 2.5, "arrival_s": 1_797_000_000.25, "object": 4, "seq": 17, "sweep": 33, "axis": 1,
        "position": [0.1, 1.5, -0.25], "quaternion": [1.0, 0.0, 0.0, 0.0], "velocity": [0.1, 0.0, -0.2],
        "angular_velocity": [0.0, 0.0, 0.0], "covariance": [[6.0 * i + j for j in range(6)] for i in range(6)],
        "rms_residual": 1.5e-6, "ambiguous": True, "flags": 9, "calibrated": True, "stations": [0]}


def test_json_and_csv_write_the_stations_the_estimate_used(tmp_path):
    with PoseWriter(tmp_path / "p.jsonl", tmp_path / "p.csv") as writer:
        writer.write([pose(stations=(0, 2, 3)), pose(stations=())])
    lines = (tmp_path / "p.jsonl").read_text().splitlines()
    assert [json.loads(line)["stations"] for line in lines] == [[0, 2, 3], []]
    rows = list(csv.DictReader((tmp_path / "p.csv").open()))
    assert CSV_COLUMNS[-1] == "stations" and [r["stations"] for r in rows] == ["0 2 3", ""]


def test_csv_has_the_same_fields_and_the_upper_covariance(tmp_path):
    with PoseWriter(tmp_path / "p.jsonl", tmp_path / "p.csv") as writer:
        writer.write([pose(), pose()])
    rows = list(csv.DictReader((tmp_path / "p.csv").open()))
    assert len(rows) == 2 and list(rows[0]) == CSV_COLUMNS
    row = rows[0]
    assert (row["object"], row["x"], row["qw"], row["vz"], row["ambiguous"], row["flags"], row["calibrated"]) == \
        ("4", "0.1", "1.0", "-0.2", "1", "9", "1")
    assert row["cov_0_0"] == "0.0" and row["cov_1_2"] == "8.0" and row["cov_5_5"] == "35.0"
    assert sum(c.startswith("cov_") for c in CSV_COLUMNS) == 21


def test_unknown_numbers_are_null_not_nan(tmp_path):
    with PoseWriter(tmp_path / "p.jsonl", tmp_path / "p.csv") as writer:
        writer.write([pose(velocity=(np.nan, np.nan, np.nan))])
    assert json.loads((tmp_path / "p.jsonl").read_text())["velocity"] == [None, None, None]  # strict JSON
    row = next(csv.DictReader((tmp_path / "p.csv").open()))
    assert (row["vx"], row["vy"], row["vz"]) == ("", "", "")
