"""Bytes to poses, sans-I/O: decoder → per-device DeviceInfo and Sweep handling → angles → tracker.

The pipeline is a pure function of the bytes it is fed and their arrival times: it reads no clock,
owns no thread or port, and draws no random numbers, so feeding a recording's chunks again gives
the same poses bit for bit. Board time (capture ticks over the board's tick rate) is what the
tracker runs on; arrival time only decides when to give up waiting for DeviceInfo and is carried
into the outputs for latency. The base station's calibration comes in the byte stream too (the
board forwards its broadcast as BaseStationInfo) unless ``[host.calibration]`` gives it; until
then the tracker uses the ideal model and its poses say they are uncalibrated.

Several base stations: each Sweep and BaseStationInfo names its station. The host tracks in the
room frame of the stations' poses ``[[host.stations]]`` (none configured: station 0 at the
identity, today's base frame); each station's calibration is its configured one, else its own
broadcast, else the ideal model; a sweep of a station with no pose is dropped (one event).

Per-pulse streaming (``[host] stream = "per_pulse"``, protocol v1.2): the board sends a SweepStart
as each window opens and a Crossing as each sensor's pulse completes. Each Crossing is one angle of
one sensor at its own time: once the tracker runs it is one filter update and one pose. Until then
(and with ``filter = false``) the crossings of a window are gathered, per (station, sweep_index),
into the Sweep the board would have sent (the widest complete pulse per sensor, as the firmware
keeps), which goes the start-up path when the station's next window opens.

Speed: each Sweep, SweepStart and Crossing first tries a steady path (``_steady_sweep``,
``_steady_sweep_start``, ``_steady_crossing``): the common case (one station at the identity, the
device known with its DeviceInfo, the track running, no sequence gap) done in one method, with the
same effects in the same order as the general path (``_message`` and what it calls). Anything else
makes it decline before it changes anything, and the general path takes the message. The two give
the same outputs bit for bit (tests/host/test_pipeline_fastpath.py). With the compiled tracker and
centre timing a Sweep frame reaches it still in bytes (the decoder's ``raw_sweeps``): ``_steady_frame``
has host/native/sweep.c read its pulses into the tracker's buffers and PoseTracker.update_buffered
take them, with no SensorPulse, Sweep, list or array made per sweep; where it declines, the frame is
decoded and goes the way above (tests/host/test_pipeline_fastpath_native.py).
"""
from __future__ import annotations

import collections
import enum
import math
import dataclasses
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

import protocol
from protocol import (BaseStationInfo, Constellation, Crossing, DecodeError, DeviceInfo, Nack, PulseFlags, SensorPulse,
                      SetStream, Status, StreamMode, Sweep, SweepStart)
from protocol.messages import CROSSING_WIDTH_MAX, PULSE_SIZE, SWEEP_HEAD, SWEEP_HEAD_SIZE
from protocol.session import HostSession

from . import native
from .config import HostConfig
from .filter import PoseEstimate, PoseTracker, TrackFlags
from .measurement import IDEAL, IDENTITY, Calibration, StationPose, angle_resolution, sweep_angles_times
from .solvers import StationAngles, solve_pose, solve_pose_stations

# A measured rotor period this far (relative) from the tracker's is another rotor speed: the tracker
# restarts with the angle noise of the new resolution. Jitter and crystal error are ~1e-5.
PERIOD_CHANGE = 0.01
DEFAULT_TIMER_CLOCK_HZ = 72_000_000  # the LPC1313 at 72 MHz with PR = 0: assumed only with a warning
MAX_HELD_SWEEPS = 1024               # sweeps (per pulse: SweepStarts and Crossings) kept per device while waiting for DeviceInfo
WINDOWS_KEPT = 2                     # per station: the open window and the one before (its NO_FALL crossings)
_SEEN, _NO_FALL, _MULTIPLE = int(PulseFlags.SEEN), int(PulseFlags.NO_FALL), int(PulseFlags.MULTIPLE)
POSE_RATE_WINDOW_S = 2.0
# A station whose windows hold several pulses of a sensor this often shares the room with light out of
# turn (wall reflections make 0.3-1 %; a free-running second station, 98 %): checked per this many pulses.
FOREIGN_SHARE = 0.25
FOREIGN_CHECK_PULSES = 400
_new = object.__new__
_SWEEP_HEAD = SWEEP_HEAD.unpack_from
_TWO_PI = 2.0 * math.pi     # the same double as 2.0 * math.pi written out (the angle scale's first product)
_PULSE_FLAGS_AT = SWEEP_HEAD_SIZE + PULSE_SIZE - 1     # a pulse's flags byte: the last of its 9


class CalibrationSource(Enum):
    """Where a device's base-station calibration comes from."""

    NONE = "none"            # not yet received: the ideal model, poses uncalibrated
    BROADCAST = "broadcast"  # the base station's broadcast, forwarded by the board (BaseStationInfo)
    CONFIG = "config"        # [host.calibration] or [host.stations.calibration]


@dataclass(frozen=True, slots=True)
class PoseOutput:
    """One pose of one tracked object, as the outputs write it."""

    object_id: int      # the board's device id
    time_s: float       # board time the pose is for (the tracker's: that sweep's last sensor crossing, or the crossing's), s
    arrival_s: float    # when the bytes completing that sweep (or carrying that crossing) reached the host
    seq: int            # the Sweep (or Crossing) frame's sequence number
    sweep_index: int
    axis: int           # the axis of that sweep (protocol.Axis)
    estimate: PoseEstimate
    seen: tuple[bool, ...] = ()  # per sensor: it saw the laser in that sweep
    calibrated: bool = False     # solved with the calibration (broadcast or configured) of every station it used
    station: int = 0             # the base station of that sweep
    stations: tuple[int, ...] = (0,)  # the stations whose sweeps the estimate used in the last 2 revolution cycles
    sensor: int | None = None    # per pulse: the sensor whose single crossing gave this pose; None: a whole sweep's


(_set_object, _set_time, _set_arrival, _set_seq, _set_index, _set_axis, _set_estimate, _set_seen, _set_calibrated,
 _set_station, _set_stations, _set_sensor) = (getattr(PoseOutput, f.name).__set__ for f in dataclasses.fields(PoseOutput))
_STATION_0 = (0,)


def _pose_output(object_id, time_s, arrival_s, seq, sweep_index, axis, estimate, seen, calibrated, station, stations,
                 sensor) -> PoseOutput:
    """PoseOutput(...) with every field given, without the frozen __init__'s setattrs: one is made per
    pose, and filling its slots directly costs about half as much."""
    pose = _new(PoseOutput)
    _set_object(pose, object_id)
    _set_time(pose, time_s)
    _set_arrival(pose, arrival_s)
    _set_seq(pose, seq)
    _set_index(pose, sweep_index)
    _set_axis(pose, axis)
    _set_estimate(pose, estimate)
    _set_seen(pose, seen)
    _set_calibrated(pose, calibrated)
    _set_station(pose, station)
    _set_stations(pose, stations)
    _set_sensor(pose, sensor)
    return pose


class EventLevel(enum.StrEnum):
    """How much a HostEvent matters to the user."""

    INFO = "info"
    WARNING = "warning"
    ERROR = "error"


