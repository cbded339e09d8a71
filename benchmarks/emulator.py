"""Real-time factor of the emulated world down to comparator edges (emulated seconds per CPU second).

    python benchmarks/emulator.py

One object with 4 sensors at 15 Hz (static and moving), then 1, 10 and 100 moving objects, so the
cost per object x sensor shows, 100 objects over a short run (5 s: the light made ahead of time
counts), the first moving case again taking the edges as numpy columns (what an Edge object per
edge costs), the steady cost of one object as `dualsweep run` steps it (10 minutes in 0.5 s
steps, edges as columns: the light made ahead is a small part of it), and its start-up: a fresh
world's first 20 ms step and a whole 10 s run. Medians of several runs;
`rows()` for benchmarks/run.py. Time is the process's CPU time (the machine is shared; wall time
under contention says little), advancing in 10 ms steps (unless a case says otherwise) as a consumer
would.
"""
from __future__ import annotations

import statistics
import sys
import time
import tomllib
from importlib import resources
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from emulator import World, WorldConfig  # noqa: E402

STEP_S = 0.01   # advance as the firmware model does, in small steps


def _table(preset: str, objects: int, moving: bool) -> dict:
    table = tomllib.loads((resources.files("emulator") / "presets" / f"{preset}.toml").read_text())
    table["objects"] = []
    for i in range(objects):
        x = -1.0 + 2.0 * (i % 10) / 9 if objects > 1 else 0.0
        z = -0.5 + (i // 10) * 0.1 if objects > 1 else 0.0
        traj = ({"type": "lissajous", "center_m": [x, 2.0, z], "amplitude_m": [0.1, 0.1, 0.05],
                 "frequency_hz": [0.2, 0.13, 0.3]} if moving else {"type": "static", "position_m": [x, 2.0, z]})
        table["objects"].append({"constellation": "quad", "trajectory": traj})
    return table


def _run(cfg: WorldConfig, duration_s: float, columns: bool = False, step_s: float = STEP_S) -> tuple[float, int]:
    """CPU seconds (this process) to emulate duration_s in steps of step_s, and the edges produced;
    `columns`: the edges taken as numpy columns (World.advance_columns), without an Edge object each."""
    start = time.process_time()
    world = World(cfg, 1)
    edges = 0
    for k in range(1, round(duration_s / step_s) + 1):
        until = round(k * step_s * 1e12)
        edges += len(world.advance_columns(until).time_ps) if columns else len(world.advance(until))
        world.take_crossings()
    return time.process_time() - start, edges


# Emulated durations are many times the world's look-ahead (two chunks of 64 revolutions, 8.5 s at
# 15 Hz, computed at the start), so the figures are the steady cost, not the start-up.
CASES = [  # (label, preset, objects, moving, emulated seconds, edges as columns, step s)
    ("1 object, 4 sensors, static, ideal", "ideal", 1, False, 120.0, False, STEP_S),
    ("1 object, 4 sensors, moving, paper", "paper", 1, True, 120.0, False, STEP_S),
    ("10 objects, moving, paper", "paper", 10, True, 60.0, False, STEP_S),
    ("100 objects, moving, paper", "paper", 100, True, 30.0, False, STEP_S),
    ("100 objects, moving, paper, 5 s run", "paper", 100, True, 5.0, False, STEP_S),
    ("1 object, moving, paper, edge columns", "paper", 1, True, 120.0, True, STEP_S),
    ("1 object, moving, paper, 600 s, 0.5 s steps", "paper", 1, True, 600.0, True, 0.5),
    # Start-up: a fresh world's first 20 ms step (it makes the first chunk, 4.3 s of light) and a 10 s
    # run in 0.2 s steps (three chunks, the last made a third beyond the run's end), as `dualsweep run`.
    ("1 object, moving, paper, first 20 ms step", "paper", 1, True, 0.02, True, 0.02),
    ("1 object, moving, paper, 10 s run, 0.2 s steps", "paper", 1, True, 10.0, True, 0.2),
]
SHORT_REPEATS = 5   # a run under a second is repeated this many times more (its few ms are noisy)


def rows(repeats: int = 3) -> list[dict]:
    """One row per case: real-time factor (median of `repeats`), edges per second, cost per sensor."""
    out = []
    for label, preset, n, moving, duration, columns, step_s in CASES:
        cfg = WorldConfig.from_table(_table(preset, n, moving))
        walls, edges = [], 0
        for _ in range(repeats * (SHORT_REPEATS if duration < 1 else 1)):
            wall, edges = _run(cfg, duration, columns, step_s)
            walls.append(wall)
        wall = statistics.median(walls)
        out.append({"benchmark": "emulator", "case": label, "objects": n, "sensors": 4 * n,
                    "emulated_s": duration, "cpu_s_median": round(wall, 4),
                    "realtime_factor": round(duration / wall, 1),
                    "edges_per_emulated_s": round(edges / duration),
                    "cpu_us_per_sensor_second": round(wall / duration / (4 * n) * 1e6, 1)})
    return out


def main() -> None:
    table = rows()
    base = table[1]["cpu_us_per_sensor_second"]
    print(f"{'case':44} {'RTF':>9} {'edges/s':>9} {'us/sensor/s':>12} {'x 1-object':>10}")
    for r in table:
        print(f"{r['case']:44} {r['realtime_factor']:9.1f} {r['edges_per_emulated_s']:9d} "
              f"{r['cpu_us_per_sensor_second']:12.1f} {r['cpu_us_per_sensor_second'] / base:10.2f}")


if __name__ == "__main__":
    main()
