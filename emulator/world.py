"""The world as a SimPy simulation: rotors, blinkers and every sensor's front end, down to comparator edges.

Time is integer picoseconds (env.now). The world does not depend on anything downstream, so each
producer (one process per rotor and one per blinker, for every base station) computes the light of a
whole chunk of revolutions shortly before it starts, vectorised with numpy over every object's
sensors at once; one front-end process turns the light of all stations into every sensor's
comparator edges. `advance(until_ps)` runs the environment and hands out the edges before until_ps,
exact and in order. With few sensors, a producer makes a batch of consecutive chunks at once (rows
after rows, each with its own chunk's origin), so that a numpy call covers many revolutions. A
station's two rotors make the same batch at the same time: the first of them solves both rotors'
crossings and makes both rotors' light rows in one pass (R1's rows, then R2's) and leaves the other's
rows for it; each still hands over its own crossings and light in its turn.

Bit identity: batching objects, sensors, chunks and rotors changes no edge or crossing. Elementwise
numpy maths gives each element the same bits whatever its neighbours, so only what is not elementwise
stays per object, per chunk and per shape: trajectories' poses, frame changes (matrix products), the
crossing solver's stopping rule (each object's own in each chunk, for each rotor), random draws (each
object's and sensor's own stream, in the order of one chunk at a time), the order crossings are
handed over in.

Frames: trajectories, occluders, crossings' positions and `pose_at` are in the room frame; each
station's optics work in its own frame (sensor positions and normals are taken into it). The front
end's steps are station 0's chunks; a locked station's chunks are station 0's, a free-running
station's are its own, and each goes into the first step whose end is past its origin.
"""
from __future__ import annotations

import dataclasses
import math
from bisect import bisect_left
from collections import deque
from dataclasses import dataclass
from itertools import repeat
from typing import Sequence

import numpy as np
import simpy

from protocol import sync_code as sync

from . import frontend, optics, trajectory
from .config import BaseStationConfig, ImperfectionsConfig, Sharing, WorldConfig
from .edges import Edge
from .rows import Tiled
from .timeline import ChunkBatch, LockedTimeline, Timeline

REVS_PER_CHUNK = 64
# Producers make up to this many sensor-revolutions (chunks x revolutions x sensor columns) in one
# batch of chunks: a few objects' chunks are small arrays, whose numpy calls cost more in overhead
# than in arithmetic; many objects' are large already (a batch of one chunk).
BATCH_SENSOR_REVS = 2048
# Pulses of a later chunk can begin at most this much before its first zero (sync rise, jitter).
GUARD_PS = 5_000_000_000
STREAM_LASER, STREAM_BLINKER, STREAM_FRONT_END, STREAM_TRAJECTORY = 21, 22, 23, 24
_SOURCES = 3  # per station: two rotors and the blinker deposit light for each chunk


@dataclass(frozen=True, slots=True)
class Crossing:
    """Ground truth of one fan passing one sensor (whether or not light reached the photodiode; a laser
    switched off outside its station's turns under time division makes none)."""

    time_ps: int          # when the fan plane contains the sensor (the pulse centre)
    object_id: int
    sensor: int
    axis: int             # 0 azimuth (R1), 1 elevation (R2)
    angle_rad: float      # the sensor's true sweep-plane angle then: atan2(y, x) or atan2(y, z)
    position: np.ndarray  # (3,) the sensor in the room frame, metres
    lit: bool = True      # the fan's light reached it (in the fan, facing, not occluded, not dropped)
    station: int = 0      # the base station's id (sync code); angle_rad is in its frame


def _check_object_ids(object_ids, count: int) -> list[int]:
    if object_ids is None:
        return list(range(count))
    ids = list(object_ids)
    if len(ids) != count:
        raise ValueError(f"object_ids {ids}: need one id per object, {count} objects")
    if any(not isinstance(i, (int, np.integer)) or isinstance(i, bool) or i < 0 for i in ids) or len(set(ids)) != count:
        raise ValueError(f"object_ids {ids}: must be distinct integers >= 0")
    return [int(i) for i in ids]


@dataclass(frozen=True)
class EdgeColumns:
    """Edges as columns (n,), in `advance`'s order: row i is Edge(time_ps[i], object_id[i], sensor[i], rising[i])."""

    time_ps: np.ndarray    # int64, emulated ps
    object_id: np.ndarray  # int64
    sensor: np.ndarray     # int64
    rising: np.ndarray     # bool


_NO_EDGES = EdgeColumns(np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0, bool))


@dataclass(frozen=True)
class CrossingTimes:
    """Crossings as columns (n,), in `take_crossings`' order, with only what names one: row i is the crossing
    of sensor[i] of object_id[i] by rotor axis[i] of station[i] at time_ps[i] (int64 each)."""

    time_ps: np.ndarray
    object_id: np.ndarray
    station: np.ndarray
    axis: np.ndarray
    sensor: np.ndarray


_CROSSING_FIELDS = ("time_ps", "object_id", "sensor", "axis", "angle_rad", "position", "lit", "station")
_CROSSING_ROWS = ("time", "object", "sensor", "axis", "angle", "position", "lit", "station")   # their columns
_TIME_FIELDS = tuple(f.name for f in dataclasses.fields(CrossingTimes))
_TIME_ROWS = tuple(_CROSSING_ROWS[_CROSSING_FIELDS.index(name)] for name in _TIME_FIELDS)    # their columns
_NO_CROSSINGS = CrossingTimes(*(np.empty(0, np.int64) for _ in _TIME_FIELDS))


class _Object:
    def __init__(self, object_id: int, oc, seed: int, n_stations: int = 1):
        self.object_id = object_id
        self.constellation = oc.constellation
        self.trajectory = trajectory.build(oc.trajectory, np.random.default_rng([seed, STREAM_TRAJECTORY, object_id]))
        self.body_centers = np.array([b.center_m for b in oc.body]).reshape(-1, 3)
        self.body_radii = np.array([b.radius_m for b in oc.body])
        # Per station slot; slot 0 keeps the one-station world's streams.
        self.laser_rng, self.sync_rng = [], []
        for slot in range(n_stations):
            extra = [slot] if slot else []
            self.laser_rng.append([np.random.default_rng([seed, STREAM_LASER, axis, object_id, *extra])
                                   for axis in (0, 1)])
            self.sync_rng.append(np.random.default_rng([seed, STREAM_BLINKER, object_id, *extra]))

    def sensors_at(self, t_s: np.ndarray):
        """Sensor positions and normals (M, S, 3) in the room frame at times t_s (M,)."""
        rot, p = self.trajectory.pose(t_s)
        pos = np.swapaxes(rot @ self.constellation.positions.T, 1, 2) + p[:, None, :]
        nrm = np.swapaxes(rot @ self.constellation.normals.T, 1, 2)
        return pos, nrm, rot, p

    def positions_at(self, t_s: np.ndarray) -> np.ndarray:
        """The positions of sensors_at alone, by the same products (the crossing solver's first guess)."""
        rot, p = self.trajectory.pose(t_s)
        return np.swapaxes(rot @ self.constellation.positions.T, 1, 2) + p[:, None, :]

    def positions_at_own_times(self, t_s: np.ndarray) -> np.ndarray:
        """The positions of sensors_at_own_times alone (the crossing solver needs no normals)."""
        shape = t_s.shape
        rot, p = self.trajectory.pose(t_s.ravel())
        rot, p = rot.reshape(shape + (3, 3)), p.reshape(shape + (3,))
        return (rot @ self.constellation.positions[:, :, None])[..., 0] + p

    def sensors_at_own_times(self, t_s: np.ndarray):
        """Sensor s at time t_s[..., s]: positions, normals (..., S, 3), poses (..., S, 3, 3), (..., S, 3)."""
        shape = t_s.shape
        rot, p = self.trajectory.pose(t_s.ravel())
        rot, p = rot.reshape(shape + (3, 3)), p.reshape(shape + (3,))
        pos = (rot @ self.constellation.positions[:, :, None])[..., 0] + p
        nrm = (rot @ self.constellation.normals[:, :, None])[..., 0]
        return pos, nrm, rot, p


