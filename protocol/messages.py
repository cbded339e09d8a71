"""Protocol v1 messages: plain dataclasses and their payload layouts (docs/protocol.md).

Every message carries the frame header's ``seq`` and ``device`` as keyword-only fields, so a
decoded message says which board sent it and where it stands in that board's stream.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from enum import IntEnum, IntFlag

PROTOCOL_VERSION = 1


class MessageType(IntEnum):
    """Wire type codes; host-to-board commands have the top bit set."""

    DEVICE_INFO = 0x01
    SWEEP = 0x02
    STATUS = 0x03
    PONG = 0x04
    ACK = 0x05
    NACK = 0x06
    BASE_STATION_INFO = 0x07  # v1.1
    SWEEP_START = 0x08        # v1.2
    CROSSING = 0x09           # v1.2
    PING = 0x81
    GET_INFO = 0x82
    SET_STREAM = 0x83
    RESET_COUNTERS = 0x84


class Axis(IntEnum):
    """Which rotor a sweep belongs to."""

    AZIMUTH = 0
    ELEVATION = 1


class PulseFlags(IntFlag):
    """Per-sensor flags of a Sweep."""

    SEEN = 0x01         # rise (and normally fall) are valid
    MULTIPLE = 0x02     # several pulses in the window; the best one was kept
    OVERWRITTEN = 0x04  # a capture was overwritten before the handler read it
    NO_FALL = 0x08      # the falling edge was not captured; fall is 0
    SOFTWARE = 0x10     # timestamped by a GPIO interrupt, not by hardware capture


class StreamMode(IntEnum):
    """How the board sends Sweep messages (SetStream.sweeps)."""

    OFF = 0
    PER_SWEEP = 1       # each Sweep as soon as its window closes
    PER_REVOLUTION = 2  # both axes' Sweeps together, after the elevation window
    PER_PULSE = 3       # v1.2: a SweepStart as each window opens, a Crossing as each pulse completes


class NackReason(IntEnum):
    """Why a board refused a command."""

    BAD_FRAME = 1       # CRC, COBS or header damaged; type and seq are unknown (0)
    UNKNOWN_TYPE = 2
    BAD_LENGTH = 3
    BAD_VALUE = 4
    UNSUPPORTED_VERSION = 5


class Channel(IntEnum):
    """Which input timestamps a sensor (DeviceInfo.channels)."""

    CT32B0_CAP0 = 0
    CT32B1_CAP0 = 1
    CT16B0_CAP0 = 2
    CT16B1_CAP0 = 3
    GPIO = 0x10  # GPIO + n: software-timestamped edge interrupt on pin n


class PayloadError(ValueError):
    """A payload whose length does not fit its message type."""


class PayloadValueError(PayloadError):
    """A payload of the right length holding a value its field does not allow."""


def _slot_setters(cls, names: tuple[str, ...]) -> list:
    """Setters that fill a frozen slotted dataclass's slots directly.

    Decoding builds one Sweep and N SensorPulses per frame; the generated frozen ``__init__`` costs
    more than all the rest of the decode, while setting the slots directly is about twice as fast.
    """
    return [getattr(cls, name).__set__ for name in names]


_new = object.__new__


@dataclass(frozen=True, slots=True)
class _Message:
    seq: int = field(default=0, kw_only=True)
    device: int = field(default=0, kw_only=True)


@dataclass(frozen=True, slots=True)
class SensorPulse:
    """One sensor's pulse in a sweep: capture ticks after this sensor's own capture of the sync's reference."""

    rise: int = 0
    fall: int = 0
    flags: int = 0

    @property
    def seen(self) -> bool:
        """True when the sensor saw the laser in this sweep."""
        return bool(self.flags & 1)  # PulseFlags.SEEN, as a plain int: IntFlag's & is slow


NOT_SEEN = SensorPulse(0, 0, 0)
_set_rise, _set_fall, _set_pulse_flags = _slot_setters(SensorPulse, ("rise", "fall", "flags"))


def _make_pulse(rise: int, fall: int, flags: int) -> SensorPulse:
    if not (rise or fall or flags):
        return NOT_SEEN
    pulse = _new(SensorPulse)
    _set_rise(pulse, rise)
    _set_fall(pulse, fall)
    _set_pulse_flags(pulse, flags)
    return pulse

