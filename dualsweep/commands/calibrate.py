"""`dualsweep calibrate`: the base stations' poses (and chosen rotor terms) from a recording."""
from __future__ import annotations

import argparse
import sys

import numpy as np

from protocol import Constellation

from host.calibrate import CAL_NAMES
from host.config import TIMINGS
from host.geometry import rotation_from_quaternion
from host.recording import RecordingReader

from .cli_errors import fail, integer, number
from .track import constellation_from_table


def _names(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if names == ("all",):
        return tuple(n for n in CAL_NAMES if not n.startswith("phase"))
    bad = [n for n in names if n not in CAL_NAMES]
    if bad:
        raise argparse.ArgumentTypeError(f"{', '.join(bad)}: allowed a comma-separated list of "
                                         f"{', '.join(CAL_NAMES)}, or 'all' (every one but the phases)")
    return names


def _pose(text: str):
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        v = []
    q = np.array(v[3:])
    if len(v) != 7 or not np.all(np.isfinite(v)) or abs(np.linalg.norm(q) - 1.0) > 1e-6:
        raise argparse.ArgumentTypeError(f"{text!r}: allowed 7 comma-separated numbers x,y,z,w,qx,qy,qz: the "
                                         f"position (m) and a unit quaternion (station -> room)")
    return rotation_from_quaternion(q), np.array(v[:3])


def register(subparsers) -> None:
    """Add the `calibrate` subcommand."""
    p = subparsers.add_parser(
        "calibrate", help="estimate the base stations' poses from a recording of an object moved around the room",
        description="Read a `dualsweep track --record` (or `run --record`) recording of an object moved through "
                    "the room, estimate every base station's pose relative to the reference station (and, with "
                    "--estimate, rotor calibration terms), print each with its 1-sigma and residual, and write "
                    "the [[host.stations]] TOML that track, replay and run take (--stations).")
    p.add_argument("recording", help="a raw link recording")
    p.add_argument("--constellation", metavar="FILE_OR_BUILTIN",
                   help="the object's constellation (default: the recording's)")
    p.add_argument("--out", metavar="TOML", help="write the stations here (default: print it)")
    p.add_argument("--device", type=integer(0, 255), metavar="ID",
                   help="the board to use when the recording has several")
    p.add_argument("--reference", type=integer(0, 3), metavar="ID",
                   help="the station that is the room frame (default: the lowest id seen)")
    p.add_argument("--reference-pose", type=_pose, metavar="X,Y,Z,W,QX,QY,QZ",
                   help="the reference station's surveyed pose in your room frame: the stations are written in "
                        "that frame (default: the room frame is the reference station's)")
    p.add_argument("--estimate", type=_names, default=(), metavar="NAMES",
                   help=f"rotor terms to estimate besides the poses: comma-separated {', '.join(CAL_NAMES)}, or "
                        f"'all'; default none (each station's broadcast values are held; docs/calibrate.md)")
    p.add_argument("--knot-spacing", type=number(0.0, 100.0), default=1.0, metavar="CYCLES",
                   help="the trajectory spline's control poses, in revolution cycles (default 1)")
    p.add_argument("--timing", choices=TIMINGS, default="centre", help="pulse timing (default: centre)")
    p.set_defaults(func=calibrate_command)


def calibrate_command(args) -> int:
    """Handler of `dualsweep calibrate`."""
    # Imported here, not at the top: the solver needs scipy (0.4 s), which no other command should pay.
    from host.calibrate import CalibrationDataError, calibrate, observations, read_streams
    from host.calibrate.gauge import in_room
    from host.calibrate.writer import stations_toml, summary_lines
    try:
        streams = read_streams(args.recording)
    except OSError as exc:
        return fail(args.command, f"cannot read {args.recording}: {exc.strerror}")
    except ValueError as exc:
        return fail(args.command, str(exc))
    with_sweeps = {d: s for d, s in streams.items() if s.sweeps}
    if not with_sweeps:
        return fail(args.command, f"{args.recording} holds no Sweep: record a session with a board streaming "
                                  f"(`dualsweep track --record` or `dualsweep run --record`)")
    if args.device is None and len(with_sweeps) > 1:
        return fail(args.command, f"{args.recording} holds sweeps of devices {sorted(with_sweeps)}: pick one with --device")
    device = args.device if args.device is not None else next(iter(with_sweeps))
    if device not in with_sweeps:
        return fail(args.command, f"device {device} sent no sweep in {args.recording}; devices with sweeps: "
                                  f"{sorted(with_sweeps)}")
    stream = with_sweeps[device]
    try:
        constellation = _constellation(args)
        obs = observations(stream, constellation.size, timing=args.timing)
        silent = sorted(set(stream.broadcasts) - set(obs.station_ids))
        if silent:
            raise CalibrationDataError(
                f"station(s) {', '.join(map(str, silent))} broadcast their calibration but sent no sweep with a "
                f"seen sensor: move the object where they light it")
        if args.reference is not None and args.reference not in obs.station_ids:
            raise CalibrationDataError(f"--reference {args.reference}: no sweep of that station; stations seen: "
                                       f"{list(obs.station_ids)}")
        reference = obs.station_ids.index(args.reference) if args.reference is not None else 0
        held = [_held(stream.broadcasts.get(sid)) for sid in obs.station_ids]
        result = calibrate(obs, constellation, held, reference=reference, free=args.estimate,
                           spacing_cycles=args.knot_spacing)
    except (CalibrationDataError, ValueError) as exc:
        return fail(args.command, str(exc), code=1 if isinstance(exc, CalibrationDataError) else 2)
    if args.reference_pose is not None:
        result = in_room(result, *args.reference_pose)
    for sid in obs.station_ids:
        if sid not in stream.broadcasts:
            print(f"warning: station {sid}'s broadcast calibration is not in the recording (record longer: under "
                  f"time division it takes tens of seconds): its rotor terms were held at zero", file=sys.stderr)
    text = stations_toml(result, args.recording)
    for line in summary_lines(result):
        print(line, file=sys.stderr)
    if args.out:
        try:
            with open(args.out, "w") as f:
                f.write(text)
        except OSError as exc:
            return fail(args.command, f"cannot write {args.out}: {exc.strerror}", code=1)
        print(f"  written to {args.out}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


def _constellation(args) -> Constellation:
    if args.constellation:
        return Constellation.load(args.constellation)
    with RecordingReader(args.recording) as reader:
        table = reader.metadata.get("constellation")
    if table is None:
        raise ValueError(f"{args.recording} does not say which constellation the object has: give --constellation")
    return constellation_from_table(table)


def _held(info):
    """The broadcast's rotor terms as the solver's StationCalibration (held fixed unless estimated)."""
    from host.calibrate.problem import StationCalibration  # with the handler's imports: scipy
    from host.calibrate.samples import broadcast_calibration
    cal = broadcast_calibration(info)
    return StationCalibration(cal.offset_r1, cal.offset_r2, cal.tilt)