@dataclass(frozen=True, slots=True)
class _RotorPairRows:
    """Both rotors' constants per row (R1's rows, then R2's), each laid out for a number of sensor
    columns: axis points in the station's frame (2 n, columns, 3), the room's (2 n, 1, 3), and the
    cosines of the fans' tilts (2 n, columns)."""

    center: Tiled
    center_room: np.ndarray
    cos_tilt: Tiled


def _per_row(values, n: int) -> np.ndarray:
    """(2 n, 1, ...): rotor k's value (values[k]) on each of its n rows, R1's rows then R2's."""
    return np.repeat(np.array(values, float), n, axis=0)[:, None]


class _Station:
    """One base station: its slot, config, pose and timeline; `aligned` when its chunks are station 0's."""

    def __init__(self, slot: int, config: BaseStationConfig, imperfections: ImperfectionsConfig, timeline,
                 aligned: bool):
        self.slot, self.config, self.imp, self.timeline, self.aligned = slot, config, imperfections, timeline, aligned
        self.identity = config.is_identity
        self.rotation, self.position = config.rotation, np.array(config.position_m)
        rotors = (config.azimuth_rotor, config.elevation_rotor)
        self.tilts = tuple(r.fan_tilt_rad for r in rotors)
        self._centers = [np.array(r.axis_offset_m, float) for r in rotors]
        self._rows: dict[int, _RotorPairRows] = {}

    def rotor_pair_rows(self, n: int) -> _RotorPairRows:
        """The per-row constants of both rotors' 2 n rows (R1's n, then R2's), made once per batch size."""
        rows = self._rows.get(n)
        if rows is None:
            rows = self._rows[n] = _RotorPairRows(
                Tiled(_per_row(self._centers, n), 1), _per_row([self.to_room(c) for c in self._centers], n),
                Tiled(_per_row([np.cos(t) for t in self.tilts], n), 1))   # each as a scalar cos, as one rotor alone
        return rows

    def to_station(self, v: np.ndarray, direction: bool = False) -> np.ndarray:
        """Room-frame points (or directions) (..., 3) in this station's frame: R^T (v - t)."""
        if self.identity:  # the one-station form: not even a rounding changes
            return v
        return (v if direction else v - self.position) @ self.rotation

    def to_room(self, v: np.ndarray) -> np.ndarray:
        """Station-frame points (..., 3) in the room frame: R v + t."""
        if self.identity:
            return v
        return v @ self.rotation.T + self.position


class _Pending:
    """Rows produced ahead of time (numpy columns, `fields` in order), handed out in (time, object,
    sensor) order, as columns or as objects (`make`: the columns as lists -> one object per row). The
    rows are sorted once per batch of new rows (a producer's chunk) and made into objects a block at a
    time when asked for as objects; a hand-out is then one search and a slice, the fixed cost of every
    step."""

    def __init__(self, fields: tuple, make):
        self.fields, self.make = fields, make
        self.columns: tuple | None = None   # sorted, as `fields`
        self.start = 0          # rows before this were handed out
        self.next_time = None   # the first row's time not yet handed out (a Python int), None: no rows
        # Rows [made_from, made_to) as objects, and every row's time as a list (for hand-outs as objects).
        self.made: list = []
        self.made_from = self.made_to = 0
        self.block = _FIRST_BLOCK   # objects made at once next: grows to _MADE_BLOCK as hand-outs go on
        self.times: list | None = None
        self.new: list[dict] = []

    def add(self, **columns) -> None:
        if len(columns["time"]):
            self.new.append(columns)

    def _sort_new(self) -> None:
        parts = [tuple(c[k] for k in self.fields) for c in self.new]
        if self.columns is not None and self.start < len(self.columns[0]):
            parts.insert(0, tuple(c[self.start:] for c in self.columns))
        columns = [np.concatenate(c) for c in zip(*parts)] if len(parts) > 1 else list(parts[0])
        order = np.lexsort((columns[2], columns[1], columns[0]))   # time, object, sensor
        self.columns, self.start, self.new = tuple(c[order] for c in columns), 0, []
        self.made, self.made_from, self.made_to, self.times = [], 0, 0, None
        self.next_time = int(self.columns[0][0])

    def pop_before(self, t: int) -> tuple | None:
        """The rows with time < t, sorted, as columns in `fields` order; None if there are none."""
        end = self._end_before(t)
        if end is None:
            return None
        start, self.start = self.start, end
        return tuple(c[start:end] for c in self.columns)

    def pop_objects_before(self, t: int) -> list:
        """The rows with time < t, sorted, as objects."""
        if self.new:
            self._sort_new()
        if self.times is None and self.columns is not None:
            self.times = self.columns[0].tolist()   # once per batch: a list search costs less than numpy's
        end = self._end_before(t)
        if end is None:
            return []
        start, self.start = self.start, end
        if end > self.made_to or start < self.made_from:
            # A block of objects at a time: per step, a few objects cost more in calls than in making;
            # made far ahead, they would sit through the garbage collector's passes.
            # The first blocks are small: a run's first step needs a few of a chunk's hundreds of rows.
            stop = min(max(end, start + self.block), len(self.times))
            self.block = min(2 * self.block, _MADE_BLOCK)
            self.made = self.make(*(c[start:stop].tolist() if c.ndim == 1 else list(c[start:stop])
                                    for c in self.columns))
            self.made_from, self.made_to = start, stop
        return self.made[start - self.made_from:end - self.made_from]

    def _end_before(self, t: int) -> int | None:
        """Where the rows with time >= t begin (moving on from `start`); None if no row is before t."""
        if self.new:
            self._sort_new()
        if self.next_time is None or self.next_time >= t:
            return None
        if self.times is None:
            time = self.columns[0]
            end = int(time.searchsorted(t))
            self.next_time = int(time[end]) if end < len(time) else None
        else:
            time = self.times
            end = bisect_left(time, t, self.start)
            self.next_time = time[end] if end < len(time) else None
        return end


