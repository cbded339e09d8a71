"""The tracked object's firmware, written as its C version is: integer arithmetic, fixed-size buffers.

Interrupt handlers timestamp edges into a ring; the main loop pairs edges into pulses, decodes syncs,
keeps lock, gathers each sweep window's pulses and emits protocol v1 frames into the TX ring that the
UART handler drains. Every capture is brought onto one 64-bit timeline, CT32B0 extended by its wrap
interrupt; the other timers' fixed start offsets are measured at boot, so no host-visible value
depends on them. The chip (chip.py) calls the handlers with what the registers hold at the read.
"""
from __future__ import annotations

from protocol import PulseFlags, StreamMode
from protocol.messages import Channel
from protocol.framing import MAX_COMMAND_FRAME
from protocol.session import BoardSession

from .chip import GPIO_PINS, TC_READ_CYCLES, TIMER_BITS
from .commands import Commands
from .config import BoardConfig
from .pulses import PulseAssembly
from .sweep_window import SweepWindow
from .sync_lock import SyncLock
from .sync_spec import SyncSpec
from .uart import FIFO_BYTES

MR0, MR1, MR2, MR3, CR0 = 0x01, 0x02, 0x04, 0x08, 0x10
U32 = 0xFFFFFFFF
HALF32 = 0x80000000
SOFTWARE = int(PulseFlags.SOFTWARE)
CMD_BUFFER_BYTES = MAX_COMMAND_FRAME  # longest command frame the RX side holds; longer is a BAD_FRAME
CMD_QUEUE = 4              # command frames waiting for the main loop
GPIO_EXTRA_PIN_CYCLES = 12  # GPIO handler: each further pending pin
# The same sync on different sensors: references this close. A GPIO sensor's software timestamp
# waits behind the capture handlers of the same flash (four at ~180 cycles each, measured on the ARM
# image: 11 us), so 10 us split one sync into two; distinct syncs are half a revolution apart.
MERGE_US = 100
_STREAM = {"off": StreamMode.OFF, "per_sweep": StreamMode.PER_SWEEP, "per_revolution": StreamMode.PER_REVOLUTION,
           "per_pulse": StreamMode.PER_PULSE}


