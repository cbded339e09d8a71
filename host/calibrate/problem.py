"""The calibration problem: its parameters, the whitened residual of every seen angle, and which
parameters each residual depends on (the Jacobian's sparsity).

Parameters, in this order:
  per station but the reference: a rotation vector (applied before its start orientation) and a
  position (room frame), 6;
  per station: CAL_NAMES, 9 (docs/calibrate.md says why exactly these are identifiable);
  per control pose of the object's trajectory spline: position and rotation vector, 6.

A station's rotor axis points not in CAL_NAMES (R1's axis point, R2's along x and z) are held at the
station's broadcast values: with the station's pose free they are its position (R1), or they move
no plane to first order (R2 along x, R2 along z beside R1's along z; only through the mrad fan tilts).

Measurement model (host.measurement.predict_angles, with the once-per-revolution gib terms):
    measured = a + phase + gib_sin sin(a) + gib_cos cos(a),  a the fan plane angle of the point.
Noise model: within one sweep, every angle shares one rotor error (that revolution's angle and speed
error at the object) on top of independent timing noise: covariance sigma_w^2 I + sigma_b^2 11^T per
sweep, sigma_w and sigma_b per station and axis. Residuals are whitened with it, so the solution is
the maximum-likelihood one and J^T J its Fisher information.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial.transform import Rotation

from host.measurement import Calibration, predict_angles, wrap

from .names import CAL_NAMES
from .samples import Observations
from .trajectory import Spline, evaluate

# Which calibration parameters each axis' angles depend on.
_AXIS_CAL = {0: ("tilt_az", "phase_az", "gib_sin_az", "gib_cos_az"),
             1: ("offset_r2_y", "tilt_el", "phase_el", "gib_sin_el", "gib_cos_el")}
POSE_SIZE = 6
# A weak prior on the trajectory's third differences (its jerk), so that control poses with few or no
# angles (the object out of view for a while) stay determined: 1-sigma of the jerk, m/s^3 and rad/s^3.
# A hand reaches a few m/s^3; where angles exist they outweigh this by orders of magnitude.
JERK_SIGMA = (100.0, 300.0)


@dataclass(frozen=True)
class StationCalibration:
    """One station's rotor calibration: the estimated CAL_NAMES and the held axis points."""

    offset_r1: tuple[float, float, float] = (0.0, 0.0, 0.0)
    offset_r2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tilt: tuple[float, float] = (0.0, 0.0)
    phase: tuple[float, float] = (0.0, 0.0)
    gib_sin: tuple[float, float] = (0.0, 0.0)
    gib_cos: tuple[float, float] = (0.0, 0.0)

    def vector(self) -> np.ndarray:
        """The CAL_NAMES values (9,)."""
        return np.array([self.offset_r2[1], *self.tilt, *self.phase, *self.gib_sin, *self.gib_cos])

    def with_vector(self, v) -> StationCalibration:
        """This calibration with the CAL_NAMES values ``v`` (9,)."""
        v = [float(x) for x in v]
        return StationCalibration(self.offset_r1, (self.offset_r2[0], v[0], self.offset_r2[2]),
                                  (v[1], v[2]), (v[3], v[4]), (v[5], v[6]), (v[7], v[8]))

    def plane_calibration(self) -> Calibration:
        """The host's measurement model of it."""
        return Calibration(offset_r1=self.offset_r1, offset_r2=self.offset_r2, tilt=self.tilt, phase=self.phase,
                           gib_sin=self.gib_sin, gib_cos=self.gib_cos)


def measured_angles(points: np.ndarray, axis: int, cal: StationCalibration) -> np.ndarray:
    """The angle rotor ``axis`` of a station with ``cal`` measures for station-frame points (M, 3)."""
    return predict_angles(points, axis, cal.plane_calibration())


