"""Synthetic calibration data from a forward model written here, independent of host.calibrate: room
point -> station frame -> the rotor angle at which the (tilted, offset) fan plane contains the point,
found by Newton's method on the plane equation itself -> + phase + gib terms; time-division turns by
whole revolutions, each angle at its own crossing time with the object where it is at that time."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from host.calibrate.samples import Observations

PERIOD = 1.0 / 15.0


def rot(axis, angle):
    """Rotation matrix about a unit axis (Rodrigues), written out."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def look_at(position, target):
    """Station -> room rotation with station +y towards target, station +z as near room +z as can be."""
    y = np.asarray(target, float) - position
    y /= np.linalg.norm(y)
    x = np.cross(y, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    z = np.cross(x, y)
    return np.column_stack([x, y, z])


@dataclass
class Station:
    rotation: np.ndarray
    position: np.ndarray
    offset_r1: np.ndarray = field(default_factory=lambda: np.zeros(3))
    offset_r2: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tilt: tuple = (0.0, 0.0)
    phase: tuple = (0.0, 0.0)
    gib_sin: tuple = (0.0, 0.0)
    gib_cos: tuple = (0.0, 0.0)


def plane_angle(q, axis, tilt):
    """Rotor angle whose fan contains q (station frame, relative to the axis point): Newton on
    n(phi) . q = 0 with n = cos t n0(phi) + sin t a, n0 and a as docs/host.md defines them."""
    if axis == 0:
        n0 = lambda p: np.array([-math.sin(p), math.cos(p), 0.0])
        dn0 = lambda p: np.array([-math.cos(p), -math.sin(p), 0.0])
        a = np.array([0.0, 0.0, 1.0])
        phi = math.atan2(q[1], q[0])
    else:
        n0 = lambda p: np.array([0.0, math.cos(p), -math.sin(p)])
        dn0 = lambda p: np.array([0.0, -math.sin(p), -math.cos(p)])
        a = np.array([-1.0, 0.0, 0.0])
        phi = math.atan2(q[1], q[2])
    for _ in range(50):
        f = (math.cos(tilt) * n0(phi) + math.sin(tilt) * a) @ q
        df = math.cos(tilt) * dn0(phi) @ q
        step = f / df
        phi -= step
        if abs(step) < 1e-17:
            break
    return phi


def measured(st: Station, room_point, axis):
    """The angle station ``st``'s rotor ``axis`` measures for a room point (rad, in [0, 2 pi))."""
    q = st.rotation.T @ (room_point - st.position)
    q = q - (st.offset_r1 if axis == 0 else st.offset_r2)
    a = plane_angle(q, axis, st.tilt[axis])
    m = a + st.phase[axis] + st.gib_sin[axis] * math.sin(a) + st.gib_cos[axis] * math.cos(a)
    return m % (2 * math.pi)


def cubic_motion(rng, duration, centre=(0.0, 0.0, 1.0), extent=0.6, turn=0.0):
    """A smooth motion: position a cubic polynomial in time through the room; orientation face-up,
    turned about a fixed axis by an angle cubic in time (``turn`` rad over the run)."""
    c = rng.uniform(-1, 1, (4, 3)) * extent
    c[0] = centre
    axis = rng.normal(size=3)
    k = rng.uniform(-1, 1, 4) * turn

    def pose(t):
        u = t / duration - 0.5
        p = c[0] + c[1] * u + c[2] * u ** 2 + c[3] * u ** 3 * 2
        return rot(axis, k[0] + k[1] * u + k[2] * u * u + k[3] * u ** 3), p
    return pose


def sine_motion(rng, centre=(0.0, 0.0, 1.0), extent=0.8, speed=0.4, tilt=0.4):
    """A hand-like motion: sums of sinusoids (0.05-0.5 Hz), turning by up to ``tilt`` rad."""
    f = rng.uniform(0.05, 0.5, (3, 3))
    ph = rng.uniform(0, 2 * np.pi, (3, 3))
    amp = rng.uniform(0.2, 1.0, (3, 3))
    amp *= np.minimum(extent / amp.sum(1, keepdims=True), speed / np.sqrt(3) / (amp * 2 * np.pi * f).sum(1, keepdims=True))
    g = rng.uniform(0.05, 0.3, (3, 2))
    chi = rng.uniform(0, 2 * np.pi, (3, 2))
    b = rng.uniform(0.2, 1.0, (3, 2)) * tilt / 2 / np.sqrt(3)

    def pose(t):
        p = np.asarray(centre) + np.sum(amp * np.sin(2 * np.pi * f * t + ph), 1)
        r = np.sum(b * np.sin(2 * np.pi * g * t + chi), 1)
        n = np.linalg.norm(r)
        return (rot(r, n) if n > 0 else np.eye(3)), p
    return pose


def observe(stations, pose, points, duration, *, rng=None, white=0.0, shared=0.0, t0=0.001,
            period=PERIOD, ids=None):
    """Observations of ``points`` (object frame) moving by ``pose(t)`` -> (R, p), time division."""
    S = len(stations)
    cols = {k: [] for k in ("station", "axis", "sensor", "sweep", "angle", "time")}
    sweep = 0
    revolutions = int(duration / period)
    for r in range(revolutions):
        k = r % S
        for axis in (0, 1):
            start = t0 + r * period + axis * period / 2
            offset = rng.normal() * shared if shared else 0.0
            for i, s in enumerate(points):
                t = start + 0.25 * period
                for _ in range(8):  # the crossing time depends on where the object is then
                    R, p = pose(t)
                    m = measured(stations[k], R @ s + p, axis)
                    t = start + m / (2 * math.pi) * period
                if not (0.2 < m < 2.9):
                    continue
                noise = offset + (rng.normal() * white if white else 0.0)
                for key, v in zip(cols, (k, axis, i, sweep, m + noise, t)):
                    cols[key].append(v)
            sweep += 1
    return Observations(tuple(ids or range(S)), np.array(cols["station"]), np.array(cols["axis"]),
                        np.array(cols["sensor"]), np.array(cols["sweep"]), np.array(cols["angle"], float),
                        np.array(cols["time"], float), period)


def two_stations(calibrated=True):
    """Two stations high in opposite corners of a 5 x 5 m room, looking at its centre; the first is the
    room frame (identity), as the calibration's gauge puts it."""
    p1 = np.array([-2.4, -2.4, 2.5])
    p2 = np.array([2.4, 2.4, 2.4])
    r1, r2 = look_at(p1, [0, 0, 1.0]), look_at(p2, [0, 0, 1.0])
    # express everything in station 0's frame
    to0 = r1.T
    a = Station(np.eye(3), np.zeros(3))
    b = Station(to0 @ r2, to0 @ (p2 - p1))
    if calibrated:
        a.offset_r2 = np.array([0.0, 0.004, -0.035])
        a.tilt, a.phase = (0.001, -0.0015), (2e-4, -1e-4)
        a.gib_sin, a.gib_cos = (1.5e-4, -1e-4), (1e-4, 2e-4)
        b.offset_r2 = np.array([0.0, -0.003, -0.035])
        b.tilt, b.phase = (-0.0008, 0.0012), (-1e-4, 3e-4)
        b.gib_sin, b.gib_cos = (-2e-4, 1e-4), (5e-5, -1.5e-4)
    return [a, b], to0, p1
