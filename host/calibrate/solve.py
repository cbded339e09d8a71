"""Solving the calibration: start values, one sparse trust-region least-squares problem over every
station and control pose, the noise of each station and axis re-estimated from the residuals, and
outliers (reflections, merged pulses) rejected until none are left; then the bound of the result."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from . import crlb
from .initial import station_poses, station_samples, trajectory_start
from .problem import CAL_NAMES, Noise, Problem, StationCalibration, rms
from .samples import CalibrationDataError, Observations
from .trajectory import Spline

REJECT_SIGMA = 5.0       # a whitened residual beyond this is an outlier
MAX_ROUNDS = 6
NOISE_FLOOR = 1e-12      # rad: exact synthetic data has no noise at all
GN_STEPS = 20
START_NOISE = 1e-6       # rad: the first round's weight, before the residuals give the noise
# 1-sigma beyond which a parameter counts as not determined by the recording (m, rad).
UNDETERMINED_M, UNDETERMINED_RAD = 0.05, 0.05


@dataclass(frozen=True)
class StationEstimate:
    """One station's result: pose (station -> room), calibration, their covariance, its residual."""

    station_id: int
    rotation: np.ndarray         # (3, 3) station -> room
    position: np.ndarray         # (3,) room frame, m
    calibration: StationCalibration
    covariance: np.ndarray       # (6 + 9, 6 + 9): position, rotation vector (room frame), CAL_NAMES
    residual_rms: tuple[float, float]   # (azimuth, elevation) rad, raw angles
    noise_white: tuple[float, float]
    noise_shared: tuple[float, float]
    angles: tuple[int, int]      # angles used (azimuth, elevation)
    rejected: int

    @property
    def sigma(self) -> np.ndarray:
        """1-sigma of each covariance entry's parameter (15,)."""
        return np.sqrt(np.diag(self.covariance))


@dataclass(frozen=True)
class CalibrationResult:
    """Every station's estimate, with what the solve did."""

    stations: list[StationEstimate]
    reference: int
    rounds: int
    angles: int
    rejected: int
    knots: int
    spacing_s: float
    free: tuple[str, ...] = ()


def estimate_noise(problem: Problem, r: np.ndarray, keep: np.ndarray, dof_factor: float) -> Noise:
    """sigma_w and sigma_b per station and axis from the raw residuals ``r`` of the kept angles."""
    S = problem.layout.stations
    white, shared = np.full((S, 2), NOISE_FLOOR), np.full((S, 2), NOISE_FLOOR)
    sweep = problem.sweep_of
    for k, axis, rows in problem.groups:
        rows = rows[keep[rows]]
        if len(rows) < 2:
            continue
        ids, inv = np.unique(sweep[rows], return_inverse=True)
        n = np.bincount(inv).astype(float)
        mean = np.bincount(inv, r[rows]) / n
        within = np.sum((r[rows] - mean[inv]) ** 2)
        dof = np.sum(n - 1)
        sw2 = within / dof if dof > 0 else np.mean(r[rows] ** 2)
        sw2 *= dof_factor
        sb2 = np.mean(mean ** 2 - sw2 / n) * dof_factor
        white[k, axis] = max(math.sqrt(max(sw2, 0.0)), NOISE_FLOOR)
        shared[k, axis] = max(math.sqrt(max(sb2, 0.0)), NOISE_FLOOR)
    return Noise(white, shared)


def _solve(problem: Problem, x0: np.ndarray, sparsity, tol: float):
    res = _trf(problem, x0, sparsity, tol)
    # lsmr's inexact steps stall trf short of the minimum on this banded problem: finish with
    # Gauss-Newton steps solved exactly (sparse LU of the normal equations) on trf's own Jacobian.
    x, cost = res.x, res.cost
    for _ in range(GN_STEPS):
        J = sp.csc_matrix(res.jac)
        r = problem.residuals(x)
        H = (J.T @ J).tocsc()
        try:
            step = spla.splu(H).solve(-(J.T @ r))
        except RuntimeError:  # singular: trf's answer stands
            break
        for _ in range(12):  # backtrack along the step while it does not lower the cost
            x_new = x + step
            new_cost = 0.5 * float(np.sum(problem.residuals(x_new) ** 2))
            if new_cost < cost:
                break
            step = 0.5 * step
        else:
            break
        improved = cost - new_cost
        x, cost = x_new, new_cost
        res = _trf(problem, x, sparsity, tol, max_nfev=1)
        if improved <= 1e-15 * max(cost, 1e-300):
            break
    res.x, res.cost = x, cost
    return res


def _trf(problem: Problem, x0: np.ndarray, sparsity, tol: float, max_nfev: int = 50):
    return least_squares(problem.residuals, x0, jac_sparsity=sparsity, method="trf", x_scale="jac",
                         ftol=tol, xtol=tol, gtol=tol, max_nfev=max_nfev, tr_solver="lsmr")


