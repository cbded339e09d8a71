"""The C core at the edges, on purpose, each beside the Python firmware on the same hand-made edges:
the CT32B0 wrap with its MR0 interrupt still pending, 16-bit captures read late, the u32 sweep index
wrapping, a full edge ring, a full TX ring, a full command queue and oversize command frames. Each
test checks that the case really happened and what it must give, worked out by hand."""
from __future__ import annotations

import pytest

import protocol
from firmware_model import Board
from protocol import Nack, NackReason, Ping, Pong, PulseFlags, Status, Sweep, broadcast
from protocol.conformance.exchange import raw_frame
from tests.helpers.firmware import BOOT, HALF, LASER, T0, WIDTH, messages, ps, pulse, quiet_config, \
    revolution_edges, sync_pair, to_edges
from tests.helpers.native_core import compiler, library, native_board, python_state

pytestmark = pytest.mark.skipif(compiler() is None, reason="no host C compiler (gcc, cc or $CC) for firmware/core")

WRAP = BOOT + 2**32  # the cycle CT32B0's TC (started at BOOT, prescaler 0) wraps to 0 and MR0 matches


def twins(config=None, sensors: int = 4, rotor_hz: float = 15.0) -> tuple[Board, Board]:
    """A Python-firmware board and a native-core board, otherwise the same."""
    kw = dict(sensor_count=sensors, device_id=3, seed=1, nominal_rotor_hz=rotor_hz)
    config = config or quiet_config()
    return Board(config, native=False, **kw), native_board(config, **kw)


def drive(pair, items, until_cycle: int, writes=(), step_cycles: int = 720_000) -> list[tuple[int, bytes]]:
    """Run both boards from where they are to ``until_cycle`` on the same edges and host writes (cycle, bytes);
    asserts identical packets at every step and returns them."""
    python, native = pair
    edges = [e for e in to_edges(items) if python.now_ps <= e.time_ps < ps(until_cycle)]
    writes = sorted(writes)
    out, i, now = [], 0, python.now_ps
    while now < ps(until_cycle):
        now = min(ps(until_cycle), now + ps(step_cycles))
        while writes and ps(writes[0][0]) < now:
            cycle, data = writes.pop(0)
            python.write(ps(cycle), data)
            native.write(ps(cycle), data)
        chunk = []
        while i < len(edges) and edges[i].time_ps < now:
            chunk.append(edges[i])
            i += 1
        want, got = python.advance(now, chunk), native.advance(now, chunk)
        assert got == want, f"the streams part before {now} ps"
        out += want
    return out


def assert_same_state(pair) -> dict:
    python, native = pair
    state = python_state(python.firmware)
    assert native.firmware.state() == state
    assert native.handler_cycles == python.handler_cycles
    return state


def test_captures_around_the_32_bit_wrap_with_mr0_pending():
    """Captures on all four timers latched just before and after CT32B0 wraps: the 16-bit timers' handlers
    (IRQ 41, 42) run before CT32B0's (43) and read TC with the wrap's MR0 still pending, so the time
    base must count that wrap itself. Each sweep still carries exactly the ticks put in."""
    period = 72_000_000  # 1 Hz: the wrap is reached in 120 revolutions
    half = period // 2
    t0 = 500_000
    k_wrap = (WRAP - t0) // half
    offset = WRAP - t0 - k_wrap * half  # where the wrap falls in its sweep window
    assert 100_000 < offset < half - 100_000
    laser = (9_000_000, 17_000_003, 25_000_011, 30_000_029)
    # pulse starts (cycles after the sync) in window k_wrap, each latched 3 cycles later, around the wrap:
    # CT16B0, CT16B1 latch 10 and 8 cycles before it: their handlers (IRQ 41, 42) read TC after the wrap
    # while CT32B0's MR0 is pending; CT32B0's own capture 6 before: its handler sees CR0 and MR0 at once;
    # CT32B1's 1 after: it runs once the wrap is counted
    near = (offset - 9, offset - 2, offset - 13, offset - 11)
    items = []
    for k in range(k_wrap + 6):
        start = t0 + k * half
        items += sync_pair(start, k % 2, range(4))
        for s in range(4):
            items += pulse(start + (near[s] if k == k_wrap else laser[s]), WIDTH, [s])
    pair = twins(sensors=4, rotor_hz=1.0)
    out = drive(pair, items, t0 + (k_wrap + 6) * half, step_cycles=36_000_000)
    sweeps = [m for m in messages(out) if isinstance(m, Sweep)]
    at_wrap = [m for m in sweeps if m.sync_tick < WRAP - BOOT < m.sync_tick + half]
    assert len(at_wrap) == 1
    assert [(p.rise, p.fall, p.flags) for p in at_wrap[0].pulses] == [(n, n + WIDTH, PulseFlags.SEEN) for n in near]
    after = [m for m in sweeps if m.sync_tick > WRAP - BOOT]
    assert len(after) >= 4 and all(m.sync_tick - prev.sync_tick == half for prev, m in zip(sweeps, sweeps[1:]))
    assert assert_same_state(pair)["master_high"] == 1


