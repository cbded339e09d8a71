"""Object trajectories: vectorised poses (R object->room, p) at arrays of times in seconds."""
from __future__ import annotations

import numpy as np

from . import trajectory_config as cfg
from .rows import Tiled


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from unit quaternions (..., 4), w first."""
    w, x, y, z = np.moveaxis(np.asarray(q, float), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def rotvec_to_matrix(r: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from rotation vectors (..., 3) (Rodrigues)."""
    r = np.asarray(r, float)
    theta = np.linalg.norm(r, axis=-1)[..., None, None]
    k = np.zeros(r.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -r[..., 2], r[..., 1], -r[..., 0]
    k[..., 1, 0], k[..., 2, 0], k[..., 2, 1] = r[..., 2], -r[..., 1], r[..., 0]
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta ** 2 / 6, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta ** 2 / 24, (1 - np.cos(safe)) / safe ** 2)
    return np.eye(3) + a * k + b * (k @ k)


def face_base(p: np.ndarray) -> np.ndarray:
    """Orientations (M, 3, 3) turning object +z towards the base origin, object x as near base x as can be."""
    p = np.asarray(p, float)
    # Component by component, each written straight into its column of the result (a broadcast over
    # rows of three costs more than the arithmetic); the two sums of squares stay einsum's over
    # (..., 3) arrays (a sum's rounding may follow its layout). The same operations, the same bits.
    out = np.empty(p.shape[:-1] + (3, 3))
    z0, z1, z2 = out[..., 0, 2], out[..., 1, 2], out[..., 2, 2]
    norm = np.sqrt(np.einsum("...i,...i->...", p, p))
    minus_p = -p
    for k, zk in enumerate((z0, z1, z2)):
        np.divide(minus_p[..., k], norm, out=zk)
    # x = base x minus its z part; where z is (nearly) along base x, base y instead.
    near = np.abs(z0) > 0.999
    x = np.empty(p.shape)
    minus_z0 = -z0
    np.multiply(minus_z0, z0, out=x[..., 0])
    x[..., 0] += 1.0
    np.multiply(minus_z0, z1, out=x[..., 1])
    np.multiply(minus_z0, z2, out=x[..., 2])
    if near.any():
        z = out[..., 2]
        x[near] = np.array([0.0, 1.0, 0.0]) - z[near, 1:2] * z[near]
    norm = np.sqrt(np.einsum("...i,...i->...", x, x))
    x0, x1, x2 = out[..., 0, 0], out[..., 1, 0], out[..., 2, 0]
    for k, xk in enumerate((x0, x1, x2)):
        np.divide(x[..., k], norm, out=xk)
    # y = z cross x
    np.subtract(z1 * x2, z2 * x1, out=out[..., 0, 1])
    np.subtract(z2 * x0, z0 * x2, out=out[..., 1, 1])
    np.subtract(z0 * x1, z1 * x0, out=out[..., 2, 1])
    return out


def _slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    dot = np.sum(q0 * q1, -1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)
    dot = np.abs(dot).clip(-1, 1)
    omega = np.arccos(dot)
    so = np.sin(omega)
    lin = so < 1e-9
    s0 = np.where(lin, 1 - u, np.sin((1 - u) * omega) / np.where(lin, 1, so))
    s1 = np.where(lin, u, np.sin(u * omega) / np.where(lin, 1, so))
    q = s0[:, None] * q0 + s1[:, None] * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


