"""Two end-to-end measurements on `dualsweep run`'s own loop.

- latency: crossing → bytes at the host, split into its stages, for the settings that move it
  (baud, the USB bridge's latency timer, per-sweep, per-revolution or per-pulse streaming);
- per pulse against per sweep on the same world and seed: the pose error of each (the ratio), and
  the lag of the poses behind a moving object;
- quantisation: the `ideal` chain's position RMSE over a grid of static objects against the
  Cramér–Rao bound of the timer's quantisation noise alone (one tick / √12 per angle).
"""
from __future__ import annotations

import json
import math
import tomllib

import numpy as np

LATENCY_SETTINGS = ((115200, 16, "per_sweep"), (115200, 1, "per_sweep"), (921600, 16, "per_sweep"),
                    (921600, 1, "per_sweep"), (115200, 16, "per_revolution"), (921600, 1, "per_revolution"),
                    (115200, 16, "per_pulse"), (115200, 1, "per_pulse"), (921600, 16, "per_pulse"),
                    (921600, 1, "per_pulse"))
# A quad on a circle at 0.5 m/s (0.2 m radius, 2.51 s a turn) in the middle of the scan volume, facing
# the station: the moving object of the lag measurement.
MOVING_OBJECT = {"constellation": "quad", "trajectory": {"type": "circle", "center_m": [0.0, 1.5, 0.0],
                                                         "radius_m": 0.2, "period_s": 0.8 * math.pi}}
ACCURACY_STREAMS = ("per_sweep", "per_pulse")
STAGE_NAMES = ("sweep_wait", "firmware", "uart", "usb_bridge")
QUANTISATION_CENTRES = ((0.0, 1.5, 0.0), (1.2, 1.2, 0.6), (0.0, 3.0, 0.0))


def _rig(preset: str, seed: int, board: dict | None = None, host: dict | None = None, objects=None):
    from dualsweep.rig import preset_text, rig_from_table

    table = tomllib.loads(preset_text(preset))
    table["board"] = {**table.get("board", {}), **(board or {})}
    table["host"] = {**table.get("host", {}), **(host or {})}
    if objects is not None:
        table["objects"] = objects
    return rig_from_table(table, f"preset {preset!r}", seed=seed)


def latency_rows(duration_s: float = 6.0, seed: int = 1) -> list[dict]:
    """One row per setting: latency p50/p99 over laser crossings and the median of each stage, s."""
    from dualsweep.run import RigRun, RunOptions

    rows = []
    for baud, timer_ms, stream in LATENCY_SETTINGS:
        # the board streams in this mode from power-on; the host asks for the same on connecting
        rig = _rig("paper", seed, board={"baud": baud, "usb_latency_timer_ms": timer_ms, "stream": stream},
                   host={"stream": stream} if stream == "per_pulse" else None)
        s = RigRun(rig, RunOptions(duration_s=duration_s)).run()
        rows.append({"baud": baud, "latency_timer_ms": timer_ms, "stream": stream, "p50_s": s.latency_p50_s,
                     "p99_s": s.latency_p99_s, **{k: s.latency_stages_s[k] for k in STAGE_NAMES},
                     "host_s": s.host_processing_p50_s, "pose_rate_hz": s.pose_rate_hz})
    return rows


def along_track_lag_s(records, world) -> float:
    """Median lag of the poses behind a moving object, s: each pose's error along the true velocity
    at its instant, over the speed (positive: the estimate trails the truth)."""
    lags = []
    for r in records:
        t_ps = round(r.time_s * 1e12)
        _, before = world.pose_at(r.object_id, t_ps - 500_000_000)
        _, after = world.pose_at(r.object_id, t_ps + 500_000_000)
        v = (after - before) / 1e-3
        speed2 = float(v @ v)
        if speed2 > 1e-4:
            lags.append(-float((np.asarray(r.position) - np.asarray(r.true_position)) @ v) / speed2)
    return float(np.median(lags)) if lags else math.nan


def accuracy_rows(duration_s: float = 20.0, seed: int = 1) -> list[dict]:
    """Per object (the paper's triangle; a quad moving at 0.5 m/s) and stream mode (per sweep, per
    pulse) on the low-latency link, the same world and seed: position RMSE (all poses; once calibrated),
    latency p50/p99, poses per second, the median lag behind the truth, and the age of a pose at the
    host (latency p50 + lag), all over the calibrated poses (the broadcast arrives at 7.5 s)."""
    from dualsweep.run import RigRun, RunOptions

    rows = []
    for name, objects in (("paper triangle, Lissajous", None), ("quad, circle at 0.5 m/s", [MOVING_OBJECT])):
        for stream in ACCURACY_STREAMS:
            rig = _rig("low-latency", seed, board={"stream": stream}, host={"stream": stream}, objects=objects)
            run = RigRun(rig, RunOptions(duration_s=duration_s))
            summary = run.run()
            records = run.evaluator.records
            err = np.array([r.position_error_m for r in records])
            calibrated = [r for r in records if r.calibrated]
            cal = np.array([r.position_error_m for r in calibrated])
            lag = along_track_lag_s(calibrated, run.world)
            rows.append({"object": name, "stream": stream, "poses": len(records),
                         "pose_rate_hz": summary.pose_rate_hz,
                         "rmse_m": float(np.sqrt(np.mean(err ** 2))) if len(err) else math.nan,
                         "rmse_calibrated_m": float(np.sqrt(np.mean(cal ** 2))) if len(cal) else math.nan,
                         "p50_s": summary.latency_p50_s, "p99_s": summary.latency_p99_s,
                         "lag_s": lag, "age_s": summary.latency_p50_s + lag})
    return rows


