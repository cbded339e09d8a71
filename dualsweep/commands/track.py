"""`dualsweep track` (a board on a serial port to poses) and `dualsweep replay` (a recording to poses)."""
from __future__ import annotations

import argparse
import sys
import time
import tomllib

import numpy as np

import protocol
from protocol import Constellation, StreamMode

from host.config import TIMINGS, HostConfig
from host.link import Chunk, LinkEvent, LinkEventKind, SerialLink
from host.outputs import OutputError, OutputSet, PoseWriter, check_output, open_outputs
from host.pipeline import CalibrationSource, EventLevel, HostPipeline
from host.recording import Recorder, RecordingReader, RecordKind

from .cli_errors import (CommandError, add_output_option, add_stations_option, fail, positive_int, seconds,
                         stations_file, tcp_port, with_stations)
from .console import Console, StopFlag, start_view, view_stations

NO_DATA_WARNING_S = 2.0
STOP_BUDGET_S = 1.0  # after a stop, how long what already arrived may still be processed


def register(subparsers) -> None:
    """Add the `track` and `replay` subcommands."""
    track = subparsers.add_parser(
        "track", help="track a board on a serial port or pyserial URL",
        description="Connect to a board (a device path or a pyserial URL such as socket://host:port), "
                    "print its DeviceInfo, show a live status line and stream poses to files. "
                    "Ctrl-C stops cleanly: every file is flushed and closed.")
    track.add_argument("--port", required=True, help="/dev/ttyUSB0, a pty path, socket://H:P, rfc2217://H:P, loop://")
    track.add_argument("--baud", type=positive_int, default=115200, help="line rate (default 115200)")
    track.add_argument("--record", metavar="RAW", help="record the raw byte stream to this file (for replay)")
    track.add_argument("--duration", type=seconds, metavar="S",
                       help="stop after S seconds (default: until Ctrl-C)")
    track.add_argument("--view", action="store_true", help="serve the live 3D view on 127.0.0.1")
    track.add_argument("--view-port", type=tcp_port, default=8765, metavar="N",
                       help="port of the live view (default 8765; 0 picks a free one)")
    _common(track)
    track.set_defaults(func=track_command)

    replay = subparsers.add_parser(
        "replay", help="turn a --record file into poses again, exactly as the live session did",
        description="Feed a raw recording through the host pipeline. With the recording's own "
                    "constellation and host settings (the default) the poses are identical to the live ones.")
    replay.add_argument("file", help="a file written by `dualsweep track --record`")
    replay.add_argument("--realtime", action="store_true",
                        help="pace the replay to the recorded arrival times (to re-stream a session to --output "
                             "receivers as it happened); default: as fast as possible")
    _common(replay, replaying=True)
    replay.set_defaults(func=replay_command)


def _common(parser: argparse.ArgumentParser, replaying: bool = False) -> None:
    default = "the recording's" if replaying else "paper-triangle"
    parser.add_argument("--constellation", metavar="FILE_OR_BUILTIN",
                        help=f"constellation TOML file or built-in name (default: {default})")
    parser.add_argument("--config", metavar="FILE", help="rig TOML whose [host] table sets the host options")
    parser.add_argument("--timing", choices=TIMINGS, help="pulse timing (default: centre)")
    parser.add_argument("--out", metavar="JSONL", help="write poses as JSON lines")
    parser.add_argument("--csv", metavar="CSV", help="write poses as CSV")
    add_output_option(parser)
    add_stations_option(parser)


def _host_config(args, recorded: dict | None = None) -> HostConfig:
    table = dict(recorded or {})
    if args.config:
        try:
            with open(args.config, "rb") as f:
                table = tomllib.load(f).get("host", {})
        except OSError as exc:
            raise ValueError(f"cannot read {args.config}: {exc.strerror}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{args.config}: not valid TOML: {exc}") from None
    if args.timing:
        table["timing"] = args.timing
    return HostConfig.from_table(table)


def constellation_table(c: Constellation) -> dict:
    """A constellation as JSON-ready data, exact to the last bit (floats round-trip through JSON)."""
    return {"name": c.name, "positions": c.positions.tolist(), "normals": c.normals.tolist()}


