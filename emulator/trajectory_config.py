"""Trajectory configs: how each object moves, as validated plain data (`trajectory.py` turns them into motion).

Each ``[objects.trajectory]`` table names a ``type`` and its keys; errors name the key path, the bad
value and what is allowed. All values are SI (metres, seconds, radians).
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from typing import Any

from protocol.config_reader import ConfigError, Reader

# Orientation is "face-base" (object +z towards the room origin — the one-station form's base
# station —, object x along room x as far as possible), "up" (object +z along room +z and x along room
# x: the identity, for an object seen by stations high in the room's corners) or a unit quaternion
# [w, x, y, z], object -> room.

Orientation = Any  # "face-base" | tuple of 4 floats ("up" is read as the identity quaternion)

UP = (1.0, 0.0, 0.0, 0.0)


def _orientation(r: Reader, key: str = "orientation") -> Orientation:
    value = r.raw(key, "face-base")
    if value == "face-base":
        return value
    if value == "up":
        return UP
    ok = (isinstance(value, list) and len(value) == 4
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value))
    norm = math.sqrt(sum(v * v for v in value)) if ok else 0.0
    if not ok or norm < 1e-9:
        raise r.fail(key, value, "must be \"face-base\", \"up\" or a quaternion [w, x, y, z]")
    return tuple(v / norm for v in value)


@dataclass(frozen=True)
class Static:
    """The object stays put."""

    position_m: tuple[float, float, float]
    orientation: Orientation = "face-base"


@dataclass(frozen=True)
class Waypoints:
    """Timed poses, positions joined by a C1 cubic (Catmull-Rom), orientations by slerp."""

    times_s: tuple[float, ...]
    positions_m: tuple[tuple[float, float, float], ...]
    orientations: tuple[Orientation, ...]
    loop: bool = False


@dataclass(frozen=True)
class Circle:
    """Uniform motion on a circle about `center_m` in the plane normal to `axis`."""

    center_m: tuple[float, float, float]
    radius_m: float
    period_s: float
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    phase_rad: float = 0.0
    orientation: Orientation = "face-base"


@dataclass(frozen=True)
class Lissajous:
    """center + amplitude * sin(2 pi f t + phase), per axis."""

    center_m: tuple[float, float, float]
    amplitude_m: tuple[float, float, float]
    frequency_hz: tuple[float, float, float]
    phase_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: Orientation = "face-base"


@dataclass(frozen=True)
class RandomMotion:
    """Smooth random motion inside a box, speed and angular rate bounded (sum of random sinusoids)."""

    center_m: tuple[float, float, float]
    extent_m: tuple[float, float, float]      # half-size of the box the object stays in
    max_speed_m_s: float
    max_angular_rate_rad_s: float
    max_tilt_rad: float = 0.5                 # orientation wanders at most this far from `orientation`
    orientation: Orientation = "face-base"    # the orientation it wanders about ("face-base" at the centre)


TRAJECTORY_TYPES = ("static", "waypoints", "circle", "lissajous", "random", "csv")


def read_trajectory(r: Reader):
    """The trajectory described by one ``[objects.trajectory]`` table."""
    kind = r.choice("type", "static", TRAJECTORY_TYPES)
    pos = dict(lo=-100.0, hi=100.0)
    if kind == "static":
        t = Static(r.vector("position_m", [0.0, 1.0, 0.0], **pos), _orientation(r))
    elif kind == "circle":
        axis = r.vector("axis", [0.0, 0.0, 1.0])
        if math.hypot(*axis) < 1e-9:
            raise r.fail('axis', list(axis), "must not be zero")
        t = Circle(r.vector("center_m", None, **pos), r.number("radius_m", None, 0.0, 50.0),
                   r.number("period_s", None, 0.01, 1e6), axis, r.number("phase_rad", 0.0, -10, 10),
                   _orientation(r))
    elif kind == "lissajous":
        t = Lissajous(r.vector("center_m", None, **pos), r.vector("amplitude_m", None, lo=0.0, hi=50.0),
                      r.vector("frequency_hz", None, lo=0.0, hi=100.0),
                      r.vector("phase_rad", [0.0, 0.0, 0.0], lo=-10, hi=10), _orientation(r))
    elif kind == "random":
        t = RandomMotion(r.vector("center_m", None, **pos), r.vector("extent_m", None, lo=0.0, hi=50.0),
                         r.number("max_speed_m_s", 0.5, 0.0, 50.0), r.number("max_angular_rate_rad_s", 1.0, 0.0, 100.0),
                         r.number("max_tilt_rad", 0.5, 0.0, 1.5), _orientation(r))
    elif kind == "waypoints":
        items = r.items("points")
        times, positions, orients = [], [], []
        for item in items:
            times.append(item.number("time_s", None, 0.0, 1e7))
            positions.append(item.vector("position_m", None, **pos))
            orients.append(_orientation(item))
            item.done()
        t = _waypoints(times, positions, orients, r.boolean("loop", False), r.where("points"))
    else:
        path = r.raw("path", None)
        if not isinstance(path, str):
            raise r.fail('path', path, "must be the path of a CSV file "
                         "with columns time_s,x,y,z[,qw,qx,qy,qz]")
        t = _read_csv(path, r.where("path"), r.boolean("loop", False))
    r.done()
    return t


def _waypoints(times, positions, orients, loop, where) -> Waypoints:
    if len(times) < 2:
        raise ConfigError(f"{where}: needs at least 2 points, got {len(times)}")
    if any(b <= a for a, b in zip(times, times[1:])):
        raise ConfigError(f"{where}: time_s = {times!r}: must increase strictly")
    if len({o == 'face-base' for o in orients}) > 1:
        raise ConfigError(f"{where}: orientation must be \"face-base\" at every point or a quaternion "
                          f"(or \"up\") at every point")
    return Waypoints(tuple(times), tuple(positions), tuple(orients), loop)


def _read_csv(path: str, where: str, loop: bool) -> Waypoints:
    try:
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
    except OSError as exc:
        raise ConfigError(f"{where} = {path!r}: cannot read: {exc.strerror}") from None
    header = [h.strip() for h in rows[0]] if rows else []
    columns = ["time_s", "x", "y", "z"]
    has_q = header[4:8] == ["qw", "qx", "qy", "qz"]
    if header[:4] != columns or len(header) not in (4, 8) or (len(header) == 8 and not has_q):
        raise ConfigError(f"{where} = {path!r}: header {header!r} must be time_s,x,y,z or "
                          f"time_s,x,y,z,qw,qx,qy,qz")
    times, positions, orients = [], [], []
    for line, row in enumerate(rows[1:], start=2):
        try:
            values = [float(v) for v in row]
        except ValueError:
            raise ConfigError(f"{where} = {path!r}: line {line}: {row!r}: not numbers") from None
        if len(values) != len(header):
            raise ConfigError(f"{where} = {path!r}: line {line}: {len(values)} columns, expected {len(header)}")
        times.append(values[0])
        positions.append(tuple(values[1:4]))
        if has_q:
            q = values[4:8]
            n = math.sqrt(sum(v * v for v in q))
            if n < 1e-9:
                raise ConfigError(f"{where} = {path!r}: line {line}: quaternion {q!r} is zero")
            orients.append(tuple(v / n for v in q))
        else:
            orients.append("face-base")
    return _waypoints(times, positions, orients, loop, f"{where} = {path!r}")
