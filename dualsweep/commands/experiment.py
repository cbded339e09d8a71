"""`dualsweep experiment ...`: the paper's evaluation, rerun."""
from __future__ import annotations

import sys
import time
from pathlib import Path

from protocol.constellation import Constellation

from ..experiments import budget, chain, stations, table1
from ..sweep.executors import ExecutorError
from . import cli_errors

_positive_int = cli_errors.positive_int
_seed = cli_errors.seed


def register(subparsers) -> None:
    """Add `experiment` and its sub-subcommands."""
    parser = subparsers.add_parser("experiment", help="rerun the paper's evaluation (Table I, Fig. 7) and the end-to-end budgets",
                                   description=__doc__.split(":")[0] + ".")
    sub = parser.add_subparsers(dest="experiment", metavar="EXPERIMENT", required=True)
    t1 = sub.add_parser(
        "table1", help="Table I and Fig. 7: range error against angular noise, paper's method vs ours vs CRLB",
        description="Reproduce the paper's Table I and Fig. 7 with the paper's method, our solver and the "
                    "Cramér–Rao bound, for the paper's triangle and the 4-sensor quad, on and off axis.")
    t1.add_argument("--out", type=Path, metavar="DIR",
                    help="write table1.md and the fig7_*.png plots into DIR (created if missing)")
    cli_errors.add_executor_options(t1)
    t1.add_argument("--trials", type=_positive_int, metavar="N",
                    help=f"noise draws per range and noise level (default {table1.Table1Config.trials}, "
                         f"with --quick {table1.Table1Config.quick().trials})")
    t1.add_argument("--seed", type=_seed, default=table1.Table1Config.seed,
                    help="seed of every noise draw (default %(default)s); same seed, same table")
    t1.add_argument("--quick", action="store_true", help="a small run: 4 ranges and fewer trials")
    t1.add_argument("--constellation", action="append", metavar="NAME|FILE",
                    help="a built-in constellation or a constellation TOML file; repeat for several "
                         f"(default: {', '.join(table1.Table1Config.constellations)})")
    t1.add_argument("--no-chain", action="store_true",
                    help="skip the second table (noise from the emulated chain, `experiment chain`)")
    t1.set_defaults(func=run_table1)
    ch = sub.add_parser(
        "chain", help="Table I with the noise of the emulated chain (world -> firmware -> host)",
        description="The Table I error, with the noise made by the emulated rig (rotor jitter, optics, "
                    "timer capture, firmware, host) for the ideal and paper presets instead of added "
                    "to angles.")
    ch.add_argument("--out", type=Path, metavar="DIR", help="write chain.md into DIR (created if missing)")
    cli_errors.add_executor_options(ch)
    ch.add_argument("--seed", type=_seed, default=chain.ChainConfig.seed,
                    help="seed of every run (default %(default)s); same seed, same table")
    ch.add_argument("--quick", action="store_true", help="a small run: 3 ranges, 2 s each")
    ch.set_defaults(func=run_chain)
    lat = sub.add_parser("latency", help="the latency budget: crossing → host, by stage, for baud, "
                                         "latency timer and streaming mode",
                         description="Runs the paper preset through dualsweep run's loop for each setting "
                                     "and prints latency p50/p99 per laser crossing and each stage's median; "
                                     "then per pulse against per sweep on the low-latency link, the same "
                                     "seed: pose RMSE (and their ratio), and the lag behind a moving quad.")
    lat.add_argument("--duration", type=cli_errors.seconds, default=6.0, metavar="S",
                     help="emulated seconds per setting")
    lat.add_argument("--accuracy-duration", type=cli_errors.seconds, default=20.0, metavar="S",
                     help="emulated seconds of each per pulse / per sweep accuracy run (default 20: the "
                          "calibration arrives at 7.5 s)")
    lat.add_argument("--seed", type=_seed, default=1, help="seed of every run (default 1)")
    lat.set_defaults(func=run_latency)
    qu = sub.add_parser("quantisation", help="the ideal chain's position RMSE against the Cramér–Rao bound "
                                             "of timer quantisation alone",
                        description="A grid of static quad constellations (ideal preset, frame by frame) "
                                    "at three places, on and off axis; RMSE against the CRLB for one tick/√12.")
    qu.add_argument("--objects", type=_positive_int, default=49, metavar="K", help="objects per grid (default 49)")
    qu.add_argument("--seed", type=_seed, default=1, help="seed (default 1)")
    qu.set_defaults(func=run_quantisation)
    st = sub.add_parser("stations", help="several base stations: coverage, accuracy with 1, 2 and 4 stations, "
                                         "the cost of sharing the room",
                        description="Coverage of a 5 x 5 x 2 m room, then dualsweep run's loop on the "
                                    "four-stations room with its first 1, 2 and 4 stations (quad and the "
                                    "3-sensor triangle), and with the stations in time division or free-running.")
    st.add_argument("--duration", type=cli_errors.seconds, default=60.0, metavar="S",
                    help="emulated seconds per run (default %(default)s)")
    st.add_argument("--seed", type=_seed, default=1, help="seed of every run (default 1)")
    st.set_defaults(func=run_stations)


