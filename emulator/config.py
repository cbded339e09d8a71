"""The world's configuration: base stations, optics, front end, imperfections, occluders and objects
(each object's trajectory config is in trajectory_config.py).

One base station is `[base_station]` (at the identity: room frame = station frame); up to four are
`[[base_stations]]`, each with its pose in the room frame, and `[room] sharing` says how they share
it (docs/architecture.md, "Several base stations").

`WorldConfig.from_table` validates a parsed TOML table (a rig without `seed`, `[board]`, `[host]`);
every error names the key path, the bad value and what is allowed, and unknown keys are rejected.
All values are SI (metres, seconds, radians, watts, volts). Configs are frozen and picklable.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from protocol.config_reader import ConfigError, Reader, read_table
from protocol.constellation import Constellation

from .station_pose import look_at_matrix, matrix_to_quaternion, quaternion_to_matrix
from .trajectory_config import read_trajectory

from protocol import sync_code as sync


# ---------------------------------------------------------------------------------------------------
# Base station


@dataclass(frozen=True)
class RotorConfig:
    """Mounting of one rotor: where its axis really is, and how its fan leans."""

    axis_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # axis passes through this point
    fan_tilt_rad: float = 0.0        # fan plane rotated about its central ray; 0 = contains the axis

    @classmethod
    def read(cls, r: Reader) -> RotorConfig:
        c = cls(r.vector("axis_offset_m", [0.0, 0.0, 0.0], lo=-0.5, hi=0.5),
                r.number("fan_tilt_rad", 0.0, -0.2, 0.2))
        r.done()
        return c


@dataclass(frozen=True)
class LaserConfig:
    """Each rotor's line laser: power, fan opening and the Gaussian profile across the fan."""

    power_w: float = 5e-3                 # optical power leaving the line lens
    fan_half_angle_rad: float = math.radians(60)   # the fan covers +- this from its central ray
    waist_radius_m: float = 0.5e-3        # 1/e^2 radius of the profile across the fan, at the waist
    waist_distance_m: float = 0.0         # distance of the waist from the rotor axis
    divergence_rad: float = 0.5e-3        # far-field 1/e^2 half-angle across the fan

    @classmethod
    def read(cls, r: Reader) -> LaserConfig:
        c = cls(r.number("power_w", 5e-3, 0.0, 10.0, lo_open=True),
                r.number("fan_half_angle_rad", math.radians(60), 0.01, math.pi / 2 - 0.01),
                r.number("waist_radius_m", 0.5e-3, 1e-6, 0.05, lo_open=True),
                r.number("waist_distance_m", 0.0, 0.0, 100.0),
                r.number("divergence_rad", 0.5e-3, 0.0, 0.1))
        r.done()
        return c


@dataclass(frozen=True)
class BlinkerConfig:
    """The sync LED: where it is, how bright, how wide its beam, how fast it switches."""

    position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radiant_intensity_w_sr: float = 5.0   # on-axis (+y); an SFH 4716S pulsed at about 3 A
    half_angle_rad: float = math.radians(60)  # intensity falls to half this far off +y
    rise_time_s: float = 20e-9            # 10-90 % optical rise (and fall) time

    @classmethod
    def read(cls, r: Reader) -> BlinkerConfig:
        c = cls(r.vector("position_m", [0.0, 0.0, 0.0], lo=-0.5, hi=0.5),
                r.number("radiant_intensity_w_sr", 5.0, 0.0, 100.0, lo_open=True),
                r.number("half_angle_rad", math.radians(60), 0.05, math.pi / 2 - 0.01),
                r.number("rise_time_s", 20e-9, 0.0, 5e-6))
        r.done()
        return c


