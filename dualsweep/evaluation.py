"""Scoring a run against the world's ground truth: pose errors and end-to-end latency.

Only this module reads ground truth; the firmware and the host never do. Board time is mapped back
to emulated time through the board's own crystal (``Board.tick_to_ps``), as an ideal observer would.
"""
from __future__ import annotations

import bisect
import math
from collections import defaultdict, deque
from dataclasses import asdict, dataclass

import numpy as np

from host.geometry import quaternion_from_rotation

from .running_stats import DecimatedSample, Quantiles

KEEP_PAST_PS = 10 * 10**12  # crossings and frame traces older than this are never named by a new pose


@dataclass(frozen=True)
class PoseRecord:
    """One host pose next to the truth at the same instant."""

    time_s: float            # emulated time the pose refers to
    object_id: int
    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    true_position: tuple[float, float, float]
    true_quaternion: tuple[float, float, float, float]
    position_error_m: float
    orientation_error_rad: float
    range_m: float           # from the base station whose sweep gave the pose
    ambiguous: bool
    flags: int
    latency_s: float         # first sensor crossing of the sweep (per pulse: the pose's crossing) → its bytes at the host
    seen: tuple[bool, ...] = ()  # per sensor: it saw the laser in that sweep
    rms_residual: float = math.nan  # the host's angle residual for this pose, rad
    calibrated: bool = False        # the host solved it with the base station's calibration
    station: int = 0                # the base station whose sweep gave the pose
    stations: tuple[int, ...] = (0,)  # the stations whose sweeps the estimate used
    sensor: int | None = None         # per pulse: the sensor whose crossing gave the pose (None: a whole sweep)


STAGES = ("sweep_wait", "firmware", "uart", "usb_bridge")


@dataclass(frozen=True)
class RunSummary:
    """What `dualsweep run` ends with; every key but the wall-clock ones is a function of the seed."""

    duration_s: float
    objects: int
    frames_ok: int
    frames_bad: int
    poses: int
    pose_rate_hz: float
    position_rmse_m: float
    position_max_m: float
    orientation_rmse_rad: float
    ambiguous_fraction: float
    # The base station's calibration reaches the host through the light (a broadcast frame takes
    # 7.5 s at 15 Hz): the last object's arrival of it, emulated s (NaN: never), and the position
    # error of the poses solved without it and with it.
    calibration_arrival_s: float
    position_rmse_uncalibrated_m: float
    position_rmse_calibrated_m: float
    latency_p50_s: float
    latency_p99_s: float
    latency_stages_s: dict
    seed: int
    realtime_factor: float        # wall clock: differs from machine to machine
    host_processing_p50_s: float  # wall clock: measured on this machine

    def as_dict(self) -> dict:
        """Plain dict for JSON."""
        return asdict(self)


