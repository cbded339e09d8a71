"""Shared helpers for the emulator tests: small worlds built directly, and pulses read back from edges."""
from __future__ import annotations

import tomllib
from fractions import Fraction
from importlib import resources

import numpy as np

from emulator import WorldConfig
from emulator.config import ObjectConfig
from emulator.trajectory_config import Static
from protocol.constellation import Constellation

SYNC_P1 = {0: 60e-6, 1: 100e-6}   # docs/architecture.md: P1 width by axis


def preset_table(name: str) -> dict:
    return tomllib.loads((resources.files("emulator") / "presets" / f"{name}.toml").read_text())


def world_config(preset: str = "ideal", objects=None, **tables) -> WorldConfig:
    """A preset's world with other objects and some tables overridden (dicts merged one level deep)."""
    table = preset_table(preset)
    table.pop("objects", None)
    for key, value in tables.items():
        table[key] = {**table.get(key, {}), **value}
    cfg = WorldConfig.from_table(table)
    return WorldConfig(cfg.base_station, cfg.laser, cfg.blinker, cfg.front_end, cfg.imperfections,
                       cfg.occluders, tuple(objects or ()))


def point_object(positions, normals=None, orientation=(1.0, 0.0, 0.0, 0.0)) -> ObjectConfig:
    """An object at the origin whose sensors sit at the given base-frame positions (identity pose)."""
    positions = np.asarray(positions, float)
    if normals is None:  # face the base station
        normals = -positions / np.linalg.norm(positions, axis=1, keepdims=True)
    return ObjectConfig(Constellation("test", positions, np.asarray(normals, float)),
                        Static((0.0, 0.0, 0.0), orientation))


def bearing(az: float, el: float) -> np.ndarray:
    """Unit vector with sweep-plane angles (az, el): (cos az sin el, sin az sin el, sin az cos el), normalised."""
    d = np.array([np.cos(az) * np.sin(el), np.sin(az) * np.sin(el), np.sin(az) * np.cos(el)])
    return d / np.linalg.norm(d)


def pulses(edges, object_id=0, sensor=0):
    """(rise, fall) integer ps arrays of one sensor's pulses."""
    mine = [e for e in edges if e.object_id == object_id and e.sensor == sensor]
    rise = np.array([e.time_ps for e in mine if e.rising], np.int64)
    fall = np.array([e.time_ps for e in mine if not e.rising], np.int64)
    assert len(rise) == len(fall) and all(e.rising == (i % 2 == 0) for i, e in enumerate(mine))
    return rise, fall


def split_pulses(rise, fall, spacing_s=150e-6):
    """Classify pulses: a sync is P1 (width says the axis) followed by P2 at the station's spacing
    (a laser pulse at close range can be as wide as a P1, so the width alone is not enough).
    Returns (syncs [(axis, ref_ps)], lasers [(rise, fall)])."""
    syncs, lasers = [], []
    i = 0
    while i < len(rise):
        width = (fall[i] - rise[i]) * 1e-12
        axis = next((a for a, w in SYNC_P1.items() if abs(width - w) < 8e-6), None)
        paired = i + 1 < len(rise) and abs((rise[i + 1] - rise[i]) * 1e-12 - spacing_s) < 8e-6
        if axis is not None and paired:
            # reference = P1's centre minus half its nominal width (the flood's 50 % start)
            syncs.append((axis, (rise[i] + fall[i]) / 2 - SYNC_P1[axis] * 1e12 / 2))
            i += 2  # P1 and P2
            continue
        lasers.append((rise[i], fall[i]))
        i += 1
    return syncs, lasers


def sweep_angles(edges, object_id=0, sensor=0):
    """Angles measured as a firmware would: 2 pi (laser centre - sync ref) / previous sync-to-sync period."""
    rise, fall = pulses(edges, object_id, sensor)
    syncs, lasers = split_pulses(rise, fall)
    refs = {0: [], 1: []}
    out = {0: [], 1: []}
    events = sorted([(ref, "s", axis) for axis, ref in syncs] + [((r + f) / 2, "l", None) for r, f in lasers])
    current, first_seen = None, False
    for t, kind, axis in events:
        if kind == "s":
            refs[axis].append(t)
            current, first_seen = axis, False
        elif current is not None and not first_seen and len(refs[current]) >= 2:
            period = refs[current][-1] - refs[current][-2]
            out[current].append(2 * np.pi * (t - refs[current][-1]) / period)
            first_seen = True  # keep the first pulse of a sweep (later ones are reflections)
    return np.array(out[0]), np.array(out[1])


T0 = Fraction(10**12, 15)  # rotor period at 15 Hz, ps, exact


def advance_all(world, ends) -> tuple[list, list]:
    """Every edge and crossing of ``world`` advanced to each of ``ends`` in turn."""
    edges, crossings = [], []
    for until in ends:
        edges += world.advance(until)
        crossings += world.take_crossings()
    return edges, crossings


def crossing_key(c) -> tuple:
    """A crossing's every field to the bit (angle and position as their bytes), for exact comparisons."""
    return (c.time_ps, c.object_id, c.sensor, c.axis, c.station, c.lit, type(c.time_ps), type(c.lit),
            np.float64(c.angle_rad).tobytes(), np.asarray(c.position, np.float64).tobytes(), np.shape(c.position))


def mixed_rig(preset: str, count: int = 4, **room) -> WorldConfig:
    """A preset's world with the first ``count`` of four objects of different sizes (3 and 4 sensors): a
    moving one with a body that shades its own sensors, a still one, a circling one, a randomly moving
    one; a room occluder in the light's way; ``room`` overrides the preset's [room]."""
    table = preset_table(preset)
    table["room"] = {**table.get("room", {}), **room}
    if room.get("sharing") == "free-running":
        for k, st in enumerate(table["base_stations"]):
            st["rotor_rate_hz"], st["first_sync_s"] = 15.0 + 0.04 * k, 0.001 + 0.013 * k
    table["occluders"] = [{"center_m": [0.1, 0.9, 0.05], "radius_m": 0.12}]
    table["objects"] = [
        {"constellation": "paper-triangle", "trajectory": {"type": "lissajous", "center_m": [0.0, 1.5, 0.0],
                                                           "amplitude_m": [0.3, 0.1, 0.1], "frequency_hz": [0.3, 0.2, 0.25]},
         "body": [{"center_m": [0.0, 0.0, -0.02], "radius_m": 0.015}]},
        {"constellation": "quad", "trajectory": {"type": "static", "position_m": [-0.4, 1.8, 0.2],
                                                                              "orientation": "face-base"}},
        {"constellation": "quad", "trajectory": {"type": "circle", "center_m": [-0.2, 1.6, 0.0], "radius_m": 0.15,
                                                 "period_s": 3.0}},
        {"constellation": "paper-triangle", "trajectory": {"type": "random", "center_m": [0.1, 2.0, -0.1],
                                                           "extent_m": [0.2, 0.2, 0.1]}},
    ][:count]
    return WorldConfig.from_table(table)
