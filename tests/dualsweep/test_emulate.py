"""`dualsweep emulate` over a real pseudo-terminal: commands answered, survives close and reopen."""
import os
import subprocess
import sys
import time

import pytest
import serial

from protocol import Decoder, DeviceInfo, GetInfo, Ping, Pong, Sweep, encode


def read_until(port, decoder, want, timeout=5.0):
    got = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not any(isinstance(m, want) for m in got):
        got += decoder.feed(port.read(4096))
    return got


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs pseudo-terminals")
def test_emulate_on_a_pty_answers_and_survives_reopening(tmp_path):
    link = tmp_path / "dualsweep0"
    proc = subprocess.Popen([sys.executable, "-m", "dualsweep", "emulate", "--preset", "ideal",
                             "--pty", str(link), "--duration", "8"], stdout=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline()
        assert "/dev/" in first and str(link) in first
        proc.stdout.readline()
        assert os.path.realpath(link).startswith("/dev/")
        with serial.Serial(str(link), 115200, timeout=0.05) as port:
            port.write(encode(GetInfo(seq=1)))
            got = read_until(port, Decoder(), DeviceInfo)
        info = [m for m in got if isinstance(m, DeviceInfo)]
        assert info and info[0].timer_clock_hz == 72_000_000
        with serial.Serial(str(link), 115200, timeout=0.05) as port:  # the host comes back
            port.write(encode(Ping(4242, seq=2)))
            decoder = Decoder()
            got = read_until(port, decoder, Pong)
            got += read_until(port, decoder, Sweep)
        assert [m.token for m in got if isinstance(m, Pong)] == [4242]
        assert any(isinstance(m, Sweep) for m in got)  # streaming goes on
    finally:
        out = proc.communicate(timeout=30)[0]
    assert proc.returncode == 0, out
    assert not link.exists()  # the symlink is removed on exit


def test_emulate_refuses_a_bad_baud(capsys):
    from dualsweep.cli import main
    assert main(["emulate", "--preset", "ideal", "--baud", "2000000", "--duration", "0.1"]) == 2
    assert "baud = 2000000" in capsys.readouterr().err


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs pseudo-terminals")
def test_emulate_objects_gives_each_its_own_device(tmp_path):
    """--objects 3: three boards, LINK0..LINK2, each streaming with its own device id (0, 1, 2)."""
    link = tmp_path / "obj"
    proc = subprocess.Popen([sys.executable, "-m", "dualsweep", "emulate", "--preset", "ideal", "--objects", "3",
                             "--pty", str(link), "--duration", "6"], stdout=subprocess.PIPE, text=True)
    try:
        lines = [proc.stdout.readline() for _ in range(4)]
        assert [f"object {i} -> " in lines[i] and f"{link}{i}" in lines[i] for i in range(3)] == [True] * 3
        assert "3 board(s)" in lines[3]
        devices = []
        for i in range(3):
            with serial.Serial(f"{link}{i}", 115200, timeout=0.05) as port:
                port.write(encode(GetInfo(seq=1)))
                info = [m for m in read_until(port, Decoder(), DeviceInfo) if isinstance(m, DeviceInfo)]
            devices.append(info[0].device if info else None)
        assert devices == [0, 1, 2]
    finally:
        out = proc.communicate(timeout=30)[0]
    assert proc.returncode == 0, out