def rotation_angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Angle in radians of the rotation between two rotation matrices."""
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(math.acos(min(1.0, max(-1.0, c))))


class Evaluator:
    """Collects the host's poses and the world's crossings, and scores them."""

    def __init__(self, world, object_count: int, *, keep_records: bool = True) -> None:
        self.world = world
        self.object_count = object_count
        # every PoseRecord when keep_records (experiments read them); a run of any length keeps only the
        # running figures below and a decimated sample for plots, and streams its records to listeners
        self.records: list[PoseRecord] | None = [] if keep_records else None
        self.plot_sample = DecimatedSample()
        self.host_seconds = Quantiles()
        # (object, station id, axis) → sorted ps: with several stations a pose is matched to the
        # crossings of its own sweep's station only
        self._crossings: dict[tuple[int, int, int], list[int]] = defaultdict(list)
        # (object, station id, axis, sensor) → sorted ps: a per-pulse pose is one sensor's crossing
        self._sensor_crossings: dict[tuple[int, int, int, int], list[int]] = defaultdict(list)
        self._station_position = {bs.station_id: np.array(bs.position_m) for bs in world.config.base_stations}
        self._frames: list[dict[int, object]] = [{} for _ in range(object_count)]  # per board: seq → FrameTrace
        self.latencies = Quantiles()   # per laser crossing: crossing → its Sweep's bytes at the host
        self.recent_latencies: deque[float] = deque(maxlen=200)
        self.stages = {name: Quantiles() for name in STAGES}
        self.last_error_m = math.nan
        self.pose_count = 0
        self._error_sq = self._rotation_sq = 0.0
        self._error_max = -math.inf
        self._ambiguous = 0
        self._error_sq_by_calibration = [0.0, 0.0]  # [uncalibrated, calibrated] poses
        self._count_by_calibration = [0, 0]

    def add_crossings(self, crossings) -> None:
        """Remember the true laser crossing times, for latency; those long past are forgotten."""
        newest = None
        for c in crossings:
            self._crossings[(c.object_id, c.station, c.axis)].append(c.time_ps)
            self._sensor_crossings[(c.object_id, c.station, c.axis, c.sensor)].append(c.time_ps)
            newest = c.time_ps
        if newest is not None:
            horizon = newest - KEEP_PAST_PS
            for times in (*self._crossings.values(), *self._sensor_crossings.values()):
                if times and times[0] < horizon:
                    del times[:bisect.bisect_left(times, horizon)]

    def add_frame_trace(self, index: int, records) -> None:
        """Remember the board's frame trace (firmware_model.board.FrameTrace), for the latency split; frames
        delivered long ago that no pose named (Status, replies, sweeps without a pose) are forgotten."""
        frames = self._frames[index]
        for record in records:
            frames.pop(record.seq, None)  # re-inserted at the end, so the dict stays in delivery order
            frames[record.seq] = record
        if records:
            horizon = records[-1].delivered_ps - KEEP_PAST_PS
            while frames and next(iter(frames.values())).delivered_ps < horizon:
                del frames[next(iter(frames))]

    def add_pose(self, output, arrival_ps: int, host_s: float, t_ps: int) -> PoseRecord:
        """Score one pose output of the host pipeline against the truth at its own instant ``t_ps`` (emulated
        ps: the board's tick of the pose, through the board's crystal, ``Board.tick_to_ps``)."""
        est = output.estimate
        R_true, p_true = self.world.pose_at(output.object_id, t_ps)
        p_est = np.asarray(est.position, float)
        R_est = np.asarray(est.rotation, float)
        # The sweep's sensors are crossed within a few milliseconds of each other; an eighth of a
        # revolution around the estimate's time holds them and no other sweep's.
        window = self.world.rotor_period_ps // 8
        station = output.station
        sensor = getattr(output, "sensor", None)
        if sensor is None:
            times = self._crossings[(output.object_id, station, output.axis)]
            first = bisect.bisect_left(times, t_ps - window)
            last = bisect.bisect_right(times, t_ps + window)
        else:
            # A per-pulse pose is as of its own crossing (to the tick): that sensor's nearest, and only it.
            times = self._sensor_crossings[(output.object_id, station, output.axis, sensor)]
            first = bisect.bisect_left(times, t_ps - window)
            last = bisect.bisect_right(times, t_ps + window)
            if first < last:
                first = min(range(first, last), key=lambda k: abs(times[k] - t_ps))
                last = first + 1
        # Up to the bytes reaching the host: emulated, so reproducible; the host's own (wall-clock)
        # processing is kept apart in host_seconds.
        latency = (arrival_ps - times[first]) * 1e-12 if first < last else math.nan
        frame = self._frames[output.object_id].pop(output.seq, None)
        for crossing_ps in times[first:last]:
            self.latencies.add((arrival_ps - crossing_ps) * 1e-12)
            self.recent_latencies.append((arrival_ps - crossing_ps) * 1e-12)
            if frame is not None and (frame.window_close_ps is not None or sensor is not None):
                # A Crossing frame waits for no window: its trace's "close" is its pulse's falling-edge
                # capture, so "sweep_wait" is the pulse's second half (none known: nothing)
                close = frame.window_close_ps if frame.window_close_ps is not None else crossing_ps
                for name, begin, end in (("sweep_wait", crossing_ps, close),
                                         ("firmware", close, frame.queued_ps),
                                         ("uart", frame.queued_ps, frame.last_byte_end_ps),
                                         ("usb_bridge", frame.last_byte_end_ps, frame.delivered_ps)):
                    self.stages[name].add((end - begin) * 1e-12)
        record = PoseRecord(
            time_s=t_ps * 1e-12, object_id=output.object_id,
            position=tuple(float(v) for v in p_est), quaternion=tuple(float(v) for v in est.quaternion),
            true_position=tuple(float(v) for v in p_true), true_quaternion=tuple(float(v) for v in quaternion_from_rotation(R_true)),
            position_error_m=float(np.linalg.norm(p_est - p_true)),
            orientation_error_rad=rotation_angle(R_est, R_true),
            range_m=float(np.linalg.norm(p_true - self._station_position.get(station, np.zeros(3)))),
            ambiguous=bool(est.ambiguous), flags=int(est.flags),
            latency_s=latency, seen=tuple(output.seen), rms_residual=float(est.rms_residual),
            calibrated=bool(output.calibrated), station=station, stations=tuple(output.stations), sensor=sensor)
        if self.records is not None:
            self.records.append(record)
        self.plot_sample.add(record)
        self.host_seconds.add(host_s)
        self.last_error_m = record.position_error_m
        self.pose_count += 1
        self._error_sq += record.position_error_m ** 2
        self._rotation_sq += record.orientation_error_rad ** 2
        self._error_max = max(self._error_max, record.position_error_m)
        self._ambiguous += record.ambiguous
        self._error_sq_by_calibration[record.calibrated] += record.position_error_m ** 2
        self._count_by_calibration[record.calibrated] += 1
        return record

    def summary(self, duration_s: float, wall_s: float, stats, devices, seed: int) -> RunSummary:
        """The run's figures from the host counters (host.pipeline.PipelineStats) and device ids of each
        object's pipeline; latency is per laser crossing, its stages are medians."""
        n = self.pose_count
        arrivals = [s.calibration_arrival_s.get(d, math.nan) for s, ids in zip(stats, devices) for d in ids] or [math.nan]
        lat = self.latencies
        stages = {name: v.median() for name, v in self.stages.items()}

        def rms(sum_sq, count=n):
            return math.sqrt(sum_sq / count) if count else math.nan

        return RunSummary(
            duration_s=duration_s, objects=self.object_count,
            frames_ok=sum(s.frames_ok for s in stats),
            frames_bad=sum(s.frames_bad for s in stats),
            poses=n, pose_rate_hz=n / duration_s / max(1, self.object_count) if duration_s > 0 else math.nan,
            position_rmse_m=rms(self._error_sq), position_max_m=self._error_max if n else math.nan,
            orientation_rmse_rad=rms(self._rotation_sq),
            ambiguous_fraction=self._ambiguous / n if n else math.nan,
            calibration_arrival_s=float(max(arrivals)),
            position_rmse_uncalibrated_m=rms(self._error_sq_by_calibration[False], self._count_by_calibration[False]),
            position_rmse_calibrated_m=rms(self._error_sq_by_calibration[True], self._count_by_calibration[True]),
            latency_p50_s=lat.percentile(50), latency_p99_s=lat.percentile(99),
            latency_stages_s=stages, seed=seed,
            realtime_factor=duration_s / wall_s if wall_s > 0 else math.inf,
            host_processing_p50_s=self.host_seconds.median())