def calibrate(obs: Observations, constellation, held: list[StationCalibration], *, reference: int = 0,
              free: tuple[str, ...] = (), spacing_cycles: float = 1.0, tol: float = 1e-12) -> CalibrationResult:
    """Estimate every station's pose (the ``reference``-th fixed at the identity) and the calibration
    parameters named in ``free`` (CAL_NAMES); the others are held at ``held``."""
    S = len(obs.station_ids)
    if S == 1 and not free:
        raise CalibrationDataError(
            f"the recording has sweeps of station {obs.station_ids[0]} only: one station is the room frame by "
            f"itself, so there is no pose to estimate; record where two or more stations see the object, or "
            f"name rotor terms to estimate (--estimate)")
    points = np.asarray(constellation.positions, float)
    cycle = S * obs.period_s   # under time division every station sweeps once per cycle
    samples = station_samples(obs, constellation, held)
    poses = station_poses(samples, reference, 1.5 * cycle, points, obs.station_ids)
    spline = Spline.covering(obs.time, spacing_cycles * cycle)
    starts = [Rotation.from_matrix(r) for r, _ in poses]
    base, control = trajectory_start(samples, poses, spline)

    def problem_of(o: Observations) -> Problem:
        return Problem(o, points, spline, reference, starts, base, held, free)

    problem = problem_of(obs)
    # Until the residuals say otherwise: independent noise of a few timer ticks, nothing shared.
    problem.noise = Noise(np.full((S, 2), START_NOISE), np.full((S, 2), NOISE_FLOOR))
    lay = problem.layout
    x = np.zeros(lay.size)
    for k in range(S):
        s = lay.pose_slice(k)
        if s is not None:
            x[s] = np.concatenate([np.zeros(3), poses[k][1]])
        start = lay.cal_start(k)
        x[start:start + len(lay.free)] = held[k].vector()[problem.free_index]
    x[lay.knot_start:] = control.ravel()

    kept = np.ones(obs.size, bool)
    rounds = 0
    while True:
        rounds += 1
        sub = problem if kept.all() else problem_of(obs.subset(kept))
        sub.noise = problem.noise
        res = _solve(sub, x, sub.sparsity(), tol)
        x = res.x
        r = problem.raw_residuals(x)
        dof_factor = kept.sum() / max(kept.sum() - lay.size, 1)
        problem.noise = estimate_noise(problem, r, kept, dof_factor)
        z = np.abs(problem.whiten(np.where(kept, r, 0.0)))
        new = kept & (z <= REJECT_SIGMA)
        if (rounds > 1 and np.array_equal(new, kept)) or rounds >= MAX_ROUNDS:
            break
        kept = new
    final = problem if kept.all() else problem_of(obs.subset(kept))
    final.noise = problem.noise
    result = _solve(final, x, final.sparsity(), tol)
    cov = crlb.station_covariance(result.jac, lay.station_size)
    return _result(final, result.x, cov, obs, kept, rounds, spline)


def _order(lay, k: int) -> list[int]:
    """Station k's parameter indices as the report orders them: position, rotation, free calibration."""
    s = lay.pose_slice(k)
    pose = [s.start + 3, s.start + 4, s.start + 5, s.start, s.start + 1, s.start + 2] if s else []
    return pose + list(range(lay.cal_start(k), lay.cal_start(k) + len(lay.free)))


def _result(problem: Problem, x, cov, all_obs: Observations, kept, rounds, spline) -> CalibrationResult:
    lay = problem.layout
    r = problem.raw_residuals(x)
    stations, names, limits, order = [], [], [], []
    slots = [3 + 3 + CAL_NAMES.index(n) for n in lay.free]
    for k in range(lay.stations):
        rot, pos = problem.station_pose(x, k)
        idx = _order(lay, k)
        where = ([0, 1, 2, 3, 4, 5] if lay.pose_slice(k) else []) + slots
        c = np.zeros((15, 15))
        c[np.ix_(where, where)] = cov[np.ix_(idx, idx)]
        sid = all_obs.station_ids[k]
        if lay.pose_slice(k):
            names += [f"station {sid} {n}" for n in ("x", "y", "z", "rotation x", "rotation y", "rotation z")]
            limits += [UNDETERMINED_M] * 3 + [UNDETERMINED_RAD] * 3
        names += [f"station {sid} {n}" for n in lay.free]
        limits += [UNDETERMINED_M if n.startswith("offset") else UNDETERMINED_RAD for n in lay.free]
        order += idx
        az = (problem.obs.station == k) & (problem.obs.axis == 0)
        el = (problem.obs.station == k) & (problem.obs.axis == 1)
        stations.append(StationEstimate(
            sid, rot.as_matrix(), pos, problem.calibration(x, k), c,
            (rms(r[az]), rms(r[el])), tuple(map(float, problem.noise.white[k])),
            tuple(map(float, problem.noise.shared[k])),
            (int(az.sum()), int(el.sum())), int(np.sum(~kept & (all_obs.station == k)))))
    bad = crlb.undetermined(cov[np.ix_(order, order)], names, np.array(limits))
    if bad:
        raise CalibrationDataError(
            f"the recording does not determine {', '.join(bad)} (1-sigma beyond {UNDETERMINED_M * 1e3:g} mm / "
            f"{UNDETERMINED_RAD * 1e3:g} mrad): move the object through more of the room and turn it, where "
            f"the stations see it, or estimate fewer calibration parameters")
    return CalibrationResult(stations, lay.reference, rounds, problem.obs.size, int((~kept).sum()),
                             lay.knots, spline.spacing_s, lay.free)
