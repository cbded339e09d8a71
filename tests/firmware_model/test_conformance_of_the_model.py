"""The firmware model is a conforming protocol v1 board: `dualsweep conformance` against `dualsweep emulate`.

This is the check a firmware team runs on a real board; the C port must pass it the same way.
"""
from __future__ import annotations

import subprocess
import sys
import time
import xml.etree.ElementTree as ET


def test_emulated_board_passes_every_conformance_check(tmp_path):
    link = tmp_path / "board"
    board = subprocess.Popen([sys.executable, "-m", "dualsweep", "emulate", "--preset", "paper", "--pty", str(link)],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 20
        while not link.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert link.exists(), "dualsweep emulate made no pty"
        report = tmp_path / "conformance.xml"
        result = subprocess.run([sys.executable, "-m", "dualsweep", "conformance", "--port", str(link),
                                 "--duration", "3", "--junit", str(report)],
                                capture_output=True, text=True, timeout=60)
        assert result.returncode == 0, result.stdout + result.stderr
        lines = [line for line in result.stdout.splitlines() if line.startswith(("PASS", "FAIL"))]
        assert len(lines) >= 8 and all(line.startswith("PASS") for line in lines), result.stdout
        # 1.2: the model streams per pulse when asked (it does not pass by refusing it)
        (per_pulse,) = [line for line in lines if line.startswith("PASS per_pulse ")]
        assert "Crossings, each after its window's SweepStart" in per_pulse and "refused" not in per_pulse
        suite = ET.parse(report).getroot()
        cases = suite.findall(".//testcase")
        assert len(cases) == len(lines)
        assert not suite.findall(".//failure")
    finally:
        board.terminate()
        board.communicate(timeout=10)
