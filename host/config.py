"""The host's settings: the rig's optional ``[host]`` table, validated; and the stations file
(``[[host.stations]]`` alone, as `dualsweep calibrate` writes it) that ``--stations`` reads."""
from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass
from pathlib import Path

from protocol.config_reader import ConfigError, Reader, read_table
from protocol.messages import StreamMode

from .measurement import GIB_LIMIT, Calibration, StationPose

TIMINGS = ("centre", "rising")
# [host] stream: what the host asks the board to stream on connecting (SetStream)
STREAMS = {"per_sweep": StreamMode.PER_SWEEP, "per_revolution": StreamMode.PER_REVOLUTION,
           "per_pulse": StreamMode.PER_PULSE}
MAX_STATIONS = 4              # sync codes carry a station id 0..3
QUATERNION_TOLERANCE = 1e-3   # |norm − 1| allowed of a typed quaternion (it is normalised)


@dataclass(frozen=True)
class HostConfig:
    """How the host turns sweeps into poses; every field has the default a real board needs."""

    timing: str = "centre"        # "centre": mean of rising and falling capture; "rising": the paper's
    filter: bool = True           # track with the Kalman filter; False: independent per-revolution solves
    gate_sigma: float = 5.0       # filter outlier gate: reject sweeps whose innovation exceeds this (sigma)
    info_timeout_s: float = 2.0   # arrival time to wait for DeviceInfo before assuming 72 MHz, PR = 0
    # The angle noise the host expects, one sigma, in ticks of the board's timer: in radians it is
    # this times 2π / (the board's measured ticks per rotor revolution), so a board at another clock
    # or a rotor at another rate needs no edit. The default is the paper's measured 400 ticks (at
    # 72 MHz and 15 Hz, 400 x 1.309 urad). Too small and good angles are gated as outliers; too
    # large and the filter smooths less.
    angle_noise_ticks: float = 400.0
    # The share (0 to 0.99) of that noise's variance common to every sensor of one sweep: the rotor's
    # own angle error (wobble, speed ripple), which all sensors crossed within a few milliseconds
    # share. Per-pulse updates model it as one error per sweep, so that a single angle does not pull
    # the pose by it; per-sweep updates do not use it.
    angle_noise_common: float = 0.0
    # [host.calibration]: the base station's calibration, for one that does not broadcast it (or to
    # override what it broadcasts); None: the broadcast's, and the ideal model until it arrives.
    calibration: Calibration | None = None
    # [[host.stations]]: each base station's surveyed pose in the room frame (and optionally its
    # calibration); empty: station 0 at the identity, the room frame being its frame.
    stations: tuple[StationConfig, ...] = ()
    # What to ask the board to stream on connecting: "per_sweep", "per_revolution" or "per_pulse" (a
    # Crossing per laser pulse, each a filter update: the lowest latency). None: `dualsweep track`
    # asks for per_sweep, `dualsweep run` leaves the emulated board in its [board] stream.
    stream: str | None = None

    @property
    def stream_mode(self) -> StreamMode | None:
        """``stream`` as the SetStream value, None when not set."""
        return None if self.stream is None else STREAMS[self.stream]

    @classmethod
    def from_table(cls, table: dict) -> HostConfig:
        """Config from the rig's parsed ``[host]`` table; raises ConfigError naming the key, value and what is allowed."""
        return read_table(table, "host", cls.read)

    @classmethod
    def read(cls, r: Reader) -> HostConfig:
        """Take every key of the ``[host]`` table out of ``r``; the caller rejects what is left."""
        if r.has("angle_sigma_rad"):
            raise r.fail("angle_sigma_rad", r.raw("angle_sigma_rad"),
                         "angle_sigma_rad was replaced by angle_noise_ticks, the angle noise in ticks of the "
                         "board's timer (the radians follow from each board's measured rotor period); e.g. "
                         "the paper's 5.236e-4 rad is 400 ticks")
        d = cls()
        config = cls(timing=r.choice("timing", d.timing, TIMINGS), filter=r.boolean("filter", d.filter),
                     gate_sigma=r.number("gate_sigma", d.gate_sigma, 1.0),
                     info_timeout_s=r.number("info_timeout_s", d.info_timeout_s, 0.0),
                     angle_noise_ticks=r.number("angle_noise_ticks", d.angle_noise_ticks, 1e-3),
                     angle_noise_common=r.number("angle_noise_common", d.angle_noise_common, 0.0, 0.99),
                     calibration=_calibration(r.sub("calibration")) if r.has("calibration") else None,
                     stations=read_stations(r) if r.has("stations") else (),
                     stream=r.choice("stream", None, tuple(STREAMS)) if r.has("stream") else None)
        for station in config.stations:
            if station.id == 0 and station.calibration is not None and config.calibration is not None:
                raise ConfigError("host.calibration and host.stations (id 0) calibration both set station 0's "
                                  "calibration; allowed: one of them")
        return config

    def to_table(self) -> dict:
        """The config as a ``[host]`` table (``from_table`` reads it back)."""
        table = asdict(self)
        if self.calibration is None:
            del table["calibration"]
        else:
            table["calibration"] = _calibration_table(self.calibration)
        if self.stations:
            table["stations"] = [station.to_table() for station in self.stations]
        else:
            del table["stations"]
        if self.stream is None:
            del table["stream"]
        return table

    def station_calibration(self, station: int) -> Calibration | None:
        """The configured calibration of ``station`` ([host.stations.calibration], or for station 0
        [host.calibration]), None when the config gives none."""
        for s in self.stations:
            if s.id == station and s.calibration is not None:
                return s.calibration
        return self.calibration if station == 0 else None

    def station_poses(self) -> dict[int, StationPose]:
        """Each configured station's pose by id; no stations configured: station 0 at the identity."""
        if not self.stations:
            return {0: StationPose()}
        return {s.id: s.pose for s in self.stations}