def constellation_from_table(table: dict) -> Constellation:
    """The inverse of constellation_table (no re-normalising, so replay sees the very same numbers)."""
    positions, normals = np.array(table["positions"], float), np.array(table["normals"], float)
    if not (np.isfinite(positions).all() and np.isfinite(normals).all()):
        raise ValueError("constellation: positions and normals must be finite numbers")
    return Constellation(str(table["name"]), positions, normals)


class _Session:
    """Routes link items (live or recorded) through the pipeline into the files, the same way both times."""

    def __init__(self, pipeline: HostPipeline, writer: OutputSet, console: Console,
                 recorder: Recorder | None = None, link: SerialLink | None = None) -> None:
        self.pipeline = pipeline
        self.writer = writer
        self.console = console
        self.recorder = recorder
        self.link = link
        self.last_rx_mono = time.monotonic()
        self.warned_no_data = False
        self.warned_baud = False
        self.fatal = ""
        self.view = None  # a host.view.ViewServer, when --view
        self.view_ids: set[int] = set()
        self.view_constellation = None
        self.view_stations: list | None = None  # the scene's base stations: the pipeline's own

    def data(self, data: bytes, time_ns: int) -> None:
        """Bytes that arrived at time_ns."""
        if self.recorder is not None:
            self.recorder.rx(data, time_ns)
        poses = self.pipeline.feed(data, time_ns / 1e9)
        self.writer.write(poses)
        for warning in self.writer.take_warnings():
            self.console.say(warning)
        if self.view is not None and poses:
            ids = {p.object_id for p in poses}
            if not ids <= self.view_ids:  # a board the scene does not show yet: add it
                from host.view import scene_for
                self.view_ids |= ids
                self.view.set_scene(scene_for({i: self.view_constellation for i in sorted(self.view_ids)},
                                              base_stations=self.view_stations))
            self.view.publish([view_pose(p) for p in poses])
        self.report_events()
        if self.link is not None:
            self.send(self.pipeline.outgoing())
        stats = self.pipeline.stats
        if not self.warned_baud and stats.frames_bad >= 20 and stats.frames_ok == 0:
            self.warned_baud = True
            self.console.say(f"warning: {stats.frames_bad} damaged frames and no good one: is the baud "
                             f"rate right and is this a dualsweep board?")

    def link_event(self, event: LinkEventKind | str, detail: str, time_ns: int) -> None:
        """A link event, live or recorded (a recording's is its stored string, equal to the kind's value)."""
        if self.recorder is not None:
            self.recorder.event(event, detail, time_ns)
        if event == LinkEventKind.DISCONNECTED:
            self.pipeline.link_reset(time_ns / 1e9)
        if self.link is None:
            return
        if event == LinkEventKind.CONNECTED:
            self.console.say(f"connected: {detail}")
            self.last_rx_mono = time.monotonic()
            self.warned_no_data = False
            # a board may be left in any stream mode by an earlier session: ask for [host] stream's, else the default
            self.send(self.pipeline.connect(time_ns / 1e9, self.pipeline.stream_request(StreamMode.PER_SWEEP)))
        elif event == LinkEventKind.DISCONNECTED:
            self.console.say(f"disconnected: {detail}; waiting for the device to come back")
        elif event == LinkEventKind.OPEN_FAILED:
            self.console.say(detail)
        elif event == LinkEventKind.FATAL:
            self.console.say(f"error: {detail}")
            self.fatal = detail

    def handle(self, item: Chunk | LinkEvent) -> None:
        """One item from the live link."""
        if isinstance(item, Chunk):
            self.last_rx_mono = time.monotonic()
            self.data(item.data, item.time_ns)
        else:
            self.link_event(item.event, item.detail, item.time_ns)

    def send(self, data: bytes) -> None:
        """Send command bytes from the pipeline's session to the board (and record them)."""
        if not data:
            return
        sent_ns = self.link.write(data)
        if sent_ns is not None and self.recorder is not None:
            self.recorder.tx(data, sent_ns)

    def report_events(self) -> None:
        """Print what the pipeline has to say."""
        for event in self.pipeline.take_events():
            prefix = "" if event.level == EventLevel.INFO else f"{event.level}: "
            self.console.say(prefix + event.message)

    def check_silence(self, port: str, baud: int) -> None:
        """Say once when a connected board has sent nothing for a while."""
        if (self.link.stats.connected and not self.warned_no_data
                and time.monotonic() - self.last_rx_mono > NO_DATA_WARNING_S):
            self.warned_no_data = True
            self.console.say(f"warning: no data from {port} for {NO_DATA_WARNING_S:g} s: is the board powered, "
                             f"streaming, and at {baud} baud? (GetInfo and SetStream were sent)")


