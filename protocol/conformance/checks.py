"""The conformance checks: pure functions from a recorded Exchange to a PASS/FAIL with its evidence."""
from __future__ import annotations

import dataclasses
import statistics
from collections import Counter
from dataclasses import dataclass, fields

from ..framing import DecodeError, is_command, seq_gap
from ..broadcast import FRAME_BITS, OFFSET_UNIT_UM, TILT_UNIT_URAD
from ..messages import (PROTOCOL_VERSION, Ack, Axis, BaseStationInfo, Channel, Crossing, DeviceInfo, Nack, NackReason,
                        PulseFlags, Status, Sweep, SweepStart)
from .exchange import ACKED, MALFORMED, Exchange

DEFAULT_PERIOD_TOLERANCE = 0.02  # a base station's speed control holds its rate far tighter than 2 %
MAX_LISTED = 3                   # violations quoted in full; the rest are counted


@dataclass(frozen=True, slots=True)
class CheckResult:
    """One check's outcome: its name, what it checks, PASS or FAIL, and the evidence either way."""

    name: str
    description: str
    passed: bool
    evidence: str


def _result(name: str, description: str, problems: list[str], ok_evidence: str) -> CheckResult:
    if not problems:
        return CheckResult(name, description, True, ok_evidence)
    listed = "; ".join(problems[:MAX_LISTED])
    more = f" (+{len(problems) - MAX_LISTED} more)" if len(problems) > MAX_LISTED else ""
    return CheckResult(name, description, False, listed + more)


def device_info_of(exchange: Exchange) -> DeviceInfo | None:
    """The DeviceInfo that answered the first GetInfo, if any."""
    for sent in exchange.probes("get_info")[:1]:
        reply = exchange.first_reply(sent)
        if reply and isinstance(reply[1].item, DeviceInfo):
            return reply[1].item
    return None


def _ms(seconds: float) -> str:
    return f"{seconds * 1e3:.0f} ms"


def check_device_info(exchange: Exchange) -> CheckResult:
    """GetInfo is answered with a DeviceInfo within the timeout, and its fields make sense."""
    name, description = "device_info", f"GetInfo answered with a valid DeviceInfo within {exchange.timeout_s:g} s"
    sent = exchange.probes("get_info")[0]
    reply = exchange.first_reply(sent)
    if reply is None:
        return CheckResult(name, description, False, f"no DeviceInfo within {exchange.timeout_s:g} s of GetInfo")
    received = reply[1]
    info, latency = received.item, received.time - sent.time
    if not isinstance(info, DeviceInfo):
        return CheckResult(name, description, False, f"GetInfo answered with {info} instead of a DeviceInfo")
    problems = []
    if latency > exchange.timeout_s:
        problems.append(f"DeviceInfo took {_ms(latency)}, more than the {exchange.timeout_s:g} s timeout")
    if info.protocol_version != PROTOCOL_VERSION:
        problems.append(f"protocol_version {info.protocol_version}, this suite checks {PROTOCOL_VERSION}")
    for field in ("timer_clock_hz", "rotor_rate_mhz", "uart_baud"):
        if getattr(info, field) <= 0:
            problems.append(f"{field} is {getattr(info, field)}, must be > 0")
    if not info.channels:
        problems.append("no sensors (channels is empty)")
    for i, code in enumerate(info.channels):
        if Channel.CT16B1_CAP0 < code < Channel.GPIO:
            problems.append(f"sensor {i} channel code {code}: allowed 0-3 (timer CAP0) or 0x10+n (GPIO pin n)")
    repeated = [code for code, n in Counter(info.channels).items() if n > 1]
    if repeated:
        problems.append(f"channel(s) {repeated} used by several sensors; each input captures one sensor")
    channels = ", ".join(_channel_name(c) for c in info.channels)
    evidence = (f"DeviceInfo after {_ms(latency)}: firmware {'.'.join(map(str, info.firmware_version))}, "
                f"protocol {info.protocol_version}, {info.timer_clock_hz} Hz / (PR {info.prescaler} + 1), "
                f"{info.sensor_count} sensors on {channels}, rotor {info.rotor_rate_mhz / 1000:g} Hz, "
                f"{info.uart_baud} baud")
    return _result(name, description, problems, evidence)


