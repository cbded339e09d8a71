"""From Sweep ticks to sweep-plane angles, and the plane model every angle stands for.

Each measured angle says: the sensor lies on one known plane, the fan of that rotor at that
angle. Ideal base station: the azimuth fan at angle φ is the plane through the z axis with normal
(-sin φ, cos φ, 0), so tan φ = y/x; the elevation fan is the plane through the x axis with normal
(0, cos φ, -sin φ), so tan φ = y/z. A real base station adds, per rotor k (R1 = azimuth, R2 =
elevation): its axis displaced to pass through ``offset_rk``; its fan turned by ``tilt[k]``
right-handedly about the fan's central ray u(φ), which turns the normal towards u × n0,

    n_k(φ) = cos(tilt_k) · n0_k(φ) + sin(tilt_k) · a_k,   a_1 = u × n0 = z, a_2 = u × n0 = −x,
    plane:  n_k(φ) · (p − o_k) = 0;

a phase offset: the board measures φ_measured = φ_plane + phase[k] (sync not exactly at 0);
and a once-per-revolution angle error (Lighthouse's "gib" terms; a rotor's wobble is one),

    φ_measured = φ_plane + phase[k] + gib_sin[k] · sin(φ_plane) + gib_cos[k] · cos(φ_plane).

The emulator's base-station geometry must follow the same definitions (docs/host.md).

Several base stations: each has its own frame as above, and its pose in the room frame,
room_point = R_k · station_point + t_k (``StationPose``); the angles of station k are predicted
from the room point moved into its frame, R_kᵀ (room_point − t_k).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from protocol.messages import PulseFlags, Sweep

from .geometry import rotation_from_quaternion


def angle_resolution(period_ticks: float) -> float:
    """One timer tick as a sweep angle (rad): 2π over the ticks of one rotor revolution."""
    if not period_ticks > 0:
        raise ValueError(f"period_ticks is {period_ticks!r}; must be > 0")
    return 2.0 * math.pi / period_ticks


# The paper's board (72 MHz timer, 15 Hz rotors: 4.8 million ticks a revolution), 1.309 µrad: the
# default of the library calls that take an angle noise. The host pipeline never uses it: it takes
# the resolution from each board's measured rotor period.
ANGLE_RESOLUTION = angle_resolution(72e6 / 15.0)

TIMINGS = ("centre", "rising")
GIB_LIMIT = 0.1   # rad: |gib_sin|, |gib_cos| below this (Calibration.__post_init__)


def _vec3(value, name: str) -> tuple[float, float, float]:
    try:
        out = tuple(float(v) for v in value)
    except TypeError:
        raise ValueError(f"Calibration.{name} = {value!r}: must be 3 numbers (metres)") from None
    if len(out) != 3 or not all(math.isfinite(v) for v in out):
        raise ValueError(f"Calibration.{name} = {value!r}: must be 3 finite numbers (metres)")
    return out


def _pair(value, name: str, limit: float) -> tuple[float, float]:
    try:
        out = tuple(float(v) for v in value)
    except TypeError:
        raise ValueError(f"Calibration.{name} = {value!r}: must be 2 numbers (radians)") from None
    if len(out) != 2 or not all(math.isfinite(v) and abs(v) < limit for v in out):
        raise ValueError(f"Calibration.{name} = {value!r}: must be 2 finite numbers in radians, "
                         f"|value| < {limit:g}")
    return out


@dataclass(frozen=True)
class Calibration:
    """Base-station calibration; the defaults (all zero) are the ideal base station.

    offset_r1, offset_r2: a point on each rotor's axis, metres, base frame (R1 azimuth, R2 elevation).
    tilt: (azimuth fan, elevation fan) right-handed turn about the fan's central ray, radians.
    phase: (azimuth, elevation) offset added to the true plane angle by the sync timing, radians.
    gib_sin, gib_cos: (azimuth, elevation) once-per-revolution angle error, radians: the measured
    angle gains gib_sin · sin(φ) + gib_cos · cos(φ) of the plane angle φ.
    """

    offset_r1: tuple[float, float, float] = (0.0, 0.0, 0.0)
    offset_r2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tilt: tuple[float, float] = (0.0, 0.0)
    phase: tuple[float, float] = (0.0, 0.0)
    gib_sin: tuple[float, float] = (0.0, 0.0)
    gib_cos: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "offset_r1", _vec3(self.offset_r1, "offset_r1"))
        object.__setattr__(self, "offset_r2", _vec3(self.offset_r2, "offset_r2"))
        object.__setattr__(self, "tilt", _pair(self.tilt, "tilt", 0.5))
        object.__setattr__(self, "phase", _pair(self.phase, "phase", math.pi))
        # Below GIB_LIMIT the measured angle stays a monotonic function of the plane angle (its
        # derivative 1 + gib_sin cos φ − gib_cos sin φ > 1 − √2 · 0.1), so plane() can invert it.
        object.__setattr__(self, "gib_sin", _pair(self.gib_sin, "gib_sin", GIB_LIMIT))
        object.__setattr__(self, "gib_cos", _pair(self.gib_cos, "gib_cos", GIB_LIMIT))

    @property
    def is_ideal(self) -> bool:
        """True when every parameter is zero."""
        return not any(self.offset_r1 + self.offset_r2 + self.tilt + self.phase + self.gib_sin + self.gib_cos)

    @property
    def has_gib(self) -> bool:
        """True when a once-per-revolution term is set."""
        return any(self.gib_sin + self.gib_cos)

    def plane_angle(self, axis: int, measured):
        """The plane angle φ (minus nothing) whose measured angle is ``measured``: the inverse of
        φ + phase + gib_sin sin φ + gib_cos cos φ, by Newton's method (a few steps: the terms are small)."""
        axis = _check_axis(axis)
        target = np.asarray(measured, float) - self.phase[axis]
        gs, gc = self.gib_sin[axis], self.gib_cos[axis]
        if not (gs or gc):
            return target
        phi = target
        for _ in range(8):
            phi = phi - (phi + gs * np.sin(phi) + gc * np.cos(phi) - target) / (1.0 + gs * np.cos(phi) - gc * np.sin(phi))
        return phi

    def offset(self, axis: int) -> np.ndarray:
        """The point on rotor ``axis``'s rotation axis (3,), metres."""
        return np.array(self.offset_r1 if axis == 0 else self.offset_r2)