def _command_line(args) -> str:
    parts = ["dualsweep experiment table1"]
    if args.quick:
        parts.append("--quick")
    if args.trials is not None:
        parts.append(f"--trials {args.trials}")
    parts += [f"--constellation {c}" for c in args.constellation or ()]
    parts.append(f"--seed {args.seed}")
    return " ".join(parts)


def run_table1(args) -> int:
    """Handler of `dualsweep experiment table1`."""
    overrides = {"seed": args.seed}
    if args.trials is not None:
        overrides["trials"] = args.trials
    if args.constellation:
        for name in args.constellation:
            try:
                Constellation.load(name)
            except (ValueError, OSError) as exc:
                return cli_errors.fail("experiment", f"--constellation: {exc}")
        overrides["constellations"] = tuple(args.constellation)
    config = table1.Table1Config.quick(**overrides) if args.quick else table1.Table1Config(**overrides)
    if args.out is not None:
        try:
            args.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            return cli_errors.fail("experiment", f"cannot create output directory {args.out}: {exc.strerror}",
                                   code=1)
    start = time.monotonic()
    try:
        result = table1.run(config, workers=args.workers, progress=True, executor=args.executor)
    except ExecutorError as exc:
        return cli_errors.fail("experiment", f"--executor {args.executor}: {exc}")
    text = table1.format_markdown(result, _command_line(args))
    print(text)
    print(f"table1: {time.monotonic() - start:.1f} s on {args.workers} worker(s) ({args.executor})", file=sys.stderr)
    if args.out is not None:
        (args.out / "table1.md").write_text(text + "\n")
    if not args.no_chain and run_chain(args) != 0:
        return 1
    if args.out is None:
        return 0
    try:
        paths = table1.write_plots(result, args.out)
    except ImportError:
        print(f"wrote {args.out / 'table1.md'}; the plots need matplotlib: pip install matplotlib",
              file=sys.stderr)
        return 1
    print(f"wrote {args.out / 'table1.md'} and {len(paths)} plots in {args.out}", file=sys.stderr)
    return 0


def run_chain(args) -> int:
    """Handler of `dualsweep experiment chain` (and the second half of `table1`)."""
    overrides = {"seed": args.seed}
    if getattr(args, "constellation", None):
        overrides["constellations"] = tuple(args.constellation)
    if args.quick:
        overrides.update(ranges_m=(0.3, 1.5, 5.0), duration_s=2.0)
    config = chain.ChainConfig(**overrides)
    start = time.monotonic()
    try:
        result = chain.run(config, workers=args.workers, progress=True, executor=args.executor)
    except ExecutorError as exc:
        return cli_errors.fail("experiment", f"--executor {args.executor}: {exc}")
    command = " ".join(["dualsweep experiment chain"] + (["--quick"] if args.quick else [])
                       + [f"--constellation {c}" for c in overrides.get("constellations", ())]
                       + [f"--seed {args.seed}"])
    text = chain.format_markdown(result, command)
    print("\n" + text)
    print(f"chain: {time.monotonic() - start:.1f} s on {args.workers} worker(s) ({args.executor})", file=sys.stderr)
    if args.out is not None:
        try:
            args.out.mkdir(parents=True, exist_ok=True)
            (args.out / "chain.md").write_text(text + "\n")
        except OSError as exc:
            return cli_errors.fail("experiment", f"cannot write {args.out / 'chain.md'}: {exc.strerror}", code=1)
    return 0


def run_latency(args) -> int:
    """Handler of `dualsweep experiment latency`."""
    print(budget.latency_markdown(budget.latency_rows(args.duration, args.seed)))
    print()
    print(budget.accuracy_markdown(budget.accuracy_rows(args.accuracy_duration, args.seed)))
    return 0


def run_quantisation(args) -> int:
    """Handler of `dualsweep experiment quantisation`."""
    print(budget.quantisation_markdown(budget.quantisation_rows(args.objects, seed=args.seed)))
    return 0


def run_stations(args) -> int:
    """Handler of `dualsweep experiment stations`."""
    command = f"dualsweep experiment stations --duration {args.duration:g} --seed {args.seed}"
    print(stations.markdown(stations.coverage_rows(), stations.accuracy_rows(args.duration, args.seed),
                            stations.sharing_rows(args.duration, args.seed), command))
    return 0
