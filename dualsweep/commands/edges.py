"""`dualsweep edges` (comparator edges to VCD and CSV) and `dualsweep config` (print a preset)."""
from __future__ import annotations

import contextlib
import sys

import numpy as np

from . import cli_errors

STEP_PS = 100_000_000_000        # advance 0.1 emulated seconds at a time
ASSOCIATE_PS = 1_000_000_000     # an edge within 1 ms of a crossing of its sensor belongs to that pulse

CSV_HEADER = ("time_s,time_ps,object,sensor,level,crossing_time_s,axis,station,true_angle_rad,"
              "sensor_x_m,sensor_y_m,sensor_z_m\n")


def register(subparsers) -> None:
    """Add the `edges` and `config` subcommands."""
    p = subparsers.add_parser("edges", help="export the emulated comparator edges as VCD and CSV",
                              description="Run the emulated world and write every sensor's comparator "
                                          "edges as a Value Change Dump (GTKWave, PulseView, Surfer) "
                                          "and as CSV with the ground truth of each laser crossing.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--config", metavar="FILE", help="rig TOML file")
    src.add_argument("--preset", metavar="NAME", help="a shipped preset (see `dualsweep config --list`)")
    p.add_argument("--seed", type=cli_errors.seed, help="override the rig's seed")
    p.add_argument("--duration", type=cli_errors.seconds, required=True, metavar="S", help="emulated seconds")
    p.add_argument("--vcd", metavar="OUT.vcd", help="write a VCD file (timescale 1 ps)")
    p.add_argument("--csv", metavar="OUT.csv", help="write edges with ground truth as CSV")
    p.set_defaults(func=run_edges)

    c = subparsers.add_parser("config", help="print a complete, commented rig to start from",
                              description="Print a preset as a complete, commented rig TOML.")
    g = c.add_mutually_exclusive_group(required=True)
    g.add_argument("--preset", metavar="NAME", help="the preset to print")
    g.add_argument("--list", action="store_true", help="list the presets")
    c.set_defaults(func=run_config)


def run_config(args) -> int:
    """Print a preset's TOML, or the list of presets."""
    from dualsweep import rig
    if args.list:
        print("\n".join(rig.preset_names()))
        return 0
    try:
        sys.stdout.write(rig.preset_text(args.preset))
    except rig.RigError as exc:
        return cli_errors.fail("config", str(exc))
    return 0


def _ps_text(t: int) -> str:
    """Exact decimal seconds of an integer number of picoseconds."""
    sign = "-" if t < 0 else ""
    t = abs(t)
    return f"{sign}{t // 10**12}.{t % 10**12:012d}"


class _CsvWriter:
    """Writes edges one step late, so each is matched with its crossing even if that falls after the step."""

    def __init__(self, out):
        self.out = out
        self.out.write(CSV_HEADER)
        self.edges, self.crossings = [], []

    def add(self, edges, crossings) -> None:
        self.crossings += crossings
        self._write(self.edges)
        if edges:  # crossings too early for any edge still to be written are done with
            self.crossings = [c for c in self.crossings if c.time_ps >= edges[0].time_ps - 2 * ASSOCIATE_PS]
        self.edges = edges

    def _write(self, edges) -> None:
        by_sensor: dict[tuple, tuple] = {}
        for c in self.crossings:
            by_sensor.setdefault((c.object_id, c.sensor), []).append(c)
        index = {k: (np.array([c.time_ps for c in v], np.int64), v) for k, v in by_sensor.items()}
        lines = []
        for e in edges:
            truth = ",,,,,,"
            found = index.get((e.object_id, e.sensor))
            if found is not None:
                times, cs = found
                i = int(np.searchsorted(times, e.time_ps))
                best = min((j for j in (i - 1, i) if 0 <= j < len(cs)), key=lambda j: abs(int(times[j]) - e.time_ps),
                           default=None)
                if best is not None and abs(int(times[best]) - e.time_ps) <= ASSOCIATE_PS:
                    c = cs[best]
                    x, y, z = (float(v) for v in c.position)
                    truth = f"{_ps_text(c.time_ps)},{c.axis},{c.station},{c.angle_rad!r},{x!r},{y!r},{z!r}"
            lines.append(f"{_ps_text(e.time_ps)},{e.time_ps},{e.object_id},{e.sensor},{int(e.rising)},{truth}\n")
        self.out.write("".join(lines))

    def close(self) -> None:
        self._write(self.edges)
        self.edges = []
        self.out.flush()


def run_edges(args) -> int:
    """Run the world for --duration and write the requested files; Ctrl-C ends them cleanly at a step."""
    from dualsweep import rig
    from emulator.vcd import VcdWriter
    from emulator.world import World

    from ..chain import Chain, steps
    from .console import StopFlag

    try:
        r = rig.load_rig(path=args.config, preset=args.preset, seed=args.seed)
    except rig.RigError as exc:
        return cli_errors.fail("edges", str(exc))
    world = World(r.world, r.seed)
    end_ps = round(args.duration * 1e12)
    counts = [o.constellation.size for o in world.objects]
    n_edges = 0
    t = 0
    try:
        with StopFlag() as stop, contextlib.ExitStack() as stack:  # Ctrl-C finishes the step, then stops
            vcd = csvw = None
            if args.vcd:
                vcd = VcdWriter(stack.enter_context(open(args.vcd, "w")), counts,
                                f"{r.source}, seed {r.seed}, {args.duration:g} s")
            if args.csv:
                csvw = _CsvWriter(stack.enter_context(open(args.csv, "w")))
            chain = Chain(world)
            for t in steps(chain, end_ps, STEP_PS, stop=stop):
                step = chain.advance(t)
                n_edges += len(step.edges)
                if vcd:
                    vcd.write(step.edges)
                if csvw:
                    csvw.add(step.edges, step.crossings)
            if vcd:
                vcd.close(t)
            if csvw:
                csvw.close()
    except OSError as exc:
        return cli_errors.fail("edges", f"cannot write {exc.filename}: {exc.strerror}", code=1)
    if stop:
        print(f"interrupted after {t * 1e-12:g} emulated s; {n_edges} edges written", file=sys.stderr)
        return 130
    print(f"{n_edges} edges from {sum(counts)} sensors on {len(counts)} object(s) in "
          f"{t * 1e-12:g} emulated s ({r.source}, seed {r.seed})", file=sys.stderr)
    return 0
