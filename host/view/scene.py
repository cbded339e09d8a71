"""What the live view draws, checked: the scene (base stations, floor, objects), poses and the panel's figures.

Pure functions from the host's data to the JSON the page receives; every bad input is refused with
a message naming the key, the value and what is allowed. `server.py` serves what these return.
"""
from __future__ import annotations

import math

import numpy as np

POSE_KEYS = {"id", "time_s", "position", "quaternion", "seen", "truth", "station", "stations"}
POSE_REQUIRED = {"id", "time_s", "position", "quaternion", "seen"}
SCENE_KEYS = {"objects", "base_stations", "floor_z"}
OBJECT_KEYS = {"id", "name", "sensors", "normals"}
BASE_KEYS = {"id", "name", "position", "quaternion", "fan_half_angle_rad", "reach_m"}
DECIMALS = 6            # micrometres and 1e-6 of a quaternion: far below what a screen shows
# The fan's half angle when the scene does not give one: the paper's and the emulator's presets' 60 degrees
# (the host is never told it: it is the station's optics, not a measurement).
FAN_HALF_ANGLE_RAD = math.radians(60)
REACH_M = 3.0           # how far the drawn field of view reaches: a display length, not the laser's range


def _vector(value, length: int, where: str, rounded: bool = True) -> list[float]:
    if isinstance(value, (str, bytes)):
        raise ValueError(f"{where} = {value!r}: must be {length} numbers")
    try:
        out = [float(v) for v in value]
    except (TypeError, ValueError):
        raise ValueError(f"{where} = {value!r}: must be {length} numbers") from None
    if len(out) != length or not math.isfinite(sum(out)):   # the sum is finite only if every term is
        raise ValueError(f"{where} = {value!r}: must be {length} finite numbers")
    return [round(v, DECIMALS) for v in out] if rounded else out


def _quaternion(value, where: str) -> list[float]:
    q = _vector(value, 4, where, rounded=False)
    norm = math.sqrt(sum(v * v for v in q))
    if norm < 1e-9:
        raise ValueError(f"{where} = {value!r}: must not be zero (w, x, y, z)")
    return [round(v / norm, DECIMALS) for v in q]


def _points(value, where: str) -> list[list[float]]:
    try:
        rows = list(value)
    except TypeError:
        raise ValueError(f"{where}: must be a list of 3-vectors, got {value!r}") from None
    if not rows:
        raise ValueError(f"{where}: must list at least one sensor")
    return [_vector(row, 3, f"{where}[{i}]") for i, row in enumerate(rows)]


def _check_keys(table, allowed: set[str], required: set[str], where: str) -> None:
    if not isinstance(table, dict):
        raise ValueError(f"{where} must be a dict, got {type(table).__name__}")
    unknown, missing = set(table) - allowed, required - set(table)
    if unknown or missing:
        raise ValueError(f"{where}: unknown key(s) {sorted(unknown)}, missing key(s) {sorted(missing)}; "
                         f"allowed: {', '.join(sorted(allowed))}")