@dataclass(frozen=True)
class FrontEndConfig:
    """Photodiode, transimpedance amplifier (AC-coupled) and comparator of every sensor."""

    area_m2: float = 7.0e-6               # BPW34S active area, 7 mm^2
    responsivity_a_w: float = 0.45        # at the red laser's 650 nm (0.62 at 850 nm)
    fov_half_angle_rad: float = math.radians(75)  # no response beyond this incidence angle
    transimpedance_ohm: float = 100e3
    bandwidth_hz: float = 2e6             # -3 dB bandwidth of the amplifier chain (Gaussian response)
    threshold_v: float = 0.03             # comparator threshold, after AC coupling
    hysteresis_v: float = 0.0             # total hysteresis: rises at thr + h/2, falls at thr - h/2
    noise_v: float = 0.0                  # rms amplifier noise at the comparator input
    ambient_w_m2: float = 0.0             # ambient irradiance: removed by the AC coupling, adds shot noise

    @classmethod
    def read(cls, r: Reader) -> FrontEndConfig:
        c = cls(r.number("area_m2", 7e-6, 1e-9, 1e-3, lo_open=True),
                r.number("responsivity_a_w", 0.45, 0.0, 2.0, lo_open=True),
                r.number("fov_half_angle_rad", math.radians(75), 0.01, math.pi / 2),
                r.number("transimpedance_ohm", 100e3, 1.0, 1e9),
                r.number("bandwidth_hz", 2e6, 1e4, 1e9),
                r.number("threshold_v", 0.03, 0.0, 10.0, lo_open=True),
                r.number("hysteresis_v", 0.0, 0.0, 5.0),
                r.number("noise_v", 0.0, 0.0, 1.0),
                r.number("ambient_w_m2", 0.0, 0.0, 2000.0))
        if c.hysteresis_v / 2 >= c.threshold_v:
            raise r.fail('hysteresis_v', c.hysteresis_v, f"must be below "
                         f"2 x threshold_v = {2 * c.threshold_v:g}")
        # The model has no noise-only triggers and no chatter; refuse settings where a real one would.
        if c.noise_v > 0 and c.hysteresis_v < 2 * c.noise_v:
            raise r.fail('hysteresis_v', c.hysteresis_v, f"with noise_v = {c.noise_v:g} "
                         f"must be at least 2 x noise_v = {2 * c.noise_v:g} (else the comparator chatters)")
        if c.noise_v > (c.threshold_v - c.hysteresis_v / 2) / 6:
            raise r.fail('noise_v', c.noise_v, f"must be at most "
                         f"(threshold_v - hysteresis_v / 2) / 6 = {(c.threshold_v - c.hysteresis_v / 2) / 6:g} "
                         f"(else noise alone would trigger the comparator)")
        r.done()
        return c


@dataclass(frozen=True)
class ImperfectionsConfig:
    """Everything the ideal preset switches off (all zero by default)."""

    wobble_rad: float = 0.0               # mean once-per-rev angle error from rotor imbalance
    wobble_jitter_rad: float = 0.0        # rev-to-rev std of each once-per-rev coefficient
    speed_jitter_rad: float = 0.0         # std of the 2nd-harmonic coefficient (3rd, 4th: x2/3, x2/4)
    speed_residual_ppm: float = 0.0       # speed control loop residual, std per revolution
    speed_residual_correlation: float = 0.0  # its rev-to-rev correlation (AR(1) coefficient)
    phase_residual_rad: float = 0.0       # R2's phase lock residual against R1 + pi, std
    drift_ppm: float = 0.0                # slow speed drift, std
    drift_time_constant_s: float = 60.0   # its correlation time
    sync_jitter_s: float = 0.0            # blinker timing jitter against the rotor index, std
    drop_probability: float = 0.0         # a laser pulse missed by one sensor
    sync_drop_probability: float = 0.0    # a sync pulse missed by one sensor
    reflection_probability: float = 0.0   # a laser pulse followed by a reflection
    reflection_delay_s: tuple[float, float] = (50e-6, 2e-3)  # uniform range of the reflection's delay
    reflection_gain: tuple[float, float] = (0.05, 0.5)        # uniform range of its relative amplitude

    @classmethod
    def read(cls, r: Reader) -> ImperfectionsConfig:
        c = cls(r.number("wobble_rad", 0.0, 0.0, 0.01), r.number("wobble_jitter_rad", 0.0, 0.0, 0.01),
                r.number("speed_jitter_rad", 0.0, 0.0, 0.01), r.number("speed_residual_ppm", 0.0, 0.0, 1e4),
                r.number("speed_residual_correlation", 0.0, 0.0, 0.999),
                r.number("phase_residual_rad", 0.0, 0.0, 0.01), r.number("drift_ppm", 0.0, 0.0, 1e4),
                r.number("drift_time_constant_s", 60.0, 0.1, 1e6), r.number("sync_jitter_s", 0.0, 0.0, 5e-6),
                r.number("drop_probability", 0.0, 0.0, 1.0), r.number("sync_drop_probability", 0.0, 0.0, 1.0),
                r.number("reflection_probability", 0.0, 0.0, 1.0),
                r.vector("reflection_delay_s", [50e-6, 2e-3], 2, 1e-6, 0.004),
                r.vector("reflection_gain", [0.05, 0.5], 2, 0.0, 1.0))
        for key, (lo, hi) in (("reflection_delay_s", c.reflection_delay_s), ("reflection_gain", c.reflection_gain)):
            if lo > hi:
                raise r.fail(key, [lo, hi], "must be [low, high] with low <= high")
        r.done()
        return c


