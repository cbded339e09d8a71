"""A base station's rotor timeline: when each rotor passes its zero and how it turns in between.

Rotor k's revolution n starts at its zero z_k[n] and lasts T_k[n]; in between, the rotor is at angle
a at time  t(a) = z + T / (2 pi) * (a + e(a)),  e(a) = sum_h A_h sin(h a) + B_h (cos(h a) - 1),
h = 1..4, so e = 0 at both zeros (the index marks the true zero) and e is the rotor's angle error
(wobble for h = 1, speed jitter above). R1's period carries the speed loop's residual and the slow
drift; R2 is phase-locked to R1 + pi with its own residual. Times are picoseconds: each chunk of
revolutions has an integer origin and float offsets from it, so nothing loses precision over hours.

Several stations: a free-running one has a `Timeline` of its own; under time division a locked one
(`LockedTimeline`) takes station 0's zeros plus its own phase-lock residual, and every station is
active (syncs and lasers on) only in the revolutions r of station 0 with r mod N == its slot.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from protocol import broadcast

from .config import BaseStationConfig, ImperfectionsConfig
from .rows import Tiled

HARMONICS = 4
STREAM_BASE = 11


@dataclass(frozen=True)
class Chunk:
    """Revolutions [first, first + K) of both rotors and their syncs, as offsets from `origin` (ps)."""

    index: int
    first: int
    origin: int                 # integer ps
    zero: tuple                 # per rotor: (K + 1,) zero-passing offsets (the last opens the next chunk)
    period: tuple               # per rotor: (K,) revolution lengths, ps
    coef: tuple                 # per rotor: (K, HARMONICS, 2) angle-error coefficients (A, B), rad
    sync: tuple                 # per axis: (K,) sync emission offsets (P1's 50 % rise)
    bit: tuple                  # per axis: (K,) broadcast data bit of that sync
    next_origin: int = 0        # the next chunk's origin (its first R1 zero, integer ps)
    active: np.ndarray | None = None  # (K + 1,) R1 revolutions with syncs and lasers on; None: all

    def lasers_on(self, t: np.ndarray) -> np.ndarray | bool:
        """Whether the station's lasers are on at offsets t (ps): within one of its active R1 revolutions."""
        if self.active is None:
            return True
        rev = np.searchsorted(self.zero[0], t, side="right") - 1
        return self.active[np.clip(rev, 0, len(self.active) - 1)] & (rev >= 0)

    def time_of_angle(self, rotor: int, angle: np.ndarray) -> np.ndarray:
        """Offsets (ps) at which rotor `rotor` is at `angle` (K, ...) in each revolution of the chunk."""
        z, period, coef = self.zero[rotor][:-1], self.period[rotor], self.coef[rotor]
        shape = (len(period),) + (1,) * (angle.ndim - 1)
        return z.reshape(shape) + period.reshape(shape) / (2 * np.pi) * (angle + angle_error(coef, angle))

    def angle_rate(self, rotor: int, angle: np.ndarray) -> np.ndarray:
        """d angle / dt (rad/ps) at `angle` (K, ...)."""
        period, coef = self.period[rotor], self.coef[rotor]
        shape = (len(period),) + (1,) * (angle.ndim - 1)
        return 2 * np.pi / (period.reshape(shape) * (1 + angle_error_slope(coef, angle)))