def _status_line(pipeline: HostPipeline, link: SerialLink | None, elapsed_s: float, writer: OutputSet) -> str:
    """One line of everything that matters, short enough for an 80-column terminal."""
    s = pipeline.stats
    parts = [f"{elapsed_s:.1f}s"]
    if link is not None:
        ls = link.stats
        health = f"link {'up' if ls.connected else 'DOWN'} {ls.bytes_rx / 1e3:.0f}kB"
        if ls.disconnects:
            health += f" {ls.disconnects} drop {ls.reconnects} reconn"
        if ls.dropped_bytes:
            health += f" {ls.dropped_bytes}B lost"
        parts.append(health)
    parts.append(f"{s.frames_ok} ok {s.frames_bad} bad {s.sequence_gaps} gap")
    undelivered = f" {writer.dropped} undelivered" if writer.dropped else ""
    parts.append(f"{s.poses} poses {s.pose_rate_hz:.1f} Hz{undelivered}")
    if s.calibration:
        parts.append(_calibration_status(s))
    if s.poses:
        parts.append(f"res {s.last_residual * 1e6:.1f} µrad")
    return " | ".join(parts)


def _calibration_status(s) -> str:
    """``cal`` with where it came from, ``UNCAL`` while some device still waits for the broadcast."""
    sources = set(s.calibration.values())
    if CalibrationSource.NONE in sources:
        return "UNCAL"
    return "cal " + "+".join(sorted(src.value for src in sources))


def _summary(pipeline: HostPipeline, link: SerialLink | None, writer: OutputSet, elapsed_s: float,
             files: list[str]) -> str:
    s = pipeline.stats
    lines = [f"summary: {elapsed_s:.1f} s, {s.bytes} bytes, {s.frames_ok} frames ok, {s.frames_bad} bad"
             + (f" ({', '.join(f'{k} {v}' for k, v in sorted(s.decode_errors.items()))})" if s.decode_errors else ""),
             f"  sequence gaps {s.sequence_gaps} ({s.frames_missing} frames missing); sweeps {s.sweeps}, used "
             f"{s.sweeps_used}, dropped {s.sweeps_dropped} (sensor-count mismatch {s.sensor_count_mismatches}, "
             f"unknown device frames {s.unknown_devices}); solver errors {s.solver_errors}"]
    if s.crossings or s.sweep_starts:
        lines.append(f"  per pulse: windows {s.sweep_starts}, crossings {s.crossings}, used one by one "
                     f"{s.crossings_used}, gathered into sweeps {s.crossings_gathered}, dropped {s.crossings_dropped}")
    lines += [f"  poses {s.poses} written {writer.count}"
             + (f", last residual {s.last_residual * 1e6:.1f} µrad" if s.poses else "")]
    if link is not None:
        ls = link.stats
        lines.append(f"  link: {ls.connects} connect(s), {ls.disconnects} disconnect(s), {ls.bytes_rx} B rx, "
                     f"{ls.bytes_tx} B tx, {ls.dropped_bytes} B dropped by overload")
    for device, source in sorted(s.calibration.items()):
        when = s.calibration_arrival_s.get(device)
        lines.append(f"  device {device} calibration: " + {
            CalibrationSource.NONE: "none received (poses uncalibrated; [host.calibration] sets one)",
            CalibrationSource.CONFIG: "[host.calibration]",
            CalibrationSource.BROADCAST: "the base station's broadcast"}[source]
            + (f", applied {when - pipeline.devices[device].first_arrival_s:.1f} s after the device's first frame"
               if when is not None and source is CalibrationSource.BROADCAST else ""))
    if len(pipeline.stations) > 1 or s.sweeps_by_station.keys() - {0}:
        lines.append("  sweeps by base station: " + ", ".join(
            f"{k} {n}" + ("" if k in pipeline.stations else " (no pose: dropped)")
            for k, n in sorted(s.sweeps_by_station.items())))
        for (device, station), source in sorted(s.station_calibration.items()):
            lines.append(f"  device {device} base station {station} calibration: " + {
                CalibrationSource.NONE: "none received (uncalibrated; [host.stations.calibration] sets one)",
                CalibrationSource.CONFIG: "configured",
                CalibrationSource.BROADCAST: "its broadcast"}[source])
    for device, status in sorted(s.status.items()):
        lines.append(f"  device {device} status: edges {status.edges_captured}, overwritten "
                     f"{status.captures_overwritten}, syncs {status.syncs_decoded} ok {status.syncs_rejected} "
                     f"rejected, UART overruns {status.uart_overruns}")
    if files:
        lines.append("  files: " + ", ".join(files))
    lines += writer.summary()
    return "\n".join(lines)