class Trajectory:
    """Poses of one object over time; `is_static` lets the crossing solver skip iterating."""

    is_static = False

    def positions(self, t: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def orientations(self, t: np.ndarray, p: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def pose(self, t) -> tuple[np.ndarray, np.ndarray]:
        """(R (M, 3, 3) object->base, p (M, 3)) at times t (M,) in seconds."""
        t = np.atleast_1d(np.asarray(t, float))
        p = self.positions(t)
        return self.orientations(t, p), p


class _FixedOrFacing(Trajectory):
    def __init__(self, orientation):
        self.fixed = None if orientation == "face-base" else quat_to_matrix(np.array(orientation))

    def orientations(self, t, p):
        if self.fixed is None:
            return face_base(p)
        return np.broadcast_to(self.fixed, (len(t), 3, 3))


class StaticTrajectory(_FixedOrFacing):
    is_static = True

    def __init__(self, c: cfg.Static):
        super().__init__(c.orientation)
        self.p = np.array(c.position_m)

    def positions(self, t):
        return np.broadcast_to(self.p, (len(t), 3))


class CircleTrajectory(_FixedOrFacing):
    def __init__(self, c: cfg.Circle):
        super().__init__(c.orientation)
        axis = np.array(c.axis) / np.linalg.norm(c.axis)
        ref = np.array([1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.array([0, 1.0, 0])
        self.u = np.cross(axis, np.cross(ref, axis))
        self.u /= np.linalg.norm(self.u)
        self.v = np.cross(axis, self.u)
        self.c, self.radius, self.omega, self.phase = np.array(c.center_m), c.radius_m, 2 * np.pi / c.period_s, c.phase_rad
        self._rows = tuple(Tiled(v[None, :], 0) for v in (self.c, self.u, self.v))   # (M, 3) per call's times

    def positions(self, t):
        a = self.omega * t + self.phase
        c, u, v = (rows(len(t)) for rows in self._rows)
        return c + self.radius * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * v)


class LissajousTrajectory(_FixedOrFacing):
    def __init__(self, c: cfg.Lissajous):
        super().__init__(c.orientation)
        self.c, self.a = np.array(c.center_m), np.array(c.amplitude_m)
        self.w, self.ph = 2 * np.pi * np.array(c.frequency_hz), np.array(c.phase_rad)
        self._rows = tuple(Tiled(v[None, :], 0) for v in (self.c, self.a, self.w, self.ph))   # (M, 3) per call's times

    def positions(self, t):
        # c + a sin(t w + ph), its products and sums between arrays of one shape (the same bits)
        c, a, w, ph = (rows(len(t)) for rows in self._rows)
        x = t[:, None] * w
        x += ph
        np.sin(x, out=x)
        x *= a
        x += c
        return x


class WaypointTrajectory(Trajectory):
    """Cubic Hermite positions with Catmull-Rom tangents (C1), slerped orientations."""

    def __init__(self, c: cfg.Waypoints):
        self.t = np.array(c.times_s)
        self.p = np.array(c.positions_m)
        self.loop = c.loop
        self.is_static = bool(np.all(self.p == self.p[0])) and c.orientations[0] == "face-base"
        n = len(self.t)
        idx_prev, idx_next = np.maximum(np.arange(n) - 1, 0), np.minimum(np.arange(n) + 1, n - 1)
        self.m = (self.p[idx_next] - self.p[idx_prev]) / (self.t[idx_next] - self.t[idx_prev])[:, None]
        self.q = None if c.orientations[0] == "face-base" else np.array(c.orientations)

    def _locate(self, t):
        if self.loop:
            t = self.t[0] + np.mod(t - self.t[0], self.t[-1] - self.t[0])
        t = np.clip(t, self.t[0], self.t[-1])
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2)
        h = self.t[i + 1] - self.t[i]
        return i, (t - self.t[i]) / h, h

    def positions(self, t):
        i, u, h = self._locate(t)
        u2, u3 = u * u, u * u * u
        h00, h10, h01, h11 = 2 * u3 - 3 * u2 + 1, u3 - 2 * u2 + u, -2 * u3 + 3 * u2, u3 - u2
        return (h00[:, None] * self.p[i] + (h10 * h)[:, None] * self.m[i]
                + h01[:, None] * self.p[i + 1] + (h11 * h)[:, None] * self.m[i + 1])

    def orientations(self, t, p):
        if self.q is None:
            return face_base(p)
        i, u, _ = self._locate(t)
        return quat_to_matrix(_slerp(self.q[i], self.q[i + 1], u))


class RandomTrajectory(Trajectory):
    """Sums of random sinusoids, scaled so that the box, speed and angular-rate bounds hold exactly."""

    HARMONICS = 4

    def __init__(self, c: cfg.RandomMotion, rng: np.random.Generator):
        h = self.HARMONICS
        self.c = np.array(c.center_m)
        self.f = rng.uniform(0.05, 0.5, (3, h))
        self.ph = rng.uniform(0, 2 * np.pi, (3, h))
        w = rng.uniform(0.2, 1.0, (3, h))
        extent, vmax = np.array(c.extent_m)[:, None], c.max_speed_m_s / np.sqrt(3)
        # Per axis: sum |a| <= extent and sum |a| 2 pi f <= max_speed / sqrt(3), so |v| <= max_speed.
        scale = np.minimum(extent / w.sum(1, keepdims=True),
                           vmax / (w * 2 * np.pi * self.f).sum(1, keepdims=True))
        self.a = w * scale
        self.g = rng.uniform(0.05, 0.5, (3, h))
        self.chi = rng.uniform(0, 2 * np.pi, (3, h))
        wb = rng.uniform(0.2, 1.0, (3, h))
        # Rotation vector r(t), per axis bounded by 1/sqrt(3) of each limit: |r| <= max tilt and
        # |omega| <= |dr/dt| <= max rate (the SO(3) Jacobian has norm <= 1).
        bscale = min(c.max_tilt_rad / np.sqrt(3) / wb.sum(1).max(),
                     c.max_angular_rate_rad_s / np.sqrt(3) / (wb * 2 * np.pi * self.g).sum(1).max())
        self.b = wb * bscale
        self.base = (face_base(self.c[None])[0] if c.orientation == "face-base"
                     else quat_to_matrix(np.array(c.orientation)))

    def positions(self, t):
        return self.c + np.einsum("kh,mkh->mk", self.a, np.sin(2 * np.pi * self.f * t[:, None, None] + self.ph))

    def orientations(self, t, p):
        r = np.einsum("kh,mkh->mk", self.b, np.sin(2 * np.pi * self.g * t[:, None, None] + self.chi))
        return self.base @ rotvec_to_matrix(r)


def build(c, rng: np.random.Generator) -> Trajectory:
    """The trajectory for a config dataclass; `rng` is this object's own stream (random motion only)."""
    if isinstance(c, cfg.Static):
        return StaticTrajectory(c)
    if isinstance(c, cfg.Circle):
        return CircleTrajectory(c)
    if isinstance(c, cfg.Lissajous):
        return LissajousTrajectory(c)
    if isinstance(c, cfg.Waypoints):
        return WaypointTrajectory(c)
    if isinstance(c, cfg.RandomMotion):
        return RandomTrajectory(c, rng)
    raise TypeError(f"not a trajectory config: {c!r}")