def boot_peripherals(chip, config: BoardConfig, sensors: int, x: int) -> tuple[int, list[int]]:
    """The reset handler's register writes from cycle ``x``: the timers started one after another, their
    offsets to CT32B0 measured by back-to-back TC reads, captures and CT32B0's wrap match armed, the GPIO
    sensors' interrupts enabled; returns the cycle it ends at and the offsets (TC_t - TC_CT32B0)."""
    gap, pr1 = config.timer_start_gap_cycles, config.prescaler + 1
    for t in range(4):
        chip.start_timer(t, x + t * gap)
    c = x + 4 * gap + 16
    offset = [0, 0, 0, 0]
    for t in range(1, 4):  # back-to-back TC reads, TC_READ_CYCLES apart
        a = chip.tc(0, c)
        b = chip.tc(t, c + TC_READ_CYCLES)
        offset[t] = (b - a - TC_READ_CYCLES // pr1) & ((1 << TIMER_BITS[t]) - 1)
        c += 2 * TC_READ_CYCLES
    for t in range(min(sensors, 4)):  # captures on both edges, with interrupt, once all timers run
        chip.set_capture(t, True, True, True, c)
    chip.set_match(0, 0, 0, True, c)  # MR0 = 0: the wrap of CT32B0, extended in software
    if sensors > 4:
        chip.enable_gpio((1 << (sensors - 4)) - 1, c)
    return c, offset


class Firmware(PulseAssembly, SyncLock, SweepWindow, Commands):
    """State and code of the tracked object's firmware (one instance per board).

    One firmware, as in C: its seams (pulse assembly, sync lock, sweep window, commands) are the
    base classes, each in its own module with its own state; they share it as a C firmware shares
    its globals.
    """

    def __init__(self, config: BoardConfig, *, sensor_count: int, device_id: int, period_ticks: int,
                 rotor_rate_mhz: int, spec: SyncSpec) -> None:
        n = sensor_count
        self.cfg = config
        self.n = n
        self.device = device_id
        self.spec = spec
        self.pr1 = config.prescaler + 1
        self.tick_hz = config.pclk_hz // self.pr1          # nominal: the firmware's compile-time clock
        self.period_nominal = period_ticks
        self.rotor_rate_mhz = rotor_rate_mhz
        self.tolerance = config.sync_tolerance_us * self.tick_hz // 1_000_000
        self.merge = MERGE_US * self.tick_hz // 1_000_000
        self.chip = None
        self.x = 0                          # the main loop's current cycle (register writes happen then)
        # handlers -> main loop
        self.master_high = 0
        self.offset = [0, 0, 0, 0]          # TC_t - TC_CT32B0, measured at boot
        self.last_level = [0] * n
        self.dropped = [0] * n
        self.ring = [None] * config.edge_buffer_entries
        self.ring_head = 0
        self.ring_count = 0
        self.window_due = self.status_due = self.timeout_due = False
        # counters (u32 on the wire)
        self.edges = self.overwritten = self.syncs_ok = self.syncs_rejected = self.uart_overruns = 0
        self.wraps_base = 0                  # timer_wraps at the last ResetCounters
        self._init_pulses(n)
        self._init_window(n)
        self._init_lock()
        # output
        self.stream = _STREAM[config.stream]
        self.status_ticks = config.status_interval_ms * self.tick_hz // 1000
        self.status_deadline = 0
        self.session = BoardSession(device_id)  # numbers every frame sent
        self.tx_buf = bytearray()
        self.tx_queued = 0                   # bytes that ever entered the TX ring
        # evaluation only (Board(trace=True) sets a list): one (seq, type, window end tick or -1,
        # queued cycle, index of its first byte in the TX stream, length) per frame queued
        self.trace: list | None = None
        self.tx_running = False
        self.cmd_buf = bytearray()
        self.cmd_discarding = False
        self.cmd_queue: list[bytes | None] = []
        self.channels = tuple(list(range(min(n, 4))) + [Channel.GPIO + p for p in range(max(0, n - 4))])

    # ================================================================ boot
    def boot(self, chip, x: int) -> None:
        """Reset handler: start the timers one after another, measure their offsets, arm captures."""
        self.chip = chip
        c, self.offset = boot_peripherals(chip, self.cfg, self.n, x)
        if self.status_ticks:
            self.status_deadline = self._now(c) + self.status_ticks
            chip.set_match(0, 2, self.status_deadline & U32, True, c)

    # ================================================================ time base
    def _master(self, tc0: int, ir0: int) -> int:
        """CT32B0 extended to 64 bits; a wrap whose MR0 interrupt is still pending is counted here."""
        high = self.master_high
        if ir0 & MR0 and tc0 < HALF32:
            high += 1
        return high << 32 | tc0

    def _now(self, x: int) -> int:
        chip = self.chip
        return self._master(chip.tc(0, x), chip.ir[0])

    # ================================================================ interrupt handlers
    def timer_irq(self, x: int, t: int, ir: int, cr0: int, pin: int, tc0: int, ir0: int) -> int:
        """TIMERn_IRQHandler after reading IR, CR0, the CAP pin and CT32B0's TC; returns its cycles."""
        cycles = 0
        if ir & CR0:
            master = self._master(tc0, ir0)
            mask = (1 << TIMER_BITS[t]) - 1
            age = ((master & mask) - ((cr0 - self.offset[t]) & mask)) & mask
            self._push_edge(t, master - age, pin, 0)
            cycles += self.cfg.capture_handler_cycles
        if ir & 0x0F:
            cycles += self.cfg.match_handler_cycles
            if ir & MR0:
                self.master_high += 1
            if ir & MR1:
                self.window_due = True
            if ir & MR2:
                self.status_due = True
            if ir & MR3:
                self.timeout_due = True
        return cycles or self.cfg.match_handler_cycles

    def gpio_irq(self, x: int, mis: int, levels: int, tc0: int, ir0: int) -> int:
        """PIOINT2_IRQHandler: one software timestamp (CT32B0's TC) for every pending pin."""
        stamp = self._master(tc0, ir0)
        pins = 0
        for p in range(GPIO_PINS):
            if mis >> p & 1:
                self._push_edge(4 + p, stamp, levels >> p & 1, SOFTWARE)
                pins += 1
        return self.cfg.gpio_handler_cycles + GPIO_EXTRA_PIN_CYCLES * max(0, pins - 1)

    def _push_edge(self, s: int, tick: int, level: int, soft: int) -> None:
        # CR0 holds the latest edge, whose level the pin still shows; the same level as the last
        # recorded edge means an edge in between was overwritten.
        lost = level == self.last_level[s]
        self.last_level[s] = level
        if lost:
            self.overwritten += 1
        if self.ring_count == len(self.ring):
            self.overwritten += 1
            self.dropped[s] = 1
            return
        i = (self.ring_head + self.ring_count) % len(self.ring)
        self.ring[i] = (s, tick, level, lost or self.dropped[s], soft)
        self.dropped[s] = 0
        self.ring_count += 1
        self.edges += 1

    def uart_irq(self, x: int, rx: bytes, thre: bool, overrun: bool = False) -> int:
        """UART_IRQHandler: RX bytes into the command buffer, TX FIFO refilled from the TX ring; U0LSR.OE
        (``overrun``: received bytes were lost) counts one UART overrun."""
        self.uart_overruns += overrun
        for b in rx:
            if b == 0:
                if self.cmd_discarding or self.cmd_buf:
                    if len(self.cmd_queue) < CMD_QUEUE:
                        self.cmd_queue.append(None if self.cmd_discarding else bytes(self.cmd_buf))
                    else:  # a host flooding commands faster than the main loop answers
                        self.uart_overruns += 1
                self.cmd_buf.clear()
                self.cmd_discarding = False
            elif not self.cmd_discarding:
                if len(self.cmd_buf) < CMD_BUFFER_BYTES:
                    self.cmd_buf.append(b)
                else:
                    self.cmd_discarding = True
                    self.cmd_buf.clear()
        if thre:
            if self.tx_buf:
                self._send_fifo(x)
            else:
                self.tx_running = False
        return self.cfg.uart_handler_cycles

    def _send_fifo(self, x: int) -> None:
        chunk = bytes(self.tx_buf[:FIFO_BYTES])
        del self.tx_buf[:FIFO_BYTES]
        self.chip.uart_send(x, chunk)
        self.tx_running = True

    # ================================================================ main loop
    def main_next(self, x: int):
        """One pass of the main loop over all pending work: (cycles, completion action or None), or None (WFI).

        Its register writes happen at ``x``; its frames enter the TX ring when the pass ends.
        """
        if not (self.ring_count or self.window_due or self.timeout_due or self.status_due or self.cmd_queue):
            return None  # nothing to do: WFI
        cfg = self.cfg
        step = cfg.main_edge_cycles
        self.x = x
        frames: list[tuple] = []  # (frame, seq, type, window end tick or -1), see _frame
        cost = 0
        ring = self.ring
        while self.ring_count:
            s, tick, level, lost, soft = ring[self.ring_head]
            k = self._first_window()
            if k >= 0 and tick >= self.windows[k].end:
                self._close_window(k, frames)  # the window ended before this edge
            else:
                self.ring_head = (self.ring_head + 1) % len(ring)
                self.ring_count -= 1
                self._edge(s, tick, level, lost, soft, frames)
            cost += step
        if self.window_due:
            self.window_due = False
            self._window_ended(x, frames)
            cost += step
        if self.timeout_due:
            self.timeout_due = False
            self._sync_missed(x)
            cost += step
        if self.status_due:
            self.status_due = False
            now = self._now(x)
            if self.status_ticks and now >= self.status_deadline:
                frames.append(self._frame(self._status(now)))
                self.status_deadline += self.status_ticks
                self.chip.set_match(0, 2, self.status_deadline & U32, True, x)
            cost += step
        while self.cmd_queue:
            self._command(self.cmd_queue.pop(0), x, frames)
            cost += step
        if not cost:
            return None
        if not frames:
            return cost, None
        cost += sum(cfg.main_frame_cycles + cfg.main_byte_cycles * len(f[0]) for f in frames)
        return cost, lambda at: self._queue_frames(at, frames)

    def _queue_frames(self, x: int, frames: list[tuple]) -> None:
        limit = self.cfg.tx_buffer_bytes
        for frame, seq, kind, window_end in frames:
            if len(self.tx_buf) + len(frame) > limit:
                self.uart_overruns += 1  # the line drains slower than we produce: drop the whole frame
                continue
            if self.trace is not None:
                self.trace.append((seq, kind, window_end, x, self.tx_queued, len(frame)))
            self.tx_buf += frame
            self.tx_queued += len(frame)
        if self.tx_buf and not self.tx_running:
            self._send_fifo(x)

    def _frame(self, message, window_end: int = -1) -> tuple[bytes, int, int, int]:
        """Encode ``message`` under the next seq: (frame, seq, type, end tick of its sweep window or -1)."""
        seq = self.session.seq
        return self.session.send(message), seq, message.TYPE, window_end

    # the one-station view: station 0's lock (each station's is in self.stations)
    @property
    def locked(self) -> bool:
        """Whether the board is locked to station 0."""
        return self.stations[0].locked

    @property
    def misses(self) -> int:
        """Station 0's consecutive missed syncs."""
        return self.stations[0].misses

    @property
    def index(self) -> int:
        """Station 0's sweep_index of its next window."""
        return self.stations[0].index

    @index.setter
    def index(self, value: int) -> None:
        self.stations[0].index = value

    @property
    def index_axis(self) -> int:
        """The axis of station 0's last window (-1: none yet)."""
        return self.stations[0].index_axis

    @property
    def period(self) -> list[int]:
        """Station 0's measured period by axis, ticks per rotor revolution."""
        return self.stations[0].period

    @property
    def tx_seq(self) -> int:
        """The seq of the next frame the board sends."""
        return self.session.seq