def view_pose(p) -> dict:
    """A pipeline PoseOutput as the live view takes it."""
    e = p.estimate
    return {"id": p.object_id, "time_s": p.time_s, "position": [float(v) for v in e.position],
            "quaternion": [float(v) for v in e.quaternion], "seen": list(p.seen),
            "station": p.station, "stations": list(p.stations)}


def _open_outputs(args) -> OutputSet:
    """--out, --csv and every --output, all checked before any is opened; CommandError naming what is wrong."""
    try:
        for url in args.output:
            check_output(url)
        files = PoseWriter(args.out, args.csv)
        try:
            return open_outputs(args.output, first=files.outputs)
        except BaseException:
            files.close()
            raise
    except OutputError as exc:
        raise CommandError(str(exc)) from None
    except OSError as exc:
        raise CommandError(f"cannot write {exc.filename}: {exc.strerror}") from None


def _load_constellation(name: str) -> Constellation:
    return Constellation.load(name)


def track_command(args) -> int:
    """Handler of `dualsweep track`."""
    try:
        constellation = _load_constellation(args.constellation or "paper-triangle")
        config = _host_config(args)
        if args.stations:
            config = with_stations(config, stations_file(args.stations))
    except (ValueError, CommandError) as exc:
        return fail(args.command, str(exc))
    console = Console()
    files = [f for f in (args.out, args.csv, args.record) if f]
    writer = _open_outputs(args)
    with StopFlag() as stop, writer:
        link = SerialLink(args.port, args.baud)
        recorder = None
        try:
            if args.record:
                recorder = Recorder(args.record, {
                    "format": "dualsweep raw link recording", "port": args.port, "baud": args.baud,
                    "started_ns": link.now_ns(), "constellation": constellation_table(constellation),
                    "host": config.to_table()})
        except OSError as exc:
            return fail(args.command, f"cannot write {exc.filename}: {exc.strerror}")
        pipeline = HostPipeline(constellation, config)
        session = _Session(pipeline, writer, console, recorder, link)
        if args.view:
            session.view_stations = view_stations(pipeline.stations)
            session.view = start_view(args.view_port, {}, session.view_stations)
            session.view_constellation = constellation
        console.say(f"tracking {args.port} at {args.baud} baud with constellation {constellation.name!r} "
                    f"({constellation.size} sensors); Ctrl-C to stop")
        start = time.monotonic()
        output_error = ""
        try:
            link.start()
            while not stop and not session.fatal:
                if args.duration is not None and time.monotonic() - start >= args.duration:
                    break
                item = link.get(timeout=0.1)
                if item is not None:
                    session.handle(item)
                elif recorder is not None:
                    recorder.flush()  # a quiet line: nothing recorded waits in a buffer
                session.check_silence(args.port, args.baud)
                console.status(_status_line(pipeline, link, time.monotonic() - start, writer))
        except OSError as exc:  # a pose file or the recording cannot be written (disk full, ...): stop here
            output_error = f"cannot write {exc.filename}: {exc.strerror}"
        finally:
            link.close()
            session.link = None  # no more commands: only process and record what already arrived
            if not output_error:
                try:
                    _finish_backlog(session, link.drain(), stop, console, recorder)
                except OSError as exc:
                    output_error = f"cannot write {exc.filename}: {exc.strerror}"
            for closing in (recorder, writer):
                try:
                    if closing is not None:
                        closing.close()
                except OSError as exc:
                    output_error = output_error or f"cannot write {exc.filename}: {exc.strerror}"
            console.done()
            if session.view is not None:
                session.view.stop()
            print(_summary(pipeline, link, writer, time.monotonic() - start, files), file=sys.stderr)
    if output_error:
        return fail(args.command, f"{output_error}; stopped there (the poses before are whole)", code=1)
    if session.fatal:
        return 2
    if not link.stats.connects:
        return fail(args.command, f"{args.port} never opened ({link.stats.last_error or 'no reason given'})")
    return 0


