"""`dualsweep run`: the emulated rig end to end, with a live line and a summary."""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

from firmware_model.arm import FirmwareFault, ImageError, UnicornMissing
from host.outputs import OutputError, check_output, open_outputs

from ..rig import RigError, load_rig, with_board
from . import cli_errors
from .cli_errors import fail
from .console import Console, StopFlag, start_view, view_stations


def register(sub) -> None:
    """Add the `run` subcommand."""
    p = sub.add_parser("run", help="run the emulated rig end to end: world → firmware → bytes → host → poses",
                       description="Run the emulated rig end to end through the real byte stream and the "
                                   "same host code that serves real boards; ends with a summary against "
                                   "ground truth. With no arguments: the paper preset for 10 s.")
    source = p.add_mutually_exclusive_group()
    source.add_argument("--preset", default=None, help="a shipped rig preset (default: paper)")
    source.add_argument("--config", type=Path, help="a rig TOML file (see `dualsweep config`)")
    p.add_argument("--duration", type=cli_errors.seconds, default=10.0, metavar="S",
                   help="emulated seconds (default 10)")
    p.add_argument("--seed", type=cli_errors.seed, default=None, help="override the rig's seed")
    p.add_argument("--objects", type=cli_errors.integer(1, 1000), default=None, metavar="K",
                   help="track K objects (copies of the rig's objects, spread apart)")
    p.add_argument("--workers", type=cli_errors.integer(1, 64), default=1, metavar="N",
                   help="spread the objects over N processes (default 1); the results are the same")
    p.add_argument("--realtime", action="store_true", help="pace the run to the wall clock")
    cli_errors.add_firmware_option(p)
    p.add_argument("--pty", action="store_true",
                   help="send each board's bytes through a real pseudo-terminal to the host (paced to the wall clock)")
    p.add_argument("--json", action="store_true", help="print only the summary, as one JSON object")
    p.add_argument("--out", type=Path, metavar="DIR", help="write poses.csv, summary.json and PNG plots here")
    cli_errors.add_output_option(p)
    cli_errors.add_stations_option(p)
    p.add_argument("--view", action="store_true", help="serve the live 3D view on 127.0.0.1")
    p.add_argument("--view-port", type=cli_errors.tcp_port, default=8765, metavar="N",
                   help="port of the live view (default 8765)")
    p.set_defaults(func=run_command)


def run_command(args: argparse.Namespace) -> int:
    """Handler of `dualsweep run`."""
    from ..run import RigRun, RunOptions

    try:
        rig = load_rig(path=args.config, preset=None if args.config else (args.preset or "paper"), seed=args.seed)
        if args.objects is not None:
            from ..rig import with_object_count
            rig = with_object_count(rig, args.objects)
        if args.firmware is not None:
            rig = with_board(rig, firmware=args.firmware)
        if args.stations is not None:
            rig = dataclasses.replace(rig, host=cli_errors.with_stations(rig.host, cli_errors.stations_file(args.stations)))
    except (RigError, cli_errors.CommandError) as exc:
        return fail("run", str(exc))
    try:
        for url in args.output:  # every URL checked before anything is made, the --out directory too
            check_output(url)
    except OutputError as exc:
        return fail("run", str(exc))
    if args.out:
        cli_errors.writable_dir(args.out, "--out")  # now, not after the whole run
    try:
        outputs = open_outputs(args.output)  # every URL checked, every receiver set up, before the run
    except OutputError as exc:
        return fail("run", str(exc))
    except OSError as exc:
        return fail("run", f"cannot write {exc.filename}: {exc.strerror}")
    if args.pty and args.workers > 1:
        outputs.close()
        return fail("run", "--pty runs every board in this process, each pty paced to the wall clock here: "
                           "use it with --workers 1")
    try:
        runner = RigRun(rig, RunOptions(duration_s=args.duration, realtime=args.realtime, pty=args.pty,
                                        keep_records=False), workers=args.workers)
    except (UnicornMissing, ImageError) as exc:  # --firmware arm without the engine, the toolchain or an image
        outputs.close()
        return fail("run", str(exc))
    poses_csv = None
    view = None
    console = None if args.json else Console(pipe_interval_s=1.0)
    runner.pose_listeners.append(lambda poses: _write_outputs(outputs, poses, console))
    try:
        if args.out:
            from ..report import PosesCsv
            poses_csv = PosesCsv(args.out)
            runner.listeners.append(poses_csv.write)
        if args.view:
            view = start_view(args.view_port, {o.object_id: o.constellation for o in runner.world.objects},
                              view_stations(runner.host_stations))
            runner.listeners.append(lambda records: _publish(view, runner, records))
    except BaseException:
        runner.close()
        outputs.close()
        if poses_csv is not None:
            poses_csv.close()
        raise
    error = ""
    try:
        with StopFlag() as stop:
            summary = runner.run((lambda p: _show_progress(console, p)) if console else None, stop)
    except OSError as exc:  # poses.csv or an --output file could not be written (disk full, ...)
        error = f"cannot write {exc.filename or args.out}: {exc.strerror}"
        summary = runner.summary()
    except FirmwareFault as exc:  # the ARM image stopped its board: the run ends there, with the report
        error = f"a board stopped at {runner.now_ps / 1e12:.6f} s emulated; {exc}"
        summary = runner.summary()
    finally:
        runner.close()
        try:
            outputs.close()
        except OSError as exc:
            error = error or f"cannot write {exc.filename}: {exc.strerror}"
        if view is not None:
            view.stop()
        if poses_csv is not None:
            try:
                poses_csv.close()
            except OSError as exc:
                error = error or f"cannot write {args.out}/poses.csv: {exc.strerror}"
    if console:
        console.done(keep=True)
    if stop:
        print("interrupted: summary of what ran so far", file=sys.stderr)
    if outputs.outputs:
        print("\n".join(outputs.summary()), file=sys.stderr)
    if args.out and not error:
        from ..report import write_outputs
        try:
            write_outputs(args.out, runner, summary)
        except OSError as exc:
            error = f"cannot write {exc.filename or args.out}: {exc.strerror}"
    if error:
        print(format_summary(summary, rig.source), file=sys.stderr)
        return fail("run", error, code=1)
    if args.json:
        print(json.dumps(summary.as_dict(), sort_keys=True))
    else:
        print(format_summary(summary, rig.source))
        if args.out:
            print(f"wrote {args.out}/poses.csv, summary.json and plots")
    return 0