class EventCode(enum.StrEnum):
    """What a HostEvent is about: stable, machine-readable names."""

    DECODE_ERROR = "decode_error"
    UNKNOWN_DEVICE = "unknown_device"
    SEQUENCE_GAP = "sequence_gap"
    NACK = "nack"
    NO_DEVICE_INFO = "no_device_info"
    DEVICE_INFO = "device_info"
    SENSOR_COUNT_MISMATCH = "sensor_count_mismatch"
    TRACKER_RESTART = "tracker_restart"
    SWEEP_DROPPED = "sweep_dropped"
    SOLVER_ERROR = "solver_error"
    CALIBRATION = "calibration"
    CALIBRATION_IGNORED = "calibration_ignored"
    CALIBRATION_INVALID = "calibration_invalid"
    FOREIGN_LIGHT = "foreign_light"


@dataclass(frozen=True, slots=True)
class HostEvent:
    """Something the user should hear about: a new board, a mismatch, the first of a kind of error."""

    arrival_s: float
    level: EventLevel
    code: EventCode
    device: int | None
    message: str


@dataclass
class PipelineStats:
    """Counters of everything the pipeline saw; ``decode_errors`` is keyed by protocol.ErrorCause value."""

    bytes: int = 0
    frames_ok: int = 0
    decode_errors: dict[str, int] = field(default_factory=dict)
    sequence_gaps: int = 0           # places where the sequence number jumped
    frames_missing: int = 0          # frames those jumps skipped (damaged or never sent)
    sweeps: int = 0                  # Sweep messages decoded
    sweeps_used: int = 0             # ... of them given to a tracker
    sweeps_held: int = 0             # waiting for DeviceInfo right now
    sweeps_dropped: int = 0          # unusable: mismatch, unknown device, bad period, waiting overflow
    sweep_starts: int = 0            # per pulse: SweepStart messages decoded
    crossings: int = 0               # per pulse: Crossing messages decoded
    crossings_used: int = 0          # ... of them given to the tracker one by one
    crossings_gathered: int = 0      # ... gathered into a sweep for the tracker's start-up (or filter = false)
    crossings_dropped: int = 0       # unusable: no SweepStart, unknown sensor, no falling edge (centre timing)
    poses: int = 0
    sensor_count_mismatches: int = 0  # sweeps dropped because their sensor count differs from the constellation
    unknown_devices: int = 0         # frames from a device id with no constellation
    nacks: int = 0
    board_resets: int = 0            # board time went backwards: the tracker was restarted
    solver_errors: int = 0
    link_resets: int = 0             # disconnects: the decoder's half frame was dropped
    status: dict[int, Status] = field(default_factory=dict)  # last Status per device
    calibration: dict[int, CalibrationSource] = field(default_factory=dict)  # per device (the least of its stations')
    calibration_arrival_s: dict[int, float] = field(default_factory=dict)   # per device: broadcast applied
    station_calibration: dict[tuple[int, int], CalibrationSource] = field(default_factory=dict)  # (device, station)
    sweeps_by_station: dict[int, int] = field(default_factory=dict)  # Sweep messages per base station
    last_residual: float = math.nan
    pose_rate_hz: float = 0.0        # poses per second of arrival time, over the last 2 s

    @property
    def frames_bad(self) -> int:
        """Frames dropped by the decoder, all causes."""
        return sum(self.decode_errors.values())


class _Device:
    """What the pipeline knows about one board."""

    def __init__(self, device: int, constellation: Constellation | None, arrival_s: float):
        self.id = device
        self.constellation = constellation
        self.first_arrival_s = arrival_s
        self.info: DeviceInfo | None = None
        self.assumed_clock = False          # no DeviceInfo came: running on the default tick rate
        self.held: collections.deque[tuple[Sweep | SweepStart | Crossing, float]] = collections.deque()
        # per pulse: each station's recent windows by sweep_index & 0xFFFF, and the crossings gathered
        # into sweeps while the tracker is not running: (station, index16) -> [SweepStart, pulses]
        self.windows: dict[int, dict[int, SweepStart]] = {}
        self.gathering: dict[tuple[int, int], list] = {}
        self.tracker = None
        self.period_ticks = 0                # the rotor period the tracker's angle noise was set from
        self.periods: dict[int, int] = {}    # per station: its rotor period since the tracker started
        self.last_sync: dict[int, int] = {}  # per station: the last sweep's sync tick (several stations)
        self.calibrations: dict[int, Calibration] = {}   # per station: configured or broadcast
        self.sources: dict[int, CalibrationSource] = {}  # per station
        self.last_seq: int | None = None
        self.last_sync_tick: int | None = None
        self.mismatch_reported = False
        self.slots: dict[int, list[int]] = {}   # per station: [pulses seen, of them MULTIPLE] since the last check

    @property
    def calibration(self) -> Calibration | None:
        """Station 0's calibration, None while there is none."""
        return self.calibrations.get(0)

    @property
    def calibration_source(self) -> CalibrationSource:
        """Station 0's calibration source."""
        return self.sources.get(0, CalibrationSource.NONE)

    @property
    def ready(self) -> bool:
        return self.info is not None or self.assumed_clock

    @property
    def tick_hz(self) -> float:
        return self.info.tick_hz if self.info is not None else float(DEFAULT_TIMER_CLOCK_HZ)


