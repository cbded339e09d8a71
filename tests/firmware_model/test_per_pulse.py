"""Per-pulse streaming (protocol 1.2): a SweepStart as each window opens, a Crossing as the main loop
completes each pulse. Hand-made edges at 15 Hz (tests/helpers/firmware.py); every time and tick below
is worked out by hand from the chip's documented costs (chip.py: entry 12 + 3 wait states, tail-chain
6 + 3, exit 10; HAND_COSTS) and the edges' cycles, as tests/firmware_model/test_frame_trace.py does.
"""
import pytest

from firmware_model.board import Board
from protocol import (Ack, Crossing, MessageType, PulseFlags, SetStream, StreamMode, Sweep, SweepStart, encode)

from tests.helpers.native_core import compiler, native_board
from tests.helpers.firmware import (HALF, LASER, PERIOD_15HZ, STATION_SHIFT, T0, WIDTH, messages, ps, pulse,
                                    quiet_config, revolution_edges, run, tdm_edges)

SEEN, MULTIPLE, OVERWRITTEN, NO_FALL, SOFTWARE = (int(f) for f in (
    PulseFlags.SEEN, PulseFlags.MULTIPLE, PulseFlags.OVERWRITTEN, PulseFlags.NO_FALL, PulseFlags.SOFTWARE))
LATCH = 1 + 2            # next PCLK edge, then the 2-cycle synchroniser
IRQ_IN = 12 + 3          # exception entry, flash wait states
CAPTURE = 60             # HAND_COSTS capture handler
EXIT = 10
EDGE, FRAME, BYTE = 150, 600, 40   # main_edge_cycles, main_frame_cycles, main_byte_cycles
CROSSING_WIRE = 25       # 8 header + 11 payload + 4 CRC, one COBS code byte, the delimiter
START_WIRE = 32          # 8 + 18 + 4, one COBS code byte, the delimiter
BOOT = 72_000            # CT32B0 starts at cycle 72 000: ticks are cycles - BOOT
TOLERANCE = 200 * 72     # sync_tolerance_us in ticks


# every test runs on the Python firmware and on the C core (natively, when a C compiler is there)
IMPLEMENTATIONS = [Board, pytest.param(native_board, marks=pytest.mark.skipif(compiler() is None,
                                                                             reason="no host C compiler"))]


@pytest.fixture(params=IMPLEMENTATIONS, ids=["python", "c-core"])
def make(request):
    return request.param


def board_of(make, config, sensors=4):
    return make(config, sensor_count=sensors, device_id=0, seed=1, nominal_rotor_hz=15.0, trace=True)


def per_pulse_board(make, sensors=4, **changes):
    return board_of(make, quiet_config(status_interval_ms=0, stream="per_pulse", **changes), sensors)


def of(kind, msgs):
    return [m for m in msgs if isinstance(m, kind)]


def test_costs_are_the_ones_worked_out_by_hand():
    c = quiet_config()
    assert (c.main_edge_cycles, c.main_frame_cycles, c.main_byte_cycles) == (EDGE, FRAME, BYTE)
    assert (c.flash_wait_states, c.sync_delay_cycles, c.capture_handler_cycles) == (3, 2, CAPTURE)
    assert len(encode(Crossing(0, 0, 0, 1, 0, 0, 0))) == CROSSING_WIRE
    assert len(encode(SweepStart(0, 0, 0, 0, 0))) == START_WIRE