def _object_id(value, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{where} = {value!r}: must be an integer >= 0")
    return int(value)


def _number(value, where: str, low: float, high: float, allowed: str) -> float:
    """A finite number in (low, high]; the error names the key, the value and ``allowed``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)) \
            or not math.isfinite(value) or not low < value <= high:
        raise ValueError(f"{where} = {value!r}: must be {allowed}")
    return float(value)


def _base_station(base, where: str) -> dict:
    _check_keys(base, BASE_KEYS, {"id"}, where)
    bid = _object_id(base["id"], f"{where}.id")
    return {"id": bid, "name": str(base.get("name", f"base station {bid}")),
            "position": _vector(base.get("position", (0, 0, 0)), 3, f"{where}.position"),
            "quaternion": _quaternion(base.get("quaternion", (1, 0, 0, 0)), f"{where}.quaternion"),
            "fan_half_angle_rad": _number(base.get("fan_half_angle_rad", FAN_HALF_ANGLE_RAD),
                                          f"{where}.fan_half_angle_rad", 0.0, math.pi / 2,
                                          "a number of radians in (0, pi/2]"),
            "reach_m": _number(base.get("reach_m", REACH_M), f"{where}.reach_m", 0.0, 1e3,
                               "a number of metres in (0, 1000]")}


def outline(sensors: np.ndarray) -> list[int]:
    """Sensor indices in order around the constellation's convex hull, in its best-fit plane."""
    pts = np.asarray(sensors, float)
    if len(pts) < 3:
        return list(range(len(pts)))
    centred = pts - pts.mean(axis=0)
    _, s, vt = np.linalg.svd(centred, full_matrices=False)
    if s[1] < 1e-9 * max(s[0], 1e-12):
        return list(range(len(pts)))    # collinear: no polygon, the page draws the line
    uv = centred @ vt[:2].T
    order = sorted(range(len(pts)), key=lambda i: (uv[i, 0], uv[i, 1]))

    def half(indices):
        hull: list[int] = []
        for i in indices:
            while len(hull) >= 2:
                (ax, ay), (bx, by), (cx, cy) = uv[hull[-2]], uv[hull[-1]], uv[i]
                if (bx - ax) * (cy - ay) - (by - ay) * (cx - ax) > 0:
                    break
                hull.pop()
            hull.append(i)
        return hull

    lower, upper = half(order), half(order[::-1])
    return lower[:-1] + upper[:-1]


def normalise_scene(scene: dict) -> dict:
    """Check a scene and return it as served.

    Keys: ``objects`` (list of {id, name?, sensors (N, 3) m, normals (N, 3)}), optional
    ``base_stations`` (list of {id, name?, position? (3,) m, quaternion? (w, x, y, z) station->room,
    fan_half_angle_rad? (default 60 degrees), reach_m? (default 3 m)}; default one at the origin) and
    ``floor_z`` (m, room frame, where the 20 cm grid is drawn; default -1.0).
    """
    _check_keys(scene, SCENE_KEYS, {"objects"}, "scene")
    stations = scene.get("base_stations", [{"id": 0}])
    if not isinstance(stations, (list, tuple)):
        raise ValueError(f"scene.base_stations = {stations!r}: must be a list of base stations")
    bases = []
    for i, base in enumerate(stations):
        where = f"scene.base_stations[{i}]"
        bases.append(_base_station(base, where))
        if any(b["id"] == bases[-1]["id"] for b in bases[:-1]):
            raise ValueError(f"{where}.id = {bases[-1]['id']}: used twice; base station ids must be unique")
    objects, ids = [], set()
    if not isinstance(scene["objects"], (list, tuple)):
        raise ValueError(f"scene.objects must be a list of objects, got {type(scene['objects']).__name__}")
    for i, obj in enumerate(scene["objects"]):
        where = f"scene.objects[{i}]"
        _check_keys(obj, OBJECT_KEYS, {"id", "sensors", "normals"}, where)
        oid = _object_id(obj["id"], f"{where}.id")
        if oid in ids:
            raise ValueError(f"{where}.id = {oid}: used twice; object ids must be unique")
        ids.add(oid)
        sensors = _points(obj["sensors"], f"{where}.sensors")
        normals = _points(obj["normals"], f"{where}.normals")
        if len(normals) != len(sensors):
            raise ValueError(f"{where}: {len(normals)} normals for {len(sensors)} sensors; one each")
        objects.append({"id": oid, "name": str(obj.get("name", f"object {oid}")), "sensors": sensors,
                        "normals": normals, "outline": outline(np.array(sensors))})
    floor_z = scene.get("floor_z", -1.0)
    if isinstance(floor_z, bool) or not isinstance(floor_z, (int, float)) or not math.isfinite(floor_z):
        raise ValueError(f"scene.floor_z = {floor_z!r}: must be a finite number of metres")
    return {"base_stations": bases, "floor_z": float(floor_z), "grid_m": 0.2, "objects": objects}


def scene_for(constellations: dict, *, floor_z: float = -1.0, base_stations: list | None = None) -> dict:
    """A scene from {object id: protocol.constellation.Constellation}, ready for ViewServer.set_scene."""
    scene = {"objects": [{"id": oid, "name": c.name or f"object {oid}", "sensors": c.positions,
                          "normals": c.normals} for oid, c in constellations.items()],
             "floor_z": floor_z}
    if base_stations is not None:
        scene["base_stations"] = base_stations
    return scene


def scene_stations(stations=None, *, fan_half_angle_rad: float = FAN_HALF_ANGLE_RAD) -> list[dict]:
    """The scene's ``base_stations`` from the host's surveyed stations (HostConfig.stations: objects or
    dicts with ``id``, ``position_m``, ``orientation`` (w, x, y, z) station->room); none: one at the identity."""
    if not stations:
        return [{"id": 0, "fan_half_angle_rad": fan_half_angle_rad}]
    out = []
    for i, station in enumerate(stations):
        get = station.get if isinstance(station, dict) else (lambda key, s=station: getattr(s, key, None))
        missing = [key for key in ("id", "position_m", "orientation") if get(key) is None]
        if missing:
            raise ValueError(f"stations[{i}]: missing {', '.join(missing)}; each station needs id, position_m "
                             f"and orientation (w, x, y, z)")
        out.append({"id": get("id"), "position": [float(v) for v in get("position_m")],
                    "quaternion": [float(v) for v in get("orientation")],
                    "fan_half_angle_rad": fan_half_angle_rad})
    return out


def _station_id(value, where: str, station_ids: set[int] | None) -> int:
    sid = _object_id(value, where)
    if station_ids is not None and sid not in station_ids:
        known = ", ".join(map(str, sorted(station_ids))) or "none"
        raise ValueError(f"{where} = {sid}: not a base station of the scene; scene base station ids: {known}")
    return sid


def normalise_pose(pose: dict, sensor_counts: dict[int, int], station_ids: set[int] | None = None) -> dict:
    """Check one pose against the scene.

    Keys: ``id`` (an object of the scene), ``time_s``, ``position`` (3,) m in the room frame,
    ``quaternion`` (w, x, y, z) object→room, ``seen`` (one bool per sensor: it saw the laser),
    optional ``truth`` {position, quaternion} (an emulated run's ground truth, or None), optional
    ``station`` (the base station of the sweep that gave this pose, whose laser ``seen`` is about) and
    ``stations`` (the stations the estimate used); both must be stations of the scene (``station_ids``;
    None: not checked). Absent, they are None and the page draws no seen-by lines.
    """
    _check_keys(pose, POSE_KEYS, POSE_REQUIRED, "pose")
    oid = _object_id(pose["id"], "pose.id")
    if oid not in sensor_counts:
        known = ", ".join(map(str, sorted(sensor_counts))) or "none (call set_scene first)"
        raise ValueError(f"pose.id = {oid}: not an object of the scene; scene object ids: {known}")
    time_s = pose["time_s"]
    if isinstance(time_s, bool) or not isinstance(time_s, (int, float, np.number)) or not math.isfinite(time_s):
        raise ValueError(f"pose.time_s = {time_s!r}: must be a finite number of seconds")
    seen = list(pose["seen"]) if not isinstance(pose["seen"], (str, bytes)) else None
    if seen is None or len(seen) != sensor_counts[oid]:
        raise ValueError(f"pose.seen = {pose['seen']!r} for object {oid}: must be {sensor_counts[oid]} "
                         f"booleans, one per sensor")
    truth = pose.get("truth")
    if truth is not None:
        _check_keys(truth, {"position", "quaternion"}, {"position", "quaternion"}, "pose.truth")
        truth = {"position": _vector(truth["position"], 3, "pose.truth.position"),
                 "quaternion": _quaternion(truth["quaternion"], "pose.truth.quaternion")}
    station = pose.get("station")
    if station is not None:
        station = _station_id(station, "pose.station", station_ids)
    stations = pose.get("stations")
    if stations is not None:
        if isinstance(stations, (str, bytes, dict)) or not hasattr(stations, "__iter__"):
            raise ValueError(f"pose.stations = {stations!r}: must be a list of base station ids")
        stations = sorted({_station_id(s, f"pose.stations[{i}]", station_ids) for i, s in enumerate(stations)})
    return {"id": oid, "time_s": float(time_s), "position": _vector(pose["position"], 3, "pose.position"),
            "quaternion": _quaternion(pose["quaternion"], "pose.quaternion"),
            "seen": [bool(s) for s in seen], "truth": truth, "station": station, "stations": stations}


def normalise_stats(stats: dict) -> dict:
    """Check the panel's figures; a non-finite number becomes None (shown as a dash)."""
    if not isinstance(stats, dict):
        raise ValueError(f"stats must be a dict of name -> value, got {type(stats).__name__}")
    out = {}
    for key, value in stats.items():
        if not isinstance(key, str):
            raise ValueError(f"stats key {key!r}: must be a string")
        if isinstance(value, (bool, np.bool_, str)) or value is None:
            out[key] = value if not isinstance(value, np.bool_) else bool(value)
        elif isinstance(value, (int, float, np.number)):
            out[key] = float(value) if math.isfinite(value) else None
        else:
            raise ValueError(f"stats[{key!r}] = {value!r}: must be a number, string, boolean or None")
    return out
