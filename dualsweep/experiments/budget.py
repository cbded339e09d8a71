"""Two end-to-end measurements on `dualsweep run`'s own loop.

- latency: crossing → bytes at the host, split into its stages, for the settings that move it
  (baud, the USB bridge's latency timer, per-sweep or per-revolution streaming);
- quantisation: the `ideal` chain's position RMSE over a grid of static objects against the
  Cramér–Rao bound of the timer's quantisation noise alone (one tick / √12 per angle).
"""
from __future__ import annotations

import json
import math
import tomllib

import numpy as np

LATENCY_SETTINGS = ((115200, 16, "per_sweep"), (115200, 1, "per_sweep"), (921600, 16, "per_sweep"),
                    (921600, 1, "per_sweep"), (115200, 16, "per_revolution"), (921600, 1, "per_revolution"))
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
        rig = _rig("paper", seed, board={"baud": baud, "usb_latency_timer_ms": timer_ms, "stream": stream})
        s = RigRun(rig, RunOptions(duration_s=duration_s)).run()
        rows.append({"baud": baud, "latency_timer_ms": timer_ms, "stream": stream, "p50_s": s.latency_p50_s,
                     "p99_s": s.latency_p99_s, **{k: s.latency_stages_s[k] for k in STAGE_NAMES},
                     "host_s": s.host_processing_p50_s})
    return rows


def latency_markdown(rows: list[dict]) -> str:
    """The latency table in milliseconds."""
    out = ["| baud | latency timer | stream | p50 (ms) | p99 (ms) | sweep wait | firmware | UART | USB bridge | host (measured) |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['baud']} | {r['latency_timer_ms']} ms | {r['stream']} | {r['p50_s'] * 1e3:.1f} | "
                   f"{r['p99_s'] * 1e3:.1f} | " + " | ".join(f"{r[k] * 1e3:.2f}" for k in STAGE_NAMES)
                   + f" | {r['host_s'] * 1e3:.2f} |")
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
