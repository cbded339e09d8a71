"""The conformance checks on the non-conforming boards they exist to catch: any malformed value is a FAIL with
evidence, never an exception; the other checks still run; arbitrary exchanges always give one result per check."""
import dataclasses

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol import DecodeError, DeviceInfo, ErrorCause, Status
from protocol.conformance import Exchange, Received, Sent, plan, run_checks
from protocol.framing import MAX_ENCODED
from tests.helpers.conformance_exchanges import INFO, exchange, reply_to
from tests.helpers.protocol_strategies import MESSAGES

CHECKS = ["device_info", "ping", "frames_valid", "sequence", "acks", "nack_malformed", "sweeps", "status_counters",
          "base_station_info", "per_pulse"]


def with_info(info):
    return exchange(answer=lambda p: info if p.name == "get_info" else reply_to(p))


def verdicts(ex):
    results = run_checks(ex)
    assert [r.name for r in results] == CHECKS
    return {r.name: r for r in results}


def test_channel_code_out_of_range_is_a_fail_with_evidence():
    results = verdicts(with_info(dataclasses.replace(INFO, channels=(0, 1, 7, 3))))
    assert not results["device_info"].passed
    assert "sensor 2 channel code 7" in results["device_info"].evidence
    assert results["ping"].passed and results["sweeps"].passed  # the other checks still ran


@pytest.mark.parametrize("field", ["rotor_rate_mhz", "timer_clock_hz"])
def test_zero_rates_while_streaming_fail_device_info_and_sweeps(field):
    results = verdicts(with_info(dataclasses.replace(INFO, **{field: 0})))
    assert not results["device_info"].passed and f"{field} is 0" in results["device_info"].evidence
    assert not results["sweeps"].passed and "no nominal period" in results["sweeps"].evidence
    assert results["status_counters"].passed


def test_a_check_that_cannot_evaluate_is_a_fail_and_the_rest_run(monkeypatch):
    from protocol.conformance import checks

    def broken(exchange):
        raise ArithmeticError("boom")
    monkeypatch.setattr(checks, "check_ping", broken)
    results = verdicts(exchange())
    assert not results["ping"].passed and "ArithmeticError: boom" in results["ping"].evidence
    assert all(r.passed for name, r in results.items() if name != "ping")


def test_bytes_without_any_delimiter_fail_frames_valid():
    ex = exchange()
    unterminated = Received(DecodeError(ErrorCause.OVERSIZE, 5000, "no delimiter"), 1.0)
    results = verdicts(dataclasses.replace(ex, received=ex.received + (unterminated,)))
    assert not results["frames_valid"].passed and "oversize" in results["frames_valid"].evidence


def test_the_runner_reports_a_stream_that_never_ends_a_frame():
    """A port that only ever sends non-zero bytes: the recorder turns them into an OVERSIZE at the end."""
    import serial
    from host.conformance import record_exchange

    class Babbler(serial.serial_for_url("loop://").__class__):
        def read(self, size=1):
            return b"\x07" * 64
    port = Babbler("loop://", timeout=0.01)
    ex = record_exchange(port, timeout_s=0.05, duration_s=0.2)
    results = verdicts(ex)
    assert not results["frames_valid"].passed and "no 0x00 delimiter" in results["frames_valid"].evidence
    assert ex.discarded + sum(r.item.size for r in ex.received if isinstance(r.item, DecodeError)) > MAX_ENCODED


board_message = st.one_of(*(MESSAGES[cls] for cls in MESSAGES if not cls.TYPE & 0x80))
decode_error = st.builds(DecodeError, st.sampled_from(list(ErrorCause)), st.integers(0, 10**6), st.text(max_size=5))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(items=st.lists(st.one_of(board_message, decode_error), max_size=30),
       times=st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=30, max_size=30),
       tolerance=st.floats(1e-6, 10))
def test_any_exchange_gives_a_result_per_check(items, times, tolerance):
    probes = plan(1.0)
    step = max(1, len(items) // len(probes))
    sent = tuple(Sent(p, i * 0.1, min(len(items), i * step)) for i, p in enumerate(probes))
    received = tuple(Received(item, t) for item, t in zip(items, times))
    results = run_checks(Exchange(sent, received, 0.5), period_tolerance=tolerance)
    assert [r.name for r in results] == CHECKS and all(isinstance(r.evidence, str) and r.evidence for r in results)


@settings(max_examples=60, deadline=None)
@given(info=MESSAGES[DeviceInfo], status=MESSAGES[Status])
def test_any_device_info_with_a_stream_gives_a_result_per_check(info, status):
    ex = with_info(info)
    ex = dataclasses.replace(ex, received=ex.received + (Received(status, 0.9),))
    assert list(verdicts(ex)) == CHECKS


@pytest.mark.parametrize("option, value", [("--timeout", "nan"), ("--period-tolerance", "nan"),
                                           ("--duration", "inf"), ("--timeout", "inf"), ("--baud", "0")])
def test_non_finite_arguments_are_refused(option, value, capsys):
    from dualsweep.cli import main
    with pytest.raises(SystemExit) as exit_:
        main(["conformance", "--port", "loop://", option, value])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert f"dualsweep conformance: error: argument {option}: {value}: allowed: " in err


def test_junit_is_written_even_when_the_port_cannot_be_opened(tmp_path, capsys):
    import xml.etree.ElementTree as ET
    from dualsweep.cli import main
    junit = tmp_path / "report.xml"
    assert main(["conformance", "--port", str(tmp_path / "no-such-tty"), "--junit", str(junit)]) == 2
    (case,) = ET.parse(junit).getroot().iter("testcase")
    assert case.get("name") == "port" and "cannot open port" in case.find("failure").get("message")
    assert "dualsweep conformance: error: cannot open port" in capsys.readouterr().err