def test_sweep_start_at_the_windows_open_and_each_crossing_at_the_pass_that_completes_it(make):
    b = per_pulse_board(make)
    msgs = messages(run(b, revolution_edges(3), T0 + 6 * HALF))
    trace = {r.seq: r for r in b.take_frame_trace()}
    assert not of(Sweep, msgs)  # per pulse: no Sweep at all
    first = msgs[0]
    # locked at sync k = 2 (azimuth, P1 rise latched at T0 + 2 HALF + 3: that cycle less BOOT in ticks)
    assert first == SweepStart(0, 0, 0, T0 + 2 * HALF + 3 - BOOT, PERIOD_15HZ, seq=0)
    # the window opens in the pass that decodes the sync: P2 (150 us after P1, 30 us wide) falls on all
    # four sensors at once; four capture interrupts (the first from WFI, three tail-chained), then one pass
    # of four edges and the 32-byte SweepStart
    p2_fall = T0 + 2 * HALF + 150 * 72 + 30 * 72
    opened = p2_fall + LATCH + IRQ_IN + CAPTURE + 3 * (6 + 3 + CAPTURE) + EXIT + 4 * EDGE + FRAME + START_WIRE * BYTE
    assert trace[0].type == MessageType.SWEEP_START and trace[0].queued_ps == ps(opened)
    # then sensor s's Crossing: its pulse 600 000 + 50 000 s cycles after the sync, 1500 wide; its fall
    # latches, one capture interrupt from WFI, one pass of one edge and a 25-byte frame
    crossings = msgs[1:5]
    assert crossings == [Crossing(s, 0, 0, SEEN, 0, LASER[s], WIDTH, seq=1 + s) for s in range(4)]
    for s in range(4):
        fall = T0 + 2 * HALF + LASER[s] + WIDTH
        queued = fall + LATCH + IRQ_IN + CAPTURE + EXIT + EDGE + FRAME + CROSSING_WIRE * BYTE
        assert queued - fall == 1838
        r = trace[1 + s]
        assert r.type == MessageType.CROSSING and r.queued_ps == ps(queued)
        # the trace's event time: the capture of the fall (CT32B0 tick fall + LATCH - BOOT, counted at the
        # cycle it latched)
        assert r.window_close_ps == ps(fall + LATCH)
    # the first found the line idle: its start bit at once. A Crossing is 25 x 10 bits x 624 cycles =
    # 156 000 cycles on the line at 115 385 baud, longer than the 50 000 between two sensors' pulses, so
    # each of the others waits for the one before it
    assert trace[1].first_byte_start_ps == trace[1].queued_ps
    for s in range(1, 4):
        assert trace[1 + s].first_byte_start_ps == trace[s].last_byte_end_ps > trace[1 + s].queued_ps
        assert trace[1 + s].last_byte_end_ps - trace[1 + s].first_byte_start_ps in (ps(156_000) - 1, ps(156_000), ps(156_000) + 1)
    # the next windows: elevation (index 1, its pulses 7 cycles later), azimuth (index 2)
    assert msgs[5] == SweepStart(1, 0, 1, T0 + 3 * HALF + 3 - BOOT, PERIOD_15HZ, seq=5)
    assert msgs[6:10] == [Crossing(s, 1, 0, SEEN, 1, LASER[s] + 7, WIDTH, seq=6 + s) for s in range(4)]
    assert msgs[10] == SweepStart(0, 0, 2, T0 + 4 * HALF + 3 - BOOT, PERIOD_15HZ, seq=10)


def test_a_second_pulse_of_a_sensor_is_multiple_and_an_overwritten_fall_is_no_fall(make):
    start = T0 + 2 * HALF
    reflection = pulse(start + LASER[1] + 120_000, 800, [1])        # a second, narrower pulse of sensor 1
    # sensor 2 later: rise, then its fall and the next rise 5 cycles apart, so the capture handler (15
    # cycles of entry) reads the rise: the fall is lost, the pulse ends with NO_FALL at that rise
    c = start + 1_000_000
    lost_fall = [(c, 2, True), (c + 1500, 2, False), (c + 1505, 2, True), (c + 3000, 2, False)]
    b = per_pulse_board(make)
    msgs = messages(run(b, revolution_edges(2, extra=reflection + lost_fall), T0 + 4 * HALF))
    window = [m for m in of(Crossing, msgs) if m.sweep_index == 0]
    assert window == [
        Crossing(0, 0, 0, SEEN, 0, LASER[0], WIDTH, seq=1),
        Crossing(1, 0, 0, SEEN, 0, LASER[1], WIDTH, seq=2),
        Crossing(2, 0, 0, SEEN, 0, LASER[2], WIDTH, seq=3),
        Crossing(3, 0, 0, SEEN, 0, LASER[3], WIDTH, seq=4),
        Crossing(1, 0, 0, SEEN | MULTIPLE, 0, LASER[1] + 120_000, 800, seq=5),
        Crossing(2, 0, 0, SEEN | MULTIPLE | OVERWRITTEN | NO_FALL, 0, 1_000_000, 0, seq=6),
        Crossing(2, 0, 0, SEEN | MULTIPLE, 0, 1_000_000 + 1505, 1495, seq=7),
    ]
    # the next window starts afresh: no MULTIPLE
    assert all(m.flags == SEEN for m in of(Crossing, msgs) if m.sweep_index == 1)


