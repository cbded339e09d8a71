"""The project's headline figures in one table: `python benchmarks/run.py [--runs N] [--baseline REV]`.

Real-time factor, wall time per object-second and peak memory of whole `dualsweep run` processes (1,
10 and 100 objects, 100 also over two worker processes), the host pipeline's sweeps per second with
the filter, decoder throughput, and solver speed beside poselib's P3P. Medians of --runs runs.

--baseline REV checks out that git revision (e.g. the version before a change) into a temporary
directory and runs each process figure there too, interleaved with this tree's runs (A, B, A, B, ...)
so both see the same machine; the ratio column is this tree's figure over the baseline's. The
machine may be shared: quote the medians and ratios, not single runs.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

# (objects, emulated seconds, worker processes): a few wall seconds each. 100 objects run 5 s: the world
# computes its light a few revolutions ahead, which a 1 s run pays without the seconds that use it. One
# object also runs 60 s: a 10 s run's figure includes its start (the first light, the host's first solves).
CASES = ((1, 10.0, 1), (1, 60.0, 1), (10, 5.0, 1), (100, 5.0, 1), (100, 5.0, 2))
GOALS = {(1, 10.0, 1): "≥ 200x", (100, 5.0, 1): "≥ 1x"}
PIPELINE_LINE = re.compile(r"^pipeline, filter\s+([\d,]+)\s", re.M)


# `dualsweep run` in a child that reports, after it, its own peak RSS and its largest worker's (KiB on Linux)
_WRAPPER = ("import resource, sys\nfrom dualsweep.cli import main\ncode = main(sys.argv[1:])\n"
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, "
            "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, file=sys.stderr)\nsys.exit(code)")


def run_process(tree: Path, objects: int, duration: float, workers: int) -> dict | None:
    """One `dualsweep run --json` of the code in ``tree`` as a child process: its summary, wall time and peak
    memory (the run's process and its largest worker, MiB); None when that version has no --workers."""
    args = ["run", "--json", "--duration", str(duration), "--objects", str(objects)]
    if workers > 1:
        args += ["--workers", str(workers)]
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", _WRAPPER, *args], capture_output=True, cwd=tree,
                          env=dict(os.environ, PYTHONPATH=str(tree)))
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        if workers > 1 and b"--workers" in proc.stderr:
            return None
        raise RuntimeError(f"dualsweep {' '.join(args)} in {tree} failed with exit code {proc.returncode}:\n"
                           f"{proc.stderr.decode()}")
    own, worker = (int(v) / 1024 for v in proc.stderr.split()[-2:])
    return {"summary": json.loads(proc.stdout), "wall_s": wall, "peak_mib": own, "worker_mib": worker}


def host_sweeps_per_s(tree: Path) -> float:
    """The host pipeline's sweeps/s with the filter, from ``tree``'s own benchmarks/host_pipeline.py."""
    out = subprocess.run([sys.executable, "benchmarks/host_pipeline.py", "--runs", "3", "--revolutions", "300"],
                         cwd=tree, env=dict(os.environ, PYTHONPATH=str(tree)), capture_output=True, text=True,
                         check=True).stdout
    return float(PIPELINE_LINE.search(out).group(1).replace(",", ""))


def _checkout(rev: str, where: Path) -> Path:
    """``rev`` of this repository, as files in ``where`` (its native parts built in place if it has any)."""
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-f", str(where), rev], check=True,
                   capture_output=True)
    if (where / "setup.py").exists():
        subprocess.run([sys.executable, "setup.py", "-q", "build_ext", "--inplace"], cwd=where, capture_output=True)
    return where


def _ratio(new: float, old: float | None) -> str:
    return f"{new / old:.2f}" if old else ""


def process_rows(runs: int, baseline: Path | None) -> list[dict]:
    """One row per case: medians of this tree (and the baseline, interleaved) and their ratio."""
    rows = []
    for objects, duration, workers in CASES:
        mine, theirs = [], []
        for _ in range(runs):
            mine.append(run_process(ROOT, objects, duration, workers))
            if baseline is not None:
                theirs.append(run_process(baseline, objects, duration, workers))
        rtf = statistics.median(r["summary"]["realtime_factor"] for r in mine)
        per = statistics.median(r["wall_s"] for r in mine)
        old = [r for r in theirs if r is not None]
        old_rtf = statistics.median(r["summary"]["realtime_factor"] for r in old) if old else None
        rows.append({"figure": f"dualsweep run, {objects} object(s), {duration:g} s emulated"
                               + (f", {workers} workers" if workers > 1 else ""),
                     "median": f"{rtf:.2f}x real time" if rtf < 10 else f"{rtf:.1f}x real time",
                     "baseline": (f"{old_rtf:.2f}x" if old_rtf < 10 else f"{old_rtf:.1f}x") if old else "—",
                     "ratio": _ratio(rtf, old_rtf), "goal": GOALS.get((objects, duration, workers), ""),
                     "note": f"loop {1e3 / rtf / objects:.2f} ms per object-second; process wall {per:.1f} s; "
                             f"peak RSS {max(r['peak_mib'] for r in mine):.0f} MiB"
                             + (f" + {max(r['worker_mib'] for r in mine):.0f} MiB per worker" if workers > 1 else "")})
    return rows


def host_rows(runs: int, baseline: Path | None) -> list[dict]:
    """The host pipeline with the filter, this tree beside the baseline (benchmarks/host_pipeline.py)."""
    mine, theirs = [], []
    for _ in range(runs):
        mine.append(host_sweeps_per_s(ROOT))
        if baseline is not None:
            theirs.append(host_sweeps_per_s(baseline))
    new, old = statistics.median(mine), statistics.median(theirs) if theirs else None
    return [{"figure": "host pipeline with the filter, 4 sensors", "median": f"{new:,.0f} sweeps/s",
             "baseline": f"{old:,.0f} sweeps/s" if old else "—", "ratio": _ratio(new, old),
             "goal": "≥ 30,000 sweeps/s", "note": f"{1e6 / new:.1f} µs per sweep, one core"}]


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
    cols = ["figure", "median", "baseline", "ratio", "goal", "note"]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        print("| " + " | ".join(str(r.get(c, "")) for c in cols) + " |")


def main() -> int:
    """Run every headline benchmark and print one table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="runs per figure (default 3)")
    ap.add_argument("--baseline", metavar="REV", help="a git revision to run side by side (e.g. da4d474)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="dualsweep-baseline-") as tmp:
        baseline = _checkout(args.baseline, Path(tmp) / "tree") if args.baseline else None
        try:
            rows = process_rows(args.runs, baseline) + host_rows(args.runs, baseline)
        finally:
            if baseline is not None:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(baseline)],
                               capture_output=True)
    print_table(rows + decoder_rows(args.runs) + solver_rows())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
