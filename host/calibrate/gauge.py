"""Moving the solution into a room frame of the user's: the reference station's surveyed pose (the
estimate's own frame is that station's), applied to every station, covariances turned with it."""
from __future__ import annotations

import dataclasses

import numpy as np

from .solve import CalibrationResult


def in_room(result: CalibrationResult, rotation: np.ndarray, position: np.ndarray) -> CalibrationResult:
    """``result`` with the reference station at (rotation (3, 3) station -> room, position (3,) m)."""
    R, t = np.asarray(rotation, float), np.asarray(position, float)
    turn = np.eye(15)
    turn[:3, :3] = R   # position and (room-frame) rotation vector turn with the room; the rotor terms do not
    turn[3:6, 3:6] = R
    stations = [dataclasses.replace(s, rotation=R @ s.rotation, position=R @ s.position + t,
                                    covariance=turn @ s.covariance @ turn.T) for s in result.stations]
    return dataclasses.replace(result, stations=stations)
