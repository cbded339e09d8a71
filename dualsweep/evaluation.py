"""Scoring a run against the world's ground truth: pose errors and end-to-end latency.

Only this module reads ground truth; the firmware and the host never do. Board time is mapped back
to emulated time through the board's own crystal (``Board.tick_to_ps``), as an ideal observer would.

The truth is looked up in batches: `add_pose` returns its PoseRecord at once, but the record's truth
fields (TRUTH_FIELDS) and the running error figures are filled in for every pose waiting, with one
vectorised trajectory evaluation per object, when any waiting record's truth field is first read, when
`last_error_m`, `latencies`, `stages` or `summary` is asked for, or when FLUSH_POSES per object wait (fewer
than SMALL_BATCH, as when a listener reads every step's records, are scored in scalar form, where
numpy's per-call cost would outweigh vectorising). Every figure is the same to
the bit as scoring each pose on its own (`score_one` keeps that straightforward path; the identity
tests compare the two): the trajectories are elementwise in time, the 3-vector norms are the
sequential sum numpy's dot gives, and the rotation angle's matrix products go through the same matmul.
"""
from __future__ import annotations

import bisect
import math
from collections import defaultdict, deque
from dataclasses import asdict, dataclass

import numpy as np

from host.geometry import quaternion_from_rotation, quaternion_of

from .running_stats import DecimatedSample, Quantiles

KEEP_PAST_PS = 10 * 10**12  # crossings and frame traces older than this are never named by a new pose
SMALL_BATCH = 8             # fewer poses than this are scored in scalar form
FLUSH_POSES = 256           # poses per object waiting for their truth at most: amortises numpy's per-call cost
                            # (one trajectory call per object per batch), bounds memory
_ORIGIN = np.zeros(3)
TRUTH_FIELDS = ("true_position", "true_quaternion", "position_error_m", "orientation_error_rad", "range_m")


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

    def __getattr__(self, name: str):
        # Reached only for an attribute the record does not hold: a truth field of a pose still waiting
        # in its evaluator's batch (see the module docstring). Scoring the batch fills it in.
        batch = self.__dict__.get("_batch")
        if batch is None or name not in TRUTH_FIELDS:
            raise AttributeError(f"{type(self).__name__!s} has no attribute {name!r}")
        batch.score()
        return self.__dict__[name]

    def __getstate__(self) -> dict:
        """Pickled and copied whole: the truth is scored first."""
        if "_batch" in self.__dict__:
            self.__dict__["_batch"].score()
        return dict(self.__dict__)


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


def _norms(v: np.ndarray) -> np.ndarray:
    """Euclidean norms of 3-vectors (N, 3), each equal to the bit to np.linalg.norm of the row (whose
    dot sums the squares in order, without a fused multiply-add)."""
    sq = v * v
    return np.sqrt((sq[:, 0] + sq[:, 1]) + sq[:, 2])


def _norm3(v: list[float]) -> float:
    """_norms of one 3-vector, in Python floats (the same operations, so the same bits)."""
    return math.sqrt((v[0] * v[0] + v[1] * v[1]) + v[2] * v[2])


def _rotation_angles(Ra: np.ndarray, Rb: np.ndarray) -> list[float]:
    """rotation_angle of each pair (N, 3, 3): the same matmul per pair, the trace summed in numpy's
    order, the arccos from math (numpy's may differ in the last place)."""
    prod = np.matmul(Ra.transpose(0, 2, 1), Rb)
    c = ((prod[:, 0, 0] + prod[:, 1, 1]) + prod[:, 2, 2] - 1.0) / 2.0
    return [math.acos(min(1.0, max(-1.0, v))) for v in c.tolist()]


