"""Poses as JSON lines: one object per pose, keys in a fixed order (docs/host-io.md)::

    {"time_s": board time, "arrival_s": host arrival (Unix s), "object": device id, "seq": frame seq,
     "sweep": sweep index, "axis": 0|1, "position": [x, y, z] (m), "quaternion": [w, x, y, z],
     "velocity": [vx, vy, vz] (m/s), "angular_velocity": [wx, wy, wz] (rad/s, base frame),
     "covariance": 6x6 rows, "rms_residual": rad, "ambiguous": bool, "flags": int (host.filter.TrackFlags),
     "calibrated": bool (solved with the base stations' calibration, broadcast or configured),
     "stations": [ids] (the base stations whose sweeps the estimate used in the last 2 revolution cycles)}

Non-finite numbers are written as null. Each line reaches the file in one write, whole.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Sequence

from ..pipeline import PoseOutput
from .base import Output
from .line_file import LineFile


def _num(value) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def pose_record(out: PoseOutput) -> dict:
    """The JSON-ready dict of one pose (the keys above)."""
    est = out.estimate
    cov = est.covariance
    return {
        "time_s": _num(out.time_s),
        "arrival_s": _num(out.arrival_s),
        "object": out.object_id,
        "seq": out.seq,
        "sweep": out.sweep_index,
        "axis": out.axis,
        "position": [_num(v) for v in est.position],
        "quaternion": [_num(v) for v in est.quaternion],
        "velocity": [_num(v) for v in est.velocity],
        "angular_velocity": [_num(v) for v in getattr(est, "angular_velocity", (math.nan,) * 3)],
        "covariance": None if cov is None else [[_num(v) for v in row] for row in cov],
        "rms_residual": _num(est.rms_residual),
        "ambiguous": bool(est.ambiguous),
        "flags": int(est.flags),
        "calibrated": bool(out.calibrated),
        "stations": [int(k) for k in out.stations],
    }


class JsonLinesOutput(Output):
    """``jsonl:PATH`` (or a ``.jsonl`` path): one JSON object per pose, each line whole on disk when written."""

    def __init__(self, path: str | Path, url: str | None = None) -> None:
        super().__init__(url or f"jsonl:{path}")
        self._file: LineFile | None = LineFile(path)

    def write(self, poses: Sequence[PoseOutput]) -> None:
        """Append one line per pose; OSError (naming the file) when it cannot be written."""
        for pose in poses:
            self._file.write_line(json.dumps(pose_record(pose), allow_nan=False) + "\n")
            self.stats.written += 1

    def close(self) -> None:
        """Close the file; safe to call twice."""
        if self._file is not None:
            self._file.close()
            self._file = None