@dataclass(frozen=True)
class Layout:
    """Where each block of parameters sits in the vector."""

    stations: int
    reference: int
    knots: int
    free: tuple[str, ...] = ()   # the CAL_NAMES estimated (the others held at their start values)

    @property
    def free_stations(self) -> list[int]:
        """Station indices whose pose is estimated."""
        return [k for k in range(self.stations) if k != self.reference]

    def pose_slice(self, k: int) -> slice | None:
        """Station k's pose parameters (None for the reference)."""
        if k == self.reference:
            return None
        j = self.free_stations.index(k)
        return slice(POSE_SIZE * j, POSE_SIZE * (j + 1))

    def cal_start(self, k: int) -> int:
        """Index of station k's first calibration parameter."""
        return POSE_SIZE * (self.stations - 1) + len(self.free) * k

    @property
    def knot_start(self) -> int:
        """Index of the first control pose's parameters."""
        return self.cal_start(self.stations)

    @property
    def size(self) -> int:
        """Number of parameters."""
        return self.knot_start + POSE_SIZE * self.knots

    @property
    def station_size(self) -> int:
        """Parameters before the trajectory's (station poses and calibrations)."""
        return self.knot_start


@dataclass
class Noise:
    """Per (station, axis): independent angle noise sigma_w and the per-sweep shared error sigma_b (rad)."""

    white: np.ndarray   # (stations, 2)
    shared: np.ndarray  # (stations, 2)


