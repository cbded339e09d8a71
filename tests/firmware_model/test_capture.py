"""Cycle-level timer capture: latch value, both edges, overwrite loss, the 16- and 32-bit wraps.

Expected values are worked out by hand from UM10375's timer model and docs/firmware.md's costs:
an edge at ps(c) is sampled at PCLK edge c + 1, passes the 2-cycle synchroniser and latches TC at
c + 3. CT32B0 starts at cycle 72000, CT32B1, CT16B0, CT16B1 4, 8, 12 cycles later. A handler taken
from sleep reads its registers 12 (entry) + 3 (wait states) + 8 (read point) = 23 cycles after the
latch and ends 60 - 8 = 52 cycles later; tail-chaining to the next pending handler costs 6 + 3.
"""
import dataclasses

from tests.helpers import firmware as helpers
from tests.helpers.firmware import BOOT, pulse, quiet_config, run

READ = 12 + 3 + 8        # latch to register read, from sleep
BODY_REST = 60 - 8       # read to handler end
CHAIN = 6 + 3            # tail-chain with 3 wait states


def board(config=None):
    """The Python chip and firmware: these tests spy on the firmware and rewrite the chip's timer start."""
    return helpers.board(config, native=False)


def spy(b):
    """Record every edge the capture handlers push: (sensor, master tick, level, lost)."""
    log = []
    fw = b.firmware
    original = fw._push_edge

    def push(s, tick, level, soft):
        log.append((s, tick, level, level == fw.last_level[s]))
        original(s, tick, level, soft)
    fw._push_edge = push
    return log


def test_capture_latches_tc_after_the_synchroniser():
    b = board()
    log = spy(b)
    run(b, [(144_000, s, True) for s in range(4)], 150_000)
    latch = 144_000 + 1 + 2
    assert b.chip.cr0[0] == latch - 72_000                 # CT32B0: 72003
    assert b.chip.cr0[1] == latch - 72_004                 # CT32B1: 71999
    assert b.chip.cr0[2] == (latch - 72_008) - 65_536      # CT16B0 has wrapped once: 6459
    assert b.chip.cr0[3] == (latch - 72_012) - 65_536      # CT16B1: 6455
    # the firmware puts all four on CT32B0's timeline: the same instant, the same tick
    assert sorted(log) == [(s, 72_003, 1, False) for s in range(4)]


def test_synchroniser_depth_is_a_parameter():
    b = board(quiet_config(sync_delay_cycles=5))
    run(b, [(144_000, 0, True)], 150_000)
    assert b.chip.cr0[0] == 144_000 + 1 + 5 - 72_000


def test_both_edges_are_captured():
    b = board()
    log = spy(b)
    run(b, pulse(144_000, 1000, [0]), 150_000)
    assert log == [(0, 72_003, 1, False), (0, 73_003, 0, False)]
    assert b.firmware.overwritten == 0


def test_pulse_shorter_than_the_read_point_is_overwritten():
    # the fall latches at or before the handler's read (23 cycles after the rise's latch): CR0 then
    # holds the fall, the pin reads low although the last edge recorded was low -> rise lost, flagged
    b = board()
    log = spy(b)
    run(b, pulse(144_000, READ, [0]), 150_000)
    assert log == [(0, 72_003 + READ, 0, True)]
    assert b.firmware.overwritten == 1


def test_pulse_longer_than_the_read_point_is_kept():
    b = board()
    log = spy(b)
    run(b, pulse(144_000, READ + 1, [0]), 150_000)
    assert log == [(0, 72_003, 1, False), (0, 72_003 + READ + 1, 0, False)]
    assert b.firmware.overwritten == 0


def test_simultaneous_sync_captures_queue_up_and_the_last_ones_are_lost():
    # a 100-cycle pulse on all four sensors at once: CT16B0 (IRQ 41) reads at +23, CT16B1 (42) at
    # +23 + 52 + 9 + 8 = +92, both before the falls latch at +100; by the time CT32B0 and CT32B1 are
    # served their CR0 holds the fall.
    b = board()
    log = spy(b)
    run(b, pulse(144_000, 100, range(4)), 150_000)
    assert READ + BODY_REST + CHAIN + 8 == 92
    rises = {s for s, _, level, lost in log if level == 1 and not lost}
    lost = {s for s, _, level, lost in log if lost}
    assert rises == {2, 3} and lost == {0, 1}
    assert b.firmware.overwritten == 2
    # served in order: sensor 2 first, 3 second
    assert [s for s, *_ in log][:2] == [2, 3]