class HostPipeline:
    """Turns a board's byte stream into poses: ``feed(bytes, arrival_s) -> list[PoseOutput]``.

    ``constellations`` is one Constellation for every device id, or a dict from device id to its
    constellation (frames of other ids are counted and ignored). Everything else comes from
    ``config`` and the bytes.
    """

    def __init__(self, constellations: Constellation | dict[int, Constellation],
                 config: HostConfig | None = None):
        self.config = config or HostConfig()
        self._constellations = constellations
        # With the compiled tracker, Sweep frames reach the steady path as bytes (_steady_frame), whose C
        # reads their pulses (host/native/sweep.c, centre timing); otherwise they are decoded as always.
        self._native = native.library() if self.config.timing == "centre" else None
        self._decoder = protocol.Decoder(raw_sweeps=self._native is not None)
        if self._native is not None:
            self._sweep_counts = self._native.ffi.new("int[2]")        # a frame's SEEN pulses, MULTIPLE of them
            self._sweep_mask = self._native.ffi.new("uint64_t[1]")     # ... which sensors were SEEN
        self._seen_of: dict[tuple[int, int], tuple[bool, ...]] = {}    # (sensors, mask) -> PoseOutput.seen
        self.devices: dict[int, _Device] = {}
        self.stats = PipelineStats()
        self._events: list[HostEvent] = []
        self.session = HostSession()  # numbers our commands, retries GetInfo, matches the replies
        self._outgoing = bytearray()
        self._reported: set[tuple] = set()
        self._recent_poses: collections.deque[float] = collections.deque()
        self._now = 0.0
        self._first_arrival_s = math.inf
        self._one_seen: dict[tuple[int, int], tuple[bool, ...]] = {}   # (sensors, sensor) -> PoseOutput.seen
        self.stations: dict[int, StationPose] = self.config.station_poses()
        self._one_station = list(self.stations) == [0] and self.stations[0].is_identity

    # -- public ------------------------------------------------------------------------------------
    def feed(self, data: bytes, arrival_s: float) -> list[PoseOutput]:
        """Decode ``data`` (which arrived at ``arrival_s``) and return the poses it completed, in order."""
        self._now = arrival_s
        self.stats.bytes += len(data)
        out: list[PoseOutput] = []
        stats = self.stats
        for item in self._decoder.feed(data):
            if type(item) is tuple:     # a Sweep frame, its payload checked but not decoded (raw_sweeps)
                stats.frames_ok += 1
                if not self._steady_frame(item, out):
                    sweep = Sweep.unpack(*item)
                    if not self._steady_sweep(sweep, out):
                        self._message(sweep, out)
            elif type(item) is Crossing:
                stats.frames_ok += 1
                if not self._steady_crossing(item, out):
                    self._message(item, out)
            elif type(item) is Sweep:
                stats.frames_ok += 1
                if not self._steady_sweep(item, out):
                    self._message(item, out)
            elif type(item) is SweepStart:
                stats.frames_ok += 1
                if not self._steady_sweep_start(item):
                    self._message(item, out)
            elif isinstance(item, DecodeError):
                self._decode_error(item)
            else:
                stats.frames_ok += 1
                self._message(item, out)
        if self._decoder.unfinished_bytes > protocol.MAX_ENCODED:  # said now: its delimiter may never come
            self._event(EventLevel.WARNING, EventCode.DECODE_ERROR, None,
                        f"{self._decoder.unfinished_bytes} bytes without a frame delimiter (0x00), more than a "
                        f"frame's {protocol.MAX_ENCODED}: wrong baud rate, or not a dualsweep board?",
                        once_key=("decode", protocol.ErrorCause.OVERSIZE.value))
        self._check_info_timeouts(out)
        self._update_rate(out)
        return out

    def link_reset(self, arrival_s: float) -> None:
        """The link reconnected: forget the half frame in the decoder (the stream resumes elsewhere)."""
        self._now = arrival_s
        self._decoder = protocol.Decoder(raw_sweeps=self._decoder.raw_sweeps)
        self.stats.link_resets += 1

    def connect(self, arrival_s: float, stream: SetStream | None = None) -> bytes:
        """The bytes to send on connecting to a board: GetInfo, then ``stream`` if given, else the
        SetStream of ``[host] stream`` if the config asks for one."""
        if stream is None:
            stream = self.stream_request()
        return self.session.connect(arrival_s, stream=stream)

    def stream_request(self, default: StreamMode | None = None) -> SetStream | None:
        """The SetStream of ``[host] stream`` (Status every second), else of ``default``; None if neither."""
        mode = self.config.stream_mode if self.config.stream_mode is not None else default
        return None if mode is None else SetStream(mode, 1000)

    def outgoing(self) -> bytes:
        """Command bytes the pipeline wants sent to the board (GetInfo for boards that sent none); clears them."""
        if not self._outgoing:  # asked after every feed: nothing to send, the usual answer, costs no copy
            return b""
        data, self._outgoing = bytes(self._outgoing), bytearray()
        return data

    @property
    def quiet(self) -> bool:
        """Whether the pipeline will send nothing more unless a new board appears: it has heard from its
        boards, none of its commands waits for a reply, and every known board has sent its DeviceInfo."""
        return (bool(self.devices) and not self.session.pending and not self._outgoing
                and all(d.info is not None for d in self.devices.values() if d.constellation is not None))

    def take_events(self) -> list[HostEvent]:
        """Events since the last call, oldest first; clears them."""
        events, self._events = self._events, []
        return events

    # -- internals ---------------------------------------------------------------------------------
    def _new_tracker(self, constellation: Constellation, dev: _Device, period_ticks: int, tick_hz: float):
        """A tracker with the device's calibrations and the stations' poses, its angle noise the
        configured ticks at this board's measured resolution."""
        sigma = self.config.angle_noise_ticks * angle_resolution(period_ticks)
        if self._one_station:
            # One station at the identity: exactly the single-station tracker.
            if not self.config.filter:
                return RevolutionSolver(constellation, calibration=dev.calibration, sigma=sigma)
            return PoseTracker(constellation, calibration=dev.calibration, gate=self.config.gate_sigma, sigma=sigma,
                               common_share=self.config.angle_noise_common)
        calibrations = {k: c for k, c in dev.calibrations.items() if k in self.stations}
        if not self.config.filter:
            return RevolutionSolver(constellation, sigma=sigma, stations=self.stations, calibrations=calibrations,
                                    cycle_s=self._cycle_s(period_ticks, tick_hz))
        return PoseTracker(constellation, gate=self.config.gate_sigma, sigma=sigma, stations=self.stations,
                           common_share=self.config.angle_noise_common,
                           calibrations=calibrations)

    def _cycle_s(self, period_ticks: int, tick_hz: float) -> float:
        """One revolution cycle: every configured station's turn (time division), seconds."""
        return len(self.stations) * period_ticks / tick_hz

    def _event(self, level: EventLevel, code: EventCode, device: int | None, message: str, once_key=None) -> None:
        if once_key is not None:
            if once_key in self._reported:
                return
            self._reported.add(once_key)
        self._events.append(HostEvent(self._now, level, code, device, message))

    def _decode_error(self, error: DecodeError) -> None:
        cause = error.cause.value
        self.stats.decode_errors[cause] = self.stats.decode_errors.get(cause, 0) + 1
        self._event(EventLevel.WARNING, EventCode.DECODE_ERROR, None,
                    f"dropped a damaged frame ({cause}: {error.detail}); further ones are only counted",
                    once_key=("decode", cause))

    def _constellation_for(self, device: int) -> Constellation | None:
        if isinstance(self._constellations, Constellation):
            return self._constellations
        return self._constellations.get(device)

    def _device(self, device: int) -> _Device:
        dev = self.devices.get(device)
        if dev is None:
            dev = self.devices[device] = _Device(device, self._constellation_for(device), self._now)
            self._first_arrival_s = min(self._first_arrival_s, self._now)   # of all devices: the pose rate's span
            for station in self.stations:
                configured = self.config.station_calibration(station)
                if configured is not None:
                    dev.calibrations[station] = configured
                    dev.sources[station] = CalibrationSource.CONFIG
                else:
                    dev.sources[station] = CalibrationSource.NONE
                self.stats.station_calibration[device, station] = dev.sources[station]
            self.stats.calibration[device] = self._device_source(dev)
            if dev.constellation is None:
                configured = sorted(self._constellations) if isinstance(self._constellations, dict) else []
                self._event(EventLevel.ERROR, EventCode.UNKNOWN_DEVICE, device,
                            f"device {device} has no constellation (configured: {configured}); "
                            f"its frames are ignored")
        return dev

    def _check_sequence(self, dev: _Device, seq: int) -> None:
        if dev.last_seq is not None:
            gap = protocol.seq_gap(dev.last_seq, seq)
            if gap:
                self.stats.sequence_gaps += 1
                lost = gap < 0x8000  # a larger jump is a repeat or a restart, not that many lost frames
                if lost:
                    self.stats.frames_missing += gap
                self._event(EventLevel.WARNING, EventCode.SEQUENCE_GAP, dev.id,
                            f"device {dev.id}: sequence number jumped from {dev.last_seq} to {seq} "
                            f"({f'{gap} frame(s) lost' if lost else 'a repeat or a board restart'}); "
                            f"further gaps are only counted", once_key=("gap", dev.id))
        dev.last_seq = seq

    def _message(self, msg, out: list[PoseOutput]) -> None:
        if protocol.is_command(msg):
            return  # our own commands echoed back (loop://, a half-duplex adapter): not the board's
        dev = self._device(msg.device)
        self._check_sequence(dev, msg.seq)
        answered = self.session.receive(msg)
        if dev.constellation is None:
            self.stats.unknown_devices += 1
            if isinstance(msg, (Sweep, SweepStart)):
                self.stats.sweeps += isinstance(msg, Sweep)
                self.stats.sweep_starts += isinstance(msg, SweepStart)
                self.stats.sweeps_dropped += 1
            elif isinstance(msg, Crossing):
                self.stats.crossings += 1
                self.stats.crossings_dropped += 1
            return
        if isinstance(msg, (Sweep, SweepStart, Crossing)):
            if isinstance(msg, Sweep):
                self.stats.sweeps += 1
            elif isinstance(msg, SweepStart):
                self.stats.sweep_starts += 1
            else:
                self.stats.crossings += 1
            if dev.info is None:  # keep asking, also once the default clock is assumed: the real one matters
                self._outgoing += self.session.request_info(dev.id, self._now)
            if not dev.ready:
                self._hold(dev, msg)
            elif type(msg) is Sweep:    # the per-sweep and per-pulse paths, without _timed's dispatch
                self._sweep(dev, msg, self._now, out)
            elif type(msg) is Crossing:
                self._crossing(dev, msg, self._now, out)
            else:
                self._timed(dev, msg, self._now, out)
        elif isinstance(msg, DeviceInfo):
            self._device_info(dev, msg, out)
        elif isinstance(msg, Status):
            self.stats.status[dev.id] = msg
        elif isinstance(msg, BaseStationInfo):
            self._base_station_info(dev, msg)
        elif isinstance(msg, Nack):
            self.stats.nacks += 1
            what = (f"{type(answered.command).__name__} seq {msg.command_seq}" if answered is not None else
                    f"command type 0x{msg.command_type:02x} seq {msg.command_seq}, which this host did not send")
            self._event(EventLevel.WARNING, EventCode.NACK, dev.id,
                        f"device {dev.id} refused {what}: {_nack_reason(msg.reason)}")

    def _steady_device(self, device: int, seq: int, station: int, n: int, sync: int,
                       period_ticks: int) -> tuple[_Device, float] | None:
        """The device and its tick rate (Hz) where a Sweep with these header fields takes a steady path: one
        station at the identity, the device known with its DeviceInfo, its tracker a running PoseTracker, no
        sequence gap, its sensor count and a rotor period it knows. None, having changed nothing, otherwise."""
        dev = self.devices.get(device)
        if dev is None or not self._one_station:    # (session.receive: a Sweep answers no command)
            return None
        info, tracker, last_sync, last_seq = dev.info, dev.tracker, dev.last_sync_tick, dev.last_seq
        if info is None or type(tracker) is not PoseTracker or last_sync is None or last_seq is None:
            return None
        constellation = dev.constellation
        if ((seq - last_seq - 1) & 0xFFFF or constellation is None or station != 0 or sync < last_sync
                or period_ticks <= 0 or n != constellation.size or 0 not in dev.periods):
            return None
        period = dev.period_ticks
        tick_hz = info.timer_clock_hz / (info.prescaler + 1)    # DeviceInfo.tick_hz
        if (period and abs(period_ticks - period) > PERIOD_CHANGE * period) or not tick_hz > 0:
            return None
        return dev, tick_hz

    def _steady_use(self, dev: _Device, seq: int, seen: int, multiple: int, flags, sync: int) -> None:
        """A steady Sweep's bookkeeping, as _message, _sweep and _window_opens do it: its seq, the counts
        (``seen`` SEEN pulses, ``multiple`` of them MULTIPLE; ``flags()`` every pulse's flags, for
        _count_multiple's check) and its sync."""
        dev.last_seq = seq
        stats = self.stats
        stats.sweeps += 1
        counts = dev.slots.get(0)
        if counts is None or counts[0] + seen >= FOREIGN_CHECK_PULSES:
            self._count_multiple(dev, 0, flags())
        else:
            counts[0] += seen
            counts[1] += multiple
        by_station = stats.sweeps_by_station
        by_station[0] = by_station.get(0, 0) + 1
        dev.last_sync_tick = sync
        dev.last_sync[0] = sync

    def _steady_pose(self, dev: _Device, estimate, seq: int, index: int, axis: int, seen: tuple,
                     out: list[PoseOutput]) -> None:
        """_use_sweep's end for a steady Sweep the tracker took: the pose out, if it gave one."""
        stats = self.stats
        stats.sweeps_used += 1
        if estimate is not None:
            out.append(_pose_output(dev.id, estimate.time_s, self._now, seq, index, axis, estimate, seen,
                                    0 in dev.calibrations, 0, _STATION_0, None))
            stats.poses += 1
            stats.last_residual = float(estimate.rms_residual)

    def _steady_sweep(self, sweep: Sweep, out: list[PoseOutput]) -> bool:
        """_message for a Sweep in the common case (_steady_device's), done in one place. False, having changed
        nothing, where it does not hold: _message then takes it, with every check and event."""
        seq, pulses, sync = sweep.seq, sweep.pulses, sweep.sync_tick
        timing = self.config.timing
        target = self._steady_device(sweep.device, seq, sweep.base_station, len(pulses), sync, sweep.period_ticks)
        if target is None or (timing != "centre" and timing != "rising"):
            return False
        dev, tick_hz = target
        # One pass over the pulses: _count_multiple's counts, sweep_angles_times' numbers (centre timing:
        # SEEN and not NO_FALL) and PoseOutput.seen.
        seen = multiple = 0
        nan = math.nan
        scale = 2.0 * math.pi / sweep.period_ticks
        angles, times, seen_flags = [], [], []
        for p in pulses:
            f = p.flags
            if f & _SEEN:
                seen += 1
                if f & _MULTIPLE:
                    multiple += 1
                seen_flags.append(True)
                if f & _NO_FALL:
                    angles.append(nan)
                    times.append(nan)
                else:
                    t = 0.5 * (p.rise + p.fall)
                    angles.append(t * scale)
                    times.append((sync + t) / tick_hz)
            else:
                seen_flags.append(False)
                angles.append(nan)
                times.append(nan)
        self._steady_use(dev, seq, seen, multiple, lambda: [p.flags for p in pulses], sync)
        try:
            if timing != "centre":
                angles, times = sweep_angles_times(sweep, tick_hz, timing=timing)
            estimate = dev.tracker.update_unchecked(sweep.axis, angles, sync / tick_hz, times)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            self._solver_error(dev, f"sweep {sweep.sweep_index}", exc)
            return True
        self._steady_pose(dev, estimate, seq, sweep.sweep_index, sweep.axis, tuple(seen_flags), out)
        return True

    def _steady_frame(self, frame: tuple[bytes, int, int], out: list[PoseOutput]) -> bool:
        """_steady_sweep for a Sweep frame still in bytes, ``(payload, seq, device)`` (the decoder's raw_sweeps):
        the same checks and effects in the same order, its pulses read by the C (host/native/sweep.c) straight
        into the tracker's buffers, so no SensorPulse, Sweep, list or array is made per sweep. False, having
        changed nothing, where a check fails or the tracker cannot take a sweep so (no track yet, no compiled
        code): the frame is then decoded and goes _steady_sweep or _message."""
        payload, seq, device = frame
        axis, station, n, _, index, sync, period_ticks = _SWEEP_HEAD(payload)
        target = self._steady_device(device, seq, station, n, sync, period_ticks)
        if target is None or self.config.timing != "centre":   # (the C computes centre timing's numbers)
            return False
        dev, tick_hz = target
        tracker = dev.tracker
        buffers = tracker.sweep_buffers()
        if buffers is None:
            return False
        # The angles and times _steady_sweep computes (centre timing), _count_multiple's counts and the SEEN
        # sensors, into the tracker's scratch buffers (no state of either changes here).
        counts, mask = self._sweep_counts, self._sweep_mask
        if self._native.lib.sweep_centre_angles(payload, n, sync, _TWO_PI / period_ticks, tick_hz, *buffers,
                                                counts, mask):
            return False
        self._steady_use(dev, seq, counts[0], counts[1],
                         lambda: [payload[_PULSE_FLAGS_AT + PULSE_SIZE * i] for i in range(n)], sync)
        try:
            estimate = tracker.update_buffered(axis, sync / tick_hz)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            self._solver_error(dev, f"sweep {index}", exc)
            return True
        key = n, mask[0]
        seen_flags = self._seen_of.get(key)
        if seen_flags is None:  # per sensor: SEEN (tuples kept, not rebuilt per sweep)
            seen_flags = self._seen_of[key] = tuple(bool(key[1] >> i & 1) for i in range(n))
        self._steady_pose(dev, estimate, seq, index, axis, seen_flags, out)
        return True

    def _steady_sweep_start(self, start: SweepStart) -> bool:
        """_message for a SweepStart in the common case, done in one place: one station at the identity, the
        device known with its DeviceInfo, its tracker made, no sequence gap, no crossings gathered and the
        window usable as it is. False, having changed nothing, where any of these does not hold."""
        dev = self.devices.get(start.device)
        if dev is None or not self._one_station:    # (session.receive: a SweepStart answers no command)
            return False
        last_sync, last_seq = dev.last_sync_tick, dev.last_seq
        if (dev.info is None or dev.tracker is None or last_sync is None or last_seq is None or dev.gathering
                or dev.constellation is None):
            return False
        seq, sync, period_ticks = start.seq, start.sync_tick, start.period_ticks
        if (seq - last_seq - 1) & 0xFFFF or start.base_station != 0 or sync < last_sync or period_ticks <= 0:
            return False
        period = dev.period_ticks
        if (period and abs(period_ticks - period) > PERIOD_CHANGE * period) or 0 not in dev.periods:
            return False
        # What _message, _sweep_start and _window_opens do with it, in their order.
        dev.last_seq = seq
        stats = self.stats
        stats.sweep_starts += 1
        by_station = stats.sweeps_by_station
        by_station[0] = by_station.get(0, 0) + 1
        dev.last_sync_tick = sync
        dev.last_sync[0] = sync
        windows = dev.windows.setdefault(0, {})
        windows[start.sweep_index & 0xFFFF] = start
        while len(windows) > WINDOWS_KEPT:
            del windows[next(iter(windows))]
        return True

    def _steady_crossing(self, crossing: Crossing, out: list[PoseOutput]) -> bool:
        """_message for a Crossing in the common case, done in one place: one station at the identity, the
        device known with its DeviceInfo and matching sensor count, its window open, its tracker a running
        PoseTracker, a usable time and no sequence gap. False, having
        changed nothing, where any of these does not hold: _message then takes it."""
        dev = self.devices.get(crossing.device)
        if dev is None or not self._one_station:    # (session.receive: a Sweep or Crossing answers no command)
            return False
        info, tracker, last_seq, constellation = dev.info, dev.tracker, dev.last_seq, dev.constellation
        if (info is None or type(tracker) is not PoseTracker or last_seq is None or constellation is None
                or not tracker._hyps):
            return False
        seq, station, sensor, axis = crossing.seq, crossing.base_station, crossing.sensor, crossing.axis
        if (seq - last_seq - 1) & 0xFFFF or station != 0:
            return False
        windows = dev.windows.get(0)
        start = None if windows is None else windows.get(crossing.sweep_index & 0xFFFF)
        n = constellation.size
        if start is None or start.axis != axis or sensor >= n or len(info.channels) != n:
            return False
        flags = crossing.flags
        if not flags & _SEEN:       # crossing_ticks, inline: None (not usable) declines
            return False
        if self.config.timing == "rising":
            ticks = float(crossing.rise)
        elif flags & _NO_FALL or crossing.width >= CROSSING_WIDTH_MAX:
            return False
        else:
            ticks = crossing.rise + 0.5 * crossing.width
        tick_hz = info.timer_clock_hz / (info.prescaler + 1)    # DeviceInfo.tick_hz
        if not tick_hz > 0:
            return False
        # What _message and _crossing do with it, in their order.
        dev.last_seq = seq
        stats = self.stats
        stats.crossings += 1
        counts = dev.slots.get(0)
        if counts is None or counts[0] + 1 >= FOREIGN_CHECK_PULSES:
            self._count_multiple(dev, 0, (flags,))
        elif flags & _SEEN:     # _count_multiple's counts
            counts[0] += 1
            if flags & _MULTIPLE:
                counts[1] += 1
        try:
            estimate = tracker.update_crossing_unchecked(0, axis, sensor, _TWO_PI * ticks / start.period_ticks,
                                                         (start.sync_tick + ticks) / tick_hz)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            self._solver_error(dev, f"a crossing of sweep {start.sweep_index}", exc)
            return True
        stats.crossings_used += 1
        if estimate is None:    # the track was lost: the next windows' crossings are gathered again
            return True
        seen = self._one_seen.get((n, sensor))
        if seen is None:
            seen = self._one_seen[n, sensor] = tuple(i == sensor for i in range(n))
        out.append(_pose_output(dev.id, estimate.time_s, self._now, seq, start.sweep_index, axis, estimate, seen,
                                0 in dev.calibrations, 0, _STATION_0, sensor))
        stats.poses += 1
        stats.last_residual = float(estimate.rms_residual)
        return True

    def _hold(self, dev: _Device, msg: Sweep | SweepStart | Crossing) -> None:
        if len(dev.held) >= MAX_HELD_SWEEPS:
            dropped, _ = dev.held.popleft()
            if isinstance(dropped, Crossing):
                self.stats.crossings_dropped += 1
            else:
                self.stats.sweeps_dropped += 1
        else:
            self.stats.sweeps_held += 1
        dev.held.append((msg, self._now))

    def _release(self, dev: _Device, out: list[PoseOutput]) -> None:
        held, dev.held = dev.held, collections.deque()
        self.stats.sweeps_held -= len(held)
        for msg, arrival_s in held:
            self._timed(dev, msg, arrival_s, out)

    def _timed(self, dev: _Device, msg: Sweep | SweepStart | Crossing, arrival_s: float,
               out: list[PoseOutput]) -> None:
        """A message that needs the board's clock, once it is known."""
        if isinstance(msg, Sweep):
            self._sweep(dev, msg, arrival_s, out)
        elif isinstance(msg, SweepStart):
            self._sweep_start(dev, msg, arrival_s, out)
        else:
            self._crossing(dev, msg, arrival_s, out)

    def _check_info_timeouts(self, out: list[PoseOutput]) -> None:
        for dev in self.devices.values():
            if dev.held and not dev.ready and self._now - dev.first_arrival_s >= self.config.info_timeout_s:
                dev.assumed_clock = True
                self._event(EventLevel.WARNING, EventCode.NO_DEVICE_INFO, dev.id,
                            f"device {dev.id} sent no DeviceInfo within {self.config.info_timeout_s:g} s; "
                            f"assuming a {DEFAULT_TIMER_CLOCK_HZ / 1e6:g} MHz timer with PR = 0. Angles do "
                            f"not depend on it; board times and velocities do")
                self._release(dev, out)

    def _device_info(self, dev: _Device, info: DeviceInfo, out: list[PoseOutput]) -> None:
        previous, dev.info = dev.info, info
        # a repeated DeviceInfo differs only in its seq; anything else means the board changed
        changed = previous is not None and previous != dataclasses.replace(info, seq=previous.seq)
        if dev.assumed_clock and info.tick_hz != DEFAULT_TIMER_CLOCK_HZ or changed:
            self._restart(dev, "its DeviceInfo changed" if changed else
                          f"its real tick rate {info.tick_hz:g} Hz replaces the assumed one")
        dev.assumed_clock = False
        if previous is None or changed:
            major, minor, patch = info.firmware_version
            self._event(EventLevel.INFO, EventCode.DEVICE_INFO, dev.id,
                        f"device {dev.id}: firmware {major}.{minor}.{patch}, protocol v{info.protocol_version}, "
                        f"{info.sensor_count} sensors, timer {info.timer_clock_hz / 1e6:g} MHz / "
                        f"(PR {info.prescaler} + 1), rotor {info.rotor_rate_mhz / 1000:g} Hz, "
                        f"UART {info.uart_baud} baud")
        if info.sensor_count != dev.constellation.size:
            self._event(EventLevel.ERROR, EventCode.SENSOR_COUNT_MISMATCH, dev.id,
                        f"device {dev.id} has {info.sensor_count} sensors but constellation "
                        f"{dev.constellation.name!r} has {dev.constellation.size}: its sweeps are dropped; "
                        f"give a constellation with {info.sensor_count} sensors (--constellation)",
                        once_key=("mismatch", dev.id, info.sensor_count))
            dev.mismatch_reported = True
        self._release(dev, out)

    def _device_source(self, dev: _Device) -> CalibrationSource:
        """The device's calibration as one word: NONE while a station waits for its broadcast,
        else BROADCAST if any station's came through the light, else CONFIG."""
        sources = set(dev.sources.values())
        for source in (CalibrationSource.NONE, CalibrationSource.BROADCAST):
            if source in sources:
                return source
        return CalibrationSource.CONFIG

    def _base_station_info(self, dev: _Device, info: BaseStationInfo) -> None:
        station = info.base_station
        if station not in self.stations or dev.sources.get(station) is CalibrationSource.CONFIG:
            if station not in self.stations:
                why = ("this host tracks base station 0 only" if self._one_station else
                       f"the host has no pose for it (stations {sorted(self.stations)})")
            else:
                why = ("[host.calibration] overrides it" if station == 0 and self.config.calibration is not None
                       else "[host.stations.calibration] overrides it")
            self._event(EventLevel.INFO, EventCode.CALIBRATION_IGNORED, dev.id, f"device {dev.id}: base station "
                        f"{station}'s broadcast calibration is not used: {why}",
                        once_key=("calibration_ignored", dev.id, station))
            return
        try:
            calibration = Calibration(offset_r1=tuple(v * 1e-6 for v in info.r1_offset_um),
                                      offset_r2=tuple(v * 1e-6 for v in info.r2_offset_um),
                                      tilt=(info.r1_tilt_urad * 1e-6, info.r2_tilt_urad * 1e-6))
        except ValueError as exc:
            self._event(EventLevel.WARNING, EventCode.CALIBRATION_INVALID, dev.id,
                        f"device {dev.id}: the base station's broadcast calibration cannot be used: {exc}"
                        + ("" if self._one_station else f" (base station {station})"),
                        once_key=("calibration_invalid", dev.id, station))
            return
        previous = dev.calibrations.get(station)
        if calibration == previous:
            return  # the broadcast repeats every frame
        first = previous is None
        if calibration != (previous or IDEAL):
            # The state was estimated with the other model, by up to centimetres: start again with this one.
            dev.tracker = None
        dev.calibrations[station], dev.sources[station] = calibration, CalibrationSource.BROADCAST
        self.stats.station_calibration[dev.id, station] = CalibrationSource.BROADCAST
        self.stats.calibration[dev.id] = self._device_source(dev)
        if self.stats.calibration[dev.id] is not CalibrationSource.NONE:
            self.stats.calibration_arrival_s[dev.id] = self._now
        whose = "base station" if self._one_station else f"base station {station}"
        self._event(EventLevel.INFO, EventCode.CALIBRATION, dev.id,
                    f"device {dev.id}: {whose} calibration {'received' if first else 'changed'} through "
                    f"the light: R1 axis at {_mm(calibration.offset_r1)} mm, R2 axis at "
                    f"{_mm(calibration.offset_r2)} mm, fan tilts {calibration.tilt[0] * 1e3:g} / "
                    f"{calibration.tilt[1] * 1e3:g} mrad; poses from here on are calibrated")

    def _restart(self, dev: _Device, why: str) -> None:
        dev.tracker = None
        dev.last_sync_tick = None
        dev.last_sync = {}
        dev.gathering = {}
        self.stats.board_resets += 1
        self._event(EventLevel.WARNING, EventCode.TRACKER_RESTART, dev.id,
                    f"device {dev.id}: tracker restarted because {why}; further restarts are only counted",
                    once_key=("restart", dev.id))

    def _sweep(self, dev: _Device, sweep: Sweep, arrival_s: float, out: list[PoseOutput]) -> None:
        constellation = dev.constellation
        if len(sweep.pulses) != constellation.size:
            self.stats.sensor_count_mismatches += 1
            self.stats.sweeps_dropped += 1
            if not dev.mismatch_reported:
                dev.mismatch_reported = True
                self._event(EventLevel.ERROR, EventCode.SENSOR_COUNT_MISMATCH, dev.id,
                            f"device {dev.id} sends sweeps of {len(sweep.pulses)} sensors but constellation "
                            f"{constellation.name!r} has {constellation.size}: its sweeps are dropped; give a "
                            f"constellation with {len(sweep.pulses)} sensors (--constellation)")
            return
        self._count_multiple(dev, sweep.base_station, [int(p.flags) for p in sweep.pulses])   # ints: IntFlag's & is slow
        if self._window_opens(dev, sweep.base_station, sweep.sync_tick, sweep.period_ticks):
            self._use_sweep(dev, sweep, arrival_s, out)

    def _count_multiple(self, dev: _Device, station: int, flags) -> None:
        """Warn once per station when most of its windows' pulses came with another (MULTIPLE): light that
        sweeps out of turn, which the board cannot tell from the station's own (a free-running station)."""
        counts = dev.slots.get(station)
        if counts is None:
            counts = dev.slots[station] = [0, 0]
        seen = multiple = 0
        for f in flags:
            if f & _SEEN:
                seen += 1
                if f & _MULTIPLE:
                    multiple += 1
        counts[0] += seen
        counts[1] += multiple
        if counts[0] < FOREIGN_CHECK_PULSES:
            return
        share, counts[:] = counts[1] / counts[0], [0, 0]
        if share > FOREIGN_SHARE:
            self._event(EventLevel.WARNING, EventCode.FOREIGN_LIGHT, dev.id,
                        f"device {dev.id}: base station {station}: {share:.0%} of the pulses in its sweep windows "
                        f"came with another pulse of the same sensor (MULTIPLE): other light sweeps the room out "
                        f"of turn (a base station not locked to the others?) and the board cannot tell which pulse "
                        f"is this station's, so its angles and poses are unreliable; share the room by time "
                        f"division (docs/architecture.md, \"Several base stations\")",
                        once_key=("foreign", dev.id, station))

    def _window_opens(self, dev: _Device, station: int, sync_tick: int, period_ticks: int) -> bool:
        """A sweep window of ``station`` (a Sweep, or per pulse its SweepStart): False if it cannot be used;
        restarts the tracker if board time went back or the rotor period changed."""
        self.stats.sweeps_by_station[station] = self.stats.sweeps_by_station.get(station, 0) + 1
        if station not in self.stations:
            self.stats.sweeps_dropped += 1
            self._event(EventLevel.WARNING, EventCode.SWEEP_DROPPED, dev.id,
                        f"device {dev.id}: dropped sweeps of base station {station}: the host has no pose for it "
                        f"(it knows {', '.join(f'station {k}' for k in sorted(self.stations))}); "
                        f"add [[host.stations]] or run dualsweep calibrate",
                        once_key=("station", dev.id, station))
            return False
        if period_ticks <= 0:
            self.stats.sweeps_dropped += 1
            self._event(EventLevel.WARNING, EventCode.SWEEP_DROPPED, dev.id,
                        f"device {dev.id}: dropped sweeps with a rotor period of {period_ticks} ticks",
                        once_key=("sweep", dev.id, False))
            return False
        # Per station: sweeps of free-running stations may reach the host out of sync-time order
        # between stations, and their rotors may turn at other rates; one station: today's checks.
        last_sync = dev.last_sync_tick if self._one_station else dev.last_sync.get(station)
        if last_sync is not None and sync_tick < last_sync:
            self._restart(dev, f"board time went back from tick {last_sync} to {sync_tick} "
                               f"(a board reset?)")
        dev.last_sync_tick = sync_tick
        dev.last_sync[station] = sync_tick
        period = dev.period_ticks if self._one_station else dev.periods.get(station, 0)
        if dev.tracker is not None and period and abs(period_ticks - period) > PERIOD_CHANGE * period:
            self._restart(dev, f"its rotor period changed from {period} to {period_ticks} ticks "
                               f"(the angle noise in radians follows it)")
        if dev.tracker is None or station not in dev.periods:
            self._ensure_tracker(dev, station, period_ticks)
        return True

    def _ensure_tracker(self, dev: _Device, station: int, period_ticks: int) -> None:
        if dev.tracker is None:
            dev.tracker = self._new_tracker(dev.constellation, dev, period_ticks, dev.tick_hz)
            dev.period_ticks = period_ticks
            dev.periods = {}
        dev.periods.setdefault(station, period_ticks)

    def _solver_error(self, dev: _Device, what: str, exc: Exception) -> None:
        """A sweep or crossing the tracker could not use: counted, and said once per device."""
        self.stats.solver_errors += 1
        self._event(EventLevel.WARNING, EventCode.SOLVER_ERROR, dev.id,
                    f"device {dev.id}: {what} could not be used: {exc}; further ones are only counted",
                    once_key=("solver", dev.id))

    def _stations_used(self, dev: _Device, estimate, tick_hz: float) -> tuple[int, ...]:
        """The stations whose sweeps the estimate used within the last 2 revolution cycles."""
        if self._one_station:
            return (0,)
        return dev.tracker.stations_used(estimate.time_s, 2.0 * self._cycle_s(dev.period_ticks, tick_hz))

    def _use_sweep(self, dev: _Device, sweep: Sweep, arrival_s: float, out: list[PoseOutput]) -> None:
        """One sweep to the tracker (its window's checks passed), and its pose to ``out``."""
        station = sweep.base_station
        if dev.tracker is None or station not in dev.periods:
            self._ensure_tracker(dev, station, sweep.period_ticks)
        tick_hz = dev.tick_hz
        try:
            angles, times = sweep_angles_times(sweep, tick_hz, timing=self.config.timing)
            if self._one_station:
                estimate = dev.tracker.update(sweep.axis, angles, sweep.sync_tick / tick_hz, times_s=times)
            else:
                estimate = dev.tracker.update(sweep.axis, angles, sweep.sync_tick / tick_hz, times_s=times,
                                              station=station)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            self._solver_error(dev, f"sweep {sweep.sweep_index}", exc)
            return
        self.stats.sweeps_used += 1
        if estimate is not None:
            if self._one_station:
                used, calibrated = (0,), 0 in dev.calibrations    # _stations_used's, without the call
            else:
                used = self._stations_used(dev, estimate, tick_hz)
                calibrated = all(k in dev.calibrations for k in used)
            out.append(PoseOutput(dev.id, estimate.time_s, arrival_s, sweep.seq, sweep.sweep_index,
                                  sweep.axis, estimate, tuple([p.seen for p in sweep.pulses]),
                                  calibrated, station, used))
            self.stats.poses += 1
            self.stats.last_residual = float(estimate.rms_residual)

    # -- per pulse -----------------------------------------------------------------------------------
    def _sweep_start(self, dev: _Device, start: SweepStart, arrival_s: float, out: list[PoseOutput]) -> None:
        station = start.base_station
        # The station's previous window has closed (all its crossings are in): a sweep gathered from it
        # goes to the start-up path first, before this window's checks move the station's clock on.
        for key in [k for k in dev.gathering if k[0] == station]:
            self._flush_gathered(dev, key, arrival_s, out)
        if not self._window_opens(dev, station, start.sync_tick, start.period_ticks):
            return
        windows = dev.windows.setdefault(station, {})
        windows[start.sweep_index & 0xFFFF] = start
        while len(windows) > WINDOWS_KEPT:
            del windows[next(iter(windows))]

    def _crossing(self, dev: _Device, crossing: Crossing, arrival_s: float, out: list[PoseOutput]) -> None:
        station, index = crossing.base_station, crossing.sweep_index & 0xFFFF
        self._count_multiple(dev, station, (crossing.flags,))
        start = dev.windows.get(station, {}).get(index)
        if start is None or start.axis != crossing.axis:
            self.stats.crossings_dropped += 1
            self._event(EventLevel.WARNING, EventCode.SWEEP_DROPPED, dev.id,
                        f"device {dev.id}: dropped crossings whose SweepStart did not arrive (station {station}, "
                        f"sweep_index low bits {index}, axis {crossing.axis}); further ones are only counted",
                        once_key=("crossing", dev.id))
            return
        n = dev.constellation.size
        if crossing.sensor >= n or (dev.info is not None and dev.info.sensor_count != n):
            self.stats.crossings_dropped += 1
            self.stats.sensor_count_mismatches += 1
            self._event(EventLevel.ERROR, EventCode.SENSOR_COUNT_MISMATCH, dev.id,
                        f"device {dev.id} sends crossings of sensor {crossing.sensor} but constellation "
                        f"{dev.constellation.name!r} has sensors 0..{n - 1}: they are dropped; give a "
                        f"constellation with the board's sensors (--constellation)",
                        once_key=("mismatch", dev.id, "crossing"))
            return
        tracker = dev.tracker
        if not isinstance(tracker, PoseTracker) or not tracker.initialised:
            self._gather(dev, start, crossing)
            return
        ticks = crossing_ticks(crossing, timing=self.config.timing)
        if ticks is None:
            self.stats.crossings_dropped += 1
            return
        tick_hz = dev.tick_hz
        try:
            estimate = tracker.update_crossing(station, crossing.axis, crossing.sensor,
                                               2.0 * math.pi * ticks / start.period_ticks,
                                               (start.sync_tick + ticks) / tick_hz)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            self._solver_error(dev, f"a crossing of sweep {start.sweep_index}", exc)
            return
        self.stats.crossings_used += 1
        if estimate is None:    # the track was lost: the next windows' crossings are gathered again
            return
        if self._one_station:
            used, calibrated = (0,), 0 in dev.calibrations    # _stations_used's, without the call
        else:
            used = self._stations_used(dev, estimate, tick_hz)
            calibrated = all(k in dev.calibrations for k in used)
        seen = self._one_seen.get((n, crossing.sensor))
        if seen is None:    # per sensor: True for it alone (tuples: kept, not rebuilt per crossing)
            seen = self._one_seen[n, crossing.sensor] = tuple(i == crossing.sensor for i in range(n))
        out.append(PoseOutput(dev.id, estimate.time_s, arrival_s, crossing.seq, start.sweep_index, crossing.axis,
                              estimate, seen, calibrated, station, used, crossing.sensor))
        self.stats.poses += 1
        self.stats.last_residual = float(estimate.rms_residual)

    def _gather(self, dev: _Device, start: SweepStart, crossing: Crossing) -> None:
        """Keep the crossing in its window's sweep: per sensor the widest complete pulse, as the firmware's."""
        self.stats.crossings_gathered += 1
        key = (start.base_station, start.sweep_index & 0xFFFF)
        entry = dev.gathering.get(key)
        if entry is None or entry[0] is not start:
            entry = dev.gathering[key] = [start, [None] * dev.constellation.size, [0] * dev.constellation.size]
        _, pulses, counts = entry
        s = crossing.sensor
        complete = not crossing.flags & _NO_FALL
        fall = crossing.rise + crossing.width if complete else 0
        width = crossing.width if complete else -1
        counts[s] += 1
        best = pulses[s]
        if best is None or width > (best.fall - best.rise if not best.flags & _NO_FALL else -1):
            pulses[s] = SensorPulse(crossing.rise, fall, crossing.flags & ~_MULTIPLE)
        if counts[s] > 1:
            p = pulses[s]
            pulses[s] = SensorPulse(p.rise, p.fall, p.flags | _MULTIPLE)

    def _flush_gathered(self, dev: _Device, key: tuple[int, int], arrival_s: float, out: list[PoseOutput]) -> None:
        start, pulses, _ = dev.gathering.pop(key)
        sweep = Sweep(start.axis, start.sweep_index, start.sync_tick, start.period_ticks,
                      tuple(p if p is not None else SensorPulse(0, 0, 0) for p in pulses),
                      base_station=start.base_station, seq=start.seq, device=dev.id)
        self._use_sweep(dev, sweep, arrival_s, out)

    def _update_rate(self, out: list[PoseOutput]) -> None:
        recent, now = self._recent_poses, self._now
        if out:
            recent.extend([o.arrival_s for o in out])
        oldest = now - POSE_RATE_WINDOW_S
        while recent and recent[0] < oldest:
            recent.popleft()
        stats = self.stats
        if stats.poses:
            span = min(POSE_RATE_WINDOW_S, now - self._first_arrival_s)
            stats.pose_rate_hz = len(recent) / span if span > 0 else 0.0