def _finish_backlog(session: _Session, items: list, stop: StopFlag, console: Console,
                    recorder: Recorder | None) -> None:
    """Process what the link had queued for at most STOP_BUDGET_S (none after a second signal); the rest is
    only recorded, so a stop is prompt under a flood and `replay` can still make poses of every byte."""
    deadline = time.monotonic() + STOP_BUDGET_S
    for index, item in enumerate(items):
        if stop.count > 1 or time.monotonic() > deadline:
            break
        session.handle(item)
    else:
        return
    rest = items[index:]
    unprocessed = sum(len(i.data) for i in rest if isinstance(i, Chunk))
    if recorder is not None:
        for item in rest:
            if isinstance(item, Chunk):
                recorder.rx(item.data, item.time_ns)
            else:
                recorder.event(item.event, item.detail, item.time_ns)
    kept = "kept in the recording; `dualsweep replay` makes their poses" if recorder is not None \
        else "lost; --record keeps them"
    console.say(f"stopped with {unprocessed} received bytes not processed ({kept})")


def _wait_until(due: float, stop: StopFlag) -> None:
    """Sleep until time.monotonic() reaches ``due``, or a stop is asked for."""
    while not stop and (ahead := due - time.monotonic()) > 0:
        time.sleep(min(ahead, 0.1))


def replay_command(args) -> int:
    """Handler of `dualsweep replay`."""
    try:
        reader = RecordingReader(args.file)
    except OSError as exc:
        return fail(args.command, f"cannot read {args.file}: {exc.strerror}")
    except ValueError as exc:
        return fail(args.command, str(exc))
    with reader:
        meta = reader.metadata
        try:
            stations = stations_file(args.stations) if args.stations else None
        except CommandError as exc:
            return fail(args.command, str(exc))
        try:
            if args.constellation:
                constellation = _load_constellation(args.constellation)
            elif "constellation" in meta:
                constellation = constellation_from_table(meta["constellation"])
            else:
                constellation = _load_constellation("paper-triangle")
            config = _host_config(args, meta.get("host"))
        except (ValueError, KeyError, TypeError) as exc:
            return fail(args.command, f"{args.file}: metadata unusable: {type(exc).__name__}: {exc}")
        try:
            if stations is not None:
                config = with_stations(config, stations)
        except CommandError as exc:
            return fail(args.command, str(exc))
        console = Console()
        files = [f for f in (args.out, args.csv) if f]
        writer = _open_outputs(args)
        pipeline = HostPipeline(constellation, config)
        session = _Session(pipeline, writer, console)
        first_ns = last_ns = None
        start = time.monotonic()
        error = ""
        try:
            with StopFlag() as stop, writer:
                for record in reader:
                    if first_ns is None:
                        first_ns = last_ns = record.time_ns
                    if args.realtime:
                        _wait_until(start + (record.time_ns - first_ns) / 1e9, stop)
                    if stop:
                        console.say("interrupted: the poses so far are written")
                        break
                    last_ns = record.time_ns
                    if record.kind == RecordKind.RX:
                        session.data(record.data, record.time_ns)
                    elif record.kind == RecordKind.EVENT:
                        event = record.event
                        session.link_event(event.get("event", ""), event.get("detail", ""), record.time_ns)
                        if event.get("event") in (LinkEventKind.DISCONNECTED, LinkEventKind.CONNECTED):
                            console.say(f"{record.time_ns / 1e9 - (first_ns / 1e9):.3f} s: "
                                        f"{event['event']} {event.get('detail', '')}")
        except OSError as exc:  # a pose file or an --output file could not be written (disk full, ...)
            error = f"cannot {'read' if exc.filename == str(args.file) else 'write'} {exc.filename}: {exc.strerror}"
        if reader.truncated or reader.damaged:
            console.say(f"warning: {args.file} ends in a cut-off record"
                        if reader.truncated else f"warning: {args.file} is damaged {reader.damaged}; "
                                                 f"replayed up to there")
        span_s = (last_ns - first_ns) / 1e9 if first_ns is not None else 0.0
        print(_summary(pipeline, None, writer, span_s, files), file=sys.stderr)
    if error:
        return fail(args.command, f"{error}; stopped there (the poses before are whole)", code=1)
    return 0