class ChunkBatch:
    """Consecutive chunks of one station side by side, row after row (each chunk's K revolutions), so
    that one numpy call covers them all. Each row keeps its own chunk's origin and offsets, so every
    element has the bits it has in its chunk alone; what is not elementwise (the laser's on-times, a
    search in one chunk's zeros) stays per chunk."""

    def __init__(self, chunks: list):
        """`chunks`: one station's consecutive chunks, each of the same K revolutions."""
        self.chunks = chunks
        self.K = len(chunks[0].period[0])
        self._both = None
        self._rows = None
        self._origins = None
        first = chunks[0]
        if len(chunks) == 1:
            self.origin_rows = np.full(self.K, float(first.origin))
            self.stacked = first
            return
        self.origin_rows = np.repeat(np.array([float(ch.origin) for ch in chunks]), self.K)
        # Each rotor's zero offsets of the chunks' revolutions, plus a last entry that time_of_angle
        # and angle_rate never read: the stacked arrays serve Chunk's own formulas.
        zero = tuple(np.concatenate([ch.zero[r][:-1] for ch in chunks] + [chunks[-1].zero[r][-1:]]) for r in (0, 1))
        period = tuple(np.concatenate([ch.period[r] for ch in chunks]) for r in (0, 1))
        coef = tuple(np.concatenate([ch.coef[r] for ch in chunks]) for r in (0, 1))
        self.stacked = Chunk(first.index, first.first, 0, zero, period, coef, first.sync, first.bit)

    def both_rotors(self) -> Chunk:
        """A chunk whose rotor 0 is R1's rows then R2's (2 B K revolutions): its time_of_angle(0, a) and
        angle_rate(0, a) give each row its own rotor's values, so both rotors' work is one numpy call."""
        if self._both is None:
            s = self.stacked
            zero = np.concatenate([s.zero[0][:-1], s.zero[1]])
            self._both = Chunk(s.index, s.first, 0, (zero,), (np.concatenate(s.period),), (np.concatenate(s.coef),),
                               s.sync, s.bit)
        return self._both

    def both_origins(self) -> Tiled:
        """Each row's chunk origin (ps) for both_rotors' rows (R1's, then R2's), laid out for columns."""
        if self._origins is None:
            self._origins = Tiled(np.concatenate([self.origin_rows, self.origin_rows])[:, None], 1)
        return self._origins

    def rotor_rows(self) -> RotorRows:
        """both_rotors' rotor 0 as RotorRows: its per-row constants made once for the batch's rounds."""
        if self._rows is None:
            self._rows = RotorRows(self.both_rotors())
        return self._rows

    def time_of_angle(self, rotor: int, angle: np.ndarray) -> np.ndarray:
        """Chunk.time_of_angle of every row (its own chunk's offsets, ps): angle (B K, ...)."""
        return self.stacked.time_of_angle(rotor, angle)

    def angle_rate(self, rotor: int, angle: np.ndarray) -> np.ndarray:
        """Chunk.angle_rate of every row (rad/ps)."""
        return self.stacked.angle_rate(rotor, angle)

    def start_offsets(self, rotor: int) -> np.ndarray:
        """(B K,) each revolution's zero offset from its own chunk's origin (ps)."""
        return self.stacked.zero[rotor][:-1]

    def lasers_on(self, t: np.ndarray) -> np.ndarray | bool:
        """Chunk.lasers_on of each chunk's rows of t (B K, ...)."""
        if len(self.chunks) == 1 or self.chunks[0].active is None:
            return self.chunks[0].lasers_on(t)
        K = self.K
        return np.concatenate([ch.lasers_on(t[j * K:(j + 1) * K]) for j, ch in enumerate(self.chunks)])