_DEVICE_INFO = struct.Struct("<BBBBIIIIB")
_SWEEP = struct.Struct("<BBBBIQI")
_PULSE = struct.Struct("<IIB")
_STATUS = struct.Struct("<IIIIIIQ")
_U32 = struct.Struct("<I")
_SET_STREAM = struct.Struct("<BH")
_ACK = struct.Struct("<BH")
_NACK = struct.Struct("<BHB")
_BASE_STATION_INFO = struct.Struct("<BI8i")
_SWEEP_START = struct.Struct("<BBIQI")
_CROSSING = struct.Struct("<BBBHIH")
_SWEEP_BY_COUNT: dict[int, struct.Struct] = {}  # a whole Sweep payload's layout per pulse count: one unpack
SWEEP_HEAD = _SWEEP                 # a Sweep payload's head: axis, base_station, n, flags, index, sync, period
SWEEP_HEAD_SIZE = _SWEEP.size       # bytes, then per pulse rise u32, fall u32, flags u8
PULSE_SIZE = _PULSE.size


def _sweep_struct(n: int) -> struct.Struct:
    layout = _SWEEP_BY_COUNT.get(n)
    if layout is None:
        layout = _SWEEP_BY_COUNT[n] = struct.Struct(_SWEEP.format + "IIB" * n)
    return layout


def _check_len(payload: bytes, expected: int, name: str) -> None:
    if len(payload) != expected:
        raise PayloadError(f"{name} payload is {len(payload)} bytes, expected {expected}")


@dataclass(frozen=True, slots=True)
class DeviceInfo(_Message):
    """What a board is: firmware, timer clock, sensors and their capture channels, link rate."""

    firmware_version: tuple[int, int, int]
    timer_clock_hz: int
    prescaler: int          # the PR register: ticks run at timer_clock_hz / (prescaler + 1)
    rotor_rate_mhz: int     # nominal rotor rate in millihertz
    uart_baud: int
    channels: tuple[int, ...]  # one Channel code per sensor
    protocol_version: int = PROTOCOL_VERSION
    TYPE = MessageType.DEVICE_INFO

    @property
    def sensor_count(self) -> int:
        """Number of sensors on the board."""
        return len(self.channels)

    @property
    def tick_hz(self) -> float:
        """Timer tick rate in Hz."""
        return self.timer_clock_hz / (self.prescaler + 1)

    def pack(self) -> bytes:
        """Payload bytes."""
        major, minor, patch = self.firmware_version
        return _DEVICE_INFO.pack(major, minor, patch, self.protocol_version, self.timer_clock_hz,
                                 self.prescaler, self.rotor_rate_mhz, self.uart_baud,
                                 len(self.channels)) + bytes(self.channels)

    @classmethod
    def unpack(cls, payload: bytes, seq: int, device: int) -> DeviceInfo:
        """Message from payload bytes."""
        if len(payload) < _DEVICE_INFO.size:
            raise PayloadError(f"DeviceInfo payload is {len(payload)} bytes, at least {_DEVICE_INFO.size} needed")
        major, minor, patch, pver, clock, pr, rate, baud, n = _DEVICE_INFO.unpack_from(payload)
        _check_len(payload, _DEVICE_INFO.size + n, "DeviceInfo")
        return cls((major, minor, patch), clock, pr, rate, baud, tuple(payload[_DEVICE_INFO.size:]),
                   protocol_version=pver, seq=seq, device=device)


@dataclass(frozen=True, slots=True)
class Sweep(_Message):
    """One sweep of one axis as the board measured it, in raw timer ticks."""

    axis: int
    sweep_index: int
    sync_tick: int          # tick of the sync's reference, P1 centre less half its nominal width (64-bit)
    period_ticks: int       # this axis' measured rotor period
    pulses: tuple[SensorPulse, ...]
    base_station: int = 0
    flags: int = 0          # reserved, 0 in v1
    TYPE = MessageType.SWEEP

    def pack(self) -> bytes:
        """Payload bytes."""
        head = _SWEEP.pack(self.axis, self.base_station, len(self.pulses), self.flags,
                           self.sweep_index, self.sync_tick, self.period_ticks)
        return head + b"".join([_PULSE.pack(p.rise, p.fall, p.flags) for p in self.pulses])

    @classmethod
    def unpack(cls, payload: bytes, seq: int, device: int) -> Sweep:
        """Message from payload bytes."""
        size = len(payload)
        if size < _SWEEP.size:
            raise PayloadError(f"Sweep payload is {size} bytes, at least {_SWEEP.size} needed")
        n = payload[2]
        if size != _SWEEP.size + n * _PULSE.size:
            raise PayloadError(f"Sweep payload is {size} bytes, expected {_SWEEP.size + n * _PULSE.size} "
                               f"for {n} sensors")
        axis, base, n, flags, index, sync, period, *ticks = _sweep_struct(n).unpack(payload)
        if axis > Axis.ELEVATION:
            raise PayloadValueError(f"Sweep axis is {axis}, allowed 0 (azimuth) or 1 (elevation)")
        it = iter(ticks)
        return _make_sweep(axis, index, sync, period, tuple(map(_make_pulse, it, it, it)), base, flags,
                           seq, device)