# Objects made at once when handed out as objects (see _Pending.pop_objects_before).
_MADE_BLOCK = 512
_FIRST_BLOCK = 32
_EDGE_FIELDS = ("time", "object", "sensor", "rising")
# Each field's slot, set straight: a frozen dataclass's __init__ goes through object.__setattr__ per
# field, which costs twice the rest of making an Edge (Edge stays the frozen dataclass consumers know).
_EDGE_SETTERS = tuple(getattr(Edge, f.name).__set__ for f in dataclasses.fields(Edge))


def _make_edges(*columns: list) -> list[Edge]:
    edges = list(map(object.__new__, repeat(Edge, len(columns[0]))))
    for set_field, column in zip(_EDGE_SETTERS, columns):
        deque(map(set_field, edges, column), 0)   # consume: each call sets one edge's field
    return edges


# As for edges: each field's slot set straight, a column at a time (the same fields, in order).
_CROSSING_SETTERS = tuple(getattr(Crossing, name).__set__ for name in _CROSSING_FIELDS)


def _make_crossings(*columns: list) -> list[Crossing]:
    crossings = list(map(object.__new__, repeat(Crossing, len(columns[0]))))
    for set_field, column in zip(_CROSSING_SETTERS, columns):
        deque(map(set_field, crossings, column), 0)
    return crossings


def _by_column(mask_t: np.ndarray, *fields_t: np.ndarray) -> tuple:
    """The elements of each (columns, rows) field where mask_t holds, column by column (rows in order),
    and where each column's begin: (bounds as a list (columns + 1), field values...)."""
    bounds = [0]
    bounds += np.cumsum(np.count_nonzero(mask_t, axis=1)).tolist()
    return (bounds, *(f[mask_t] for f in fields_t))


@dataclass(frozen=True, slots=True)
class _LaserRows:
    """One rotor's laser light of a batch of chunks, (B K, columns) rows: each crossing's time offset
    (ps) from its chunk's origin, whether it was found and lit, its pulse (sigma ps, amplitude V,
    reflection, its delay ps and gain) and the sensors' positions then (station and room frame, m)."""

    t: np.ndarray
    ok: np.ndarray
    lit: np.ndarray
    refl: np.ndarray
    sigma: np.ndarray
    amp: np.ndarray
    delay: np.ndarray
    gain: np.ndarray
    pos: np.ndarray
    pos_room: np.ndarray

    def rows(self, which: slice) -> _LaserRows:
        """The same fields' rows `which`."""
        return _LaserRows(*(getattr(self, f.name)[which] for f in dataclasses.fields(self)))


class _Light:
    """Light reaching one sensor in one chunk: Gaussian laser pulses and rectangular sync floods."""

    __slots__ = ("gauss", "rect")

    def __init__(self):
        self.gauss, self.rect = [], []