def _write_outputs(outputs, poses, console) -> None:
    outputs.write(poses)
    for warning in outputs.take_warnings():
        if console:
            console.say(warning)
        else:
            print(warning, file=sys.stderr)


def _publish(view, runner, records) -> None:
    if records:
        view.publish([{"id": r.object_id, "time_s": r.time_s, "position": r.position, "quaternion": r.quaternion,
                       "seen": r.seen, "station": r.station, "stations": list(r.stations),
                       "truth": {"position": r.true_position, "quaternion": r.true_quaternion}}
                      for r in records])
    view.set_stats(runner.live_stats())


def _show_progress(console: Console, p) -> None:
    """The live line of a run: a progress bar and the figures so far (``p`` is a run.Progress)."""
    frac = min(1.0, p.emulated_s / p.duration_s)
    bar = "#" * int(frac * 24) + "-" * (24 - int(frac * 24))
    err = "—" if math.isnan(p.last_error_m) else f"{p.last_error_m * 1e3:.2f} mm"
    lag = "" if math.isnan(p.lag_s) else f"  lag {p.lag_s * 1e3:.0f} ms"
    console.status(f"[{bar}] {p.emulated_s:6.2f}/{p.duration_s:g} s  poses {p.poses}  frames {p.frames_ok} ok "
                   f"{p.frames_bad} bad  error {err}  {p.emulated_s / max(p.wall_s, 1e-9):.0f}x real time{lag}",
                   force=p.emulated_s >= p.duration_s)


def format_summary(s, source: str) -> str:
    """The human-readable summary (millimetres and degrees for display)."""
    def mm(v):
        return "—" if math.isnan(v) else f"{v * 1e3:.3f} mm"

    def ms(v):
        return "—" if math.isnan(v) else f"{v * 1e3:.2f} ms"

    stages = ", ".join(f"{k} {ms(v)}" for k, v in s.latency_stages_s.items())
    return "\n".join([
        f"dualsweep run: {source}, seed {s.seed}, {s.objects} object(s), {s.duration_s:g} s emulated",
        f"  frames        {s.frames_ok} ok, {s.frames_bad} bad",
        f"  poses         {s.poses} ({s.pose_rate_hz:.1f} Hz per object), ambiguous "
        f"{'—' if math.isnan(s.ambiguous_fraction) else f'{s.ambiguous_fraction:.1%}'}",
        f"  position      RMSE {mm(s.position_rmse_m)}, max {mm(s.position_max_m)}",
        f"  calibration   {_calibration_line(s, mm)}",
        f"  orientation   RMSE {math.degrees(s.orientation_rmse_rad):.4f}°",
        f"  latency       p50 {ms(s.latency_p50_s)}, p99 {ms(s.latency_p99_s)} (crossing → bytes at host)",
        f"    stages (p50) {stages}",
        f"  host          {ms(s.host_processing_p50_s)} per chunk (p50, this machine)",
        f"  speed         {s.realtime_factor:.0f}x real time",
    ])


def _calibration_line(s, mm) -> str:
    if not s.poses:
        return "no poses"
    if math.isnan(s.position_rmse_uncalibrated_m):
        return f"every pose calibrated ([host.calibration]; RMSE {mm(s.position_rmse_calibrated_m)})"
    if math.isnan(s.calibration_arrival_s):
        return f"none received: every pose uncalibrated (RMSE {mm(s.position_rmse_uncalibrated_m)})"
    return (f"the base station's broadcast arrived at {s.calibration_arrival_s:.2f} s; position RMSE before "
            f"{mm(s.position_rmse_uncalibrated_m)} (uncalibrated), after {mm(s.position_rmse_calibrated_m)}")