class RevolutionSolver:
    """``filter = false``: one independent solve per revolution, on an azimuth sweep and the
    elevation sweep that follows it; the same ``update`` interface as host.filter.PoseTracker.
    With several stations (``stations``: poses by id, room frame) each station's latest pair
    within the last revolution cycle (``cycle_s``) is solved together (host.solvers.solve_pose_stations)."""

    def __init__(self, constellation: Constellation, *, calibration=None, max_pair_gap_s: float = 0.1,
                 sigma: float | None = None, stations: dict[int, StationPose] | None = None,
                 calibrations: dict[int, Calibration] | None = None, cycle_s: float = math.inf):
        self.constellation = constellation
        self.calibration = calibration
        self.sigma = sigma  # the angle noise: scales the covariance and the ambiguity tests (None: one tick)
        self.max_pair_gap_s = max_pair_gap_s
        self.stations = {0: IDENTITY} if stations is None else dict(stations)
        cals = dict(calibrations or {})
        if calibration is not None:
            cals[0] = calibration
        self.calibrations = {k: cals.get(k) or IDEAL for k in self.stations}
        self.cycle_s = cycle_s
        self._azimuth: dict[int, tuple[np.ndarray, float]] = {}
        self._pairs: dict[int, tuple[np.ndarray, np.ndarray, float]] = {}
        self._previous = None
        self._used: tuple[int, ...] = ()

    def stations_used(self, time_s: float, window_s: float) -> tuple[int, ...]:
        """The stations (ascending) whose angles the last solve used."""
        return self._used

    def update(self, axis: int, angles: np.ndarray, time_s: float, times_s=None, station: int = 0):
        """Keep an azimuth sweep; solve on the elevation sweep after it. Raises PoseError (a ValueError)."""
        if station not in self.stations:
            raise ValueError(f"station is {station!r}; this solver knows the poses of stations {sorted(self.stations)}")
        if axis == 0:
            self._azimuth[station] = (angles, time_s)
            return None
        pending = self._azimuth.get(station)
        if pending is None or not 0 <= time_s - pending[1] <= self.max_pair_gap_s:
            return None
        azimuth = self._azimuth.pop(station)[0]
        options = {} if self.sigma is None else {"sigma": self.sigma}
        if list(self.stations) == [0] and self.stations[0].is_identity:
            sol = solve_pose(azimuth, angles, self.constellation, previous=self._previous,
                             calibration=self.calibration, **options)
            self._used = (0,)
        else:
            self._pairs[station] = (azimuth, angles, time_s)
            # The last revolution cycle: each station's latest pair, none older than one cycle.
            views = [StationAngles(k, az, el, self.stations[k], self.calibrations[k])
                     for k, (az, el, t) in sorted(self._pairs.items()) if time_s - t < self.cycle_s]
            sol = solve_pose_stations(views, self.constellation, previous=self._previous, **options)
            self._used = tuple(v.station for v in views
                               if np.isfinite(v.azimuth).any() or np.isfinite(v.elevation).any())
        self._previous = sol
        if times_s is not None and np.isfinite(times_s).any():
            time_s = float(np.nanmax(times_s))  # the pose is as of the last crossing, as the filter's
        unknown = np.full(3, np.nan)  # a single solve knows no motion
        covariance = sol.covariance if sol.covariance is not None else np.full((6, 6), np.nan)
        return PoseEstimate(time_s, sol.position, sol.rotation, sol.quaternion, unknown, unknown,
                            covariance, sol.rms_residual, sol.ambiguous,
                            int(TrackFlags.AMBIGUOUS) if sol.ambiguous else 0)


def crossing_ticks(crossing: Crossing, *, timing: str = "centre") -> float | None:
    """The crossing's time in ticks after its window's sync reference, as measurement.sweep_ticks takes a
    pulse's; None where not usable (not SEEN; centre timing without a falling edge or with a saturated width)."""
    if not crossing.flags & _SEEN:
        return None
    if timing == "rising":
        return float(crossing.rise)
    if crossing.flags & _NO_FALL or crossing.width >= CROSSING_WIDTH_MAX:
        return None     # no centre: a rising edge would be biased by half a pulse width (sweep_ticks)
    return crossing.rise + 0.5 * crossing.width


def _mm(vector) -> str:
    return "(" + ", ".join(f"{v * 1e3:g}" for v in vector) + ")"


def _nack_reason(reason: int) -> str:
    try:
        return protocol.NackReason(reason).name
    except ValueError:
        return f"reason code {reason}"