IDEAL = Calibration()


def _finite(value, name: str, n: int, unit: str) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in value)
    except TypeError:
        raise ValueError(f"StationPose.{name} = {value!r}: must be {n} numbers{unit}") from None
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise ValueError(f"StationPose.{name} = {value!r}: must be {n} finite numbers{unit}")
    return out


@dataclass(frozen=True)
class StationPose:
    """A base station's pose in the room frame: room_point = rotation · station_point + position.

    position: the station's origin in the room frame, metres; orientation: the unit quaternion
    (w, x, y, z) rotating station-frame vectors into the room frame (normalised here).
    """

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _finite(self.position, "position", 3, " (metres)"))
        q = _finite(self.orientation, "orientation", 4, " (a quaternion w, x, y, z)")
        norm = math.sqrt(sum(v * v for v in q))
        if not norm > 0.0:
            raise ValueError(f"StationPose.orientation = {self.orientation!r}: must be a unit quaternion, not zero")
        object.__setattr__(self, "orientation", tuple(v / norm for v in q))

    @property
    def is_identity(self) -> bool:
        """True when the station frame is the room frame."""
        return self.position == (0.0, 0.0, 0.0) and self.rotation_tuple == (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)

    @cached_property
    def rotation(self) -> np.ndarray:
        """R (3, 3), station → room."""
        R = rotation_from_quaternion(self.orientation)
        R.flags.writeable = False
        return R

    @cached_property
    def rotation_tuple(self) -> tuple:
        """R as a row-major 9-tuple of floats."""
        return tuple(self.rotation.ravel().tolist())

    def to_station(self, points):
        """Room-frame points (…, 3) in the station frame: Rᵀ (p − t)."""
        return (np.asarray(points, float) - np.array(self.position)) @ self.rotation

    def to_room(self, points):
        """Station-frame points (…, 3) in the room frame: R p + t."""
        return np.asarray(points, float) @ self.rotation.T + np.array(self.position)

    def pose_to_station(self, rotation, position):
        """An object pose (object → room rotation, room position) as seen in the station frame."""
        R = self.rotation
        return R.T @ np.asarray(rotation, float), self.to_station(position)

    def pose_to_room(self, rotation, position):
        """An object pose in the station frame as a room-frame pose."""
        return self.rotation @ np.asarray(rotation, float), self.to_room(position)

    def covariance_to_room(self, covariance):
        """A 6×6 (position, rotation vector) covariance from the station frame into the room frame."""
        T = np.zeros((6, 6))
        T[:3, :3] = T[3:, 3:] = self.rotation
        return T @ np.asarray(covariance, float) @ T.T