def _channel_name(code: int) -> str:
    if code >= Channel.GPIO:
        return f"GPIO{code - Channel.GPIO}"
    return Channel(code).name if code in Channel._value2member_map_ else f"invalid code {code}"


def _check_replies(exchange: Exchange, names: tuple[str, ...]) -> tuple[list[str], list[str]]:
    """Problems and per-probe evidence for probes that must be answered within the timeout."""
    problems, evidence = [], []
    for name in names:
        for sent in exchange.probes(name):
            probe = sent.probe
            reply = exchange.first_reply(sent)
            if reply is None:
                problems.append(f"{probe.description}: no reply within {exchange.timeout_s:g} s")
                continue
            item, latency = reply[1].item, reply[1].time - sent.time
            if latency > exchange.timeout_s:
                problems.append(f"{probe.description}: reply after {_ms(latency)}, timeout {exchange.timeout_s:g} s")
            elif probe.reason is not None and not (isinstance(item, Nack) and item.reason == probe.reason):
                got = (f"Nack {_reason(item.reason)}" if isinstance(item, Nack) else type(item).__name__)
                problems.append(f"{probe.description}: {got}, expected Nack {probe.reason.name}")
            elif probe.reason is None and isinstance(item, Nack):
                problems.append(f"{probe.description}: refused with Nack {_reason(item.reason)}")
            else:
                evidence.append(f"{probe.name} {_ms(latency)}")
    return problems, evidence


def _reason(code: int) -> str:
    return NackReason(code).name if code in NackReason._value2member_map_ else f"reason {code}"


def check_ping(exchange: Exchange) -> CheckResult:
    """Every Ping is answered by a Pong echoing its token within the timeout."""
    problems, evidence = _check_replies(exchange, ("ping",))
    count = len(exchange.probes("ping"))
    return _result("ping", f"every Ping answered with its token within {exchange.timeout_s:g} s", problems,
                   f"{count}/{count} Pings answered with their token ({', '.join(evidence)})")


def check_acks(exchange: Exchange) -> CheckResult:
    """SetStream and ResetCounters get exactly one Ack; no Ack/Nack answers nothing or answers twice."""
    problems, evidence = _check_replies(exchange, ACKED)
    replies = Counter((r.item.command_type, r.item.command_seq) for r in exchange.received
                      if isinstance(r.item, (Ack, Nack)))
    expected = {(s.probe.command_type, s.probe.command_seq) for s in exchange.sent}
    for key, n in replies.items():
        if key not in expected:
            problems.append(f"{n} unsolicited Ack/Nack for type 0x{key[0]:02x} seq {key[1]}")
        elif n > 1:
            problems.append(f"{n} replies to the command of type 0x{key[0]:02x} seq {key[1]}, expected one")
    return _result("acks", "SetStream and ResetCounters each get exactly one Ack; no stray Ack/Nack", problems,
                   f"{len(evidence)} commands acknowledged once ({', '.join(evidence)}); no stray replies")


def check_nacks(exchange: Exchange) -> CheckResult:
    """Each malformed command is refused with a Nack naming the right reason, not silence."""
    problems, evidence = _check_replies(exchange, MALFORMED)
    return _result("nack_malformed", "malformed commands (bad length, value, type, version, CRC) get the right Nack",
                   problems, f"{len(evidence)} malformed commands refused with the right reason "
                             f"({', '.join(evidence)})")