_SWEEP_SETTERS = _slot_setters(Sweep, ("axis", "sweep_index", "sync_tick", "period_ticks", "pulses",
                                        "base_station", "flags", "seq", "device"))


def _make_sweep(axis, sweep_index, sync_tick, period_ticks, pulses, base_station, flags, seq, device) -> Sweep:
    s_axis, s_index, s_sync, s_period, s_pulses, s_base, s_flags, s_seq, s_device = _SWEEP_SETTERS
    sweep = _new(Sweep)
    s_axis(sweep, axis)
    s_index(sweep, sweep_index)
    s_sync(sweep, sync_tick)
    s_period(sweep, period_ticks)
    s_pulses(sweep, pulses)
    s_base(sweep, base_station)
    s_flags(sweep, flags)
    s_seq(sweep, seq)
    s_device(sweep, device)
    return sweep


@dataclass(frozen=True, slots=True)
class Status(_Message):
    """The board's health counters; every counter only grows until ResetCounters."""

    edges_captured: int = 0
    captures_overwritten: int = 0
    syncs_decoded: int = 0
    syncs_rejected: int = 0
    uart_overruns: int = 0
    timer_wraps: int = 0
    uptime_ticks: int = 0
    TYPE = MessageType.STATUS

    def pack(self) -> bytes:
        """Payload bytes."""
        return _STATUS.pack(self.edges_captured, self.captures_overwritten, self.syncs_decoded,
                            self.syncs_rejected, self.uart_overruns, self.timer_wraps, self.uptime_ticks)

    @classmethod
    def unpack(cls, payload: bytes, seq: int, device: int) -> Status:
        """Message from payload bytes."""
        _check_len(payload, _STATUS.size, "Status")
        return cls(*_STATUS.unpack(payload), seq=seq, device=device)


@dataclass(frozen=True, slots=True)
class _Token(_Message):
    token: int = 0

    def pack(self) -> bytes:
        """Payload bytes."""
        return _U32.pack(self.token)

    @classmethod
    def unpack(cls, payload: bytes, seq: int, device: int):
        """Message from payload bytes."""
        _check_len(payload, _U32.size, cls.__name__)
        return cls(_U32.unpack(payload)[0], seq=seq, device=device)


@dataclass(frozen=True, slots=True)
class Ping(_Token):
    """Host asks the board to echo a token."""

    TYPE = MessageType.PING


@dataclass(frozen=True, slots=True)
class Pong(_Token):
    """Board echoes a Ping's token."""

    TYPE = MessageType.PONG


@dataclass(frozen=True, slots=True)
class _Empty(_Message):
    def pack(self) -> bytes:
        """Payload bytes (none)."""
        return b""

    @classmethod
    def unpack(cls, payload: bytes, seq: int, device: int):
        """Message from payload bytes."""
        _check_len(payload, 0, cls.__name__)
        return cls(seq=seq, device=device)


@dataclass(frozen=True, slots=True)
class GetInfo(_Empty):
    """Host asks for DeviceInfo."""

    TYPE = MessageType.GET_INFO


@dataclass(frozen=True, slots=True)
class ResetCounters(_Empty):
    """Host asks the board to zero its Status counters (uptime excepted)."""

    TYPE = MessageType.RESET_COUNTERS