IDENTITY = StationPose()


def _check_axis(axis: int) -> int:
    if axis not in (0, 1):
        raise ValueError(f"axis is {axis!r}; allowed 0 (azimuth) or 1 (elevation)")
    return int(axis)


_SEEN, _NO_FALL = int(PulseFlags.SEEN), int(PulseFlags.NO_FALL)  # plain ints: IntFlag's & is slow
assert _SEEN | _NO_FALL == 0x09   # sweep_angles_times' test of both at once


def _ticks(pulses, timing: str) -> list:
    """sweep_ticks' numbers as a list of floats (NaN where not usable)."""
    rising = timing == "rising"
    out = []
    for pulse in pulses:
        flags = int(pulse.flags)     # a plain int: IntFlag's & is slow
        if not flags & _SEEN:
            out.append(math.nan)
        elif rising:
            out.append(float(pulse.rise))
        elif not flags & _NO_FALL:
            # The rising edge moves with pulse amplitude (range, incidence), the centre does not.
            # Without a falling edge there is no centre; a rising edge would be biased by half a
            # pulse width (about 1 mrad at 1 m), far beyond the noise, so the sensor is dropped.
            out.append(0.5 * (pulse.rise + pulse.fall))
        else:
            out.append(math.nan)
    return out


def _check_timing(timing: str) -> None:
    if timing not in TIMINGS:
        raise ValueError(f"timing is {timing!r}; allowed: {', '.join(TIMINGS)}")


def _check_period(sweep: Sweep) -> None:
    if sweep.period_ticks <= 0:
        raise ValueError(f"Sweep {sweep.sweep_index}: period_ticks is {sweep.period_ticks}; must be > 0")


def _check_tick_hz(tick_hz: float) -> None:
    if not tick_hz > 0:
        raise ValueError(f"tick_hz is {tick_hz!r}; must be > 0")


def sweep_ticks(sweep: Sweep, *, timing: str = "centre") -> np.ndarray:
    """Each sensor's crossing time in ticks after the sync (N,), float, NaN where not usable."""
    _check_timing(timing)
    return np.array(_ticks(sweep.pulses, timing), dtype=float)


def sweep_angles(sweep: Sweep, *, timing: str = "centre") -> np.ndarray:
    """Measured sweep angles (N,) in radians, 2π · ticks / period_ticks; NaN where not seen.

    These are the board's raw angles: Calibration.phase is applied by the plane model, not here.
    """
    _check_period(sweep)
    return sweep_ticks(sweep, timing=timing) * (2.0 * math.pi / sweep.period_ticks)


def sweep_times(sweep: Sweep, tick_hz: float, *, timing: str = "centre") -> np.ndarray:
    """When each sensor was crossed (N,), seconds on the board's clock: (sync_tick + ticks) / tick_hz."""
    _check_tick_hz(tick_hz)
    return (sweep.sync_tick + sweep_ticks(sweep, timing=timing)) / tick_hz


def sweep_angles_times(sweep: Sweep, tick_hz: float, *, timing: str = "centre") -> tuple[np.ndarray, np.ndarray]:
    """(sweep_angles, sweep_times) of one sweep from one pass over its pulses: the same numbers, the
    same errors (the pipeline's per-sweep call)."""
    if sweep.period_ticks <= 0 or timing not in TIMINGS or not tick_hz > 0:
        _check_period(sweep)    # each raises its own error, in sweep_angles' and sweep_times' order
        _check_timing(timing)
        _check_tick_hz(tick_hz)
    if timing == "centre":      # _ticks' numbers, in one comprehension: SEEN (0x01) and not NO_FALL (0x08)
        nan = math.nan
        ticks = [0.5 * (p.rise + p.fall) if p.flags & 0x09 == 0x01 else nan for p in sweep.pulses]
    else:
        ticks = _ticks(sweep.pulses, timing)
    # Python floats round as numpy's elementwise float64 operations do (the same numbers), and
    # cost less than numpy's calls on a handful of them.
    scale, sync = 2.0 * math.pi / sweep.period_ticks, sweep.sync_tick
    return (np.array([t * scale for t in ticks], dtype=float),
            np.array([(sync + t) / tick_hz for t in ticks], dtype=float))


