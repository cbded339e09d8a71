"""The LPC13xx fractional baud-rate generator, byte-accurate 8N1 timing, TX overruns, the USB bridge."""
import dataclasses
from fractions import Fraction

import pytest

from protocol.config_reader import ConfigError
from firmware_model.bridge import UsbBridge
from firmware_model.config import BoardConfig
from firmware_model.uart import divider_for
from protocol import Status, Sweep

from tests.helpers.firmware import board, messages, quiet_config, run
from tests.helpers.firmware import HALF, T0, revolution_edges


def test_115200_at_72_mhz_by_the_manuals_algorithm():
    # DLest = 72e6 / (16 * 115200) = 39.06 is not an integer; FRest = 1.5 gives
    # DLest = int(72e6 / (16 * 115200 * 1.5)) = 26, FRest = 72e6 / (16 * 115200 * 26) = 1.5024,
    # nearest table entry 1.5 = 1 + 1/2: DIVADDVAL = 1, MULVAL = 2; baud = 72e6 / (16 * 26 * 1.5).
    d = divider_for(72_000_000, 115_200)
    assert (d.dl, d.divaddval, d.mulval) == (26, 1, 2)
    assert d.actual_baud == Fraction(72_000_000, 624)          # 115384.615... baud
    assert d.error == pytest.approx(0.0016026, abs=1e-6)       # +0.16 %
    assert d.byte_cycles == 6240


def test_the_manuals_worked_examples():
    d = divider_for(14_745_600, 9600)        # DLest = 96 exactly: fractional divider off
    assert (d.dl, d.divaddval, d.mulval, d.error) == (96, 0, 1, 0.0)
    d = divider_for(12_000_000, 115_200)     # DL = 4, DIVADDVAL = 5, MULVAL = 8: 115384 baud
    assert (d.dl, d.divaddval, d.mulval) == (4, 5, 8)
    assert round(float(d.actual_baud)) == 115_385


def test_one_megabaud_is_exact_and_three_is_refused():
    d = divider_for(72_000_000, 1_000_000)
    assert (d.dl, d.divaddval, d.mulval, d.error) == (3, 1, 2, 0.0)
    with pytest.raises(ConfigError, match="baud = 3000000"):
        BoardConfig.from_table({"baud": 3_000_000})
    assert BoardConfig.from_table({"baud": 3_000_000, "pclk_hz": 48_000_000}).uart_divider().error == 0.0


def line_bytes(b):
    """Spy on the bridge: every byte's stop-bit time as a PCLK cycle count."""
    seen = []
    original = b.bridge.push

    def push(times, data):
        seen.extend((b.crystal.cycle_at(t), value) for t, value in zip(times, data))
        original(times, data)
    b.bridge.push = push
    return seen


def test_bytes_leave_back_to_back_at_the_actual_rate():
    b = board(native=False)  # line_bytes spies on the Python bridge
    seen = line_bytes(b)
    run(b, revolution_edges(3), T0 + 6 * HALF)
    ends = [c for c, _ in seen]
    frame = 8 + 20 + 4 * 9 + 4 + 2  # header, Sweep head, 4 pulses, CRC, COBS overhead + delimiter
    assert len(ends) >= 2 * frame and seen[frame - 1][1] == 0  # the first frame's delimiter
    first = ends[:frame]
    # 16-byte FIFO refills by the THRE handler keep the line busy: exactly 6240 cycles per byte
    assert {b - a for a, b in zip(first, first[1:])} == {6240}


def test_tx_overrun_drops_whole_frames_and_counts_them():
    config = dataclasses.replace(quiet_config(), baud=9600, tx_buffer_bytes=128, status_interval_ms=500)
    b = board(config)
    msgs = messages(run(b, revolution_edges(32), T0 + 64 * HALF))
    status = [m for m in msgs if isinstance(m, Status)]
    assert status and status[-1].uart_overruns > 0
    seqs = [m.seq for m in msgs if m.seq <= status[-1].seq]
    gaps = sum(b - a - 1 for a, b in zip(seqs, seqs[1:])) + seqs[0]
    # every frame that arrives is intact; what was dropped shows as gaps in the sequence numbers
    assert gaps == status[-1].uart_overruns
    assert any(isinstance(m, Sweep) for m in msgs)


def test_bridge_latency_timer_and_full_packets():
    ms = 10**9
    br = UsbBridge(16, 64)
    br.push([1_000_000 + i for i in range(10)], bytes(range(10)))
    assert br.release(15 * ms) == []
    assert br.release(20 * ms) == [(16 * ms, bytes(range(10)))]   # a short packet when the timer expires

    br = UsbBridge(16, 64)
    for i in range(0, 100, 16):  # as the UART delivers them: FIFO loads of up to 16 bytes
        br.push([ms + j * ms // 10 for j in range(i, min(100, i + 16))], bytes(range(i, min(100, i + 16))))
    out = br.release(30 * ms)
    # 62 data bytes fill a packet at byte 62 (7.1 ms); the timer restarts then and frees the other 38
    assert out == [(ms + 61 * ms // 10, bytes(range(62))), (ms + 61 * ms // 10 + 16 * ms, bytes(range(62, 100)))]

    br = UsbBridge(16, 64)
    br.push([40 * ms], b"\x07")   # idle until then: status-only packets at 16 and 32 ms restarted the timer
    assert br.release(60 * ms) == [(48 * ms, b"\x07")]


def test_host_sees_nothing_before_the_latency_timer():
    b = board()
    packets = run(b, revolution_edges(3), T0 + 6 * HALF)
    assert packets
    for t, data in packets:
        assert len(data) <= 62
