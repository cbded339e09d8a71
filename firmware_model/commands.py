"""Status and commands: the board's counters as a Status, and each command frame answered through the
board end of the protocol session (protocol.session; part of the firmware)."""
from __future__ import annotations

from protocol import DeviceInfo, ResetCounters, SetStream, Status, StreamMode
from protocol.session import BoardSession

from .chip import TIMER_BITS

U32 = 0xFFFFFFFF


class Commands:
    """The firmware's Status and command handling."""

    def _status(self, now: int) -> Status:
        return Status(self.edges & U32, self.overwritten & U32, self.syncs_ok & U32, self.syncs_rejected & U32,
                      self.uart_overruns & U32,
                      (self._timer_wraps(now) - self.wraps_base) & U32, now)

    def _timer_wraps(self, now: int) -> int:
        """Wraps of all four free-running timers since they started, from the extended time base."""
        total = 0
        for t in range(4):
            bits = TIMER_BITS[t]
            d = self.offset[t]
            if d >= 1 << (bits - 1):  # the start offset as a small signed number of ticks
                d -= 1 << bits
            total += (now + d) >> bits
        return total

    def device_info(self) -> DeviceInfo:
        """What GetInfo answers."""
        return DeviceInfo(self.cfg.firmware_version_tuple(), self.cfg.pclk_hz, self.cfg.prescaler,
                          self.rotor_rate_mhz, self.cfg.baud, self.channels)

    def _command(self, raw: bytes | None, x: int, frames: list) -> None:
        before = self.stream
        reply = self._answer(raw, x)
        frames.append(self._frame(reply))
        if self.stream == StreamMode.PER_PULSE and before != StreamMode.PER_PULSE:
            self._announce_open(frames)  # the windows already open get their SweepStart after the Ack

    def _answer(self, raw: bytes | None, x: int):
        command = BoardSession.receive(raw)
        if isinstance(command, SetStream):
            self.stream = StreamMode(command.sweeps)
            self.held = None
            self.status_ticks = command.status_interval_ms * self.tick_hz // 1000
            if self.status_ticks:
                self.status_deadline = self._now(x) + self.status_ticks
                self.chip.set_match(0, 2, self.status_deadline & U32, True, x)
        elif isinstance(command, ResetCounters):
            self.edges = self.overwritten = self.syncs_ok = self.syncs_rejected = self.uart_overruns = 0
            self.wraps_base = self._timer_wraps(self._now(x))
        return BoardSession.reply(command, self.device_info())