MAX_STATIONS = len(sync.STATION_SPACING_S)  # one sync code per station


class Sharing(enum.Enum):
    """How several base stations share the room (docs/architecture.md, "Several base stations")."""

    TIME_DIVISION = "time-division"   # locked to station 0, active in turn by whole revolutions
    FREE_RUNNING = "free-running"     # each on its own timeline, always on


@dataclass(frozen=True)
class BaseStationConfig:
    """Rotor rate, start, base-station code, the mounting of both rotors and the station's room pose."""

    rotor_rate_hz: float = 15.0
    first_sync_s: float = 0.001      # R1 passes azimuth 0 for the first time (lasers on from then)
    station_id: int = 0              # sync code, selects the pair spacing (protocol.sync_code)
    azimuth_rotor: RotorConfig = RotorConfig()
    elevation_rotor: RotorConfig = RotorConfig()
    position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)         # room frame
    orientation: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)  # unit quaternion, station -> room
    imperfections: ImperfectionsConfig | None = None  # this station's own; None: the world's [imperfections]

    @property
    def rotation(self) -> np.ndarray:
        """R (3, 3): room_point = R @ station_point + position_m."""
        return quaternion_to_matrix(self.orientation)

    @property
    def is_identity(self) -> bool:
        """The station frame is the room frame (the one-station form)."""
        return self.position_m == (0.0, 0.0, 0.0) and self.orientation == (1.0, 0.0, 0.0, 0.0)

    @classmethod
    def read(cls, r: Reader) -> BaseStationConfig:
        """The one-station form, ``[base_station]``: at the identity pose."""
        rate = r.number("rotor_rate_hz", 15.0, 1.0, sync.MAX_ROTOR_RATE_HZ)
        c = cls(rate, r.number("first_sync_s", 0.001, 0.0, 10.0),
                r.integer("station_id", 0, 0, len(sync.STATION_SPACING_S) - 1),
                RotorConfig.read(r.sub("azimuth_rotor")), RotorConfig.read(r.sub("elevation_rotor")))
        r.done()
        return c

    @classmethod
    def read_listed(cls, r: Reader, slot: int, sharing: Sharing, first: BaseStationConfig | None) -> BaseStationConfig:
        """One ``[[base_stations]]`` entry; `first` is station 0 (None when this is it), whose rate and
        start a locked station takes."""
        locked = sharing is Sharing.TIME_DIVISION and first is not None
        if locked:
            if r.has("first_sync_s"):
                raise r.fail("first_sync_s", r.raw("first_sync_s"), "must not be set on a locked station "
                             "under [room] sharing = \"time-division\" (its zeros are station 0's; set "
                             "first_sync_s on base_stations[0] only)")
            rate = r.number("rotor_rate_hz", first.rotor_rate_hz, 1.0, sync.MAX_ROTOR_RATE_HZ)
            if rate != first.rotor_rate_hz:
                raise r.fail("rotor_rate_hz", rate, f"must equal base_stations[0].rotor_rate_hz = "
                             f"{first.rotor_rate_hz:g} under [room] sharing = \"time-division\" (the stations "
                             f"are locked to station 0); use \"free-running\" for unequal rates")
            start = first.first_sync_s
        else:
            rate = r.number("rotor_rate_hz", 15.0, 1.0, sync.MAX_ROTOR_RATE_HZ)
            start = r.number("first_sync_s", 0.001, 0.0, 10.0)
        station_id = r.integer("station_id", slot, 0, MAX_STATIONS - 1)
        position = r.vector("position_m", None, lo=-100.0, hi=100.0)
        orientation = _station_orientation(r, position)
        imperfections = ImperfectionsConfig.read(r.sub("imperfections")) if r.has("imperfections") else None
        c = cls(rate, start, station_id, RotorConfig.read(r.sub("azimuth_rotor")),
                RotorConfig.read(r.sub("elevation_rotor")), position, orientation, imperfections)
        r.done()
        return c


