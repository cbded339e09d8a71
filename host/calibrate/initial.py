"""Start values of the calibration: the object's pose per station and revolution by the project's P3P
solver, each station's pose from the samples it and an already placed station saw at about the same
time, and the trajectory's control poses from those samples in the room frame."""
from __future__ import annotations

import collections
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from host.solvers import PoseError, solve_pose

from .problem import StationCalibration
from .samples import CalibrationDataError, Observations
from .trajectory import Spline

MIN_SAMPLES = 20        # poses per station below which nothing can be said about it
MIN_PAIRS = 10          # samples two stations must share to place one from the other
MIN_EXTENT_M = 0.05     # the object must move at least this much (its samples' spread)


@dataclass(frozen=True)
class Sample:
    """The object's pose in one station's frame from one revolution (az sweep + el sweep)."""

    time_s: float
    rotation: np.ndarray  # object -> station
    position: np.ndarray


def station_samples(obs: Observations, constellation, held: list[StationCalibration]) -> list[list[Sample]]:
    """P3P (refined on all seen angles) per station and revolution, in time order, per station index."""
    n = constellation.size
    out: list[list[Sample]] = []
    for k in range(len(obs.station_ids)):
        cal = held[k].plane_calibration()
        rows = np.flatnonzero(obs.station == k)
        sweeps = collections.OrderedDict()
        for r in rows[np.argsort(obs.time[rows], kind="stable")]:
            sweeps.setdefault(obs.sweep[r], []).append(r)
        samples, pending = [], None
        for ids in sweeps.values():
            axis = obs.axis[ids[0]]
            if axis == 0:
                pending = ids
                continue
            if pending is None or np.min(obs.time[ids]) - np.max(obs.time[pending]) > 0.75 * obs.period_s:
                pending = None
                continue
            az, el = np.full(n, np.nan), np.full(n, np.nan)
            az[obs.sensor[pending]] = obs.angle[pending]
            el[obs.sensor[ids]] = obs.angle[ids]
            az, el = (np.where(v > np.pi, v - 2 * np.pi, v) for v in (az, el))  # ticks give [0, 2 pi)
            try:
                pose = solve_pose(az, el, constellation, calibration=cal)
            except (PoseError, ValueError, ArithmeticError):
                pending = None
                continue
            t = float(np.mean(np.concatenate([obs.time[pending], obs.time[ids]])))
            samples.append(Sample(t, np.asarray(pose.rotation), np.asarray(pose.position)))
            pending = None
        out.append(samples)
    return out


def _relative(a: list[Sample], b: list[Sample], window_s: float, points: np.ndarray):
    """Pose of station b's frame in station a's (R, t) and the number of samples used, or None."""
    if not a or not b:
        return None
    ta = np.array([s.time_s for s in a])
    pairs = []
    for sb in b:
        i = int(np.argmin(np.abs(ta - sb.time_s)))
        if abs(ta[i] - sb.time_s) <= window_s:
            pairs.append((a[i], sb))
    if len(pairs) < MIN_PAIRS:
        return None
    rel = Rotation.from_matrix(np.array([sa.rotation @ sb.rotation.T for sa, sb in pairs]))
    mean = rel.mean()
    spread = (rel * mean.inv()).magnitude()
    keep = spread <= max(3 * np.median(spread), 1e-9)  # wrong P3P branches, fast motion
    xa = np.concatenate([(sa.rotation @ points.T).T + sa.position for (sa, _), k in zip(pairs, keep) if k])
    xb = np.concatenate([(sb.rotation @ points.T).T + sb.position for (_, sb), k in zip(pairs, keep) if k])
    ca, cb = xa.mean(0), xb.mean(0)
    u, _, vt = np.linalg.svd((xa - ca).T @ (xb - cb))
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    r = u @ d @ vt
    return r, ca - r @ cb, int(keep.sum())


def station_poses(samples: list[list[Sample]], reference: int, window_s: float, points: np.ndarray,
                  station_ids: tuple[int, ...]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every station's pose in the reference station's frame, placed one from another through the
    samples they share (breadth first from the reference)."""
    for k, s in enumerate(samples):
        if len(s) < MIN_SAMPLES:
            raise CalibrationDataError(
                f"station {station_ids[k]} gave {len(s)} object poses (at least {MIN_SAMPLES} are needed): "
                f"record longer, with the object in view of that station")
    placed = {reference: (np.eye(3), np.zeros(3))}
    queue = [reference]
    while queue:
        a = queue.pop(0)
        for b in range(len(samples)):
            if b in placed:
                continue
            rel = _relative(samples[a], samples[b], window_s, points)
            if rel is None:
                continue
            r, t, _ = rel
            ra, t_a = placed[a]
            placed[b] = (ra @ r, ra @ t + t_a)
            queue.append(b)
    missing = [station_ids[k] for k in range(len(samples)) if k not in placed]
    if missing:
        raise CalibrationDataError(
            f"station(s) {', '.join(map(str, missing))} never saw the object at the same time as station "
            f"{station_ids[reference]} or a station placed from it (at least {MIN_PAIRS} shared revolutions "
            f"are needed): move the object where those stations and another both see it")
    return [placed[k] for k in range(len(samples))]


def trajectory_start(samples: list[list[Sample]], poses, spline: Spline) -> tuple[Rotation, np.ndarray]:
    """The base orientation and the control poses (count, 6) from every station's samples in the room."""
    times, rots, positions = [], [], []
    for (r_k, t_k), ss in zip(poses, samples):
        for s in ss:
            times.append(s.time_s)
            rots.append(r_k @ s.rotation)
            positions.append(r_k @ s.position + t_k)
    times, positions = np.array(times), np.array(positions)
    order = np.argsort(times)
    times, positions = times[order], positions[order]
    rots = Rotation.from_matrix(np.array(rots)[order])
    extent = float(np.max(np.ptp(positions, axis=0)))
    if extent < MIN_EXTENT_M:
        raise CalibrationDataError(
            f"the object hardly moved (its positions span {extent * 1e3:.1f} mm, at least "
            f"{MIN_EXTENT_M * 1e3:.0f} mm are needed): a static object gives no geometry; move it through "
            f"the room while recording")
    base = rots.mean()
    control = np.empty((spline.count, 6))
    for q, tc in enumerate(spline.control_times()):
        near = np.abs(times - tc) <= spline.spacing_s
        if not near.any():
            near = np.abs(times - tc) == np.min(np.abs(times - tc))
        control[q, :3] = np.median(positions[near], axis=0)
        i = np.flatnonzero(near)[np.argmin(np.abs(times[near] - tc))]
        control[q, 3:] = (rots[int(i)] * base.inv()).as_rotvec()
    return base, control