class Problem:
    """Residuals and sparsity of one calibration problem (observations, object, fixed start values)."""

    def __init__(self, obs: Observations, points: np.ndarray, spline: Spline, reference: int,
                 start_rotations: list[Rotation], base: Rotation, held: list[StationCalibration],
                 free: tuple[str, ...] = ()):
        self.obs = obs
        self.points = np.asarray(points, float)
        self.spline = spline
        unknown = [n for n in free if n not in CAL_NAMES]
        if unknown:
            raise ValueError(f"calibration parameter(s) {', '.join(unknown)}: allowed {', '.join(CAL_NAMES)}")
        free = tuple(n for n in CAL_NAMES if n in free)
        self.layout = Layout(len(obs.station_ids), reference, spline.count, free)
        self.free_index = np.array([CAL_NAMES.index(n) for n in free], int)
        self.start_rotations = start_rotations
        self.base = base
        self.held = held
        self.first, self.weights = spline.weights(obs.time)
        _, self.sweep_of = np.unique(obs.sweep, return_inverse=True)
        self.sweep_count = np.bincount(self.sweep_of).astype(float)
        self.sensor_points = self.points[obs.sensor]
        self.groups = [(k, a, np.flatnonzero((obs.station == k) & (obs.axis == a)))
                       for k in range(self.layout.stations) for a in (0, 1)]
        self.noise: Noise | None = None

    # -- parameters ---------------------------------------------------------------------------------
    def station_pose(self, x: np.ndarray, k: int) -> tuple[Rotation, np.ndarray]:
        """Station k's orientation (station -> room) and position (room frame) in ``x``."""
        s = self.layout.pose_slice(k)
        if s is None:
            return Rotation.identity(), np.zeros(3)
        v = x[s]
        return Rotation.from_rotvec(v[:3]) * self.start_rotations[k], v[3:].copy()

    def calibration(self, x: np.ndarray, k: int) -> StationCalibration:
        """Station k's calibration in ``x``."""
        start = self.layout.cal_start(k)
        v = self.held[k].vector()
        v[self.free_index] = x[start:start + len(self.free_index)]
        return self.held[k].with_vector(v)

    def control(self, x: np.ndarray) -> np.ndarray:
        """The trajectory's control poses (knots, 6)."""
        return x[self.layout.knot_start:].reshape(-1, POSE_SIZE)

    # -- model --------------------------------------------------------------------------------------
    def predicted(self, x: np.ndarray) -> np.ndarray:
        """Every observation's predicted measured angle (M,)."""
        rot, pos = evaluate(self.control(x), self.first, self.weights, self.base)
        room = rot.apply(self.sensor_points) + pos
        out = np.empty(self.obs.size)
        for k, axis, rows in self.groups:
            if not len(rows):
                continue
            r_k, t_k = self.station_pose(x, k)
            local = r_k.inv().apply(room[rows] - t_k)
            out[rows] = measured_angles(local, axis, self.calibration(x, k))
        return out

    def raw_residuals(self, x: np.ndarray) -> np.ndarray:
        """Measured minus predicted angle (M,), rad, wrapped."""
        return wrap(self.obs.angle - self.predicted(x))

    def whiten(self, r: np.ndarray) -> np.ndarray:
        """Residuals in units of their noise, with the per-sweep shared error taken out (M,)."""
        if self.noise is None:
            return r
        white = self.noise.white[self.obs.station, self.obs.axis]
        shared = self.noise.shared[self.obs.station, self.obs.axis]
        n = self.sweep_count[self.sweep_of]
        c = 1.0 - np.sqrt(white ** 2 / (white ** 2 + n * shared ** 2))
        mean = np.bincount(self.sweep_of, r, minlength=len(self.sweep_count)) / self.sweep_count
        return (r - c * mean[self.sweep_of]) / white

    def prior_residuals(self, x: np.ndarray) -> np.ndarray:
        """The trajectory's jerk prior, whitened ((knots - 3) * 6,)."""
        c = self.control(x)
        d3 = c[3:] - 3 * c[2:-1] + 3 * c[1:-2] - c[:-3]
        h3 = self.spline.spacing_s ** 3
        scale = np.repeat(np.array(JERK_SIGMA) * h3, 3)
        return (d3 / scale).ravel()

    def residuals(self, x: np.ndarray) -> np.ndarray:
        """The whitened residuals least squares minimises: every angle's (M,), then the jerk prior's."""
        return np.concatenate([self.whiten(self.raw_residuals(x)), self.prior_residuals(x)])

    # -- structure ----------------------------------------------------------------------------------
    def sparsity(self) -> sp.csr_matrix:
        """Which parameters each whitened residual depends on (M, P), 0/1: its station's pose and
        calibration of its axis, its four control poses, and those of every angle of its sweep."""
        lay, obs = self.layout, self.obs
        rows, cols = [], []
        m = np.arange(obs.size)
        for k in range(lay.stations):
            sel = obs.station == k
            s = lay.pose_slice(k)
            if s is not None:
                for c in range(s.start, s.stop):
                    rows.append(m[sel])
                    cols.append(np.full(sel.sum(), c))
            for axis, names in _AXIS_CAL.items():
                sa = sel & (obs.axis == axis)
                for name in names:
                    if name not in lay.free:
                        continue
                    rows.append(m[sa])
                    cols.append(np.full(sa.sum(), lay.cal_start(k) + lay.free.index(name)))
        for j in range(4):
            for c in range(POSE_SIZE):
                rows.append(m)
                cols.append(lay.knot_start + POSE_SIZE * (self.first + j) + c)
        r, c = np.concatenate(rows), np.concatenate(cols)
        depends = sp.csr_matrix((np.ones(len(r)), (r, c)), shape=(obs.size, lay.size))
        by_sweep = sp.csr_matrix((np.ones(obs.size), (self.sweep_of, m)), shape=(len(self.sweep_count), obs.size))
        union = by_sweep.T @ (by_sweep @ depends)
        union.data[:] = 1.0
        n = lay.knots - 3
        r = np.repeat(np.arange(n * POSE_SIZE), 4)
        q = np.repeat(np.arange(n), POSE_SIZE)[:, None] + np.arange(4)
        comp = np.tile(np.arange(POSE_SIZE), n)[:, None]
        c = (lay.knot_start + POSE_SIZE * q + comp).ravel()
        prior = sp.csr_matrix((np.ones(len(r)), (r, c)), shape=(n * POSE_SIZE, lay.size))
        return sp.vstack([union, prior]).tocsr()


def rms(values: np.ndarray) -> float:
    """Root mean square (0 for none)."""
    return math.sqrt(float(np.mean(np.square(values)))) if len(values) else 0.0
