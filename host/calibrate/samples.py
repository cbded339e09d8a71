"""From a raw link recording to calibration observations: every seen sensor angle with its station,
axis, sensor, sweep and its own crossing time on the board's clock."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

import protocol
from protocol import BaseStationInfo, DeviceInfo, Sweep

from host.measurement import Calibration, sweep_angles, sweep_times
from host.recording import RecordingReader, RecordKind

DEFAULT_TICK_HZ = 72_000_000.0  # the LPC1313 at 72 MHz, PR = 0: used only when no DeviceInfo came


class CalibrationDataError(ValueError):
    """The recording cannot calibrate the stations; the message names what is missing and what to do."""


@dataclass
class DeviceStream:
    """What one board sent: its sweeps in order, its clock, the stations' broadcast calibrations."""

    device: int
    sweeps: list[Sweep] = field(default_factory=list)
    info: DeviceInfo | None = None
    broadcasts: dict[int, BaseStationInfo] = field(default_factory=dict)

    @property
    def tick_hz(self) -> float:
        """Timer tick rate in Hz (DeviceInfo's, else the LPC1313's default)."""
        return self.info.tick_hz if self.info is not None else DEFAULT_TICK_HZ


def read_streams(path) -> dict[int, DeviceStream]:
    """Decode every board's messages in a recording (bytes received only); {device id: DeviceStream}."""
    streams: dict[int, DeviceStream] = {}
    decoder = protocol.Decoder()
    with RecordingReader(path) as reader:
        for record in reader:
            if record.kind == RecordKind.EVENT and record.event.get("event") == "disconnected":
                decoder = protocol.Decoder()  # the stream resumes elsewhere: forget the half frame
            if record.kind != RecordKind.RX:
                continue
            for msg in decoder.feed(record.data):
                if isinstance(msg, protocol.DecodeError) or protocol.is_command(msg):
                    continue
                stream = streams.setdefault(msg.device, DeviceStream(msg.device))
                if isinstance(msg, Sweep):
                    stream.sweeps.append(msg)
                elif isinstance(msg, DeviceInfo):
                    stream.info = msg
                elif isinstance(msg, BaseStationInfo):
                    stream.broadcasts[msg.base_station] = msg
    return streams


def broadcast_calibration(info: BaseStationInfo | None) -> Calibration:
    """A station's broadcast record as a Calibration (offsets and tilts; zero when none came)."""
    if info is None:
        return Calibration()
    return Calibration(offset_r1=tuple(v * 1e-6 for v in info.r1_offset_um),
                       offset_r2=tuple(v * 1e-6 for v in info.r2_offset_um),
                       tilt=(info.r1_tilt_urad * 1e-6, info.r2_tilt_urad * 1e-6))


@dataclass(frozen=True)
class Observations:
    """Seen angles, one entry each (M,): ``station`` is an index into ``station_ids`` (ascending ids)."""

    station_ids: tuple[int, ...]
    station: np.ndarray   # (M,) int
    axis: np.ndarray      # (M,) int, 0 azimuth, 1 elevation
    sensor: np.ndarray    # (M,) int
    sweep: np.ndarray     # (M,) int, one number per Sweep (the noise of one sweep is shared)
    angle: np.ndarray     # (M,) measured angle, rad (raw: phase not removed)
    time: np.ndarray      # (M,) when the fan crossed that sensor, s (board clock)
    period_s: float       # one rotor revolution, s (median measured)

    @property
    def size(self) -> int:
        """Number of angles."""
        return len(self.angle)

    def subset(self, keep: np.ndarray) -> Observations:
        """These observations where ``keep`` (M,) is true."""
        return Observations(self.station_ids, self.station[keep], self.axis[keep], self.sensor[keep],
                            self.sweep[keep], self.angle[keep], self.time[keep], self.period_s)


def observations(stream: DeviceStream, sensor_count: int, *, timing: str = "centre") -> Observations:
    """Every seen angle of a board's sweeps with ``sensor_count`` sensors; sweeps of another size are
    refused by name (a wrong constellation)."""
    ids = sorted({s.base_station for s in stream.sweeps if s.period_ticks > 0})
    index = {sid: k for k, sid in enumerate(ids)}
    cols: list[list] = [[], [], [], [], [], []]
    periods = []
    tick_hz = stream.tick_hz
    for n, sweep in enumerate(stream.sweeps):
        if sweep.period_ticks <= 0:
            continue
        if len(sweep.pulses) != sensor_count:
            raise CalibrationDataError(
                f"device {stream.device} sends sweeps of {len(sweep.pulses)} sensors but the constellation has "
                f"{sensor_count}: give the constellation of the object in the recording (--constellation)")
        angles = sweep_angles(sweep, timing=timing)
        times = sweep_times(sweep, tick_hz, timing=timing)
        seen = np.flatnonzero(np.isfinite(angles))
        if not len(seen):
            continue
        periods.append(sweep.period_ticks / tick_hz)
        for col, values in zip(cols, (np.full(len(seen), index[sweep.base_station]), np.full(len(seen), sweep.axis),
                                      seen, np.full(len(seen), n), angles[seen], times[seen])):
            col.append(values)
    if not periods:
        raise CalibrationDataError(f"device {stream.device} sent no sweep with a seen sensor: record an object "
                                   f"that the stations light")
    station, axis, sensor, sweep_id, angle, time = (np.concatenate(c) for c in cols)
    return Observations(tuple(ids), station.astype(int), axis.astype(int), sensor.astype(int),
                        sweep_id.astype(int), angle.astype(float), time.astype(float), float(np.median(periods)))