def test_16_bit_captures_read_almost_a_wrap_late():
    """A long higher-priority GPIO handler keeps the CT16 captures waiting up to 60,000 ticks (of 65,536):
    the age taken modulo 2^16 still puts each edge on its tick."""
    config = quiet_config(gpio_irq_priority=0, gpio_handler_cycles=60_000)
    wide = 70_000  # longer than the wait, so the fall does not overwrite the rise before it is read
    k_late = 6
    items = []
    for k in range(12):
        start = T0 + k * HALF
        items += sync_pair(start, k % 2, range(4))
        for s in range(4):
            late = k == k_late and s in (2, 3)
            items += pulse(start + LASER[s] + 7 * (k % 2), wide if late else WIDTH, [s])
    items += pulse(T0 + k_late * HALF + LASER[2] - 50, 200_000, [4])  # sensor 5 on PIO2_0, just before
    pair = twins(config, sensors=5)
    out = drive(pair, items, T0 + 12 * HALF)
    sync_tick = T0 + k_late * HALF + 3 - BOOT  # P1's rise, latched 3 cycles after it, on CT32B0's ticks
    late = [m for m in messages(out) if isinstance(m, Sweep) and m.sync_tick == sync_tick]
    assert len(late) == 1
    for s in (2, 3):
        p = late[0].pulses[s]
        assert (p.rise, p.fall, p.flags) == (LASER[s], LASER[s] + wide, PulseFlags.SEEN)
    assert late[0].pulses[4].flags == PulseFlags.SEEN | PulseFlags.SOFTWARE
    assert_same_state(pair)


def test_the_sweep_index_wraps_at_2_to_the_32():
    pair = twins()
    items = revolution_edges(12)
    drive(pair, items, T0 + 5 * HALF)
    python, native = pair
    assert python.firmware.locked
    index = 2**32 - 6 + python.firmware.index_axis  # as if 2^32 sweeps had gone by; its parity is its axis
    python.firmware.index = index
    native.firmware.set_sweep_index(index)
    out = drive(pair, items, T0 + 24 * HALF)
    indices = [(m.sweep_index, m.axis) for m in messages(out) if isinstance(m, Sweep)]
    indices = indices[next(i for i, (index, _) in enumerate(indices) if index > 2**31):]  # from the poke on
    assert indices[0][0] == index + 1 and (2**32 - 1, 1) in indices and (0, 0) in indices and len(indices) > 12
    for (a, axis_a), (b, axis_b) in zip(indices, indices[1:]):
        assert b == (a + 1) % 2**32 and axis_b != axis_a
        assert b % 2 == axis_b  # the index's parity is the axis, across the wrap too
    assert_same_state(pair)


def test_a_full_edge_ring_drops_edges_and_flags_them():
    """Four ring entries and five sensors: each sync edge comes on all five at once, and the GPIO sensor's,
    timestamped last (IRQ 54 after the timers'), finds the ring full. 40 syncs x 4 edges are lost of
    the 1200 (40 x 5 x 4 sync edges, 40 x 5 x 2 laser edges); the GPIO sensor's pulses carry OVERWRITTEN."""
    config = quiet_config(edge_buffer_entries=4, main_edge_cycles=800)
    pair = twins(config, sensors=5)
    out = drive(pair, revolution_edges(20, sensors=range(5)), T0 + 41 * HALF)
    state = assert_same_state(pair)
    assert (state["edges"], state["overwritten"]) == (1200 - 160, 160)
    sweeps = [m for m in messages(out) if isinstance(m, Sweep)]
    assert len(sweeps) >= 36
    flags = PulseFlags.SEEN | PulseFlags.OVERWRITTEN | PulseFlags.SOFTWARE
    assert all([p.flags for p in m.pulses] == [PulseFlags.SEEN] * 4 + [flags] for m in sweeps[1:])