@dataclass(frozen=True)
class StationConfig:
    """One ``[[host.stations]]`` entry: a base station's id (its sync code's, 0..3), its pose in the
    room frame, and optionally its calibration (overriding what it broadcasts)."""

    id: int
    pose: StationPose
    calibration: Calibration | None = None

    def to_table(self) -> dict:
        """The entry as a ``[[host.stations]]`` table."""
        table = {"id": self.id, "position_m": list(self.pose.position), "orientation": list(self.pose.orientation)}
        if self.calibration is not None:
            table["calibration"] = _calibration_table(self.calibration)
        return table


def read_stations(r: Reader) -> tuple[StationConfig, ...]:
    """``[[stations]]`` of the table ``r`` reads (``host``): validated, ids unique, in file order."""
    out: list[StationConfig] = []
    items = r.items("stations")
    if len(items) > MAX_STATIONS:
        raise r.fail("stations", f"{len(items)} stations", f"allowed: 1 to {MAX_STATIONS} stations (ids 0..3)")
    for item in items:
        for key in ("id", "position_m", "orientation"):
            if not item.has(key):
                raise ConfigError(f"{item.where(key)} is missing; required in every [[{r.where('stations')}]]: id (the "
                                  f"sync code, 0..3), position_m [x, y, z] (m, room frame), orientation [w, x, y, z] "
                                  f"(a unit quaternion, station -> room)")
        sid = item.integer("id", None, 0, MAX_STATIONS - 1)
        if any(s.id == sid for s in out):
            raise item.fail("id", sid, f"duplicate: another [[{r.where('stations')}]] has id {sid}; each station's id "
                                       f"(its sync code 0..3) must be unique")
        position = item.vector("position_m", None)
        q = item.vector("orientation", None, 4)
        norm = math.sqrt(sum(v * v for v in q))
        if abs(norm - 1.0) > QUATERNION_TOLERANCE:
            raise item.fail("orientation", list(q), f"must be a unit quaternion [w, x, y, z] (station -> room, norm 1 "
                                                    f"within {QUATERNION_TOLERANCE:g}); its norm is {norm:.6g}")
        calibration = _calibration(item.sub("calibration")) if item.has("calibration") else None
        item.done()
        out.append(StationConfig(sid, StationPose(position, q), calibration))
    return tuple(out)


def load_stations(path: str | Path) -> tuple[StationConfig, ...]:
    """The ``[[host.stations]]`` of a stations TOML (as `dualsweep calibrate` writes it, or a rig);
    raises ConfigError naming the file, the key and what is allowed."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    host = data.get("host")
    if not isinstance(host, dict) or "stations" not in host:
        raise ConfigError(f"{path}: no [[host.stations]]; allowed: a TOML with one [[host.stations]] table per base "
                          f"station (id, position_m, orientation), as `dualsweep calibrate` writes")
    try:
        reader = Reader(host, "host")
        stations = read_stations(reader)
        reader.done()   # a stations file sets the stations only: other [host] keys would be ignored
        if not stations:
            raise ConfigError("host.stations is empty; allowed: 1 to 4 [[host.stations]] tables")
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return stations


def _calibration_table(calibration: Calibration) -> dict:
    return {k: list(v) for k, v in asdict(calibration).items()}


def _calibration(r: Reader) -> Calibration:
    """[host.calibration]: offset_r1, offset_r2 ([x, y, z] m), tilt, phase, gib_sin, gib_cos
    ([azimuth, elevation] rad), each optional (0)."""
    values = dict(offset_r1=r.vector("offset_r1", (0.0, 0.0, 0.0)), offset_r2=r.vector("offset_r2", (0.0, 0.0, 0.0)),
                  tilt=r.vector("tilt", (0.0, 0.0), 2, -0.5, 0.5), phase=r.vector("phase", (0.0, 0.0), 2, -3.14159, 3.14159),
                  gib_sin=r.vector("gib_sin", (0.0, 0.0), 2, -GIB_LIMIT, GIB_LIMIT),
                  gib_cos=r.vector("gib_cos", (0.0, 0.0), 2, -GIB_LIMIT, GIB_LIMIT))
    r.done()
    try:
        return Calibration(**values)
    except ValueError as exc:     # a bound the vectors' ranges do not state exactly (|tilt| < 0.5)
        raise ConfigError(f"{r.path}: {str(exc).removeprefix('Calibration.')}") from None