def accuracy_markdown(rows: list[dict]) -> str:
    """The per-pulse against per-sweep table, with the RMSE ratio per object."""
    out = ["| object | stream | poses/s | RMSE (mm) | RMSE once calibrated (mm) | ratio pulse/sweep | latency p50 / p99 (ms) "
           "| lag (ms) | age at host (ms) |", "|---|---|---|---|---|---|---|---|---|"]
    sweep = {r["object"]: r for r in rows if r["stream"] == "per_sweep"}
    for r in rows:
        base = sweep.get(r["object"])
        ratio = (f"{r['rmse_calibrated_m'] / base['rmse_calibrated_m']:.2f}"
                 if r["stream"] == "per_pulse" and base is not None else "")
        out.append(f"| {r['object']} | {r['stream']} | {r['pose_rate_hz']:.1f} | {r['rmse_m'] * 1e3:.3f} | "
                   f"{r['rmse_calibrated_m'] * 1e3:.3f} | {ratio} | {r['p50_s'] * 1e3:.2f} / {r['p99_s'] * 1e3:.2f} | "
                   f"{r['lag_s'] * 1e3:.2f} | {r['age_s'] * 1e3:.2f} |")
    return "\n".join(out)


def latency_markdown(rows: list[dict]) -> str:
    """The latency table in milliseconds."""
    out = ["| baud | latency timer | stream | p50 (ms) | p99 (ms) | sweep wait | firmware | UART | USB bridge | "
           "host (measured) | poses/s |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['baud']} | {r['latency_timer_ms']} ms | {r['stream']} | {r['p50_s'] * 1e3:.2f} | "
                   f"{r['p99_s'] * 1e3:.2f} | " + " | ".join(f"{r[k] * 1e3:.2f}" for k in STAGE_NAMES)
                   + f" | {r['host_s'] * 1e3:.2f} | {r.get('pose_rate_hz', math.nan):.1f} |")
    return "\n".join(out)


def quantisation_rows(objects: int = 49, spacing_m: float = 0.13, seed: int = 1) -> list[dict]:
    """Per grid centre: the ideal chain's RMSE over static objects (frame by frame), the quantisation
    CRLB at each object's true pose (RMS over objects), and their ratio."""
    from dualsweep.rig import with_object_count
    from dualsweep.run import RigRun, RunOptions
    from host import ANGLE_RESOLUTION, position_crlb, position_rmse_bound, rotation_from_quaternion

    sigma = ANGLE_RESOLUTION / math.sqrt(12)  # a uniform error over one tick
    rows = []
    for centre in QUANTISATION_CENTRES:
        rig = _rig("ideal", seed, host={"filter": False},
                   objects=[{"constellation": "quad", "trajectory": {"type": "static", "position_m": list(centre)}}])
        run = RigRun(with_object_count(rig, objects, spacing_m), RunOptions(duration_s=1.0))
        run.run()
        last = {r.object_id: r for r in run.evaluator.records}  # static: every revolution gives the same ticks
        constellation = run.world.objects[0].constellation
        err2, bound2 = [], []
        for r in last.values():
            cov = position_crlb(rotation_from_quaternion(np.asarray(r.true_quaternion)),
                                np.asarray(r.true_position), constellation, sigma)
            bound2.append(position_rmse_bound(cov) ** 2)
            err2.append(r.position_error_m ** 2)
        rmse, crlb = math.sqrt(np.mean(err2)), math.sqrt(np.mean(bound2))
        rows.append({"centre_m": centre, "objects": len(err2), "rmse_m": rmse, "crlb_m": crlb, "ratio": rmse / crlb})
    return rows


def quantisation_markdown(rows: list[dict]) -> str:
    """The quantisation table in micrometres."""
    out = ["| grid centre (m) | objects | RMSE (µm) | CRLB, tick/√12 (µm) | RMSE / CRLB |", "|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {', '.join(f'{v:g}' for v in r['centre_m'])} | {r['objects']} | {r['rmse_m'] * 1e6:.2f} | "
                   f"{r['crlb_m'] * 1e6:.2f} | {r['ratio']:.2f} |")
    return "\n".join(out)


def to_json(rows: list[dict]) -> str:
    """Rows as JSON, for scripts."""
    return json.dumps(rows, indent=2)