def test_long_sync_pulses_lose_nothing():
    b = board()
    log = spy(b)
    run(b, pulse(144_000, 60 * 72, range(4)), 150_000)
    assert sorted(log) == sorted([(s, 72_003, 1, False) for s in range(4)]
                                 + [(s, 72_003 + 4320, 0, False) for s in range(4)])


def test_16_bit_capture_extended_across_the_wrap():
    # CT16B0 (sensor 2) starts at 72008; TC = 0xFFFE, 0xFFFF and 0x0000 around its 4th wrap. The
    # handler reads 23 cycles later, when TC has already wrapped: the capture-next-to-wrap race.
    b = board()
    log = spy(b)
    start16 = BOOT + 8
    latches = [start16 + 3 * 65_536 + 65_534, start16 + 3 * 65_536 + 65_535 + 200,
               start16 + 4 * 65_536 + 400]
    items = [(latches[0] - 3, 2, True), (latches[0] - 3 + 100, 2, False), (latches[2] - 3, 2, True)]
    items.append((latches[1] - 3, 3, True))  # CT16B1 (start 72012): its TC is 0xFFFF + 200 - 4 ... wrapped
    run(b, items, 500_000)
    ticks = {(s, level): tick for s, tick, level, _ in log}
    assert b.chip.cr0[2] == 0x0000 + 400  # the last capture on CT16B0, raw
    assert ticks[(2, 1)] == latches[2] - BOOT
    assert [t for s, t, level, _ in log if s == 2] == [latches[0] - BOOT, latches[0] + 100 - BOOT,
                                                        latches[2] - BOOT]
    assert ticks[(3, 1)] == latches[1] - BOOT


def test_16_bit_extension_at_exactly_ffff_and_0000():
    for raw in (0xFFFF, 0x0000, 0x0001, 0x7FFF, 0x8000):
        b = board()
        log = spy(b)
        latch = BOOT + 8 + 5 * 65_536 + raw
        run(b, [(latch - 3, 2, True)], latch + 1000)
        assert b.chip.cr0[2] == raw
        assert log == [(2, latch - BOOT, 1, False)], raw


def shifted_board(wrap_cycle: int):
    """A board whose timers were written (TC is writable) so that CT32B0 wraps at ``wrap_cycle``."""
    b = board()
    shift = BOOT - (wrap_cycle - 2**32)
    original = b.chip.start_timer
    b.chip.start_timer = lambda t, c: original(t, c - shift)
    return b


def test_32_bit_wrap_and_the_race_with_its_match_interrupt():
    W = 1_000_000  # CT32B0 wraps here; MR0 = 0 raises its interrupt at the wrap
    b = shifted_board(W)
    log = spy(b)
    # CT16B0 (IRQ 41, served before CT32B0's wrap handler) captures 5 ticks before the wrap and reads
    # 18 ticks after it, with MR0 still pending: the firmware counts the pending wrap itself
    items = [(W - 5 - 3, 2, True), (W - 5 - 3 + 2000, 2, False)]
    run(b, items, W + 50_000)
    assert b.firmware.master_high == 1
    assert log[0] == (2, 2**32 - 5, 1, False)
    assert log[1] == (2, 2**32 - 5 + 2000, 0, False)


def test_32_bit_capture_on_ct32b0_itself_around_its_wrap():
    W = 1_000_000
    for offset in (-3, 0, 2, 40):
        b = shifted_board(W)
        log = spy(b)
        run(b, [(W + offset - 3, 0, True)], W + 50_000)
        assert log == [(0, 2**32 + offset, 1, False)], offset
        assert b.firmware.master_high == 1


def test_capture_while_a_long_handler_runs_waits_its_turn():
    # a capture arriving during another handler is served after it (tail-chained), not lost
    b = board(dataclasses.replace(quiet_config(), capture_handler_cycles=2000))
    log = spy(b)
    run(b, [(144_000, 0, True), (144_500, 1, True)], 160_000)
    assert log == [(0, 72_003, 1, False), (1, 72_503, 1, False)]