class RotorRows:
    """Chunk.time_of_angle and Chunk.angle_rate of one chunk's rotor 0 for angles (rows, columns), one
    row per revolution: each row's constants are laid out once at full size, (rows, columns) and
    (rows, columns, HARMONICS), so that every product is between arrays of one shape (numpy's loops
    over a broadcast row of 3 or 4 cost several times the arithmetic); a crossing solver asks for
    several rounds, with ever fewer columns (a slice of the full layout). time_and_rate shares the
    harmonics' sines and cosines. The same elementwise operations on the same values in the same
    order, and the same sums over the harmonics (shape (rows, columns, HARMONICS), contiguous), as
    Chunk's: the same bits."""

    def __init__(self, chunk: Chunk):
        """`chunk`'s rotor 0 (a ChunkBatch's both_rotors(): R1's rows, then R2's)."""
        period, coef = chunk.period[0], chunk.coef[0]
        rows = len(period)
        zero, period = chunk.zero[0][:-1].reshape(rows, 1), period.reshape(rows, 1)
        scale = period / (2 * np.pi)      # as Chunk's period / (2 pi) * (...), evaluated left to right
        h = np.arange(1, HARMONICS + 1, dtype=float)   # exact: Chunk's integers, as its products cast them
        self._tiled = tuple(Tiled(v, 1) for v in (
            zero, scale, period, coef[..., 0].reshape(rows, 1, HARMONICS), coef[..., 1].reshape(rows, 1, HARMONICS),
            h.reshape(1, 1, HARMONICS).repeat(rows, axis=0)))

    def _constants(self, columns: int) -> tuple:
        """(zero, scale, period) (rows, columns) and (a, b, h) (rows, columns, HARMONICS)."""
        return tuple(v(columns) for v in self._tiled)

    def _harmonics(self, angle: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ha = angle[..., None] * h
        return np.sin(ha), np.cos(ha)

    @staticmethod
    def _offsets(angle, sin, cos, zero, scale, a, b) -> np.ndarray:
        error = a * sin
        error += b * (cos - 1)
        return zero + scale * (angle + np.sum(error, -1))

    @staticmethod
    def _rates(sin, cos, period, a, b, h) -> np.ndarray:
        slope = a * cos
        slope -= b * sin
        slope *= h
        return 2 * np.pi / (period * (1 + np.sum(slope, -1)))

    def time_of_angle(self, angle: np.ndarray) -> np.ndarray:
        """Offsets (ps) at which each row's revolution is at `angle` (rows, columns)."""
        zero, scale, _, a, b, h = self._constants(angle.shape[1])
        return self._offsets(angle, *self._harmonics(angle, h), zero, scale, a, b)

    def time_and_rate(self, angle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """time_of_angle and d angle / dt (rad/ps) at `angle` (rows, columns)."""
        zero, scale, period, a, b, h = self._constants(angle.shape[1])
        sin, cos = self._harmonics(angle, h)
        return self._offsets(angle, sin, cos, zero, scale, a, b), self._rates(sin, cos, period, a, b, h)


def _harmonic_terms(coef, angle):
    h = np.arange(1, HARMONICS + 1)
    shape = (coef.shape[0],) + (1,) * (angle.ndim - 1) + (HARMONICS,)
    return h, coef[..., 0].reshape(shape), coef[..., 1].reshape(shape), angle[..., None] * h


def angle_error(coef: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """e(a) for each revolution's coefficients (K, H, 2) at angles (K, ...)."""
    _, a, b, ha = _harmonic_terms(coef, angle)
    return np.sum(a * np.sin(ha) + b * (np.cos(ha) - 1), -1)


def angle_error_slope(coef: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """de/da."""
    h, a, b, ha = _harmonic_terms(coef, angle)
    return np.sum(h * (a * np.cos(ha) - b * np.sin(ha)), -1)


def _station_bits(bs: BaseStationConfig) -> np.ndarray:
    return np.array(broadcast.frame_bits(broadcast.encode_payload(
        bs.station_id, bs.rotor_rate_hz, bs.azimuth_rotor.axis_offset_m, bs.elevation_rotor.axis_offset_m,
        bs.azimuth_rotor.fan_tilt_rad, bs.elevation_rotor.fan_tilt_rad)))


def _rotor_coefficients(imp: ImperfectionsConfig, g: np.ndarray, wobble_phase: float) -> np.ndarray:
    """(K, HARMONICS, 2) angle-error coefficients of one rotor from its (K, 2 HARMONICS) normals."""
    scale = np.array([imp.wobble_jitter_rad] + [imp.speed_jitter_rad * 2 / h for h in range(2, HARMONICS + 1)])
    cf = g.reshape(len(g), HARMONICS, 2) * scale[None, :, None]
    cf[:, 0, 0] += imp.wobble_rad * math.cos(wobble_phase)
    cf[:, 0, 1] += imp.wobble_rad * math.sin(wobble_phase)
    return cf


class _Slots:
    """Time division: which revolutions a station is active in, and which broadcast bit each carries."""

    def __init__(self, bits: np.ndarray, slot: int, slots: int):
        self.bits, self.slot, self.slots = bits, slot, slots

    def bits_and_active(self, first: int, K: int):
        """Per axis (K,) broadcast bits, and the (K + 1,) active mask (None: always on)."""
        r = np.arange(first, first + K)
        # The station's m-th active revolution carries bits 2m and 2m + 1: its record stays whole.
        m = (r - self.slot) // self.slots
        bits = (self.bits[(2 * m) % len(self.bits)], self.bits[(2 * m + 1) % len(self.bits)])
        if self.slots == 1:
            return bits, None
        return bits, np.arange(first, first + K + 1) % self.slots == self.slot


class Timeline:
    """Generates chunks of revolutions in order, deterministic for a seed; keeps the last few."""

    def __init__(self, station: BaseStationConfig, imperfections: ImperfectionsConfig, seed: int,
                 revs_per_chunk: int, stream: tuple = (), slot: int = 0, slots: int = 1):
        """One station's own timeline; `stream` tells a second station's random draws from the first's,
        `slot` of `slots` its turn under time division (1 slot: always on)."""
        self.imp, self.bs = imperfections, station
        self.K = revs_per_chunk
        self.T0 = 1e12 / self.bs.rotor_rate_hz
        self.rng = np.random.default_rng([seed, STREAM_BASE, *stream])
        self.wobble_phase = self.rng.uniform(0, 2 * np.pi, 2)  # where each rotor's imbalance sits
        self.bits = _station_bits(station)
        self.slots = _Slots(self.bits, slot, slots)
        self._drift = self._speed = 0.0
        self._z_int, self._z_frac = round(self.bs.first_sync_s * 1e12), 0.0
        self._raw: dict[int, dict] = {}
        self._chunks: dict[int, Chunk] = {}
        self._next_raw = 0
        self.keep = 2   # chunks kept before the newest (the world raises it for batches of chunks)

    def _draw_raw(self, c: int) -> dict:
        """Per-revolution random state for chunk c (drawn strictly in chunk order)."""
        while self._next_raw <= c:
            imp, K, T0 = self.imp, self.K, self.T0
            g = self.rng.standard_normal((K, 5 + 4 * HARMONICS))
            decay = math.exp(-T0 * 1e-12 / imp.drift_time_constant_s)
            rho = imp.speed_residual_correlation
            # The recurrences in Python floats (the same double operations, in the same order, as on
            # numpy scalars, at a fraction of the cost per revolution); their inputs (gain x normal)
            # and the periods from them are elementwise, so numpy's arrays give each the same bits.
            drift_gain = imp.drift_ppm * 1e-6 * math.sqrt(1 - decay ** 2)
            speed_gain = imp.speed_residual_ppm * 1e-6 * math.sqrt(1 - rho ** 2)
            drifts, speeds, z_int, z_frac = [], [], [], []
            drift, speed, zi, zf = self._drift, self._speed, self._z_int, self._z_frac
            for kick_drift, kick_speed in zip((drift_gain * g[:, 0]).tolist(), (speed_gain * g[:, 1]).tolist()):
                drift = decay * drift + kick_drift
                speed = rho * speed + kick_speed
                drifts.append(drift), speeds.append(speed)
            period = T0 * (1 + np.array(drifts) + np.array(speeds))
            floor = math.floor
            for p in period.tolist():
                z_int.append(zi), z_frac.append(zf)
                zf += p
                carry = floor(zf)
                zi += carry
                zf -= carry
            self._drift, self._speed, self._z_int, self._z_frac = drift, speed, zi, zf
            z_int, z_frac = np.array(z_int, np.int64), np.array(z_frac)
            phase = imp.phase_residual_rad * g[:, 2]
            coef = [_rotor_coefficients(imp, g[:, 5 + rotor * 2 * HARMONICS: 5 + (rotor + 1) * 2 * HARMONICS],
                                        self.wobble_phase[rotor]) for rotor in range(2)]
            self._raw[self._next_raw] = dict(z_int=z_int, z_frac=z_frac, period=period, phase=phase,
                                             coef=coef, jitter=g[:, 3:5] * imp.sync_jitter_s * 1e12)
            self._next_raw += 1
        return self._raw[c]

    def first_period(self, c: int) -> float:
        """The length (ps) of chunk c's first R1 revolution (drawn already once chunk c - 1 is)."""
        return float(self._draw_raw(c)["period"][0])

    def chunk(self, c: int) -> Chunk:
        """Chunk c (revolutions [c K, (c + 1) K))."""
        if c in self._chunks:
            return self._chunks[c]
        raw, nxt = self._draw_raw(c), self._draw_raw(c + 1)
        origin = int(raw["z_int"][0])
        z1 = np.append((raw["z_int"] - origin) + raw["z_frac"], (nxt["z_int"][0] - origin) + nxt["z_frac"][0])
        period1 = raw["period"]
        half = np.append(period1, nxt["period"][0]) / 2
        phase = np.append(raw["phase"], nxt["phase"][0])
        z2 = z1 + half + phase * self.T0 / (2 * np.pi)
        first = c * self.K
        bits, active = self.slots.bits_and_active(first, self.K)
        ch = Chunk(c, first, origin, (z1, z2), (period1, np.diff(z2)), tuple(raw["coef"]),
                   (z1[:-1] + raw["jitter"][:, 0], z2[:-1] + raw["jitter"][:, 1]), bits,
                   int(nxt["z_int"][0]), active)
        self._chunks[c] = ch
        _forget_before(self._chunks, self._raw, c, self.keep)
        return ch


def _forget_before(chunks: dict, raw: dict, c: int, keep: int) -> None:
    """Keep the chunks producers may still ask for (c - keep on: a batch of chunks is asked for by each
    of a station's producers in turn) and the draws those need."""
    for old in [k for k in chunks if k < c - keep]:
        del chunks[old]
    for old in [k for k in raw if k < c - keep + 1]:
        del raw[old]


class LockedTimeline:
    """A station locked to station 0 (time division): station 0's R1 zeros (its drift and speed
    residual) plus this station's own per-revolution phase-lock residual for each rotor, its own
    angle-error coefficients and sync jitter; chunks share station 0's origins."""

    def __init__(self, master: Timeline, station: BaseStationConfig, imperfections: ImperfectionsConfig,
                 seed: int, slot: int, slots: int):
        """`master` is station 0's timeline; this station is active in its revolutions r = slot mod slots."""
        self.master, self.imp, self.bs = master, imperfections, station
        self.K, self.T0 = master.K, master.T0
        self.rng = np.random.default_rng([seed, STREAM_BASE, slot])
        self.wobble_phase = self.rng.uniform(0, 2 * np.pi, 2)
        self.bits = _station_bits(station)
        self.slots = _Slots(self.bits, slot, slots)
        self._raw: dict[int, dict] = {}
        self._chunks: dict[int, Chunk] = {}
        self._next_raw = 0
        self.keep = 2   # chunks kept before the newest (the world raises it for batches of chunks)

    def _draw_raw(self, c: int) -> dict:
        while self._next_raw <= c:
            imp, K = self.imp, self.K
            g = self.rng.standard_normal((K, 4 + 4 * HARMONICS))
            coef = [_rotor_coefficients(imp, g[:, 4 + rotor * 2 * HARMONICS: 4 + (rotor + 1) * 2 * HARMONICS],
                                        self.wobble_phase[rotor]) for rotor in range(2)]
            self._raw[self._next_raw] = dict(phase=g[:, 0:2] * imp.phase_residual_rad, coef=coef,
                                             jitter=g[:, 2:4] * imp.sync_jitter_s * 1e12)
            self._next_raw += 1
        return self._raw[c]

    def chunk(self, c: int) -> Chunk:
        """Chunk c (revolutions [c K, (c + 1) K)), on station 0's chunk c."""
        if c in self._chunks:
            return self._chunks[c]
        m = self.master.chunk(c)
        raw, nxt = self._draw_raw(c), self._draw_raw(c + 1)
        phase = np.concatenate([raw["phase"], nxt["phase"][:1]]) * self.T0 / (2 * np.pi)   # (K + 1, 2) ps
        z0 = m.zero[0]
        z1 = z0 + phase[:, 0]
        z2 = z0 + np.append(m.period[0], self.master.first_period(c + 1)) / 2 + phase[:, 1]  # R2 half a turn on
        bits, active = self.slots.bits_and_active(m.first, self.K)
        ch = Chunk(c, m.first, m.origin, (z1, z2), (np.diff(z1), np.diff(z2)), tuple(raw["coef"]),
                   (z1[:-1] + raw["jitter"][:, 0], z2[:-1] + raw["jitter"][:, 1]), bits, m.next_origin, active)
        self._chunks[c] = ch
        _forget_before(self._chunks, self._raw, c, self.keep)
        return ch