def test_a_full_tx_ring_drops_whole_frames():
    """128 bytes of TX ring at 1200 baud (120 bytes/s) and a Status every 10 ms: most frames are dropped,
    each counted once, and every frame that is sent arrives whole."""
    config = quiet_config(tx_buffer_bytes=128, baud=1200, status_interval_ms=10)
    pair = twins(config)
    out = drive(pair, revolution_edges(30), T0 + 61 * HALF)
    state = assert_same_state(pair)
    assert state["uart_overruns"] > 100
    got = messages(out)  # asserts no frame arrived damaged
    line_bytes_per_s = float(config.uart_divider().actual_baud) / 10  # 8N1
    assert sum(len(d) for _, d in out) <= line_bytes_per_s * (T0 + 61 * HALF) / 72e6
    # every frame built (each took a seq) arrived, was dropped and counted, or is still on its way:
    # at most 128 ring + 16 FIFO + 64 bridge bytes: parts of six frames of >= 40 bytes
    assert len(got) + state["uart_overruns"] <= state["seq"] <= len(got) + state["uart_overruns"] + 6
    seqs = [m.seq for m in got]
    assert any(b - a > 1 for a, b in zip(seqs, seqs[1:]))  # the dropped frames took their seq


def test_a_full_command_queue_loses_the_frames_beyond_four():
    """Ten Pings back to back while the main loop takes 14 ms a step: the UART handler queues four
    frames; each one more finds the queue full (one overrun each). Every Ping is answered or counted."""
    config = quiet_config(main_edge_cycles=1_000_000, status_interval_ms=0)
    pair = twins(config)
    flood = b"".join(protocol.encode(Ping(0x1000 + i, seq=i)) for i in range(10))
    out = drive(pair, [], 20 * 720_000, writes=[(BOOT + 100_000, flood)])
    pongs = [m for m in messages(out) if isinstance(m, Pong)]
    state = assert_same_state(pair)
    assert 0 < state["uart_overruns"] < 10 and len(pongs) + state["uart_overruns"] == 10
    assert pongs[0].token == 0x1000


def test_oversize_command_frames_are_refused_as_bad_frame():
    """64 COBS bytes are held and judged (a Ping with 51 payload bytes: BAD_LENGTH, its type and seq); 65
    and 300 bytes are BAD_FRAME with type and seq 0; the Ping after them is answered."""
    config = quiet_config(status_interval_ms=0)
    pair = twins(config)
    held = raw_frame(0x81, 21, b"\x11" * 51)
    longer = raw_frame(0x81, 22, b"\x11" * 52)
    assert len(held) - 1 == 64 and len(longer) - 1 == 65
    writes = [(BOOT + 100_000, held), (BOOT + 200_000, longer), (BOOT + 300_000, bytes(range(1, 256)) + b"\x01" * 45
                                                                 + b"\x00"), (BOOT + 400_000, protocol.encode(Ping(5, seq=24)))]
    out = drive(pair, [], BOOT + 10_000_000, writes=writes)
    replies = messages(out)
    assert [(type(m), getattr(m, "reason", None), getattr(m, "command_type", None), getattr(m, "command_seq", None))
            for m in replies] == [(Nack, NackReason.BAD_LENGTH, 0x81, 21), (Nack, NackReason.BAD_FRAME, 0, 0),
                                  (Nack, NackReason.BAD_FRAME, 0, 0), (Pong, None, None, None)]
    assert replies[-1].token == 5
    assert_same_state(pair)