def check_frames(exchange: Exchange) -> CheckResult:
    """Every frame from the board decodes, is a board-to-host type and comes from one device."""
    errors = [(r.time, r.item) for r in exchange.received if isinstance(r.item, DecodeError)]
    messages = [r.item for r in exchange.received if not isinstance(r.item, DecodeError)]
    problems = []
    if errors:
        causes = Counter(item.cause.value for _, item in errors)
        problems.append(f"{len(errors)} of {len(errors) + len(messages)} frames dropped "
                        f"({', '.join(f'{c} x{n}' for c, n in causes.items())})")
    commands = [m for m in messages if is_command(m)]
    if commands:
        problems.append(f"{len(commands)} host-to-board messages received from the board "
                        f"(first: {type(commands[0]).__name__}); is the port echoing?")
    devices = sorted({m.device for m in messages})
    if len(devices) > 1:
        problems.append(f"frames from several device ids {devices} on one port")
    problems += [f"{item.cause.value} at {t:.3f} s ({item.size} bytes: {item.detail})" for t, item in errors]
    skipped = f"; {exchange.discarded} bytes of a frame in flight skipped on connect" if exchange.discarded else ""
    return _result("frames_valid", "every frame decodes (COBS, CRC, version, length, type, payload)", problems,
                   f"{len(messages)} frames, all valid, device {devices[0] if devices else '-'}{skipped}")


def check_sequence(exchange: Exchange) -> CheckResult:
    """Sequence numbers run on by one per frame; a gap is acceptable only where damaged frames were dropped."""
    last: dict[int, int] = {}
    dropped_since = 0
    explained, problems, count = [], [], 0
    for received in exchange.received:
        item = received.item
        if isinstance(item, DecodeError):
            dropped_since += 1
            continue
        if is_command(item):
            continue  # our own commands echoed back: frames_valid reports them
        count += 1
        previous = last.get(item.device)
        if previous is not None:
            gap = seq_gap(previous, item.seq)
            if gap and dropped_since:
                explained.append(f"{previous}->{item.seq}")
            elif gap == 0xFFFF:
                problems.append(f"seq {item.seq} repeated at {received.time:.3f} s")
            elif gap:
                problems.append(f"seq jumped {previous}->{item.seq} at {received.time:.3f} s ({gap} missing) "
                                f"with no damaged frame received in between")
        last[item.device] = item.seq
        dropped_since = 0
    note = f"; {len(explained)} gaps where damaged frames were dropped ({', '.join(explained[:MAX_LISTED])})" \
        if explained else ""
    return _result("sequence", "sequence numbers continuous (+1 per frame, u16 wrap) or the gap is reported",
                   problems, f"{count} frames in sequence{note}")



def _window_order_problems(at: str, before, window) -> list[str]:
    """One station's windows (Sweeps, or per pulse SweepStarts) after ``before``: the index advances,
    its parity follows the axis, the sync tick moves on."""
    if before is None:
        return []
    problems = []
    step = (window.sweep_index - before.sweep_index) & 0xFFFFFFFF
    if not 0 < step < 0x80000000:
        problems.append(f"{at}: sweep index {before.sweep_index}->{window.sweep_index} does not advance")
    elif (window.axis != before.axis) != (step % 2 == 1):
        problems.append(f"{at}: axis {Axis(window.axis).name} after {Axis(before.axis).name} "
                        f"{step} window(s) earlier; axes must alternate")
    if window.sync_tick <= before.sync_tick:
        problems.append(f"{at}: sync tick {window.sync_tick} not after {before.sync_tick}")
    return problems

