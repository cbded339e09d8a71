"""Poses as CSV: the JSON lines' fields in the same order, vectors spread over columns and the
covariance as its 21 upper-triangle entries cov_i_j (i <= j), then ``stations``, the station ids
separated by spaces ("0 1"); non-finite numbers are empty cells."""
from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Sequence

from ..pipeline import PoseOutput
from .base import Output
from .jsonl import pose_record
from .line_file import LineFile

CSV_COLUMNS = (["time_s", "arrival_s", "object", "seq", "sweep", "axis", "x", "y", "z",
                "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz", "rms_residual", "ambiguous", "flags",
                "calibrated"]
               + [f"cov_{i}_{j}" for i in range(6) for j in range(i, 6)] + ["stations"])


def csv_row(record: dict) -> list:
    """The CSV row (CSV_COLUMNS order) of a pose_record."""
    cov = record["covariance"]
    upper = [cov[i][j] if cov is not None else None for i in range(6) for j in range(i, 6)]
    return ([record[k] for k in ("time_s", "arrival_s", "object", "seq", "sweep", "axis")]
            + record["position"] + record["quaternion"] + record["velocity"] + record["angular_velocity"]
            + [record["rms_residual"], int(record["ambiguous"]), record["flags"], int(record["calibrated"])] + upper
            + [" ".join(str(k) for k in record["stations"])])


class CsvOutput(Output):
    """``csv:PATH`` (or a ``.csv`` path): a header row, then one row per pose, each whole on disk when written."""

    def __init__(self, path: str | Path, url: str | None = None) -> None:
        super().__init__(url or f"csv:{path}")
        self._row = io.StringIO()
        self._csv = csv.writer(self._row, lineterminator="\n")
        self._file: LineFile | None = LineFile(path)
        try:
            self._file.write_line(self._line(CSV_COLUMNS))
        except OSError:
            self.close()
            raise

    def _line(self, row) -> str:
        self._row.seek(0)
        self._row.truncate()
        self._csv.writerow(row)
        return self._row.getvalue()

    def write(self, poses: Sequence[PoseOutput]) -> None:
        """Append one row per pose; OSError (naming the file) when it cannot be written."""
        for pose in poses:
            self._file.write_line(self._line(["" if v is None else v for v in csv_row(pose_record(pose))]))
            self.stats.written += 1

    def close(self) -> None:
        """Close the file; safe to call twice."""
        if self._file is not None:
            self._file.close()
            self._file = None