def _station_orientation(r: Reader, position) -> tuple[float, float, float, float]:
    """Exactly one of look_at_m (a room point) or orientation (a unit quaternion [w, x, y, z])."""
    has_look, has_q = r.has("look_at_m"), r.has("orientation")
    if has_look == has_q:
        raise ConfigError(f"{r.path}: give exactly one of look_at_m (a room point the station's +y "
                          f"points at) or orientation (a unit quaternion [w, x, y, z], station -> room)"
                          + (", not both" if has_look else ""))
    if has_look:
        target = r.vector("look_at_m", None, lo=-100.0, hi=100.0)
        try:
            return matrix_to_quaternion(look_at_matrix(position, target))
        except ValueError as exc:
            raise r.fail("look_at_m", r.raw("look_at_m"), f"must be a point away from position_m and not "
                         f"straight above or below it: it {exc}") from None
    q = r.raw("orientation")
    ok = (isinstance(q, list) and len(q) == 4
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in q))
    norm = math.sqrt(sum(v * v for v in q)) if ok else 0.0
    if not ok or abs(norm - 1.0) > 1e-3:
        raise r.fail("orientation", q, "must be a unit quaternion [w, x, y, z] (4 numbers, norm 1 within 1e-3)"
                     + (f"; its norm is {norm:g}" if ok else ""))
    q = tuple(float(v) / norm for v in q)
    return q if q[0] >= 0 else tuple(-v for v in q)


@dataclass(frozen=True)
class Sphere:
    """An opaque sphere: an occluder in the room (base frame) or part of an object's body (object frame)."""

    center_m: tuple[float, float, float]
    radius_m: float

    @classmethod
    def read(cls, r: Reader) -> Sphere:
        c = cls(r.vector("center_m", None, lo=-100, hi=100), r.number("radius_m", None, 0.0, 50.0, lo_open=True))
        r.done()
        return c


@dataclass(frozen=True, eq=False)
class ObjectConfig:
    """One tracked object: its constellation, its body (self-occlusion) and its trajectory."""

    constellation: Constellation
    trajectory: Any
    body: tuple[Sphere, ...] = ()

    @classmethod
    def read(cls, r: Reader) -> ObjectConfig:
        name = r.raw("constellation", "quad")
        if not isinstance(name, str):
            raise r.fail('constellation', name, "must be a built-in name "
                         "(paper-triangle, quad) or the path of a constellation TOML file")
        try:
            constellation = Constellation.load(name)
        except ValueError as exc:
            raise r.fail('constellation', name, f"{exc}") from None
        c = cls(constellation, read_trajectory(r.sub("trajectory")), tuple(Sphere.read(b) for b in r.items("body")))
        r.done()
        return c