def _quaternions(R: np.ndarray) -> np.ndarray:
    """host.geometry.quaternion_of for each rotation (N, 3, 3) at once, the same operations in the
    same order on each, so every quaternion (N, 4) is equal to the bit."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R.reshape(-1, 9).T
    trace = (r00 + r11) + r22
    k, big = np.zeros(len(trace), int), trace
    for i, d in ((1, r00), (2, r11), (3, r22)):  # the first largest wins ties, as there
        greater = d > big
        k, big = np.where(greater, i, k), np.where(greater, d, big)
    q = np.empty((len(trace), 4))
    for branch, (lead, rest, slots) in enumerate((
            (1.0 + trace, (r21 - r12, r02 - r20, r10 - r01), (1, 2, 3)),
            (((1.0 + r00) - r11) - r22, (r21 - r12, r01 + r10, r02 + r20), (0, 2, 3)),
            (((1.0 + r11) - r00) - r22, (r02 - r20, r01 + r10, r12 + r21), (0, 1, 3)),
            (((1.0 + r22) - r00) - r11, (r10 - r01, r02 + r20, r12 + r21), (0, 1, 2)))):
        m = k == branch
        if m.any():
            sv = 2.0 * np.sqrt(np.maximum(lead[m], 0.0))
            q[m, branch] = 0.25 * sv
            for slot, v in zip(slots, rest):
                q[m, slot] = v[m] / sv
    n = np.sqrt(((q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1]) + q[:, 2] * q[:, 2]) + q[:, 3] * q[:, 3])
    n = np.where(q[:, 0] < 0, -n, n)
    return q / n[:, None]


class _Batch:
    """Poses waiting for their truth: the records, and what scoring them needs."""

    def __init__(self, evaluator: Evaluator) -> None:
        self.evaluator = evaluator
        self.records: list[PoseRecord] = []
        self.times_ps: list[int] = []
        # the estimates' R and p, row by row (a batch is scored when it holds FLUSH_POSES per object): copies,
        # as the host may reuse its arrays, written into place rather than gathered from arrays at scoring
        size = FLUSH_POSES * evaluator.object_count
        self.rotations = np.empty((size, 3, 3))
        self.positions = np.empty((size, 3))
        self.done = False

    def score(self) -> None:
        """Fill in every waiting record's truth and the evaluator's running figures."""
        if not self.done:
            self.evaluator._score_batch()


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
        self._next_prune = 0   # ps: add_crossings forgets old crossings when the newest passes this
        self._station_position = {bs.station_id: np.array(bs.position_m) for bs in world.config.base_stations}
        self._frames: list[dict[int, object]] = [{} for _ in range(object_count)]  # per object: seq → FrameTrace
        self._latencies = Quantiles()   # per laser crossing: crossing → its Sweep's bytes at the host
        self.recent_latencies: deque[float] = deque(maxlen=200)
        self._stages = {name: Quantiles() for name in STAGES}
        # Values not yet in those (plain lists are cheaper per pose), taken in with each batch, in order.
        self._latencies_waiting: list[float] = []
        self._stages_waiting: dict[str, list[float]] = {name: [] for name in STAGES}
        self._last_error_m = math.nan
        self._batch = _Batch(self)
        self.pose_count = 0
        self._error_sq = self._rotation_sq = 0.0
        self._error_max = -math.inf
        self._ambiguous = 0
        self._error_sq_by_calibration = [0.0, 0.0]  # [uncalibrated, calibrated] poses
        self._count_by_calibration = [0, 0]

    def add_crossings(self, crossings) -> None:
        """Remember the true laser crossing times (emulator.Crossing, time-ordered), for latency; those long
        past are forgotten."""
        self._add_crossings([c.time_ps for c in crossings], [c.object_id for c in crossings],
                            [c.station for c in crossings], [c.axis for c in crossings], [c.sensor for c in crossings])

    def add_crossing_times(self, crossings) -> None:
        """add_crossings of emulator.CrossingTimes columns (what a run's step gives): the same state."""
        self._add_crossings(crossings.time_ps.tolist(), crossings.object_id.tolist(), crossings.station.tolist(),
                            crossings.axis.tolist(), crossings.sensor.tolist())

    def _add_crossings(self, times: list, objects: list, stations: list, axes: list, sensors: list) -> None:
        by_axis, by_sensor = self._crossings, self._sensor_crossings
        for t, o, station, axis, sensor in zip(times, objects, stations, axes, sensors):
            by_axis[(o, station, axis)].append(t)
            by_sensor[(o, station, axis, sensor)].append(t)
        newest = times[-1] if times else None
        if newest is not None and newest >= self._next_prune:
            # now and then, not every step: what is kept a little longer is never named either
            self._next_prune = newest + KEEP_PAST_PS // 100
            horizon = newest - KEEP_PAST_PS
            for kept in (*by_axis.values(), *by_sensor.values()):
                if kept and kept[0] < horizon:
                    del kept[:bisect.bisect_left(kept, horizon)]

    def add_frame_trace(self, index: int, records) -> None:
        """Remember board ``index``'s frame trace (firmware_model.board.FrameTrace), for the latency split; frames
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
        ps: the board's tick of the pose through its crystal, ``Board.tick_to_ps``; the truth fields are
        filled in with the batch's, see the module docstring)."""
        latency, sensor = self._match_crossings(output, arrival_ps, t_ps)
        est = output.estimate
        record = object.__new__(PoseRecord)   # its truth fields come with the batch
        record.__dict__.update(
            time_s=t_ps * 1e-12, object_id=output.object_id,
            position=tuple(np.asarray(est.position, float).tolist()),
            quaternion=tuple(np.asarray(est.quaternion, float).tolist()),
            ambiguous=bool(est.ambiguous), flags=int(est.flags),
            latency_s=latency, seen=tuple(output.seen), rms_residual=float(est.rms_residual),
            calibrated=bool(output.calibrated), station=output.station, stations=tuple(output.stations),
            sensor=sensor, _batch=self._batch)
        batch = self._batch
        k = len(batch.records)
        batch.rotations[k] = est.rotation
        batch.positions[k] = est.position
        batch.records.append(record)
        batch.times_ps.append(t_ps)
        if self.records is not None:
            self.records.append(record)
        self.plot_sample.add(record)
        self.host_seconds.add(host_s)
        self.pose_count += 1
        self._ambiguous += record.ambiguous
        if len(batch.records) >= FLUSH_POSES * self.object_count:
            self._score_batch()
        return record

    def _match_crossings(self, output, arrival_ps: int, t_ps: int) -> tuple[float, int | None]:
        """The pose's sweep's (or pulse's) true crossings into the latency figures; the pose's own latency
        (NaN: no crossing found) and sensor."""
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
        crossings = times[first:last]
        if crossings:
            # Per crossing, in order: as adding them one by one (Quantiles.extend keeps the order).
            lat = [(arrival_ps - crossing_ps) * 1e-12 for crossing_ps in crossings]
            self._latencies_waiting += lat
            self.recent_latencies.extend(lat)
            if frame is not None and (frame.window_close_ps is not None or sensor is not None):
                # A Crossing frame waits for no window: its trace's "close" is its pulse's falling-edge
                # capture, so "sweep_wait" is the pulse's second half (none known: nothing)
                closes = ([frame.window_close_ps] * len(crossings) if frame.window_close_ps is not None
                          else crossings)
                stages = self._stages_waiting
                stages["sweep_wait"] += [(close - c) * 1e-12 for c, close in zip(crossings, closes)]
                stages["firmware"] += [(frame.queued_ps - close) * 1e-12 for close in closes]
                stages["uart"] += [(frame.last_byte_end_ps - frame.queued_ps) * 1e-12] * len(crossings)
                stages["usb_bridge"] += [(frame.delivered_ps - frame.last_byte_end_ps) * 1e-12] * len(crossings)
        return latency, sensor

    def _score_batch(self) -> None:
        """The truth of every waiting pose, one trajectory evaluation per object; the running figures
        are summed in pose order, as one by one."""
        if self._latencies_waiting:
            self._latencies.extend(self._latencies_waiting)
            self._latencies_waiting = []
        for name, waiting in self._stages_waiting.items():
            if waiting:
                self._stages[name].extend(waiting)
                self._stages_waiting[name] = []
        batch, self._batch = self._batch, _Batch(self)
        batch.done = True
        n = len(batch.records)
        if not n:
            return
        records = batch.records
        objects = [r.object_id for r in records]
        if len(set(objects)) == 1:
            rot_true, p_true = self.world.poses_at(objects[0], batch.times_ps)
        else:
            rot_true, p_true = np.empty((n, 3, 3)), np.empty((n, 3))
            rows_of: dict[int, list[int]] = defaultdict(list)   # one pass: a batch holds every object's poses
            for i, object_id in enumerate(objects):
                rows_of[object_id].append(i)
            for object_id, rows in rows_of.items():
                rot_true[rows], p_true[rows] = self.world.poses_at(object_id, [batch.times_ps[i] for i in rows])
        stations = [self._station_position.get(r.station, _ORIGIN) for r in records]
        if n < SMALL_BATCH:
            # A few poses (a listener reads each step's records): numpy's per-call cost would outweigh
            # the vectorising, so the scalar forms, equal to the bit (see _norms and _quaternions).
            p_list = p_true.tolist()
            errors = [_norm3([a - b for a, b in zip(r.position, p)]) for r, p in zip(records, p_list)]
            ranges = [_norm3([a - b for a, b in zip(p, st.tolist())]) for p, st in zip(p_list, stations)]
            angles = [rotation_angle(R, Rt) for R, Rt in zip(batch.rotations[:n], rot_true)]
            quats = [quaternion_of(R).tolist() for R in rot_true.reshape(n, 9).tolist()]
        else:
            errors = _norms(batch.positions[:n] - p_true).tolist()
            ranges = _norms(p_true - np.array(stations)).tolist()
            angles = _rotation_angles(batch.rotations[:n], rot_true)
            quats = _quaternions(rot_true).tolist()
        for record, q, p, err, angle, rng in zip(records, quats, p_true.tolist(), errors, angles, ranges):
            d = record.__dict__
            del d["_batch"]
            d.update(true_position=tuple(p), true_quaternion=tuple(q),
                     position_error_m=err, orientation_error_rad=angle, range_m=rng)
            self._error_sq += err ** 2
            self._rotation_sq += angle ** 2
            self._error_max = max(self._error_max, err)
            self._error_sq_by_calibration[record.calibrated] += err ** 2
            self._count_by_calibration[record.calibrated] += 1
        self._last_error_m = errors[-1]

    @property
    def latencies(self) -> Quantiles:
        """Latency per laser crossing: the crossing to its Sweep's bytes at the host, s."""
        self._score_batch()
        return self._latencies

    @property
    def stages(self) -> dict[str, Quantiles]:
        """The latency's split (STAGES), per crossing, s."""
        self._score_batch()
        return self._stages

    @property
    def last_error_m(self) -> float:
        """The position error (m) of the latest pose (NaN: none yet)."""
        self._score_batch()
        return self._last_error_m

    def score_one(self, output, arrival_ps: int, host_s: float, t_ps: int) -> PoseRecord:
        """add_pose the straightforward way, for checking it: the truth of this pose alone, at once."""
        self._score_batch()
        est = output.estimate
        latency, sensor = self._match_crossings(output, arrival_ps, t_ps)
        R_true, p_true = self.world.pose_at(output.object_id, t_ps)
        p_est = np.asarray(est.position, float)
        R_est = np.asarray(est.rotation, float)
        station = output.station
        record = PoseRecord(
            time_s=t_ps * 1e-12, object_id=output.object_id,
            position=tuple(float(v) for v in p_est), quaternion=tuple(float(v) for v in est.quaternion),
            true_position=tuple(float(v) for v in p_true),
            true_quaternion=tuple(float(v) for v in quaternion_from_rotation(R_true)),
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
        self._last_error_m = record.position_error_m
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
        self._score_batch()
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
