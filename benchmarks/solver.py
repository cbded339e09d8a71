"""Host maths benchmark: accuracy against the Cramér–Rao bound, the three-sensor ambiguity while
tracking, the paper method from random starts, and solver speed beside poselib's P3P.

    python benchmarks/solver.py [--quick] [--baseline DIR]

Prints one table per figure; rows() returns them all as dicts for benchmarks/run.py.
Speeds are medians of several runs on this machine, with poselib (C++) run side by side on the
same inputs when it is installed (pip install poselib; a benchmark-only dependency).
``--baseline DIR`` (or DUALSWEEP_BASELINE=DIR): DIR holds another copy of the ``host`` package
(say an older commit's, `git worktree add DIR REV`, or a copy of its host/); its speed rows are
measured on the same inputs in a subprocess, alternating with this one's, and the table gains
its value and the speed-up (> 1: this code is faster).
"""
from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

# Run as a script, this folder leads sys.path and benchmarks/protocol.py would shadow the
# protocol package: put the repository (whose tests.helpers hold the synthetic truth) first instead.
# A baseline run (the subprocess of --baseline) puts its own host package before both.
_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(_ROOT))
if "--as-baseline" in sys.argv:
    sys.path.insert(0, sys.argv[sys.argv.index("--as-baseline") + 1])

from host.crlb import position_crlb, position_rmse_bound  # noqa: E402
from host.filter import PoseTracker  # noqa: E402
from host.geometry import bearings  # noqa: E402
from host.measurement import ANGLE_RESOLUTION, IDEAL, predict_angles  # noqa: E402
from host.solvers import PoseError, pose_distance, solve_pose, solve_poses  # noqa: E402
from host.solvers.paper import paper_pose  # noqa: E402
from host.solvers.p3p import p3p  # noqa: E402
from tests.helpers.synth import facing, paper_calibration, plane_angles, rot, sweeps  # noqa: E402
from protocol.constellation import Constellation  # noqa: E402

try:
    import poselib
except ImportError:  # benchmark-only: the columns are skipped with a note
    poselib = None

QUAD = Constellation.load("quad")
TRIANGLE = Constellation.load("paper-triangle")
LENGTH = float(np.max(np.linalg.norm(TRIANGLE.positions - TRIANGLE.positions.mean(0), axis=1)))
NOISE_MULTIPLES = (1, 2, 4, 8, 20, 100, 400)
RANGES = (0.3, 0.5, 1.0, 2.0, 3.0, 5.0)
DIRECTIONS = {"on-axis (az 90°)": (math.pi / 2, math.pi / 2), "off-axis (az 45°, el 70°)": (math.pi / 4, 1.22)}


def _point(r, az, el):
    d = np.array([math.cos(az), math.sin(az), math.sin(az) / math.tan(el)])
    return r * d / np.linalg.norm(d)


def accuracy_rows(trials: int, seed: int = 1) -> list[dict]:
    """Position RMSE of solve_poses over Monte-Carlo trials (those with a valid pose), divided by the
    Cramér–Rao bound."""
    rng = np.random.default_rng(seed)
    rows = []
    for name, (az0, el0) in DIRECTIONS.items():
        for r in RANGES:
            p = _point(r, az0, el0)
            R = facing(p, (0.25, -0.15, 0.1))
            az, el = plane_angles(QUAD.positions @ R.T + p)
            row = {"table": "accuracy", "direction": name, "range_m": r, "trials": trials}
            solved = 1.0
            for k in NOISE_MULTIPLES:
                sigma = k * ANGLE_RESOLUTION
                b = solve_poses(az + rng.normal(size=(trials, 4)) * sigma,
                                el + rng.normal(size=(trials, 4)) * sigma, QUAD, sigma=sigma)
                rmse = math.sqrt(np.mean(np.sum((b.positions[b.valid] - p) ** 2, axis=1)))
                bound = position_rmse_bound(position_crlb(R, p, QUAD, sigma))
                row[f"{k}x"] = rmse / bound
                solved = min(solved, float(b.valid.mean()))
            row["min_solved"] = solved     # share of trials with a valid pose, worst noise level
            rows.append(row)
    return rows


def _wander(p0, R0, seed):
    rng = np.random.default_rng(seed)
    f = rng.uniform(0.15, 0.4, size=6)
    a = rng.uniform(0.2, 0.5, size=3)
    w = 2 * math.pi
    return lambda t: (rot(a * np.sin(w * f[:3] * t)) @ R0,
                      p0 + 0.3 * np.array([math.cos(w * f[3] * t) - 1, math.sin(w * f[4] * t),
                                           math.sin(w * f[5] * t)]))