@dataclass(frozen=True, slots=True)
class SetStream(_Message):
    """Host chooses what the board streams: Sweeps (a StreamMode) and Status every N ms (0 = off)."""

    sweeps: int = StreamMode.PER_SWEEP
    status_interval_ms: int = 1000
    TYPE = MessageType.SET_STREAM

    def pack(self) -> bytes:
        """Payload bytes."""
        return _SET_STREAM.pack(self.sweeps, self.status_interval_ms)

    @classmethod
    def unpack(cls, payload: bytes, seq: int, device: int) -> SetStream:
        """Message from payload bytes."""
        _check_len(payload, _SET_STREAM.size, "SetStream")
        sweeps, interval = _SET_STREAM.unpack(payload)
        if sweeps > StreamMode.PER_PULSE:
            raise PayloadValueError(f"SetStream sweeps is {sweeps}, allowed 0 (off), 1 (per sweep), 2 "
                                    f"(per revolution) or 3 (per pulse)")
        return cls(sweeps, interval, seq=seq, device=device)


@dataclass(frozen=True, slots=True)
class Ack(_Message):
    """Board accepted the command of this type and sequence number."""

    command_type: int = 0
    command_seq: int = 0
    TYPE = MessageType.ACK

    def pack(self) -> bytes:
        """Payload bytes."""
        return _ACK.pack(self.command_type, self.command_seq)

    @classmethod
    def unpack(cls, payload: bytes, seq: int, device: int) -> Ack:
        """Message from payload bytes."""
        _check_len(payload, _ACK.size, "Ack")
        return cls(*_ACK.unpack(payload), seq=seq, device=device)


@dataclass(frozen=True, slots=True)
class Nack(_Message):
    """Board refused the command of this type and sequence number, for a NackReason."""

    command_type: int = 0
    command_seq: int = 0
    reason: int = NackReason.BAD_FRAME
    TYPE = MessageType.NACK

    def pack(self) -> bytes:
        """Payload bytes."""
        return _NACK.pack(self.command_type, self.command_seq, self.reason)

    @classmethod
    def unpack(cls, payload: bytes, seq: int, device: int) -> Nack:
        """Message from payload bytes."""
        _check_len(payload, _NACK.size, "Nack")
        return cls(*_NACK.unpack(payload), seq=seq, device=device)


@dataclass(frozen=True, slots=True)
class BaseStationInfo(_Message):
    """A base station's calibration record as its sync broadcast carried it (v1.1), forwarded by the board.

    Integers: rotor rate in mHz, each rotor axis' offset in µm (x, y, z, base frame), each fan's tilt
    about its central ray in µrad; R1 is the azimuth rotor, R2 the elevation rotor (docs/protocol.md §3.8).
    """

    base_station: int
    rotor_rate_mhz: int
    r1_offset_um: tuple[int, int, int]
    r2_offset_um: tuple[int, int, int]
    r1_tilt_urad: int
    r2_tilt_urad: int
    TYPE = MessageType.BASE_STATION_INFO

    def pack(self) -> bytes:
        """Payload bytes."""
        return _BASE_STATION_INFO.pack(self.base_station, self.rotor_rate_mhz, *self.r1_offset_um,
                                       *self.r2_offset_um, self.r1_tilt_urad, self.r2_tilt_urad)

    @classmethod
    def unpack(cls, payload: bytes, seq: int, device: int) -> BaseStationInfo:
        """Message from payload bytes."""
        _check_len(payload, _BASE_STATION_INFO.size, "BaseStationInfo")
        station, rate, *values = _BASE_STATION_INFO.unpack(payload)
        return cls(station, rate, tuple(values[0:3]), tuple(values[3:6]), values[6], values[7],
                   seq=seq, device=device)


@dataclass(frozen=True, slots=True)
class SweepStart(_Message):
    """A sweep window opened (v1.2, per-pulse streaming): a Sweep's header without its pulses.

    The Crossings that follow name it by ``sweep_index`` & 0xFFFF and by axis and base station.
    """

    axis: int
    base_station: int
    sweep_index: int
    sync_tick: int          # as Sweep.sync_tick (64-bit)
    period_ticks: int       # as Sweep.period_ticks
    TYPE = MessageType.SWEEP_START

    def pack(self) -> bytes:
        """Payload bytes."""
        return _SWEEP_START.pack(self.axis, self.base_station, self.sweep_index, self.sync_tick,
                                 self.period_ticks)

    @classmethod
    def unpack(cls, payload: bytes, seq: int, device: int) -> SweepStart:
        """Message from payload bytes."""
        _check_len(payload, _SWEEP_START.size, "SweepStart")
        axis, station, index, sync, period = _SWEEP_START.unpack(payload)
        if axis > Axis.ELEVATION:
            raise PayloadValueError(f"SweepStart axis is {axis}, allowed 0 (azimuth) or 1 (elevation)")
        if cls is not SweepStart:
            return cls(axis, station, index, sync, period, seq=seq, device=device)
        s_axis, s_station, s_index, s_sync, s_period, s_seq, s_device = _SWEEP_START_SETTERS
        start = _new(SweepStart)     # per pulse: one per sweep window, built slot by slot (see _slot_setters)
        s_axis(start, axis)
        s_station(start, station)
        s_index(start, index)
        s_sync(start, sync)
        s_period(start, period)
        s_seq(start, seq)
        s_device(start, device)
        return start