@dataclass(frozen=True, eq=False)
class WorldConfig:
    """Everything about the physical world; pure data (picklable), validated by `from_table`.

    `base_stations` is the truth (1..4, in slot order); `base_station` is the first of them, for the
    callers of the one-station form. Built with only `base_station` (or a one-station world replaced
    with a new one), the world has that one station."""

    base_station: BaseStationConfig = BaseStationConfig()
    laser: LaserConfig = LaserConfig()
    blinker: BlinkerConfig = BlinkerConfig()
    front_end: FrontEndConfig = FrontEndConfig()
    imperfections: ImperfectionsConfig = ImperfectionsConfig()
    occluders: tuple[Sphere, ...] = ()
    objects: tuple[ObjectConfig, ...] = field(default_factory=tuple)
    base_stations: tuple[BaseStationConfig, ...] = ()
    sharing: Sharing = Sharing.TIME_DIVISION

    def __post_init__(self) -> None:
        first = self.base_stations[0] if self.base_stations else None
        if first is None or (len(self.base_stations) == 1 and self.base_station not in (first, BaseStationConfig())):
            # the one-station form, or a one-station world given a new base_station (dataclasses.replace)
            object.__setattr__(self, "base_stations", (self.base_station,))
        elif self.base_station not in (first, BaseStationConfig()):
            raise ValueError(f"WorldConfig: base_station differs from base_stations[0] with "
                             f"{len(self.base_stations)} stations; change base_stations")
        else:
            object.__setattr__(self, "base_station", first)

    @property
    def rotor_rate_hz(self) -> float:
        """Nominal rate of station 0's rotors (every station's under time-division), Hz."""
        return self.base_station.rotor_rate_hz

    def station_imperfections(self, slot: int) -> ImperfectionsConfig:
        """The imperfections of the station in `slot`: its own table, else the world's."""
        own = self.base_stations[slot].imperfections
        return self.imperfections if own is None else own

    @classmethod
    def from_table(cls, table: dict) -> WorldConfig:
        """Validate a parsed TOML table (without seed, [board], [host]); raises ConfigError."""
        return read_table(table, "", cls.read)

    @classmethod
    def read(cls, r: Reader) -> WorldConfig:
        """Take the world's keys out of ``r`` (the rig's top level); the caller rejects what is left."""
        room = r.sub("room")
        sharing = Sharing(room.choice("sharing", Sharing.TIME_DIVISION.value, [s.value for s in Sharing]))
        room.done()
        if r.has("base_station") and r.has("base_stations"):
            raise ConfigError("[base_station] and [[base_stations]] are both given: use [base_station] for one "
                              "station at the origin, or [[base_stations]] (1 to 4, each with its pose) — not both")
        stations: tuple[BaseStationConfig, ...] = ()
        if r.has("base_stations"):
            items = r.items("base_stations")
            if not 1 <= len(items) <= MAX_STATIONS:
                raise r.fail("base_stations", f"<{len(items)} tables>", f"must list 1 to {MAX_STATIONS} "
                             f"stations (one per sync code), got {len(items)}")
            listed: list[BaseStationConfig] = []
            for slot, item in enumerate(items):
                listed.append(BaseStationConfig.read_listed(item, slot, sharing, listed[0] if listed else None))
                for other, earlier in enumerate(listed[:-1]):
                    if earlier.station_id == listed[-1].station_id:
                        raise item.fail("station_id", listed[-1].station_id, f"must be unique: "
                                        f"base_stations[{other}] has it too (allowed: 0..{MAX_STATIONS - 1}, "
                                        f"one per station)")
            stations = tuple(listed)
            base = stations[0]
        else:
            base = BaseStationConfig.read(r.sub("base_station"))
        return cls(base, LaserConfig.read(r.sub("laser")),
                   BlinkerConfig.read(r.sub("blinker")), FrontEndConfig.read(r.sub("front_end")),
                   ImperfectionsConfig.read(r.sub("imperfections")),
                   tuple(Sphere.read(o) for o in r.items("occluders")),
                   tuple(ObjectConfig.read(o) for o in r.items("objects")), stations, sharing)