def tracking_rows(runs: int, duration_s: float) -> list[dict]:
    """Three sensors (paper-triangle) tracked by PoseTracker: share of frames on the true branch,
    i.e. nearer the true pose than any other P3P solution of the true angles, in position plus
    rotation angle times the constellation radius; and share of frames that are on it or honestly
    flagged ambiguous (a wrong branch reported as decided is the failure that matters)."""
    rows = []
    for k in (20, 400):
        sigma = k * ANGLE_RESOLUTION
        for start in ("known start pose", "unknown start"):
            on = total = amb = honest = on_sep = honest_sep = sep_total = 0
            for run in range(runs):
                p0 = _point(1.0 + 0.5 * run % 2, math.pi / 2 - 0.3 + 0.1 * run, 1.4)
                traj = _wander(p0, facing(p0, (0.3, 0.2, 0.0)), seed=100 + run)
                rng = np.random.default_rng(200 + run)
                tracker = PoseTracker(TRIANGLE, sigma=sigma,
                                      initial=traj(0.0) if start == "known start pose" else None)
                for axis, t_sync, angles, times in sweeps(traj, TRIANGLE.positions, duration_s):
                    est = tracker.update(axis, angles + rng.normal(size=3) * sigma, t_sync, times)
                    if est is None:
                        continue
                    truth = traj(est.time_s)
                    R, p = truth
                    sol = solve_pose(*plane_angles(TRIANGLE.positions @ R.T + p), TRIANGLE, method="p3p")
                    wrong = [(c.rotation, c.position) for c in sol.candidates
                             if pose_distance((c.rotation, c.position), truth, LENGTH) > 1e-6]
                    mine = (est.rotation, est.position)
                    hit = pose_distance(mine, truth, LENGTH) < min(
                        [pose_distance(mine, w, LENGTH) for w in wrong] + [np.inf])
                    on += hit
                    amb += est.ambiguous
                    honest += hit or est.ambiguous
                    total += 1
                    # Frames where the branches are further apart than 3x the track's own
                    # uncertainty: there, and only there, "which branch" is a fair question.
                    unc = (math.sqrt(np.trace(est.covariance[:3, :3]))
                           + LENGTH * math.sqrt(np.trace(est.covariance[3:, 3:])))
                    if min([pose_distance(w, truth, LENGTH) for w in wrong] + [np.inf]) > 3 * unc:
                        on_sep += hit
                        honest_sep += hit or est.ambiguous
                        sep_total += 1
            rows.append({"table": "three-sensor tracking", "noise": f"{k}x", "start": start,
                         "frames": total, "on_true_branch": on / total, "ambiguous": amb / total,
                         "true_or_flagged": honest / total, "separable_frames": sep_total,
                         "on_true_when_separable": on_sep / sep_total if sep_total else float("nan"),
                         "true_or_flagged_when_separable":
                             honest_sep / sep_total if sep_total else float("nan")})
    return rows


def paper_rows(trials: int, seed: int = 2) -> list[dict]:
    """The paper's Newton iteration from random initial ranges (0.1-6 m) on exact angles: how often
    it meets its tolerance, how often it lands on the true root (nearer the truth than any other
    P3P solution, in position plus rotation angle times the constellation radius), its error."""
    rng = np.random.default_rng(seed)
    rows = []
    for name, (az0, el0) in DIRECTIONS.items():
        converged = right = 0
        errors = []
        for _ in range(trials):
            p = _point(rng.uniform(0.5, 4.0), az0, el0)
            truth = (facing(p, rng.normal(size=3) * 0.3), p)
            az, el = plane_angles(TRIANGLE.positions @ truth[0].T + p)
            R, t, _, ok = paper_pose(az, el, TRIANGLE.positions, rng)
            others = [(c.rotation, c.position) for c in solve_pose(az, el, TRIANGLE, method="p3p").candidates
                      if pose_distance((c.rotation, c.position), truth, LENGTH) > 1e-6]
            mine = (R, t)
            converged += ok
            right += ok and pose_distance(mine, truth, LENGTH) < min(
                [pose_distance(mine, o, LENGTH) for o in others] + [np.inf])
            errors.append(np.linalg.norm(t - p))
        rows.append({"table": "paper method", "direction": name, "trials": trials,
                     "converged": converged / trials, "true_root": right / trials,
                     "median_error_m": float(np.median(errors))})
    return rows


def _median_time(fn, repeats=5):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        n = fn()
        times.append((time.perf_counter() - t0) / n)
    return statistics.median(times)