class World:
    """The emulated world of 1..4 base stations and their tracked objects (see module docstring)."""

    def __init__(self, config: WorldConfig, seed: int, object_ids: Sequence[int] | None = None,
                 horizon_ps: int | None = None):
        """`object_ids`: each of config.objects' id (default 0, 1, ...). A world of a sub-list of a rig's
        objects with their ids in the full list gives those objects' edges and crossings exactly as the
        full world does (every random stream is the object's and sensor's own), so objects can be
        spread over processes. `horizon_ps`: how far the world will be advanced, if known (an unpaced
        run's end): the light up to it is then made in as few batches of chunks as the batch size allows;
        the edges and crossings are the same, and it may still be advanced further."""
        if horizon_ps is not None and horizon_ps < 0:
            raise ValueError(f"horizon_ps = {horizon_ps}: allowed None or a time >= 0 ps")
        self.config, self.seed = config, seed
        object_ids = _check_object_ids(object_ids, len(config.objects))
        self.env = simpy.Environment()
        self.stations = self._build_stations(config, seed)
        self.timeline = self.stations[0].timeline
        self.rotor_period_ps = round(1e12 / config.rotor_rate_hz)
        self.objects = [_Object(i, oc, seed, len(self.stations)) for i, oc in zip(object_ids, config.objects)]
        self._by_id = {obj.object_id: obj for obj in self.objects}
        self._slices, self._col_object, self._col_sensor = self._columns()
        self._orders: dict[int, np.ndarray] = {}
        fe = config.front_end
        self._gain = fe.transimpedance_ohm * fe.responsivity_a_w * fe.area_m2    # V per W/m^2
        self._v_hi, self._v_lo = fe.threshold_v + fe.hysteresis_v / 2, fe.threshold_v - fe.hysteresis_v / 2
        self._noise = frontend.noise_rms(fe.noise_v, fe.ambient_w_m2, fe.area_m2, fe.responsivity_a_w,
                                         fe.transimpedance_ohm, fe.bandwidth_hz)
        self._sigma_amp_ps = frontend.amplifier_sigma(fe.bandwidth_hz) * 1e12
        self._cos_fov = math.cos(fe.fov_half_angle_rad)
        self._occ_c = np.array([o.center_m for o in config.occluders]).reshape(-1, 3)
        self._occ_r = np.array([o.radius_m for o in config.occluders])
        self._light: dict[int, dict] = {}
        self._deposits: dict[int, int] = {}
        self._ready: dict[int, simpy.Event] = {}
        self._steps: dict[int, tuple] = {}       # front-end step c: (origin, R1's end offset, next origin)
        self._next_release = 0
        # Stations other than 0: chunks being deposited, chunks complete (not yet in a step), and how
        # far (the next chunk's origin) each has produced all its light.
        self._partial: list[dict] = [{} for _ in self.stations]
        self._complete: list[list] = [[] for _ in self.stations]
        self._produced: list[int] = [-(2 ** 62)] * len(self.stations)
        self._wakes: dict[tuple, int] = {}
        # A free-running station produces each chunk this long before its origin: the front-end step
        # that takes it (the first whose end is past that origin) may start two station-0 chunks before.
        # A step's earliest edge is at most GUARD_PS before its chunk's origin plus a pulse's width
        # (a merged pulse carried over from the step before: well under a revolution).
        self._ahead_ps = 2 * GUARD_PS + self.rotor_period_ps
        self._lead_ps = int((2 * REVS_PER_CHUNK + 2) * 1e12 / config.rotor_rate_hz * 1.05)
        # With a horizon: how many chunks the world makes before it, by their nominal timing (chunk k is
        # made _ahead_ps before its origin, _producer_schedule); this only groups the work into batches.
        first_ps = round(self.timeline.bs.first_sync_s * 1e12)
        self._horizon_chunks = (None if horizon_ps is None else
                                -(-(horizon_ps + self._ahead_ps - first_ps) // (REVS_PER_CHUNK * self.rotor_period_ps)))
        # Batches of chunks only when every station's chunks are station 0's (a free-running station's
        # producers interleave with station 0's chunk by chunk, and their crossings' hand-out order
        # with them). The rotors' crossings of a batch are added chunk by chunk, station by station,
        # rotor by rotor, as chunk-at-a-time producers would add them (ties keep that order).
        columns = max(len(self._col_object), 1)
        self._batch_max = (max(1, BATCH_SENSOR_REVS // (REVS_PER_CHUNK * columns))
                           if all(st.aligned for st in self.stations) else 1)
        for st in self.stations:
            st.timeline.keep = self._batch_max + 2
        self._crossing_parts: dict[int, list] = {}
        self._rows: dict[tuple, _LaserRows] = {}   # (slot, batch's first chunk, axis): the other rotor's
        self._edges = _Pending(_EDGE_FIELDS, _make_edges)
        self._crossings = _Pending(_CROSSING_ROWS, _make_crossings)
        self._taken: list[Crossing] = []
        self._until = 0
        self._next_wake = 0   # the earliest time a producer waits for (front ends follow producers)
        for st in self.stations:
            for axis in (0, 1):
                self.env.process(self._rotor(st, axis))
            self.env.process(self._blinker(st))
        self.env.process(self._front_ends())

    @staticmethod
    def _build_stations(config: WorldConfig, seed: int) -> list[_Station]:
        n = len(config.base_stations)
        locked = config.sharing is Sharing.TIME_DIVISION
        slots = n if locked else 1
        stations = []
        for slot, bs in enumerate(config.base_stations):
            imp = config.station_imperfections(slot)
            if slot == 0:
                timeline = Timeline(bs, imp, seed, REVS_PER_CHUNK, slot=0, slots=slots)
            elif locked:
                timeline = LockedTimeline(stations[0].timeline, bs, imp, seed, slot, slots)
            else:
                timeline = Timeline(bs, imp, seed, REVS_PER_CHUNK, stream=(slot,))
            stations.append(_Station(slot, bs, imp, timeline, slot == 0 or locked))
        return stations

    # ----------------------------------------------------------------------------------- public

    def advance(self, until_ps: int) -> list[Edge]:
        """Run up to until_ps; every edge with previous until <= time_ps < until_ps, sorted."""
        self._run_to(until_ps)
        return self._edges.pop_objects_before(self._until)

    def advance_columns(self, until_ps: int) -> EdgeColumns:
        """`advance` as numpy columns, without an Edge object per edge (for consumers that take arrays)."""
        self._run_to(until_ps)
        rows = self._edges.pop_before(self._until)
        if rows is None:
            return _NO_EDGES
        return EdgeColumns(*rows)

    def _run_to(self, until_ps: int) -> None:
        until_ps = int(until_ps)
        if until_ps < self._until:
            raise ValueError(f"advance(until_ps={until_ps}): time only moves forward (now {self._until})")
        if until_ps > self._next_wake:  # else no process is due before until_ps: skip SimPy's overhead
            self.env.run(until=until_ps)
        self._until = until_ps

    def pose_at(self, object_id: int, time_ps: int) -> tuple[np.ndarray, np.ndarray]:
        """Ground-truth pose of an object in the room frame: (R (3, 3) object->room, p (3,))."""
        rot, p = self._object(object_id).trajectory.pose(np.array([time_ps * 1e-12]))
        return np.array(rot[0]), np.array(p[0])

    def poses_at(self, object_id: int, times_ps) -> tuple[np.ndarray, np.ndarray]:
        """Ground-truth poses at many times in one vectorised call: (R (M, 3, 3), p (M, 3)), row i equal
        to the bit to pose_at(object_id, times_ps[i]) (the trajectories are elementwise in time)."""
        t = np.array([time_ps * 1e-12 for time_ps in times_ps], float)  # the same int -> s rounding as pose_at
        rot, p = self._object(object_id).trajectory.pose(t)
        return np.ascontiguousarray(rot), np.ascontiguousarray(p)

    def _object(self, object_id: int) -> _Object:
        try:
            return self._by_id[object_id]
        except KeyError:
            raise KeyError(f"object_id {object_id}: this world has objects {sorted(self._by_id)}") from None

    @property
    def crossings(self) -> list[Crossing]:
        """Ground truth of every fan crossing before the last `advance` that was not yet taken."""
        self._collect_crossings()
        return list(self._taken)

    def take_crossings(self) -> list[Crossing]:
        """The crossings so far (as `crossings`), forgetting them, so long runs stay small."""
        self._collect_crossings()
        taken, self._taken = self._taken, []
        return taken

    def take_crossing_times(self) -> CrossingTimes:
        """`take_crossings` as columns of their times and names only, without a Crossing object each (a
        run's scoring needs no more)."""
        rows = self._crossings.pop_before(self._until)
        columns = [] if rows is None else [rows[_CROSSING_ROWS.index(k)] for k in _TIME_ROWS]
        if self._taken:     # collected as objects by `crossings`, not yet taken: they come first
            taken, self._taken = self._taken, []
            earlier = [np.array([getattr(c, k) for c in taken], np.int64) for k in _TIME_FIELDS]
            columns = [np.concatenate(pair) for pair in zip(earlier, columns)] if columns else earlier
        if not columns:
            return _NO_CROSSINGS
        return CrossingTimes(*(c.astype(np.int64, copy=False) for c in columns))

    # ------------------------------------------------------------------------------- processes

    def _producer_schedule(self, st: _Station, who: tuple, c: int):
        """Chunk 0 at once; chunk c `_ahead_ps` before its origin, when its earliest edge is still
        ahead (a free-running station's: its origin minus the lead, so it is ready for its step).
        Producing no earlier than that keeps a short run from paying for light it never reaches."""
        if st.aligned:
            start = max(self.timeline.chunk(c).origin - self._ahead_ps, 0) if c >= 1 else 0
        else:
            start = st.timeline.chunk(c - 1).next_origin - self._lead_ps if c >= 1 else 0
        self._wakes[who] = start
        if start > self.env.now:
            self._next_wake = min(self._wakes.values())
            yield self.env.timeout(start - self.env.now)
        elif not st.aligned:
            # Its three producers take turns chunk by chunk (a fast station has many chunks due at
            # once), so none runs ahead of the chunks its timeline still holds.
            yield self.env.timeout(0)

    def _batch_size(self, c: int) -> int:
        """How many chunks from chunk c every producer makes at once, the same for all producers: with a
        horizon, every chunk the world will reach by it (by its nominal timing: this only groups the work,
        and a chunk made later comes in a batch of its own); without, chunks 0, 1-2, 3-6, ... (doubling, so
        a short run pays for little light it never reaches); at most the batch's limit either way."""
        if self._horizon_chunks is None:
            return min(self._batch_max, c + 1)
        return max(1, min(self._batch_max, self._horizon_chunks - c))

    def _batch(self, st: _Station, c: int) -> ChunkBatch:
        return ChunkBatch([st.timeline.chunk(c + j) for j in range(self._batch_size(c))])

    def _rotor(self, st: _Station, axis: int):
        c = 0
        while True:
            yield from self._producer_schedule(st, (st.slot, axis), c)
            batch = self._batch(st, c)
            for ch, light in zip(batch.chunks, self._laser_chunk(st, axis, batch)):
                self._deposit(st, ch, light)
            c += len(batch.chunks)

    def _blinker(self, st: _Station):
        c = 0
        while True:
            yield from self._producer_schedule(st, (st.slot, 2), c)
            batch = self._batch(st, c)
            for ch, light in zip(batch.chunks, self._sync_chunk(st, batch)):
                self._deposit(st, ch, light)
            c += len(batch.chunks)

    def _front_ends(self):
        """Every sensor's front end, step by step (station 0's chunks): each sensor's noise comes from
        its own stream in the order a front end of its own would draw it (its Gaussian pulses, then
        its floods, step after step), and the comparator edges of all sensors' pulses of every step
        released at once (a batch of chunks) are found in one batch; merging stays step by step."""
        keys = [(obj.object_id, s) for obj in self.objects for s in range(obj.constellation.size)]
        rngs = [np.random.default_rng([self.seed, STREAM_FRONT_END, o, s]) for o, s in keys]
        key_object = np.array([o for o, _ in keys], np.int64)
        key_sensor = np.array([s for _, s in keys], np.int64)
        pending = [(np.empty(0), np.empty(0))] * len(keys)
        origin = None
        c = 0
        while True:
            yield self._ready_event(c)
            steps = range(c, self._next_release)   # every step released so far (c and any after it)
            gauss, gauss_z, rect, rect_z = [], [], [], []
            taken = []   # per step: (origin, end, per sensor: its entries in gauss and in rect, [start, end))
            for step in steps:
                self._ready.pop(step, None)
                ch_origin, ch_end, _ = self._steps.pop(step)
                chunk_light = self._light.pop(step, {})
                spans = []
                for key, rng in zip(keys, rngs):
                    light = chunk_light.get(key)
                    g0, r0 = len(gauss), len(rect)
                    if light is not None:
                        # One draw is the entries' (3, n) draws one after the other (a row-major fill).
                        sizes = [3 * len(entry[0]) for entries in (light.gauss, light.rect) for entry in entries]
                        z, at = rng.standard_normal(sum(sizes)), 0
                        for entries, zs, n in ((light.gauss, gauss_z, 0), (light.rect, rect_z, len(light.gauss))):
                            for entry, size in zip(entries, sizes[n:]):
                                zs.append(z[at:at + size].reshape(3, -1))
                                at += size
                        gauss += light.gauss
                        rect += light.rect
                    spans.append((g0, len(gauss), r0, len(rect)))
                taken.append((ch_origin, ch_end, spans))
            g_rise, g_fall, g_at = self._seen_edges(frontend.gaussian_edges, gauss, gauss_z)
            r_rise, r_fall, r_at = self._seen_edges(frontend.rect_edges, rect, rect_z)
            for ch_origin, ch_end, spans in taken:
                shift = 0 if origin is None else origin - ch_origin
                origin = ch_origin
                horizon = ch_end - GUARD_PS
                rises, falls = [], []
                for k, (g0, g1, r0, r1) in enumerate(spans):
                    p_rise, p_fall = pending[k]
                    if shift:
                        p_rise, p_fall = p_rise + shift, p_fall + shift
                    rise, fall = frontend.merge(
                        np.concatenate([p_rise, g_rise[g_at[g0]:g_at[g1]], r_rise[r_at[r0]:r_at[r1]]]),
                        np.concatenate([p_fall, g_fall[g_at[g0]:g_at[g1]], r_fall[r_at[r0]:r_at[r1]]]))
                    final = fall < horizon
                    pending[k] = (rise[~final], fall[~final])
                    rises.append(rise[final]), falls.append(fall[final])
                self._add_edges(rises, falls, ch_origin, key_object, key_sensor)
            c = steps.stop

    def _seen_edges(self, edges_of, entries: list, zs: list):
        """Comparator edges (rise, fall) of every entry's pulses at once, only those seen, and where
        each entry's start in them (entry i's are [at[i], at[i + 1]))."""
        if not entries:
            return np.empty(0), np.empty(0), np.zeros(1, np.int64)
        columns = [np.concatenate(c) for c in zip(*entries)]
        rise, fall, seen = edges_of(*columns, self._v_hi, self._v_lo, self._noise, np.concatenate(zs, axis=1))
        # How many seen before each entry's start and after the last: a running count read at the bounds.
        seen_before = np.zeros(len(seen) + 1, np.int64)
        np.cumsum(seen, out=seen_before[1:])
        bounds = np.zeros(len(entries) + 1, np.int64)
        np.cumsum([len(e[0]) for e in entries], out=bounds[1:])
        return rise[seen], fall[seen], seen_before[bounds]

    def _add_edges(self, rises: list, falls: list, ch_origin: int, key_object, key_sensor) -> None:
        """The final edges of one step, every sensor's rises then its falls, sensor by sensor (the
        order the hand-out's stable sort keeps for ties)."""
        counts = np.array([len(r) for r in rises])
        if not counts.sum():
            return
        which = np.repeat(np.arange(len(rises)), counts)
        rise = np.rint(np.concatenate(rises)).astype(np.int64) + ch_origin
        fall = np.rint(np.concatenate(falls)).astype(np.int64) + ch_origin
        started = rise >= 0  # the world starts at 0: a pulse already under way then is not seen
        which, rise, fall = which[started], rise[started], fall[started]
        n = len(which)
        if not n:
            return
        order = np.argsort(np.concatenate([2 * which, 2 * which + 1]), kind="stable")
        sensor_of = np.concatenate([which, which])[order]
        self._edges.add(time=np.concatenate([rise, fall])[order], object=key_object[sensor_of],
                        sensor=key_sensor[sensor_of], rising=np.concatenate([np.ones(n, bool), np.zeros(n, bool)])[order])

    def _ready_event(self, c: int) -> simpy.Event:
        if c not in self._ready:
            self._ready[c] = self.env.event()
        return self._ready[c]

    @staticmethod
    def _add_light(chunk_light: dict, per_sensor: dict, shift: int = 0) -> None:
        for key, (gauss, rect) in per_sensor.items():
            light = chunk_light.setdefault(key, _Light())
            if shift:
                gauss = [(tc + shift, sigma, amp) for tc, sigma, amp in gauss]
                rect = [(t0 + shift, width, sigma, amp) for t0, width, sigma, amp in rect]
            light.gauss += gauss
            light.rect += rect

    def _deposit(self, st: _Station, ch, per_sensor: dict) -> None:
        """Add one producer's light for chunk ch of station st; a step is released to the front ends
        when station 0's three producers have given its chunk and every other station its light up to
        the step's end."""
        if st.slot == 0:
            c = ch.index
            self._add_light(self._light.setdefault(c, {}), per_sensor)
            self._deposits[c] = self._deposits.get(c, 0) + 1
            if self._deposits[c] == _SOURCES:
                self._steps[c] = (ch.origin, ch.zero[0][-1], ch.next_origin)
        else:
            entry = self._partial[st.slot].setdefault(ch.index, [ch.origin, {}, 0])
            self._add_light(entry[1], per_sensor)
            entry[2] += 1
            if entry[2] == _SOURCES:
                del self._partial[st.slot][ch.index]
                self._complete[st.slot].append((ch.origin, entry[1]))
                self._produced[st.slot] = ch.next_origin
        self._release()

    def _release(self) -> None:
        """Release every front-end step whose light is complete, in order."""
        while True:
            c = self._next_release
            if self._deposits.get(c, 0) < _SOURCES:
                return
            origin, _, end = self._steps[c]
            if any(self._produced[st.slot] < end for st in self.stations[1:]):
                return
            del self._deposits[c]
            chunk_light = self._light.setdefault(c, {})
            for st in self.stations[1:]:
                queue = self._complete[st.slot]
                while queue and queue[0][0] < end:
                    chunk_origin, per_sensor = queue.pop(0)
                    self._add_light(chunk_light, {k: (v.gauss, v.rect) for k, v in per_sensor.items()},
                                    chunk_origin - origin)
            if not chunk_light:
                del self._light[c]
            self._ready_event(c).succeed()   # the front end forgets it and the step when it takes them
            self._next_release = c + 1

    # ------------------------------------------------------------------------------ the physics

    def _blocked(self, obj: _Object, a: np.ndarray, b: np.ndarray, rot: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Segments sensor a -> emitter b (..., 3) hidden by a room occluder or the object's body
        (rot (..., 3, 3), p (..., 3): the object's pose for each segment, broadcastable)."""
        if not len(self._occ_r) and not len(obj.body_radii):
            return np.zeros(a.shape[:-1], bool)
        start = a + 1e-3 * (b - a) / np.linalg.norm(b - a, axis=-1, keepdims=True)  # off the sensor's own surface
        blocked = optics.segment_blocked(start, b, self._occ_c, self._occ_r)
        if len(obj.body_radii):
            centers = np.einsum("...ij,kj->...ki", rot, obj.body_centers) + p[..., None, :]
            blocked |= optics.segment_blocked(start, b, centers, obj.body_radii)
        return blocked

    def _columns(self) -> tuple:
        """The batched layout: every object's sensors side by side, object by object; per column its
        object id and sensor, per object its columns' slice."""
        sizes = [obj.constellation.size for obj in self.objects]
        ends = np.cumsum(sizes, dtype=np.int64)
        slices = [slice(int(e - n), int(e)) for e, n in zip(ends, sizes)]
        col_object = np.repeat(np.array([obj.object_id for obj in self.objects], np.int64), sizes)
        col_sensor = np.concatenate([np.arange(n, dtype=np.int64) for n in sizes]) if sizes else np.empty(0, np.int64)
        return slices, col_object, col_sensor

    def _object_major(self, K: int) -> np.ndarray:
        """Flat indices of a (K, columns) array object by object, each object's (K, S) block row by
        row: the order one object at a time would give its rows in."""
        if K not in self._orders:
            n = len(self._col_object)
            rows = np.arange(K, dtype=np.int64)[:, None] * n
            self._orders[K] = np.concatenate([(rows + np.arange(sl.start, sl.stop)).ravel() for sl in self._slices]
                                             ) if self._slices else np.empty(0, np.int64)
        return self._orders[K]

    def _to_station_each(self, st: _Station, parts: list, direction: bool = False) -> np.ndarray:
        """Room-frame arrays, one per object, in the station's frame side by side (axis 1): each object's
        own product keeps the bits of one object at a time (a matrix product's rounding may follow
        its shape)."""
        parts = parts if st.identity else [st.to_station(v, direction) for v in parts]
        return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)

    def _solve_crossings(self, st: _Station, batch: ChunkBatch) -> tuple:
        """Both rotors' angles (2 B K, columns: R1's rows, then R2's) where the fan plane meets each
        moving sensor, and whether they converged: the root of n(a) . q(t(a)) = 0 (q in station st's
        frame, relative to the rotor's axis point). Both rotors' rows side by side: every object
        iterates in each chunk, for each rotor, until its own sensors there have converged, as it
        would alone, one rotor and one chunk at a time: a group (rotor, chunk, object) that has
        converged keeps its angles while the others go on."""
        K, B = batch.K, len(batch.chunks)
        n = B * K
        groups = 2 * B    # (rotor, chunk): K consecutive rows each
        both = batch.both_rotors()
        center, tilts = st.rotor_pair_rows(n).center, st.tilts    # (2 n, columns, 3)
        origin_rows = batch.both_origins()                        # (2 n, columns)

        def plane_angle(pos):
            return optics.plane_angles((pos - center(pos.shape[1])).reshape(2, n, -1, 3), tilts).reshape(2 * n, -1)

        t_mid = both.zero[0][:-1] + both.period[0] / 2
        t_mid_s = (origin_rows(1)[:, 0] + t_mid) * 1e-12
        angle = plane_angle(self._to_station_each(st, [obj.positions_at(t_mid_s) for obj in self.objects]))
        ok = np.ones(angle.shape, bool)
        # Fixed-point iteration a <- angle(q(t(a))); it contracts by r = (sensor's angular speed seen
        # from the rotor) / (rotor's), and Aitken's extrapolation a + step / (1 - r), with r measured
        # from two successive steps, takes it to machine precision in three or four rounds. A still
        # sensor's plane angle does not depend on when: its objects do not iterate.
        active = [k for k, obj in enumerate(self.objects) if not obj.trajectory.is_static]
        if active:
            self._iterate_crossings(st, batch.rotor_rows(), origin_rows, plane_angle, groups, K, active, angle, ok)
        return angle, ok

    def _iterate_crossings(self, st: _Station, rotor_rows, origin_rows, plane_angle, groups: int, K: int,
                           active: list, angle: np.ndarray, ok: np.ndarray) -> None:
        """_solve_crossings' fixed-point rounds for the moving objects `active`, in place on angle, ok."""
        cols = np.concatenate([np.arange(self._slices[k].start, self._slices[k].stop) for k in active])
        iterated = cols
        a = angle[:, cols]
        widths = [self._slices[k].stop - self._slices[k].start for k in active]
        starts = np.cumsum([0] + widths[:-1])   # each active object's first column in a
        previous = step = None
        frozen = None   # (rotor and chunk, object) groups that have converged; None: none yet
        for _ in range(60):
            t_s = (origin_rows(a.shape[1]) + rotor_rows.time_of_angle(a)) * 1e-12
            parts = np.split(t_s, starts[1:], axis=1) if len(active) > 1 else [t_s]
            new = plane_angle(self._to_station_each(
                st, [self.objects[k].positions_at_own_times(ts) for k, ts in zip(active, parts)]))
            new_step = np.mod(new - a + np.pi, 2 * np.pi) - np.pi
            if previous is None:   # no step before: the ratio is 0, and a + step / (1 - 0) is a + step
                new_a = a + new_step
            else:
                ratio = np.divide(new_step, previous, out=np.zeros_like(new_step), where=np.abs(previous) > 1e-11)
                ratio = np.where(np.abs(ratio) < 0.5, ratio, 0.0)
                new_a = a + new_step / (1 - ratio)
            if frozen is not None:   # converged groups stay as they were when they converged
                keep = np.repeat(np.repeat(frozen, widths, axis=1), K, axis=0)
                a, previous, step = np.where(keep, a, new_a), np.where(keep, previous, new_step), np.where(keep, step, new_step)
            else:
                a, previous, step = new_a, new_step, new_step
            small = (np.abs(step) < 1e-12).reshape(groups, K, -1).all(axis=1)   # 1e-12 rad of rotor turn is 0.01 ps at 15 Hz
            frozen = np.logical_and.reduceat(small, starts, axis=1)   # per object: all its columns
            if not frozen.any():
                frozen = None
                continue
            done = frozen.all(axis=0)
            if done.any():   # those objects have converged in every group: their angles are final, all ok
                done_cols = np.repeat(done, widths)
                angle[:, cols[done_cols]] = a[:, done_cols]
                if done.all():
                    break
                keep_cols = ~done_cols
                cols, a, previous, step = cols[keep_cols], a[:, keep_cols], previous[:, keep_cols], step[:, keep_cols]
                frozen = frozen[:, ~done]
                active = [k for k, d in zip(active, done.tolist()) if not d]
                widths = [w for w, d in zip(widths, done.tolist()) if not d]
                starts = np.cumsum([0] + widths[:-1])
        else:
            angle[:, cols] = a
            ok[:, cols] = np.abs(step) < 1e-9
        found = angle[:, iterated]   # a still sensor's angle is plane_angle's, in [0, 2 pi] as it is
        ok[:, iterated] &= (found >= 0) & (found < 2 * np.pi)

    def _laser_rows(self, st: _Station, batch: ChunkBatch) -> list[_LaserRows]:
        """Both rotors' laser light of a batch, rotor by rotor. Both rotors' rows side by side (R1's,
        then R2's): elementwise maths
        gives each element the bits it has alone, products and the pose per object, random draws per
        object, rotor and chunk in the order of one chunk at a time."""
        laser, imp, K, B = self.config.laser, st.imp, batch.K, len(batch.chunks)
        n = B * K
        pair = st.rotor_pair_rows(n)
        angle, ok = self._solve_crossings(st, batch)
        t, rate = batch.rotor_rows().time_and_rate(angle)                  # (2 n, columns) ps offsets, rad/ps
        for half in (slice(0, n), slice(n, 2 * n)):   # time division: the laser is dark outside the station's turns
            ok[half] &= batch.lasers_on(t[half])
        columns = t.shape[1]
        t_s = (batch.both_origins()(columns) + t) * 1e-12
        each = [obj.sensors_at_own_times(t_s[:, sl]) for obj, sl in zip(self.objects, self._slices)]
        pos_room = np.concatenate([e[0] for e in each], axis=1) if len(each) > 1 else each[0][0]
        pos = self._to_station_each(st, [e[0] for e in each])
        nrm = self._to_station_each(st, [e[1] for e in each], direction=True)
        q = pos - pair.center(columns)
        r = np.linalg.norm(q, axis=-1)
        cos_inc = -np.sum(nrm * q, -1) / r
        along = optics.along_rays(angle.reshape(2, n, -1), q.reshape(2, n, -1, 3)).reshape(2 * n, -1)
        in_fan = optics.fan_elevation_of(along, q) <= laser.fan_half_angle_rad
        # drop, reflection, its delay, its gain: fixed draws, from each object's own stream, chunk by
        # chunk (one draw of the batch's chunks is each chunk's draw after the other: a row-major fill)
        u = [np.concatenate([obj.laser_rng[st.slot][axis].random((B, 4, K, obj.constellation.size))
                             .swapaxes(0, 1).reshape(4, n, -1) for axis in (0, 1)], axis=1)
             for obj in self.objects]
        u = u[0] if len(u) == 1 else np.concatenate(u, axis=2)
        blocked = [self._blocked(obj, e[0], np.broadcast_to(pair.center_room, e[0].shape), e[2], e[3])
                   for obj, e in zip(self.objects, each)]
        blocked = blocked[0] if len(blocked) == 1 else np.concatenate(blocked, axis=1)
        lit = ok & in_fan & (cos_inc >= self._cos_fov) & ~blocked & (u[0] >= imp.drop_probability)
        # How fast the fan's plane passes the (moving) sensor: ds/dt = -cos(tilt) (u . q) da/dt + n . v.
        speed = pair.cos_tilt(columns) * along * rate                              # m/ps
        moving = [k for k, obj in enumerate(self.objects) if not obj.trajectory.is_static]
        if moving:
            h = 1e-6  # a forward difference is plenty: n . v changes the width by < 1 %
            fan_normal = optics.normals(angle.reshape(2, n, -1), st.tilts).reshape(2 * n, -1, 3)
            for k in moving:
                sl, obj = self._slices[k], self.objects[k]
                p_plus = obj.positions_at_own_times(t_s[:, sl] + h)
                vel = st.to_station(p_plus - each[k][0], direction=True) / h * 1e-12             # m/ps
                speed[:, sl] = speed[:, sl] - np.sum(fan_normal[:, sl] * vel, -1)
        w = optics.beam_radius(r, laser.waist_radius_m, laser.waist_distance_m, laser.divergence_rad)
        sigma_light = w / (2 * np.maximum(np.abs(speed), 1e-30))                               # ps
        sigma = np.hypot(sigma_light, self._sigma_amp_ps)
        amp = (self._gain * optics.peak_irradiance(r, laser.power_w, laser.fan_half_angle_rad, w)
               * np.maximum(cos_inc, 0) * sigma_light / sigma)
        refl = lit & (u[1] < imp.reflection_probability)
        lo, hi = imp.reflection_delay_s
        delay = (lo + (hi - lo) * u[2]) * 1e12
        glo, ghi = imp.reflection_gain
        gain = glo + (ghi - glo) * u[3]
        both_rows = _LaserRows(t, ok, lit, refl, sigma, amp, delay, gain, pos, pos_room)
        return [both_rows.rows(slice(0, n)), both_rows.rows(slice(n, 2 * n))]

    def _laser_chunk(self, st: _Station, axis: int, batch: ChunkBatch) -> list[dict]:
        """Every object's laser light of rotor `axis` for each chunk of a batch (per chunk: sensor ->
        light), and their crossings. Both rotors of a station make the same batch at the same time:
        the first of them makes both rotors' rows and leaves the other's for it."""
        if not self.objects:
            return [{} for _ in batch.chunks]
        key = (st.slot, batch.chunks[0].index, axis)
        mine = self._rows.pop(key, None)
        if mine is None:
            both = self._laser_rows(st, batch)
            self._rows[(st.slot, batch.chunks[0].index, 1 - axis)] = both[1 - axis]
            mine = both[axis]
        K = batch.K
        t, ok, lit, refl, sigma, amp, delay, gain = (mine.t, mine.ok, mine.lit, mine.refl, mine.sigma, mine.amp,
                                                     mine.delay, mine.gain)
        n_cols = len(self._col_object)
        order = self._object_major(K)
        keys = list(zip(self._col_object.tolist(), self._col_sensor.tolist()))
        pos = mine.pos.reshape(-1, 3)
        pos_room = mine.pos_room.reshape(-1, 3)
        out = []
        for j, ch in enumerate(batch.chunks):
            rows = slice(j * K, (j + 1) * K)
            t_j, lit_j = t[rows], lit[rows]
            idx = order[ok[rows].ravel()[order]]
            col = idx % n_cols
            at = idx + j * K * n_cols    # the same rows of the whole batch's flat arrays
            self._add_crossings((j, st.slot, axis), batch.chunks[0].index,
                                time=ch.origin + np.rint(t_j.ravel()[idx]).astype(np.int64),
                                object=self._col_object[col], sensor=self._col_sensor[col], axis=np.full(len(idx), axis),
                                angle=self._true_angle(pos[at], axis), position=pos_room[at],
                                lit=lit_j.ravel()[idx], station=np.full(len(idx), st.config.station_id))
            # Each sensor's pulses (its column's lit rows, in row order) as slices of one array per field.
            lit_t, refl_t = lit_j.T, refl[rows].T
            pulses = _by_column(lit_t, t_j.T, sigma[rows].T, amp[rows].T)
            echoes = (_by_column(refl_t, t_j.T, delay[rows].T, sigma[rows].T, amp[rows].T, gain[rows].T)
                      if refl_t.any() else None)
            light = {}
            for c, key in enumerate(keys):
                a, b = pulses[0][c], pulses[0][c + 1]
                gauss = [(pulses[1][a:b], pulses[2][a:b], pulses[3][a:b])]
                if echoes is not None and echoes[0][c + 1] > echoes[0][c]:
                    a, b = echoes[0][c], echoes[0][c + 1]
                    tc, dl, sg, am, gn = (f[a:b] for f in echoes[1:])
                    gauss.append((tc + dl, sg, am * gn))
                light[key] = (gauss, [])
            out.append(light)
        return out

    def _add_crossings(self, key: tuple, batch_index: int, **columns) -> None:
        """One rotor's crossings of one chunk of the batch from chunk batch_index (key: chunk in the
        batch, station slot, axis); once every rotor of every station has given its own, they go to the
        hand-out in key order, the order of producers one chunk at a time (ties in the hand-out's
        sort keep it)."""
        if self._batch_max == 1:
            self._crossings.add(**columns)
            return
        parts = self._crossing_parts.setdefault(batch_index, [])
        parts.append((key, columns))
        if len(parts) == 2 * len(self.stations) * self._batch_size(batch_index):
            del self._crossing_parts[batch_index]
            for _, part in sorted(parts, key=lambda p: p[0]):
                self._crossings.add(**part)

    @staticmethod
    def _true_angle(pos: np.ndarray, axis: int) -> np.ndarray:
        return np.arctan2(pos[..., 1], pos[..., 0]) if axis == 0 else np.arctan2(pos[..., 1], pos[..., 2])

    def _sync_chunk(self, st: _Station, batch: ChunkBatch) -> list[dict]:
        """Every object's sync floods for each chunk of a batch (per chunk: sensor -> light), the
        chunks' pulses row after row (each chunk's offsets from its own origin)."""
        bl, imp = self.config.blinker, st.imp
        spacing = sync.STATION_SPACING_S[st.config.station_id] * 1e12
        led = np.array(bl.position_m)
        led_room = st.to_room(led)
        m_exp = -math.log(2) / math.log(math.cos(bl.half_angle_rad))   # cos^m pattern, half at half_angle
        sigma = math.hypot(bl.rise_time_s * 1e12 / frontend.RISE_10_90_PER_SIGMA, self._sigma_amp_ps)
        # Per chunk, both axes' pairs: starts and widths of P1 and P2, in time order per axis.
        chunk_starts, chunk_widths, chunk_t_s = [], [], []
        for ch in batch.chunks:
            starts, widths = [], []
            for axis in (0, 1):
                t0 = ch.sync[axis]
                w2 = np.where(ch.bit[axis] == 1, sync.P2_WIDTH_S[1], sync.P2_WIDTH_S[0]) * 1e12
                if ch.active is not None:  # time division: the blinker flashes in the station's turns only
                    t0, w2 = t0[ch.active[:-1]], w2[ch.active[:-1]]
                starts += [t0, t0 + spacing]
                widths += [np.full(len(t0), sync.P1_WIDTH_S[axis] * 1e12), w2]
            starts, widths = np.concatenate(starts), np.concatenate(widths)
            mid = starts + widths / 2
            chunk_starts.append(starts), chunk_widths.append(widths), chunk_t_s.append((ch.origin + mid) * 1e-12)
        if not self.objects:
            return [{} for _ in batch.chunks]
        # Every object's sensors side by side (M, columns), the chunks' pulses row after row; poses,
        # frames and draws per object.
        t_s = chunk_t_s[0] if len(batch.chunks) == 1 else np.concatenate(chunk_t_s)
        each = [obj.sensors_at(t_s) for obj in self.objects]     # (M, S, 3) each
        pos = self._to_station_each(st, [e[0] for e in each])
        nrm = self._to_station_each(st, [e[1] for e in each], direction=True)
        d = pos - led
        r = np.linalg.norm(d, axis=-1)
        cos_led = d[..., 1] / r
        pattern = np.where(cos_led > 0, np.maximum(cos_led, 0) ** m_exp, 0.0)
        cos_inc = -np.sum(nrm * d, -1) / r
        blocked = [self._blocked(obj, e[0], np.broadcast_to(led_room, e[0].shape), e[2][:, None], e[3][:, None])
                   for obj, e in zip(self.objects, each)]
        # One draw of the batch's rows is each chunk's draw after the other (a row-major fill).
        u = [obj.sync_rng[st.slot].random(e[0].shape[:-1]) for obj, e in zip(self.objects, each)]
        blocked, u = (blocked[0], u[0]) if len(u) == 1 else (np.concatenate(blocked, 1), np.concatenate(u, 1))
        lit = (cos_inc >= self._cos_fov) & ~blocked & (u >= imp.sync_drop_probability) & (pattern > 0)
        amp = self._gain * bl.radiant_intensity_w_sr * pattern / r ** 2 * np.maximum(cos_inc, 0)
        keys = list(zip(self._col_object.tolist(), self._col_sensor.tolist()))
        out, row = [], 0
        for starts, widths in zip(chunk_starts, chunk_widths):
            rows = slice(row, row + len(starts))
            row += len(starts)
            lit_t = lit[rows].T
            shape = lit_t.shape
            at, t0, width, amp_lit = _by_column(lit_t, np.broadcast_to(starts, shape), np.broadcast_to(widths, shape),
                                                amp[rows].T)
            sigmas = np.full(len(t0), sigma)
            light = {}
            for c, key in enumerate(keys):
                a, b = at[c], at[c + 1]
                light[key] = ([], [(t0[a:b], width[a:b], sigmas[a:b], amp_lit[a:b])])
            out.append(light)
        return out

    def _collect_crossings(self) -> None:
        self._taken += self._crossings.pop_objects_before(self._until)