def test_a_pulse_as_wide_as_a_sync_p1_waits_for_the_window_close(make):
    # 60 us wide: an azimuth P1's width, so it is held until the sensor's next pulse shows it was no sync;
    # none comes in this window, so it goes out when the window closes (MR1 at the elevation sync's
    # predicted time less the tolerance), in that pass
    start = T0 + 2 * HALF
    wide = pulse(start + 1_500_000, 60 * 72, [3])
    b = per_pulse_board(make)
    msgs = messages(run(b, revolution_edges(2, extra=wide), T0 + 4 * HALF))
    trace = {r.seq: r for r in b.take_frame_trace()}
    held = [m for m in of(Crossing, msgs) if m.sensor == 3 and m.sweep_index == 0]
    assert [(m.rise, m.width, m.flags) for m in held] == [(LASER[3], WIDTH, SEEN),
                                                          (1_500_000, 60 * 72, SEEN | MULTIPLE)]
    close = start + HALF + 3 - TOLERANCE  # in cycles
    # MR1 from WFI: entry 15, match handler 20, exit 10; one pass: the window, one 25-byte frame
    assert trace[held[1].seq].queued_ps == ps(close + IRQ_IN + 20 + EXIT + EDGE + FRAME + CROSSING_WIRE * BYTE)


def test_a_pulse_still_high_at_the_window_close_is_in_no_window(make):
    # as a Sweep leaves out a pulse whose fall comes after its window closed, so does per pulse
    start = T0 + 2 * HALF
    close = start + HALF + 3 - TOLERANCE
    straddling = [(close - 500, 0, True), (close + 500, 0, False)]
    for stream in ("per_pulse", "per_sweep"):
        b = board_of(make, quiet_config(status_interval_ms=0, stream=stream))
        msgs = messages(run(b, revolution_edges(2, extra=straddling), T0 + 4 * HALF))
        if stream == "per_pulse":
            assert [m.rise for m in of(Crossing, msgs) if m.sensor == 0 and m.sweep_index == 0] == [LASER[0]]
        else:
            assert of(Sweep, msgs)[0].pulses[0].flags == SEEN  # not MULTIPLE: the straddling pulse is not in it


def test_switching_to_per_pulse_and_back_mid_window(make):
    b = board_of(make, quiet_config(status_interval_ms=0))
    start = T0 + 4 * HALF  # window index 2 (azimuth): sync at start, pulses at start + 600 000 + 50 000 s
    # a command reaches the board 1 ms (the bridge) + 17 bytes at 115 200 baud = 178 250 cycles after it
    # is written: these arrive after sensor 2's pulse (falling at + 701 500) and before sensor 3's (+ 750 000)
    edges = revolution_edges(4)
    packets = run(b, edges, start + 560_000)
    b.write(b.now_ps, encode(SetStream(StreamMode.PER_PULSE, 0, seq=1)))
    packets += run(b, edges, start + HALF + 560_000)                       # window 3 (elevation)
    b.write(b.now_ps, encode(SetStream(StreamMode.PER_SWEEP, 0, seq=2)))
    msgs = messages(packets + run(b, edges, T0 + 8 * HALF))
    sweeps = of(Sweep, msgs)
    # per sweep: windows 0 and 1 as Sweeps; window 2 closes in per pulse: no Sweep of it
    assert [m.sweep_index for m in sweeps][:2] == [0, 1] and 2 not in [m.sweep_index for m in sweeps]
    ack = msgs.index(Ack(MessageType.SET_STREAM, 1, seq=msgs[2].seq))
    # right after the Ack: the open window's SweepStart, then the Crossings of the pulses still to come
    assert msgs[ack + 1] == SweepStart(0, 0, 2, start + 3 - BOOT, PERIOD_15HZ, seq=msgs[ack].seq + 1)
    # sensor 3's pulse, completed after the switch, at once; sensors 0..2's, completed before it, were
    # still held as per sweep holds every pulse until the next one: they come at the window's close, so
    # the window's Crossings are all its pulses
    assert msgs[ack + 2:ack + 6] == [Crossing(s, 0, 0, SEEN, 2, LASER[s], WIDTH, seq=msgs[ack].seq + 2 + k)
                                     for k, s in enumerate((3, 0, 1, 2))]
    # window 3 opens in per pulse; the switch back comes after sensors 0..2's Crossings of it; its Sweep
    # (sent at its close, per sweep) holds all four pulses, those already sent as Crossings too
    three = [m for m in of(Crossing, msgs) if m.sweep_index == 3]
    assert [m.sensor for m in three] == [0, 1, 2]
    assert of(SweepStart, msgs)[-1].sweep_index == 3
    (sweep3,) = [m for m in sweeps if m.sweep_index == 3]
    assert [(p.rise, p.flags) for p in sweep3.pulses] == [(LASER[s] + 7, SEEN) for s in range(4)]
    assert [m.sweep_index for m in sweeps][-2:] == [3, 4]