def test_a_frame_beyond_the_pass_buffer_is_dropped_as_the_tx_ring_drops_it():
    """A core built to hold one frame per main-loop pass (PASS_FRAMES_MAX = 1), per-revolution mode: the
    pass closing an elevation window has the held azimuth Sweep and the elevation one, so the second is
    dropped and counted as one UART overrun, its seq taken, as a full TX ring does it. Every other frame
    is the Python firmware's, byte for byte."""
    config = quiet_config(stream="per_revolution", status_interval_ms=0)
    kw = dict(sensor_count=4, device_id=3, seed=1, nominal_rotor_hz=15.0)
    python = Board(config, native=False, **kw)
    native = native_board(config, **kw, lib=library(PASS_FRAMES_MAX=1))
    items = revolution_edges(20)
    until = T0 + 41 * HALF
    want = [m for m in messages(python.advance(ps(until), to_edges(items))) if not isinstance(m, Status)]
    got = messages(native.advance(ps(until), to_edges(items)))
    elevation = [m for m in want if isinstance(m, Sweep) and m.axis == 1]
    assert len(elevation) >= 15 and [m for m in want if m not in elevation] == got
    assert native.firmware.state()["uart_overruns"] == len(elevation)
    assert native.firmware.tx_seq == python.firmware.tx_seq


def sweeps_of(out) -> list[Sweep]:
    return [m for m in messages(out) if isinstance(m, Sweep)]


def test_lock_lost_after_three_missed_syncs_and_found_again():
    pair = twins()
    sweeps = sweeps_of(drive(pair, revolution_edges(10, skip={5, 6, 7}), T0 + 20 * HALF))
    state = assert_same_state(pair)
    assert state["locked"] == 1 and state["misses"] == 0
    indices = [m.sweep_index for m in sweeps]
    # the three missed windows still took their indices before the lock went; relocked, the count restarts
    assert indices[:3] == [0, 1, 2] and indices[3:] == list(range(indices[3], indices[3] + len(indices) - 3))


def test_a_spurious_sync_is_rejected_and_the_window_survives():
    pair = twins()
    fake = sync_pair(T0 + 4 * HALF + 1_400_000, 1, [3])  # an elevation-coded pair in an azimuth window
    sweeps = sweeps_of(drive(pair, revolution_edges(4, extra=fake), T0 + 8 * HALF))
    assert assert_same_state(pair)["syncs_rejected"] == 1
    assert all(p.rise == LASER[s] for m in sweeps if m.axis == 0 for s, p in enumerate(m.pulses))


def test_reflections_and_a_pulse_whose_fall_was_overwritten():
    """Sensor 1: a later, narrower reflection (MULTIPLE, the widest kept). Sensor 0: its laser pulse's fall
    is overwritten by a rise 10 cycles later whose own fall comes after the window: no fall (NO_FALL)."""
    pair = twins()
    start = T0 + 4 * HALF
    reflection = pulse(start + LASER[1] + 40_000, 400, [1])
    lit = [(start + LASER[0], 0, True), (start + LASER[0] + WIDTH, 0, False), (start + LASER[0] + WIDTH + 10, 0, True),
           (start + HALF - 5_000, 0, False)]
    items = [i for i in revolution_edges(4) if not (i[1] == 0 and start < i[0] < start + HALF - 50_000)]
    sweeps = sweeps_of(drive(pair, items + reflection + lit, T0 + 8 * HALF))
    assert_same_state(pair)
    m = [m for m in sweeps if m.sync_tick == start + 3 - BOOT][0]
    assert (m.pulses[0].rise, m.pulses[0].fall) == (LASER[0], 0)
    assert m.pulses[0].flags == PulseFlags.SEEN | PulseFlags.OVERWRITTEN | PulseFlags.NO_FALL
    assert (m.pulses[1].rise, m.pulses[1].flags) == (LASER[1], PulseFlags.SEEN | PulseFlags.MULTIPLE)


def test_a_window_that_ends_while_the_main_loop_is_busy_closes_before_the_next_edge():
    """A main loop of 20,000 cycles an edge, busy with a pulse 1,000 cycles before each window's end when
    MR1 fires and still when the next sync comes 14,400 later: that sync's edges are in the ring behind
    the pulse's fall, and the window closes between the two."""
    config = quiet_config(main_edge_cycles=20_000)
    pair = twins(config)
    late = []
    for k in range(24):
        late += pulse(T0 + k * HALF + HALF - 14_400 - 1_000, 300, [2])
    sweeps = sweeps_of(drive(pair, revolution_edges(12) + late, T0 + 24 * HALF))
    assert_same_state(pair)
    assert len(sweeps) >= 18
    assert all(m.pulses[2].flags == PulseFlags.SEEN | PulseFlags.MULTIPLE and m.pulses[2].rise == LASER[2] + 7 * m.axis
               for m in sweeps[1:])