def check_sweeps(exchange: Exchange, period_tolerance: float = DEFAULT_PERIOD_TOLERANCE) -> CheckResult:
    """Sweeps: sensor count, period near nominal, ticks inside the period, axes alternating by index."""
    name = "sweeps"
    description = (f"Sweeps plausible: axes alternate, period within {period_tolerance:.1%} of nominal, "
                   f"ticks inside the period, sensor count as DeviceInfo")
    info = device_info_of(exchange)
    if info is None:
        return CheckResult(name, description, False, "no DeviceInfo to compare Sweeps against")
    sweeps = [r for r in exchange.received if isinstance(r.item, Sweep)]
    if len(sweeps) < 2:
        return CheckResult(name, description, False,
                           f"{len(sweeps)} Sweeps received while streaming; at least 2 are needed "
                           f"(is the board under a running base station?)")
    if not (info.tick_hz > 0 and info.rotor_rate_mhz > 0):
        return CheckResult(name, description, False,
                           f"{len(sweeps)} Sweeps but no nominal period to check them against: DeviceInfo says "
                           f"timer_clock_hz {info.timer_clock_hz}, rotor_rate_mhz {info.rotor_rate_mhz}")
    nominal = info.tick_hz * 1000 / info.rotor_rate_mhz
    problems = []
    previous: dict[tuple[int, int], Sweep] = {}
    for received in sweeps:
        sweep, at = received.item, f"sweep {received.item.sweep_index} at {received.time:.3f} s"
        if len(sweep.pulses) != info.sensor_count:
            problems.append(f"{at}: {len(sweep.pulses)} sensors, DeviceInfo says {info.sensor_count}")
        if abs(sweep.period_ticks - nominal) > period_tolerance * nominal:
            problems.append(f"{at}: period {sweep.period_ticks} ticks, nominal {nominal:.0f} "
                            f"({sweep.period_ticks / nominal - 1:+.1%})")
        for i, pulse in enumerate(sweep.pulses):
            problem = _pulse_problem(pulse, sweep.period_ticks)
            if problem:
                problems.append(f"{at} sensor {i}: {problem}")
        key = (sweep.device, sweep.base_station)
        problems += _window_order_problems(at, previous.get(key), sweep)
        previous[key] = sweep
    median = statistics.median(r.item.period_ticks for r in sweeps)
    return _result(name, description, problems,
                   f"{len(sweeps)} Sweeps, median period {median:.0f} ticks (nominal {nominal:.0f}, "
                   f"{median / nominal - 1:+.3%}), axes alternate, all ticks inside the period")


def _pulse_problem(pulse, period: int) -> str:
    if not pulse.flags & PulseFlags.SEEN:
        return "" if pulse.rise == pulse.fall == 0 else f"not seen but rise {pulse.rise}, fall {pulse.fall} (must be 0)"
    if not pulse.rise < period:
        return f"rise {pulse.rise} outside the period of {period} ticks"
    if pulse.flags & PulseFlags.NO_FALL:
        return "" if pulse.fall == 0 else f"NO_FALL but fall {pulse.fall} (must be 0)"
    if not pulse.rise <= pulse.fall < period:
        return f"fall {pulse.fall} not between rise {pulse.rise} and the period {period}"
    return ""


_COUNTERS = tuple(f.name for f in fields(Status) if f.name not in ("seq", "device"))


def check_status(exchange: Exchange) -> CheckResult:
    """Status counters never decrease, except the resettable ones across an acknowledged ResetCounters."""
    name, description = "status_counters", "Status counters never decrease (except across ResetCounters)"
    resets = set()
    for sent in exchange.probes("reset_counters"):
        reply = exchange.first_reply(sent)
        if reply and isinstance(reply[1].item, Ack):
            resets.add(reply[0])
    statuses = [(i, r) for i, r in enumerate(exchange.received) if isinstance(r.item, Status)]
    if len(statuses) < 2:
        return CheckResult(name, description, False,
                           f"{len(statuses)} Status received; SetStream asked for one every few hundred ms")
    problems = []
    (last_index, last), reset_seen = statuses[0], 0
    for index, received in statuses[1:]:
        reset = any(last_index < r < index for r in resets)
        reset_seen += reset
        for counter in _COUNTERS:
            before, now = getattr(last.item, counter), getattr(received.item, counter)
            if now < before and (counter == "uptime_ticks" or not reset):
                problems.append(f"{counter} fell {before}->{now} at {received.time:.3f} s")
        last_index, last = index, received
    return _result(name, description, problems,
                   f"{len(statuses)} Status, no counter decreased ({reset_seen} ResetCounters in between)")


def check_base_station_info(exchange: Exchange, period_tolerance: float = DEFAULT_PERIOD_TOLERANCE) -> CheckResult:
    """v1.1: a forwarded broadcast names the Sweeps' station and the nominal rotor rate, in the broadcast's units."""
    name = "base_station_info"
    description = "BaseStationInfo (v1.1, optional) consistent with the Sweeps, DeviceInfo and the broadcast's units"
    infos = [r for r in exchange.received if isinstance(r.item, BaseStationInfo)]
    if not infos:
        span = exchange.received[-1].time - exchange.received[0].time if exchange.received else 0.0
        return CheckResult(name, description, True,
                           f"none in {span:.1f} s (optional: a v1.0 board or a base station that does not broadcast "
                           f"sends none; one broadcast frame takes {FRAME_BITS} syncs, 7.5 s at 15 Hz, so "
                           f"--duration 16 sees one)")
    info = device_info_of(exchange)
    stations = {r.item.base_station for r in exchange.received if isinstance(r.item, Sweep)}
    problems, first = [], {}
    for received in infos:
        record, at = received.item, f"BaseStationInfo at {received.time:.3f} s"
        if stations and record.base_station not in stations:
            problems.append(f"{at}: base station {record.base_station}, the Sweeps come from {sorted(stations)}")
        if info is not None and abs(record.rotor_rate_mhz - info.rotor_rate_mhz) > period_tolerance * info.rotor_rate_mhz:
            problems.append(f"{at}: rotor rate {record.rotor_rate_mhz} mHz, DeviceInfo's nominal {info.rotor_rate_mhz}")
        offsets = record.r1_offset_um + record.r2_offset_um
        if any(v % OFFSET_UNIT_UM or abs(v) > 32767 * OFFSET_UNIT_UM for v in offsets):
            problems.append(f"{at}: offsets {offsets} um are not i16 counts of the broadcast's {OFFSET_UNIT_UM} um")
        tilts = (record.r1_tilt_urad, record.r2_tilt_urad)
        if any(v % TILT_UNIT_URAD or abs(v) > 32767 * TILT_UNIT_URAD for v in tilts):
            problems.append(f"{at}: tilts {tilts} urad are not i16 counts of the broadcast's {TILT_UNIT_URAD} urad")
        content = dataclasses.replace(record, seq=0)
        if first.setdefault(record.base_station, content) != content:
            problems.append(f"{at}: differs from the first record of base station {record.base_station}")
    r = infos[0].item
    return _result(name, description, problems,
                   f"{len(infos)} BaseStationInfo, first at {infos[0].time:.3f} s: station {r.base_station}, "
                   f"{r.rotor_rate_mhz / 1000:g} Hz, R1 axis {r.r1_offset_um} um, R2 axis {r.r2_offset_um} um, "
                   f"tilts {r.r1_tilt_urad} / {r.r2_tilt_urad} urad")


def _acked_at(exchange: Exchange, name: str) -> tuple[int | None, object]:
    """The index of the reply to the first probe ``name`` (None: unanswered) and the reply."""
    for sent in exchange.probes(name)[:1]:
        reply = exchange.first_reply(sent)
        if reply is not None:
            return reply[0], reply[1].item
    return None, None


def check_per_pulse(exchange: Exchange, period_tolerance: float = DEFAULT_PERIOD_TOLERANCE) -> CheckResult:
    """v1.2: per pulse, each window's SweepStart before its Crossings, the Crossings inside their window, no
    Sweeps; per sweep again afterwards. A board refusing per pulse with Nack BAD_VALUE (1.0, 1.1) passes."""
    name = "per_pulse"
    description = ("SetStream per pulse (v1.2, optional): SweepStart before its Crossings, Crossings in their "
                   "window, no Sweeps; per sweep restored after")
    start, reply = _acked_at(exchange, "per_pulse")
    if start is None:
        return CheckResult(name, description, False, f"SetStream(PER_PULSE): no reply within {exchange.timeout_s:g} s")
    if isinstance(reply, Nack):
        if reply.reason == NackReason.BAD_VALUE:
            return CheckResult(name, description, True, "refused with Nack BAD_VALUE: a board without per-pulse "
                                                        "streaming (protocol 1.0 or 1.1), as §3.6 allows")
        return CheckResult(name, description, False, f"SetStream(PER_PULSE) refused with Nack {_reason(reply.reason)}; "
                                                     f"a board without per pulse answers BAD_VALUE")
    end, back = _acked_at(exchange, "per_sweep_again")
    stop = end if end is not None else len(exchange.received)
    info = device_info_of(exchange)
    nominal = info.tick_hz * 1000 / info.rotor_rate_mhz if info and info.tick_hz > 0 and info.rotor_rate_mhz > 0 else 0
    problems: list[str] = []
    windows: dict[tuple[int, int, int], SweepStart] = {}   # (device, station, axis | index & 0xFFFF << 1)
    last_start: dict[tuple[int, int], SweepStart] = {}
    seen: set[tuple] = set()
    starts = crossings = 0
    for received in exchange.received[start + 1:stop]:
        item, at = received.item, f"at {received.time:.3f} s"
        if isinstance(item, Sweep):
            problems.append(f"Sweep {item.sweep_index} {at} while per pulse (only SweepStart and Crossing)")
        elif isinstance(item, SweepStart):
            starts += 1
            key = (item.device, item.base_station)
            problems += _window_order_problems(f"SweepStart {at}", last_start.get(key), item)
            if nominal and abs(item.period_ticks - nominal) > period_tolerance * nominal:
                problems.append(f"SweepStart {at}: period {item.period_ticks} ticks, nominal {nominal:.0f}")
            last_start[key] = item
            windows[(item.device, item.base_station, item.axis | (item.sweep_index & 0xFFFF) << 1)] = item
        elif isinstance(item, Crossing):
            crossings += 1
            window = windows.get((item.device, item.base_station, item.axis | item.sweep_index << 1))
            where = f"Crossing of sensor {item.sensor} {at} (station {item.base_station}, index {item.sweep_index})"
            if window is None:
                problems.append(f"{where}: no SweepStart of its window before it")
                continue
            if info is not None and item.sensor >= info.sensor_count:
                problems.append(f"{where}: sensor {item.sensor}, DeviceInfo says {info.sensor_count} sensors")
            if not item.flags & PulseFlags.SEEN:
                problems.append(f"{where}: no SEEN flag")
            if not item.rise < window.period_ticks:
                problems.append(f"{where}: rise {item.rise} outside its window's period of {window.period_ticks} ticks")
            if item.flags & PulseFlags.NO_FALL and item.width:
                problems.append(f"{where}: NO_FALL but width {item.width} (must be 0)")
            pulse = (item.device, item.base_station, item.axis, window.sweep_index, item.sensor)
            if pulse in seen and not item.flags & PulseFlags.MULTIPLE:
                problems.append(f"{where}: not the sensor's first in its window, but no MULTIPLE flag")
            seen.add(pulse)
    if not problems and not (starts and crossings):
        problems.append(f"{starts} SweepStart and {crossings} Crossings while per pulse; at least one of each is "
                        f"needed (is the board under a running base station?)")
    if end is None:
        problems.append(f"SetStream(PER_SWEEP) after per pulse: no reply within {exchange.timeout_s:g} s")
    else:
        after = [r.item for r in exchange.received[end + 1:]]
        stray = [m for m in after if isinstance(m, (SweepStart, Crossing))]
        if stray:
            problems.append(f"{len(stray)} SweepStart/Crossing after per sweep was acknowledged")
        if isinstance(back, Ack) and not any(isinstance(m, Sweep) for m in after):
            problems.append("no Sweep after per sweep was asked again: per sweep not restored")
    return _result(name, description, problems,
                   f"{starts} SweepStart and {crossings} Crossings, each after its window's SweepStart and inside "
                   f"its period; no Sweep while per pulse; Sweeps again after per sweep")


def run_checks(exchange: Exchange, *, period_tolerance: float = DEFAULT_PERIOD_TOLERANCE) -> list[CheckResult]:
    """Every conformance check over one recorded exchange, in report order; a check that cannot evaluate what
    the board sent is a FAIL saying why, and the others still run."""
    checks = [("device_info", check_device_info), ("ping", check_ping), ("frames_valid", check_frames),
              ("sequence", check_sequence), ("acks", check_acks), ("nack_malformed", check_nacks),
              ("sweeps", lambda ex: check_sweeps(ex, period_tolerance)), ("status_counters", check_status),
              ("base_station_info", lambda ex: check_base_station_info(ex, period_tolerance)),
              ("per_pulse", lambda ex: check_per_pulse(ex, period_tolerance))]
    results = []
    for name, check in checks:
        try:
            results.append(check(exchange))
        except Exception as exc:  # a board can send values no rule foresaw; that is its failure, not ours
            results.append(CheckResult(name, "the check could evaluate what the board sent", False,
                                       f"values the check cannot evaluate ({type(exc).__name__}: {exc})"))
    return results
