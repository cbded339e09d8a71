"""The conformance suite run end to end over real pseudo-terminals against a scripted board: a correct
board passes every check; each deliberately broken board fails exactly the check for its fault."""
import xml.etree.ElementTree as ET

import pytest

from dualsweep.cli import main
from protocol import Nack, NackReason, SetStream, StreamMode
from tests.helpers.protocol_fakeboard import FakeBoard as AnyModeBoard


class FakeBoard(AnyModeBoard):
    """The scripted board as a protocol 1.1 board: it refuses per pulse with Nack BAD_VALUE (§3.6)."""

    def _command(self, item) -> None:
        if isinstance(item, SetStream) and item.sweeps == StreamMode.PER_PULSE:
            self.commands.append(item)
            self._send(Nack(item.TYPE, item.seq, NackReason.BAD_VALUE))
            return
        super()._command(item)

CHECKS = ["device_info", "ping", "frames_valid", "sequence", "acks", "nack_malformed", "sweeps", "status_counters",
          "base_station_info", "per_pulse"]
ARGS = ["--timeout", "0.5", "--duration", "0.8"]  # the fake board answers in about 1 ms


def run_suite(board, capsys, tmp_path):
    junit = tmp_path / "conformance.xml"
    code = main(["conformance", "--port", board.path, *ARGS, "--junit", str(junit)])
    lines = capsys.readouterr().out.splitlines()
    verdicts = {line.split()[1]: line.split()[0] for line in lines if line.startswith(("PASS ", "FAIL "))}
    return code, verdicts, lines, ET.parse(junit).getroot()


def test_correct_board_passes_every_check(capsys, tmp_path):
    with FakeBoard() as board:
        code, verdicts, lines, junit = run_suite(board, capsys, tmp_path)
    assert verdicts == dict.fromkeys(CHECKS, "PASS"), "\n".join(lines)
    assert code == 0
    assert junit.get("tests") == "10" and junit.get("failures") == "0"
    assert [case.get("name") for case in junit.iter("testcase")] == CHECKS


@pytest.mark.parametrize("fault, failing, evidence", [
    ("bad_crc", "frames_valid", "crc"),
    ("skip_seq", "sequence", "with no damaged frame received in between"),
    ("wrong_period", "sweeps", "+10.0%"),
    ("no_pong", "ping", "no reply within 0.5 s"),
    ("no_nack", "nack_malformed", "no reply within 0.5 s"),
    ("counters_decrease", "status_counters", "edges_captured fell"),
])
def test_broken_board_fails_the_right_check(fault, failing, evidence, capsys, tmp_path):
    with FakeBoard({fault}) as board:
        code, verdicts, lines, junit = run_suite(board, capsys, tmp_path)
    expected = dict.fromkeys(CHECKS, "PASS") | {failing: "FAIL"}
    assert verdicts == expected, "\n".join(lines)
    assert code == 1
    (line,) = [line for line in lines if line.startswith(f"FAIL {failing} ")]
    assert evidence in line
    (case,) = [c for c in junit.iter("testcase") if c.find("failure") is not None]
    assert case.get("name") == failing and evidence in case.find("failure").get("message")


def test_a_board_that_acks_per_pulse_but_streams_sweeps_fails_per_pulse(capsys, tmp_path):
    with AnyModeBoard() as board:
        code, verdicts, lines, junit = run_suite(board, capsys, tmp_path)
    assert verdicts == dict.fromkeys(CHECKS, "PASS") | {"per_pulse": "FAIL"}, "\n".join(lines)
    (line,) = [line for line in lines if line.startswith("FAIL per_pulse ")]
    assert "while per pulse (only SweepStart and Crossing)" in line and code == 1


def test_port_that_cannot_be_opened_is_a_clear_error(capsys, tmp_path):
    code = main(["conformance", "--port", str(tmp_path / "no-such-tty"), *ARGS])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("dualsweep conformance: error: cannot open port") and "Traceback" not in err


def test_bad_arguments_are_refused(capsys):
    with pytest.raises(SystemExit):
        main(["conformance", "--port", "loop://", "--timeout", "-1"])
    assert "allowed: a finite number > 0" in capsys.readouterr().err
