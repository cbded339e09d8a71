"""The EKF algebra of one track hypothesis: an error-state extended Kalman filter over 12 states.

State: position p and velocity v (room frame: with one base station at the identity, its frame),
orientation R (object→room) with its error as a small room-frame rotation vector δθ, and angular
velocity ω (room frame). Motion model: constant
velocity and constant angular velocity driven by white acceleration noise (``process_noise``).
Measurement: the angles of one sweep, each sensor crossed at its own time offset, predicted from
the state moved to that time (``Hypothesis.measure``). The policy — which hypotheses live, gating,
noise adaptation — is host/filter.py's. host/native/ekf.c is the same algebra in C, which the
tracker runs when it is built; this module stays the reference it is tested against.
"""
from __future__ import annotations

import math

import numpy as np

from host.solvers import scalar


class Hypothesis:
    """One EKF: nominal state and 12×12 error covariance, with its cumulative innovation score.
    The nominal state is kept in floats (p, v, w 3-tuples, R a row-major 9-tuple): numpy's
    per-call overhead on 3-vectors would cost more than the arithmetic."""

    __slots__ = ("p", "v", "R", "w", "P", "t", "score", "age", "b", "Pxb", "Pbb")

    def __init__(self, R, p, P, t):
        self.p, self.v = tuple(np.asarray(p, float).tolist()), (0.0, 0.0, 0.0)
        self.R, self.w = tuple(np.asarray(R, float).ravel().tolist()), (0.0, 0.0, 0.0)
        self.P, self.t, self.score, self.age = P, t, 0.0, 0
        # Per-crossing updates: the angle error common to the current sweep (the rotor's), its
        # estimate b, its covariance with the state Pxb (12,) and its variance Pbb (host/filter.py).
        self.b, self.Pxb, self.Pbb = 0.0, np.zeros(12), 0.0

    def predict(self, t: float, q_acc: float, q_ang: float) -> None:
        """Move the state and its covariance to time t under the constant-velocity model."""
        dt = t - self.t
        if dt <= 0.0:
            return
        (px, py, pz), (vx, vy, vz), (wx, wy, wz) = self.p, self.v, self.w
        self.p = (px + vx * dt, py + vy * dt, pz + vz * dt)
        self.R = scalar.matmul3(scalar.rotation_from_vector(wx * dt, wy * dt, wz * dt), self.R)
        F = EYE12 + dt * _RATE_TO_VALUE
        P = F @ self.P @ F.T
        self.Pxb = F @ self.Pxb   # the sweep's angle error is constant: only the state moves
        P.ravel()[_Q_INDEX] += _q_values(dt, q_acc, q_ang)
        self.P = P
        self.t = t

    def measure(self, points, seen, axis, model, dts, z, station=None):
        """Innovations ν (K,) of the angles z of the seen sensors, crossed at offsets dts from
        self.t, and H (K, 12); both views of one array. ``station``: the pose (R 9-tuple, t)
        of the base station that measured them in the room frame the state is in (None: the
        state's frame is that station's)."""
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = self.R
        (px, py, pz), (vx, vy, vz), (wx, wy, wz) = self.p, self.v, self.w
        ox, oy, oz = model.o0 if axis == 0 else model.o1
        t, phase = (model.t0, model.ph0) if axis == 0 else (model.t1, model.ph1)
        g = model.g0 if axis == 0 else model.g1
        if station is not None:
            (k00, k01, k02, k10, k11, k12, k20, k21, k22), (tx, ty, tz) = station
        rows = []
        for i in seen:
            sx, sy, sz = points[i]
            dt = dts[i]
            # Exact rotation to each sensor's time: ω dt is up to ~0.1 rad for a fast-turning object.
            m0, m1, m2, m3, m4, m5, m6, m7, m8 = scalar.rotation_from_vector(wx * dt, wy * dt, wz * dt)
            ax = r00 * sx + r01 * sy + r02 * sz
            ay = r10 * sx + r11 * sy + r12 * sz
            az = r20 * sx + r21 * sy + r22 * sz
            ux, uy, uz = m0 * ax + m1 * ay + m2 * az, m3 * ax + m4 * ay + m5 * az, m6 * ax + m7 * ay + m8 * az
            X, Y, Z = ux + px + vx * dt, uy + py + vy * dt, uz + pz + vz * dt
            if station is not None:
                # Into the station's frame, Rₖᵀ (q − tₖ); the gradient back into the room's, Rₖ g.
                dx, dy, dz = X - tx, Y - ty, Z - tz
                X = k00 * dx + k10 * dy + k20 * dz
                Y = k01 * dx + k11 * dy + k21 * dz
                Z = k02 * dx + k12 * dy + k22 * dz
            if axis == 0:
                angle, gx, gy, gz = scalar.angle_gradient(X - ox, Y - oy, Z - oz, t)
            else:
                angle, gz, gy, gx = scalar.angle_gradient(Z - oz, Y - oy, X - ox, t)
            if g is not None:
                angle, gx, gy, gz = scalar.gib(angle, gx, gy, gz, g)
            if station is not None:
                gx, gy, gz = (k00 * gx + k01 * gy + k02 * gz, k10 * gx + k11 * gy + k12 * gz,
                              k20 * gx + k21 * gy + k22 * gz)
            cx, cy, cz = uy * gz - uz * gy, uz * gx - ux * gz, ux * gy - uy * gx
            rows += (gx, gy, gz, gx * dt, gy * dt, gz * dt, cx, cy, cz, cx * dt, cy * dt, cz * dt,
                     scalar.wrap(z[i] - angle - phase))
        A = np.array(rows).reshape(-1, 13)
        return A[:, 12], A[:, :12]

    def inject(self, dx) -> None:
        """Add an error-state correction dx (12,) to the nominal state."""
        d = dx.tolist()
        p, v, w = self.p, self.v, self.w
        self.p = (p[0] + d[0], p[1] + d[1], p[2] + d[2])
        self.v = (v[0] + d[3], v[1] + d[4], v[2] + d[5])
        self.R = scalar.matmul3(scalar.rotation_from_vector(d[6], d[7], d[8]), self.R)
        self.w = (w[0] + d[9], w[1] + d[10], w[2] + d[11])

    def pose_covariance(self) -> np.ndarray:
        """The 6×6 covariance of (p, δθ)."""
        return self.P.ravel()[_POSE_FLAT].reshape(6, 6)