def test_per_pulse_with_two_stations_by_time_division(make):
    # station 1's laser pulses come 11 cycles later than station 0's: each Crossing says whose it was
    b = per_pulse_board(make)
    msgs = messages(run(b, tdm_edges(8, stations=(0, 1)), T0 + 8 * PERIOD_15HZ))
    starts = of(SweepStart, msgs)
    assert {m.base_station for m in starts} == {0, 1}
    for m in of(Crossing, msgs):
        (start,) = [s for s in starts if s.base_station == m.base_station and s.sweep_index & 0xFFFF == m.sweep_index]
        assert m.axis == start.axis and m.flags == SEEN and m.width == WIDTH
        assert m.rise == LASER[m.sensor] + 7 * m.axis + STATION_SHIFT * m.base_station
    # every window of each station that opened carries its four sensors (the last may still be open)
    for s in starts[:-1]:
        assert len([m for m in of(Crossing, msgs) if (m.base_station, m.sweep_index) == (s.base_station, s.sweep_index)]) == 4


def test_gpio_sensors_crossings_are_software_timestamped(make):
    b = per_pulse_board(make, sensors=5)
    msgs = messages(run(b, revolution_edges(2, sensors=range(5)), T0 + 4 * HALF))
    fifth = [m for m in of(Crossing, msgs) if m.sensor == 4]
    assert fifth and all(m.flags == SEEN | SOFTWARE for m in fifth)


def test_fall_to_first_byte_with_the_measured_costs_at_both_baud_rates(make):
    # BoardConfig's defaults are the ARM image's measured handler costs (capture handler 185 cycles); an
    # isolated pulse's Crossing starts on an idle line: latch 3, entry 15, handler 185, exit 10, one pass
    # of one edge and a 25-byte frame: 1963 cycles = 27.3 us, whatever the baud rate
    for baud in (115_200, 921_600):
        b = per_pulse_board(make, baud=baud, capture_handler_cycles=185)
        msgs = messages(run(b, revolution_edges(2), T0 + 4 * HALF))
        trace = {r.seq: r for r in b.take_frame_trace()}
        first = [m for m in of(Crossing, msgs) if m.sweep_index == 0]
        assert len(first) == 4
        for m in first[:1]:  # sensor 0's: nothing else on the line
            fall = T0 + 2 * HALF + LASER[m.sensor] + WIDTH
            assert trace[m.seq].first_byte_start_ps == ps(fall + LATCH + IRQ_IN + 185 + EXIT + EDGE + FRAME + 25 * BYTE)
            assert trace[m.seq].first_byte_start_ps - ps(fall) in range(ps(1963) - 1, ps(1963) + 2)
        # 250 bits on the line: 624 cycles a bit-time x 10 at 115 385 baud, 78 at 923 077 (DL 3, 1 + 5/8)
        bit_cycles = 624 if baud == 115_200 else 78
        line = trace[first[0].seq].last_byte_end_ps - trace[first[0].seq].first_byte_start_ps
        assert abs(line - ps(25 * 10 * bit_cycles)) <= 1
