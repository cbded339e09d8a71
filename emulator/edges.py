"""What the world hands the firmware: comparator output transitions, in exact emulated time."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Edge:
    """One transition of one sensor's comparator output (True = rising: light detected)."""

    time_ps: int    # emulated time, integer picoseconds
    object_id: int  # which tracked object (each has its own board)
    sensor: int     # sensor index within the object's constellation, 0-based
    rising: bool