def _q_layout():
    # Flat indices into a 12×12 of the non-zero entries of Q: per (p, v) and (θ, ω) pair, the
    # (value, value), (value, rate), (rate, value) and (rate, rate) diagonals.
    idx = []
    for k in (0, 6):
        for a, b in ((0, 0), (0, 3), (3, 0), (3, 3)):
            idx += [(k + a + c) * 12 + k + b + c for c in range(3)]
    return np.array(idx)


_Q_INDEX = _q_layout()
_POSE_FLAT = (np.r_[0:3, 6:9][:, None] * 12 + np.r_[0:3, 6:9]).ravel()   # (p, θ) block, flat
EYE12 = np.eye(12)
_RATE_TO_VALUE = np.zeros((12, 12))
_RATE_TO_VALUE[0:3, 3:6] = _RATE_TO_VALUE[6:9, 9:12] = np.eye(3)   # F = I + dt · this


def _q_values(dt: float, q_acc: float, q_ang: float) -> np.ndarray:
    """The entries of process_noise at _Q_INDEX."""
    c3, c2, c1 = dt ** 3 / 3.0, dt ** 2 / 2.0, dt
    a3, a2, a1, b3, b2, b1 = q_acc * c3, q_acc * c2, q_acc * c1, q_ang * c3, q_ang * c2, q_ang * c1
    return np.array((a3, a3, a3, a2, a2, a2, a2, a2, a2, a1, a1, a1,
                     b3, b3, b3, b2, b2, b2, b2, b2, b2, b1, b1, b1))


def process_noise(dt: float, q_acc: float, q_ang: float) -> np.ndarray:
    """Discrete process noise of constant velocity under white acceleration, over dt."""
    Q = np.zeros((12, 12))
    Q.ravel()[_Q_INDEX] = _q_values(dt, q_acc, q_ang)
    return Q


def log_det(S) -> float:
    """ln det of a symmetric positive definite S; up to 3×3 in floats (numpy's call costs more)."""
    if len(S) == 3:
        (a, b, c), (_, d, e), (_, _, f) = S.tolist()
        return math.log(a * (d * f - e * e) - b * (b * f - c * e) + c * (b * e - c * d))
    return float(np.linalg.slogdet(S)[1])