CROSSING_WIDTH_MAX = 0xFFFF  # Crossing.width saturates here


@dataclass(frozen=True, slots=True)
class Crossing(_Message):
    """One sensor's laser pulse in an open sweep window, sent as soon as it is complete (v1.2, per pulse).

    ``rise`` counts ticks as a Sweep's pulse rise does (after this sensor's own capture of the sync's
    reference); ``width`` is fall - rise, saturated at 0xFFFF, and 0 with NO_FALL; ``sweep_index`` is the
    low 16 bits of its SweepStart's index. On the wire axis and station share one byte.
    """

    sensor: int
    axis: int
    base_station: int
    flags: int              # PulseFlags: SEEN always; MULTIPLE from the second pulse of a sensor in a window
    sweep_index: int        # low 16 bits of the window's sweep_index
    rise: int
    width: int
    TYPE = MessageType.CROSSING

    def pack(self) -> bytes:
        """Payload bytes."""
        return _CROSSING.pack(self.sensor, self.axis | (self.base_station << 1), self.flags,
                              self.sweep_index & 0xFFFF, self.rise, self.width)

    @classmethod
    def unpack(cls, payload: bytes, seq: int, device: int) -> Crossing:
        """Message from payload bytes."""
        _check_len(payload, _CROSSING.size, "Crossing")
        sensor, where, flags, index, rise, width = _CROSSING.unpack(payload)
        if where > 0x07:
            raise PayloadValueError(f"Crossing axis/station byte is 0x{where:02X}, allowed bit 0 (axis) and "
                                    f"bits 1-2 (station 0-3), bits 3-7 zero")
        if cls is not Crossing:
            return cls(sensor, where & 1, where >> 1, flags, index, rise, width, seq=seq, device=device)
        # per pulse: one per sensor and sweep, built slot by slot (see _slot_setters)
        c_sensor, c_axis, c_station, c_flags, c_index, c_rise, c_width, c_seq, c_device = _CROSSING_SETTERS
        crossing = _new(Crossing)
        c_sensor(crossing, sensor)
        c_axis(crossing, where & 1)
        c_station(crossing, where >> 1)
        c_flags(crossing, flags)
        c_index(crossing, index)
        c_rise(crossing, rise)
        c_width(crossing, width)
        c_seq(crossing, seq)
        c_device(crossing, device)
        return crossing


_SWEEP_START_SETTERS = _slot_setters(SweepStart, ("axis", "base_station", "sweep_index", "sync_tick", "period_ticks",
                                                  "seq", "device"))
_CROSSING_SETTERS = _slot_setters(Crossing, ("sensor", "axis", "base_station", "flags", "sweep_index", "rise", "width",
                                             "seq", "device"))


MESSAGE_CLASSES = {cls.TYPE: cls for cls in
                   (DeviceInfo, Sweep, Status, Pong, Ack, Nack, BaseStationInfo, SweepStart, Crossing, Ping,
                    GetInfo, SetStream, ResetCounters)}
COMMAND_FLAG = 0x80  # set in the type code of every host-to-board command
REPLY_TYPE = {  # every command gets exactly one reply, of this type (or a Nack)
    MessageType.GET_INFO: MessageType.DEVICE_INFO,
    MessageType.PING: MessageType.PONG,
    MessageType.SET_STREAM: MessageType.ACK,
    MessageType.RESET_COUNTERS: MessageType.ACK,
}
Message = (DeviceInfo | Sweep | Status | Pong | Ack | Nack | BaseStationInfo | SweepStart | Crossing | Ping
           | GetInfo | SetStream | ResetCounters)
