"""Instructions executed by one `dualsweep run` loop, counted by valgrind's callgrind: a cost figure that
does not move with the machine's load, for comparing two versions on a shared machine.

    python benchmarks/loop_instructions.py [--preset paper] [--duration 10] [--baseline REV]

Needs valgrind (Debian: `apt install valgrind`, which ships callgrind.h) and a C compiler: a tiny cffi
module turns callgrind's collection on and off around `RigRun.run()`, so neither the imports, the rig's
construction nor the interpreter's start are counted. Each row is one process under callgrind
(~40 s of wall time each); the count of a given version varies by well under 1 % from run to run (the
hash seed is fixed). "warm" is a run after an 8 s run in the same process (the steady cost of the code);
"first" is a fresh process's first run, what `dualsweep run` pays. Instructions are not time (a cache miss
costs many), but on the Python side of this project the two go together within ~10 %.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
if sys.path and Path(sys.path[0]).resolve() == HERE:
    sys.path.pop(0)     # this folder's protocol.py would shadow the protocol package
_TOGGLE_C = "#include <valgrind/callgrind.h>\nstatic void toggle(void) { CALLGRIND_TOGGLE_COLLECT; }\n"


def _toggle_module(where: Path):
    """The cffi module with toggle() (callgrind's CALLGRIND_TOGGLE_COLLECT), built in ``where``."""
    from cffi import FFI
    ffi = FFI()
    ffi.cdef("void toggle(void);")
    ffi.set_source("_callgrind_toggle", _TOGGLE_C)
    sys.path.insert(0, str(where))
    ffi.compile(tmpdir=str(where), verbose=False)
    import _callgrind_toggle
    return _callgrind_toggle.lib


def child(preset: str, duration: float, warm_s: float, where: Path) -> None:
    """Under callgrind: an optional warm-up run, then one run with collection on around its loop only."""
    from dualsweep.rig import load_rig
    from dualsweep.run import RigRun, RunOptions
    lib = _toggle_module(where)
    rig = load_rig(preset=preset)
    if warm_s:
        RigRun(rig, RunOptions(duration_s=warm_s)).run()
    run = RigRun(rig, RunOptions(duration_s=duration))
    lib.toggle()
    run.run()
    lib.toggle()


def count(tree: Path, preset: str, duration: float, warm_s: float) -> int:
    """Instructions of the counted loop, in ``tree``'s code (one process under callgrind)."""
    with tempfile.TemporaryDirectory(prefix="dualsweep-callgrind-") as tmp:
        out = Path(tmp) / "callgrind.out"
        cmd = ["valgrind", "--tool=callgrind", "--collect-atstart=no", f"--callgrind-out-file={out}",
               sys.executable, str(HERE / "loop_instructions.py"), "--child", "--preset", preset,
               "--duration", str(duration), "--warm", str(warm_s), "--tmp", tmp]
        env = dict(os.environ, PYTHONPATH=str(tree), PYTHONHASHSEED="0")
        proc = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
        if proc.returncode != 0 or not out.exists():
            raise RuntimeError(f"callgrind run in {tree} failed:\n{proc.stderr[-2000:]}")
        for line in out.read_text().splitlines():
            if line.startswith(("summary:", "totals:")):
                return int(line.split()[1])
    raise RuntimeError("callgrind wrote no totals")


def main() -> int:
    """Count this tree's loop (and the baseline's, if asked) and print a table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--duration", type=float, default=10.0, help="emulated seconds of the counted run")
    ap.add_argument("--baseline", metavar="REV", help="a git revision to count beside this tree")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--warm", type=float, default=0.0, help=argparse.SUPPRESS)
    ap.add_argument("--tmp", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.preset, args.duration, args.warm, Path(args.tmp))
        return 0
    import importlib.util       # benchmarks/run.py's checkout of a revision (natives built), loaded by path
    spec = importlib.util.spec_from_file_location("bench_run", HERE / "run.py")
    bench_run = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench_run)
    with tempfile.TemporaryDirectory(prefix="dualsweep-baseline-") as tmp:
        trees = [("this tree", ROOT)]
        if args.baseline:
            trees.append((args.baseline, bench_run._checkout(args.baseline, Path(tmp) / "tree")))
        try:
            rows = {name: [count(tree, args.preset, args.duration, warm) for warm in (8.0, 0.0)]
                    for name, tree in trees}
        finally:
            if args.baseline:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(Path(tmp) / "tree")],
                               capture_output=True)
    mine = rows["this tree"]
    print(f"| `dualsweep run --preset {args.preset} --duration {args.duration:g}` loop | warm | first run |")
    print("|---|---|---|")
    for name, (warm, first) in rows.items():
        ratio = "" if name == "this tree" else f" (this tree: {mine[0] / warm:.3f}, {mine[1] / first:.3f})"
        print(f"| {name} | {warm / 1e6:,.1f} M instructions | {first / 1e6:,.1f} M{ratio} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