def test_a_broadcast_frame_with_a_lost_stuffing_bit_is_dropped_and_the_next_forwarded():
    """The base station's calibration bits, one per sync: a frame whose first stuffing 1 arrives as 0 loses
    framing (nothing is forwarded for it); the intact frame after it comes as one BaseStationInfo."""
    payload = broadcast.encode_payload(1, 15.0, (0.02, 0.0, 0.0), (0.0, 0.0, -0.035), 0.001, -0.0015)
    bits = broadcast.frame_bits(payload)
    damaged = list(bits)
    damaged[broadcast.PREAMBLE_ZEROS + 1 + 8] = 0  # the stuffing bit after the first byte
    stream = damaged + bits
    items = []
    for k, bit in enumerate(stream):
        items += sync_pair(T0 + k * HALF, k % 2, range(4), bit=bit, station=1)
    pair = twins(quiet_config(status_interval_ms=0))
    got = messages(drive(pair, items, T0 + len(stream) * HALF + 720_000, step_cycles=7_200_000))
    assert_same_state(pair)
    infos = [m for m in got if isinstance(m, protocol.BaseStationInfo)]
    assert [(i.base_station, i.rotor_rate_mhz, i.r1_offset_um, i.r2_offset_um, i.r1_tilt_urad, i.r2_tilt_urad)
            for i in infos] == [(1, 15_000, (20_000, 0, 0), (0, 0, -35_000), 1000, -1500)]


def test_locking_on_the_first_sync_and_an_acquisition_broken_by_a_missing_sync():
    """lock_syncs = 1: the first sync locks with nothing known of the other axis, so its window ends half a
    nominal period after it less the tolerance. lock_syncs = 5: a missing sync after three consistent ones
    restarts the count and counts one rejection."""
    first = twins(quiet_config(lock_syncs=1))
    sweeps = sweeps_of(drive(first, revolution_edges(4), T0 + 8 * HALF))
    assert_same_state(first)
    assert sweeps[0].sync_tick == T0 + 3 - BOOT and all(p.rise == LASER[s] for s, p in enumerate(sweeps[0].pulses))
    broken = twins(quiet_config(lock_syncs=5))
    sweeps = sweeps_of(drive(broken, revolution_edges(8, skip={3}), T0 + 16 * HALF))
    state = assert_same_state(broken)
    assert state["syncs_rejected"] == 1 and state["locked"] == 1
    assert sweeps[0].sync_tick == T0 + 8 * HALF + 3 - BOOT  # syncs 4..8 locked: the first window is sync 8's


def test_received_bytes_lost_behind_a_long_capture_handler_count_one_overrun():
    """A 1.5 ms capture handler (above the UART's priority) while a 36-byte burst arrives at 115,200 baud
    (87 us a byte): the 16-byte RX FIFO overflows, U0LSR.OE counts one UART overrun, the first Ping, missing
    bytes, is refused as BAD_FRAME and the second, arriving after the handler, is answered."""
    config = quiet_config(capture_handler_cycles=108_000, status_interval_ms=0)
    pair = twins(config)
    burst = protocol.encode(Ping(1, seq=1)) + protocol.encode(Ping(2, seq=2))
    edges = pulse(BOOT + 2_000_000, 200_000, [0])  # its handlers run from 1.4 ms on, one after the other
    out = drive(pair, edges, BOOT + 8_000_000, writes=[(BOOT + 2_000_000 - 72_000 - 200, burst)])
    state = assert_same_state(pair)
    assert state["uart_overruns"] == 1
    nack, pong = messages(out)
    assert (type(nack), nack.reason, nack.command_type, nack.command_seq) == (Nack, NackReason.BAD_FRAME, 0, 0)
    assert (type(pong), pong.token) == (Pong, 2)
