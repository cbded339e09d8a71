"""The project's headline figures in one table: `python benchmarks/run.py [--runs N] [--quick]`.

Real-time factor and peak memory of whole `dualsweep run` processes (1, 10, 100 objects), decoder
throughput, and solver speed beside poselib's P3P. Medians of several runs; the machine is shared,
so quote ratios and medians, not single figures.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

CASES = ((1, 10.0), (10, 2.0), (100, 0.5))  # (objects, emulated seconds): a few wall seconds each


def run_process(objects: int, duration: float) -> dict:
    """One `dualsweep run --json` as a child process: its summary, wall time and peak memory."""
    cmd = [sys.executable, "-m", "dualsweep", "run", "--json", "--duration", str(duration),
           "--objects", str(objects)]
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, cwd=HERE.parent)
    out = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)  # this child's own peak memory, not the largest so far
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed with exit code {proc.returncode}")
    summary = json.loads(out)
    return {"summary": summary, "wall_s": wall, "peak_mib": usage.ru_maxrss / 1024}  # Linux: KiB


def run_rows(runs: int) -> list[dict]:
    """Real-time factor (in-process, from the summary) and whole-process wall time per object count."""
    rows = []
    for objects, duration in CASES:
        results = [run_process(objects, duration) for _ in range(runs)]
        rtf = [r["summary"]["realtime_factor"] for r in results]
        rows.append({"figure": f"dualsweep run, {objects} object(s), {duration:g} s emulated",
                     "median": f"{statistics.median(rtf):.1f}x real time",
                     "min–max": f"{min(rtf):.1f}–{max(rtf):.1f}",
                     "goal": "≥ 100x" if objects == 1 else "",
                     "note": f"process wall {statistics.median(r['wall_s'] for r in results):.1f} s, "
                             f"peak RSS {max(r['peak_mib'] for r in results):.0f} MiB"})
    return rows


def _sibling(name: str):
    """A benchmark module of this folder, loaded by path (benchmarks/protocol.py shares the package's name)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location(f"bench_{name}", HERE / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _fmt(value: float, unit: str) -> str:
    return f"{value:,.0f} {unit}" if value >= 100 else f"{value:.1f} {unit}"


def decoder_rows(runs: int) -> list[dict]:
    """Encoder and decoder throughput of 4-sensor Sweep frames, from benchmarks/protocol.py."""
    return [{"figure": r["benchmark"], "median": _fmt(r["value"], r["unit"]), "goal": r["goal"]}
            for r in _sibling("protocol").throughput(runs, None)]


def solver_rows() -> list[dict]:
    """Solver speed beside poselib's P3P on the same inputs, from benchmarks/solver.py."""
    goals = {"solve_pose, 4 sensors": "≤ 50 µs", "solve_poses, 4 sensors": "≥ 100,000 poses/s"}
    return [{"figure": r["what"], "median": _fmt(r["value"], r["unit"]) if r["unit"] else "—",
             "goal": next((g for k, g in goals.items() if r["what"].startswith(k)), "")}
            for r in _sibling("solver").speed_rows(5000)]


def print_table(rows: list[dict]) -> None:
    """A Markdown table."""
    cols = ["figure", "median", "min–max", "goal", "note"]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        print("| " + " | ".join(str(r.get(c, "")) for c in cols) + " |")


def main() -> int:
    """Run every headline benchmark and print one table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="runs per figure (default 3)")
    args = ap.parse_args()
    rows = run_rows(args.runs) + decoder_rows(args.runs) + solver_rows()
    print_table(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