def plane(axis: int, angle: float, calibration: Calibration = IDEAL) -> tuple[np.ndarray, float]:
    """The fan plane of rotor ``axis`` at measured ``angle``: (unit normal (3,), offset), n · p = offset."""
    axis = _check_axis(axis)
    phi = float(calibration.plane_angle(axis, angle))
    c, s = math.cos(phi), math.sin(phi)
    if axis == 0:
        n0, a = np.array([-s, c, 0.0]), np.array([0.0, 0.0, 1.0])
    else:
        n0, a = np.array([0.0, c, -s]), np.array([-1.0, 0.0, 0.0])
    t = calibration.tilt[axis]
    n = math.cos(t) * n0 + math.sin(t) * a
    return n, float(n @ calibration.offset(axis))


def predict_angles(points: np.ndarray, axis: int, calibration: Calibration = IDEAL,
                   *, gradient: bool = False, station: StationPose | None = None):
    """Measured angle (…,) that rotor ``axis`` gives for base-frame points (…, 3); with gradient=True
    also d angle / d point (…, 3). With ``station`` the points are room-frame points and the angle
    is that station's (its frame: station.to_station); the gradient is then w.r.t. the room point.

    φ = atan2(b, a) ± asin(c · tan(tilt) / hypot(a, b)), with (a, b, c) the point relative to the
    rotor axis: (x, y, z) and + for azimuth, (z, y, x) and − for elevation; the measured angle is
    φ + phase + gib_sin sin φ + gib_cos cos φ.
    """
    axis = _check_axis(axis)
    if station is not None and not station.is_identity:
        out = predict_angles(station.to_station(points), axis, calibration, gradient=gradient)
        if not gradient:
            return out
        angle, g = out
        return angle, g @ station.rotation.T      # d/d room = (d/d station) Rᵀ
    q = np.asarray(points, float) - calibration.offset(axis)
    if axis == 0:
        a, b, c = q[..., 0], q[..., 1], q[..., 2]
    else:
        a, b, c = q[..., 2], q[..., 1], q[..., 0]
    rho2 = a * a + b * b
    gs, gcos = calibration.gib_sin[axis], calibration.gib_cos[axis]
    gib = bool(gs or gcos)
    # Without gib terms the phase goes first (the order these numbers were always computed in);
    # with them it comes last, the terms being of the plane angle φ.
    angle = np.arctan2(b, a) + (0.0 if gib else calibration.phase[axis])
    t = math.tan(calibration.tilt[axis]) * (1.0 if axis == 0 else -1.0)   # a_2 = −x
    if t != 0.0:
        rho = np.sqrt(rho2)
        w = c * t / rho
        angle = angle + np.arcsin(w)
    if gib:
        sin, cos = np.sin(angle), np.cos(angle)
        factor = 1.0 + gs * cos - gcos * sin      # d measured / d φ
        angle = angle + gs * sin + gcos * cos + calibration.phase[axis]
    if not gradient:
        return angle
    if t == 0.0:
        ga, gb, gc = -b / rho2, a / rho2, np.zeros_like(a)
    else:
        k = 1.0 / np.sqrt(1.0 - w * w)
        ga = -b / rho2 - w * k * a / rho2
        gb = a / rho2 - w * k * b / rho2
        gc = t * k / rho
    if gib:
        ga, gb, gc = ga * factor, gb * factor, gc * factor
    g = np.stack([ga, gb, gc] if axis == 0 else [gc, gb, ga], axis=-1)
    return angle, g


def wrap(angle):
    """Angle difference wrapped into [-π, π)."""
    return (np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi
