"""The pure conformance checks on hand-built exchanges: each rule of docs/protocol.md, its edge cases
(u16 wrap, ResetCounters, NO_FALL, late replies), and the evidence they print."""
import dataclasses

from protocol import Ack, DecodeError, ErrorCause, Nack, NackReason, PulseFlags, SensorPulse, Status, NOT_SEEN
from protocol.conformance import Received, run_checks
from protocol.conformance.checks import check_acks, check_nacks, check_sequence, check_status, check_sweeps
from tests.helpers.conformance_exchanges import PERIOD, SEEN, exchange, reply_to, sweep

def verdicts(ex):
    return {r.name: r.passed for r in run_checks(ex)}


def test_a_correct_exchange_passes_everything_across_the_seq_wrap():
    ex = exchange()
    assert [r.item.seq for r in ex.received[15:18]] == [65535, 0, 1]
    results = run_checks(ex)
    assert all(r.passed for r in results), [r for r in results if not r.passed]


def test_sequence_gap_without_damage_fails_and_with_damage_is_reported():
    ex = exchange()
    items = list(ex.received)
    del items[5]  # a frame silently missing
    result = check_sequence(dataclasses.replace(ex, received=tuple(items)))
    assert not result.passed and "1 missing" in result.evidence
    items.insert(5, Received(DecodeError(ErrorCause.CRC, 70, "CRC-32 mismatch"), 0.2))
    result = check_sequence(dataclasses.replace(ex, received=tuple(items)))
    assert result.passed and "1 gaps where damaged frames were dropped" in result.evidence


def test_repeated_seq_fails():
    ex = exchange()
    items = list(ex.received)
    items[6] = dataclasses.replace(items[6], item=dataclasses.replace(items[6].item, seq=items[5].item.seq))
    items = items[:7]
    assert not check_sequence(dataclasses.replace(ex, received=tuple(items))).passed


def test_sweep_rules():
    ok = [sweep(i) for i in range(4)]
    assert check_sweeps(exchange(stream=ok)).passed
    # A missed sweep window keeps the parity: index +2 on the same axis is fine, +1 on the same axis is not.
    assert check_sweeps(exchange(stream=[sweep(0), sweep(2), sweep(3)])).passed
    assert "axes must alternate" in check_sweeps(exchange(stream=[sweep(0), sweep(1, axis=0)])).evidence
    assert "does not advance" in check_sweeps(exchange(stream=[sweep(3), sweep(3)])).evidence
    late = sweep(1, period=int(PERIOD * 1.03))
    result = check_sweeps(exchange(stream=[sweep(0), late]))
    assert not result.passed and "+3.0%" in result.evidence
    assert check_sweeps(exchange(stream=[sweep(0), late]), period_tolerance=0.05).passed
    outside = (SensorPulse(PERIOD, PERIOD + 10, SEEN),) + (NOT_SEEN,) * 3
    assert "outside the period" in check_sweeps(exchange(stream=[sweep(0), sweep(1, pulses=outside)])).evidence
    backwards = (SensorPulse(500, 400, SEEN),) + (NOT_SEEN,) * 3
    assert "not between rise" in check_sweeps(exchange(stream=[sweep(0), sweep(1, pulses=backwards)])).evidence
    no_fall = (SensorPulse(500, 0, SEEN | PulseFlags.NO_FALL),) + (NOT_SEEN,) * 3
    assert check_sweeps(exchange(stream=[sweep(0), sweep(1, pulses=no_fall)])).passed
    ghost = (SensorPulse(500, 600, 0),) + (NOT_SEEN,) * 3
    assert "not seen but rise 500" in check_sweeps(exchange(stream=[sweep(0), sweep(1, pulses=ghost)])).evidence
    three = (NOT_SEEN,) * 3
    assert "3 sensors, DeviceInfo says 4" in check_sweeps(exchange(stream=[sweep(0), sweep(1, pulses=three)])).evidence
    assert "0 Sweeps received" in check_sweeps(exchange(stream=[])).evidence


def test_sweeps_need_device_info():
    ex = exchange(answer=lambda p: None if p.name == "get_info" else reply_to(p))
    v = verdicts(ex)
    assert not v["device_info"] and not v["sweeps"]


def test_status_counters_may_only_fall_across_an_acknowledged_reset():
    assert check_status(exchange()).passed  # 20 -> 0 across ResetCounters
    falls = [Status(10, uptime_ticks=5), Status(9, uptime_ticks=6)]
    result = check_status(exchange(statuses=falls))
    assert not result.passed and "edges_captured fell 10->9" in result.evidence
    uptime_back = [Status(10, uptime_ticks=5), Status(11, uptime_ticks=4)]
    assert "uptime_ticks fell" in check_status(exchange(statuses=uptime_back)).evidence
    refused = exchange(answer=lambda p: Nack(p.command_type, p.command_seq, NackReason.BAD_VALUE)
                       if p.name == "reset_counters" else reply_to(p))
    assert not check_status(refused).passed  # without the Ack, 20 -> 0 is a decrease


def test_nack_with_the_wrong_reason_or_late_fails():
    wrong = exchange(answer=lambda p: Nack(p.command_type, p.command_seq, NackReason.BAD_VALUE)
                     if p.name == "bad_length" else reply_to(p))
    result = check_nacks(wrong)
    assert not result.passed and "Nack BAD_VALUE, expected Nack BAD_LENGTH" in result.evidence
    late = exchange(delay=0.7)
    assert not check_nacks(late).passed and "timeout 0.5 s" in check_nacks(late).evidence


def test_duplicate_and_unsolicited_acks_fail():
    ex = exchange()
    ack = next(r for r in ex.received if isinstance(r.item, Ack))
    assert "2 replies" in check_acks(dataclasses.replace(ex, received=ex.received + (ack,))).evidence
    stray = Received(Ack(0x83, 999), 0.9)
    assert "unsolicited" in check_acks(dataclasses.replace(ex, received=ex.received + (stray,))).evidence


def test_a_board_that_parses_a_board_to_host_type_as_a_command_fails():
    # docs/protocol.md §4: a board knows only commands; a Status sent to it is an unknown type whatever
    # its payload, not a bad length
    parsing = exchange(answer=lambda p: Nack(p.command_type, p.command_seq, NackReason.BAD_LENGTH)
                       if p.name == "not_a_command" else reply_to(p))
    result = check_nacks(parsing)
    assert not result.passed and "Nack BAD_LENGTH, expected Nack UNKNOWN_TYPE" in result.evidence
    probe = next(s.probe for s in parsing.sent if s.probe.name == "not_a_command")
    assert probe.command_type == 0x03 and probe.data[-1] == 0


def test_base_station_info_is_optional_but_checked_when_sent():
    from protocol import BaseStationInfo
    from protocol.conformance.checks import check_base_station_info

    none = check_base_station_info(exchange())
    assert none.passed and "none in" in none.evidence and "7.5 s at 15 Hz" in none.evidence
    good = BaseStationInfo(0, 15_000, (0, 0, 0), (0, 0, -35_000), 1000, -1500)
    result = check_base_station_info(exchange(stream=[sweep(i) for i in range(6)] + [good, good]))
    assert result.passed and "R2 axis (0, 0, -35000) um" in result.evidence
    bad = {
        "base station 2, the Sweeps come from [0]": dataclasses.replace(good, base_station=2),
        "rotor rate 30000 mHz": dataclasses.replace(good, rotor_rate_mhz=30_000),
        "not i16 counts of the broadcast's 20 um": dataclasses.replace(good, r2_offset_um=(0, 0, -1750)),
        "not i16 counts of the broadcast's 10 urad": dataclasses.replace(good, r1_tilt_urad=1001),
    }
    for evidence, record in bad.items():
        result = check_base_station_info(exchange(stream=[sweep(i) for i in range(6)] + [record]))
        assert not result.passed and evidence in result.evidence, result.evidence
    changed = check_base_station_info(exchange(stream=[sweep(i) for i in range(6)] + [
        good, dataclasses.replace(good, r1_tilt_urad=990)]))
    assert not changed.passed and "differs from the first record" in changed.evidence


def test_per_pulse_rules():
    from protocol import Crossing, SweepStart
    from protocol.conformance.checks import check_per_pulse
    from tests.helpers.conformance_exchanges import per_pulse_stream
    ok = per_pulse_stream()
    result = check_per_pulse(exchange(per_pulse=ok))
    assert result.passed and "3 SweepStart and 12 Crossings" in result.evidence

    def evidence(per_pulse=None, **kw):
        result = check_per_pulse(exchange(per_pulse=per_pulse, **kw))
        assert not result.passed
        return result.evidence

    # a Crossing before its window's SweepStart, or naming a window never started
    assert "no SweepStart of its window before it" in evidence([ok[1], ok[0]] + ok[2:])
    assert "no SweepStart of its window before it" in evidence(ok + [dataclasses.replace(ok[1], sweep_index=40)])
    # the station or axis must match too: the same index of another station is another window
    assert "no SweepStart" in evidence(ok + [dataclasses.replace(ok[-1], base_station=2)])
    assert "no SweepStart" in evidence(ok + [dataclasses.replace(ok[-1], axis=1 - ok[-1].axis)])
    # rise beyond its window's period, NO_FALL with a width, a second pulse without MULTIPLE, no SEEN
    assert "outside its window's period" in evidence(ok + [dataclasses.replace(ok[-1], rise=PERIOD)])
    assert "NO_FALL but width 300" in evidence(ok + [dataclasses.replace(ok[-1], flags=SEEN | PulseFlags.NO_FALL)])
    assert "no MULTIPLE flag" in evidence(ok + [dataclasses.replace(ok[-2], flags=SEEN)])
    assert "no SEEN flag" in evidence(ok + [dataclasses.replace(ok[-2], flags=PulseFlags.MULTIPLE)])
    assert "sensor 4, DeviceInfo says 4 sensors" in evidence(ok + [dataclasses.replace(ok[-2], sensor=4)])
    # SweepStarts: the index must advance with the axes alternating, the sync tick too
    assert "does not advance" in evidence(ok + [ok[0]])
    assert "axes must alternate" in evidence(ok + [dataclasses.replace(ok[0], sweep_index=9)])
    # no Sweeps while per pulse; nothing per pulse after per sweep again, and Sweeps there
    assert "while per pulse" in evidence(ok + [sweep(9)])
    assert "after per sweep was acknowledged" in evidence(after_per_pulse=[sweep(9), ok[0]])
    assert "per sweep not restored" in evidence(after_per_pulse=[])
    assert "at least one of each" in evidence([])
    # the index wraps: a Crossing carries the low 16 bits of its window's
    big = 0x1_0000 + 6
    wrapped = [SweepStart(0, 0, big, 10**9, PERIOD), Crossing(0, 0, 0, SEEN, 6, 5, 400)]
    assert check_per_pulse(exchange(per_pulse=wrapped, after_per_pulse=[sweep(big + 1)])).passed


def test_per_pulse_refused_as_an_older_board_does():
    from protocol.conformance.checks import check_per_pulse

    def answer(probe):
        if probe.name == "per_pulse":
            return Nack(probe.command_type, probe.command_seq, NackReason.BAD_VALUE)
        return reply_to(probe)
    result = check_per_pulse(exchange(answer=answer, per_pulse=[]))
    assert result.passed and "protocol 1.0 or 1.1" in result.evidence
    unknown = lambda p: Nack(p.command_type, p.command_seq, NackReason.UNKNOWN_TYPE) if p.name == "per_pulse" else reply_to(p)
    result = check_per_pulse(exchange(answer=unknown, per_pulse=[]))
    assert not result.passed and "Nack UNKNOWN_TYPE" in result.evidence
    silent = lambda p: None if p.name == "per_pulse" else reply_to(p)
    assert "no reply within 0.5 s" in check_per_pulse(exchange(answer=silent, per_pulse=[])).evidence