def _start_rows(count: int, rng) -> list[dict]:
    """solve_pose µs per call as a run's tracker starts: three sensors, no previous pose, ideal
    angles (the first solve) and the paper's calibration (the restart once it arrives)."""
    out = []
    for name, cal in (("ideal first solve", IDEAL), ("calibrated restart", paper_calibration())):
        problems = []
        for _ in range(count):
            p = _point(rng.uniform(0.8, 4.0), rng.uniform(0.8, 2.3), rng.uniform(0.9, 2.2))
            world = TRIANGLE.positions @ facing(p, rng.normal(size=3) * 0.3).T + p
            az, el = predict_angles(world, 0, cal), predict_angles(world, 1, cal)
            try:
                solve_pose(az, el, TRIANGLE, calibration=cal)
            except PoseError:
                continue        # timed on poses that are found, as a run's starts are
            problems.append((az, el))

        def solve_all():
            for az, el in problems:
                solve_pose(az, el, TRIANGLE, calibration=cal)
            return len(problems)
        out.append({"table": "speed", "what": f"solve_pose, 3 sensors, {name}", "unit": "µs/call",
                    "value": 1e6 * _median_time(solve_all)})
    return out


def _camera_view(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bearings (N, 3) in a camera frame whose +z is their mean direction, and their image points."""
    z = y.mean(axis=0)
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    C = np.stack([x, np.cross(z, x), z])
    yc = y @ C.T
    return yc, yc[:, :2] / yc[:, 2:]


def speed_rows(count: int, seed: int = 3) -> list[dict]:
    """solve_pose µs per call (4 sensors), solve_poses poses/s, our P3P and poselib's on the same inputs."""
    rng = np.random.default_rng(seed)
    az = np.empty((count, 4))
    el = np.empty((count, 4))
    for i in range(count):
        p = _point(rng.uniform(0.5, 5.0), rng.uniform(0.5, 2.6), rng.uniform(0.9, 2.2))
        R = facing(p, rng.normal(size=3) * 0.3)
        az[i], el[i] = plane_angles(QUAD.positions @ R.T + p)
    sigma = 20 * ANGLE_RESOLUTION
    az += rng.normal(size=az.shape) * sigma
    el += rng.normal(size=el.shape) * sigma
    y = bearings(az[:, :3], el[:, :3])
    x = QUAD.positions[:3]
    n_single = min(count, 2000)
    rows = [
        {"table": "speed", "what": "solve_pose, 4 sensors (P3P + Gauss-Newton)", "unit": "µs/call",
         "value": 1e6 * _median_time(lambda: [solve_pose(az[i], el[i], QUAD, sigma=sigma)
                                              for i in range(n_single)] and n_single)},
        {"table": "speed", "what": "solve_poses, 4 sensors, batch", "unit": "poses/s",
         "value": 1.0 / _median_time(lambda: solve_poses(az, el, QUAD, sigma=sigma) and count)},
        {"table": "speed", "what": "our p3p (one problem, pure Python)", "unit": "µs/call",
         "value": 1e6 * _median_time(lambda: [p3p(y[i], x) for i in range(n_single)] and n_single)},
    ]
    p0 = _point(1.5, 1.2, 1.4)
    traj = _wander(p0, facing(p0, (0.2, 0.1, 0.0)), seed=7)
    feed = [(a, t, z + rng.normal(size=4) * sigma, ts) for a, t, z, ts in sweeps(traj, QUAD.positions, 10.0)]

    def track():
        tracker = PoseTracker(QUAD, sigma=sigma)
        for a, t, z, ts in feed:
            tracker.update(a, z, t, ts)
        return len(feed)
    rows.append({"table": "speed", "what": "PoseTracker.update, 4 sensors, moving", "unit": "µs/sweep",
                 "value": 1e6 * _median_time(track)})
    rows += _start_rows(min(count, 300), rng)
    if poselib is None:
        rows.append({"table": "speed", "what": "poselib.p3p: not installed (pip install poselib)",
                     "unit": "", "value": float("nan")})
    else:
        rows.append({"table": "speed", "what": "poselib.p3p (C++, one problem per call)", "unit": "µs/call",
                     "value": 1e6 * _median_time(lambda: [poselib.p3p(y[i], x) for i in range(n_single)]
                                                 and n_single)})
        rows.append({"table": "speed", "what": "poselib.p3p looped over the batch", "unit": "poses/s",
                     "value": 1.0 / _median_time(lambda: [poselib.p3p(y[i], x) for i in range(count)]
                                                 and count)})
        # poselib's whole pose: P3P on three bearings, then its Levenberg–Marquardt on all four, as
        # a pinhole camera looking along each problem's mean bearing (its refinement's model).
        y4 = bearings(az, el)[:n_single]
        views = [_camera_view(y4[i]) for i in range(n_single)]
        camera = {"model": "PINHOLE", "width": 2, "height": 2, "params": [1.0, 1.0, 0.0, 0.0]}
        points = QUAD.positions

        def poselib_pose():
            for yc, image in views:
                poses = poselib.p3p(yc[:3], points[:3])
                if poses:
                    poselib.refine_absolute_pose(image, points, poses[0], camera, {"max_iterations": 5})
            return n_single
        rows.append({"table": "speed", "what": "poselib.p3p + refine_absolute_pose, 4 sensors (C++)",
                     "unit": "µs/call", "value": 1e6 * _median_time(poselib_pose)})
        value = {r["what"]: r["value"] for r in rows}
        rows.append({"table": "speed", "what": "solve_pose / poselib's p3p + refinement", "unit": "ratio",
                     "value": value["solve_pose, 4 sensors (P3P + Gauss-Newton)"]
                     / value["poselib.p3p + refine_absolute_pose, 4 sensors (C++)"]})
        rows.append({"table": "speed", "what": "our p3p / poselib.p3p", "unit": "ratio",
                     "value": value["our p3p (one problem, pure Python)"] / value["poselib.p3p (C++, one problem per call)"]})
        # Same inputs, same answers: the true pose is among both solvers' candidates.
        worst = 0.0
        for i in range(min(count, 500)):
            ours = [t for _, t in p3p(y[i], x)]
            theirs = [np.asarray(c.t) for c in poselib.p3p(y[i], x)]
            worst = max(worst, max(min(np.linalg.norm(a - b) for b in ours) for a in theirs))
        rows.append({"table": "speed", "what": "max |t_ours - t_poselib| over matched candidates",
                     "unit": "m", "value": worst})
    return rows


_HOST_SPEED_ROWS = 6   # the first six speed rows time host code; the rest are poselib's


def _baseline_speed(baseline: str, count: int) -> list[dict]:
    """speed_rows of the host package in ``baseline``, measured in a subprocess."""
    out = subprocess.run([sys.executable, __file__, "--speed-json", str(count), "--as-baseline", baseline],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def compared_speed_rows(count: int, baseline: str | None, rounds: int = 3) -> list[dict]:
    """speed_rows with columns ``baseline`` and ``speedup`` against the host package in ``baseline``
    (NaN without one): medians over ``rounds`` runs of each, the two alternating."""
    ours, theirs = [], []
    for _ in range(rounds if baseline else 1):
        ours.append(speed_rows(count))
        if baseline:
            theirs.append(_baseline_speed(baseline, count))
    table = []
    for i, row in enumerate(ours[0]):
        row = dict(row, value=statistics.median(r[i]["value"] for r in ours))
        base = float("nan")
        if theirs and i < _HOST_SPEED_ROWS:
            base = statistics.median(r[i]["value"] for r in theirs)
        faster = base / row["value"] if row["unit"].startswith("µs") else row["value"] / base
        table.append(dict(row, baseline=base, speedup=faster))
    return table


def rows(quick: bool = False, baseline: str | None = None) -> list[dict]:
    """Every table of this benchmark as a list of dicts; ``baseline`` as for --baseline (default:
    the DUALSWEEP_BASELINE environment variable, if set)."""
    baseline = baseline or os.environ.get("DUALSWEEP_BASELINE") or None
    return (accuracy_rows(1000 if quick else 10000) + tracking_rows(2 if quick else 6, 10.0 if quick else 20.0)
            + paper_rows(100 if quick else 500) + compared_speed_rows(2000 if quick else 20000, baseline))


def _print(table_rows: list[dict]) -> None:
    by_table: dict[str, list[dict]] = {}
    for r in table_rows:
        by_table.setdefault(r["table"], []).append(r)
    for name, rs in by_table.items():
        print(f"\n## {name}")
        keys = [k for k in rs[0] if k != "table"]
        print(" | ".join(keys))
        for r in rs:
            print(" | ".join(f"{r[k]:.4g}" if isinstance(r[k], float) else str(r[k]) for k in keys))


if __name__ == "__main__":
    if "--speed-json" in sys.argv:     # the baseline's half of --baseline
        count = int(sys.argv[sys.argv.index("--speed-json") + 1])
        print(json.dumps([{k: float(v) if isinstance(v, np.floating) else v for k, v in r.items()}
                          for r in speed_rows(count)[:_HOST_SPEED_ROWS]]))
    else:
        base = sys.argv[sys.argv.index("--baseline") + 1] if "--baseline" in sys.argv else None
        _print(rows(quick="--quick" in sys.argv, baseline=base))
