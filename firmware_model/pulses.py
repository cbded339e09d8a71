"""Pulse assembly: rise and fall captures of one sensor into pulses, and pulses into sync pairs or
laser-pulse candidates of the open sweep windows (part of the firmware, see firmware.py)."""
from __future__ import annotations

from protocol import PulseFlags, StreamMode

OVERWRITTEN = int(PulseFlags.OVERWRITTEN)
PER_PULSE = int(StreamMode.PER_PULSE)


class PulseAssembly:
    """The firmware's pulse assembly: per-sensor state and the code that turns edges into pulses."""

    def _init_pulses(self, n: int) -> None:
        self.open_rise = [-1] * n            # per sensor (-1 = none)
        self.prev_rise = [-1] * n
        self.prev_fall = [-1] * n
        self.prev_flags = [0] * n

    def _edge(self, s: int, tick: int, level: int, lost: int, soft: int, frames: list) -> None:
        if level:  # rising
            if lost:  # the fall before it was overwritten: the open pulse ends unseen
                if self.open_rise[s] >= 0:
                    self._pulse(s, self.open_rise[s], -1, OVERWRITTEN | soft, frames)
                else:
                    self._mark(s, tick, OVERWRITTEN)
            self.open_rise[s] = tick
            return
        rise = self.open_rise[s]
        self.open_rise[s] = -1
        if lost or rise < 0:  # the rise was overwritten: a pulse of unknown start
            if lost:
                self._mark(s, tick, OVERWRITTEN)
            if self.prev_rise[s] >= 0:  # the pulse before it was no P1 of a sync
                self._candidate(s, self.prev_rise[s], self.prev_fall[s], self.prev_flags[s], frames)
                self.prev_rise[s] = -1
            return
        self._pulse(s, rise, tick, soft, frames)

    def _mark(self, s: int, tick: int, flag: int) -> None:
        for w in self.windows:
            if w.open and w.start <= tick < w.end:
                w.slot_flags[s] |= flag

    def _pulse(self, s: int, rise: int, fall: int, flags: int, frames: list) -> None:
        # A pulse is held back until the next one shows it was not a sync's P1 (or its window closes),
        # so a sync-shaped pair never lands in a sweep as a laser pulse.
        if fall >= 0 and self.prev_rise[s] >= 0:
            code = self.spec.classify(self.prev_fall[s] - self.prev_rise[s], rise - self.prev_rise[s], fall - rise)
            if code is not None:
                # the timing reference: P1's centre less half its nominal width, which the comparator's
                # threshold does not move (docs/architecture.md, "Timing reference")
                w1 = self.prev_fall[s] - self.prev_rise[s]
                ref = self.prev_rise[s] + (w1 - self.spec.p1_nominal[code[0]]) // 2
                self.prev_rise[s] = -1
                self._sync(s, ref, code, frames)
                return
        if self.prev_rise[s] >= 0:
            self._candidate(s, self.prev_rise[s], self.prev_fall[s], self.prev_flags[s], frames)
        if fall >= 0 and not (self.stream == PER_PULSE and self.spec.find_p1(fall - rise) < 0):
            self.prev_rise[s], self.prev_fall[s], self.prev_flags[s] = rise, fall, flags
        else:  # without its fall, or (per pulse: sent now) too narrow or too wide for any P1, it is no P1
            self.prev_rise[s] = -1
            self._candidate(s, rise, fall, flags, frames)

    def _candidate(self, s: int, rise: int, fall: int, flags: int, frames: list) -> None:
        """A laser pulse for every open window it lies in (several stations' windows may overlap);
        per pulse, a Crossing for each at once."""
        for k, w in enumerate(self.windows):
            if self._slot(w, s, rise, fall, flags) and self.stream == PER_PULSE:
                frames.append(self._frame(self._crossing(k, s, rise, fall, flags), fall if fall >= 0 else rise))

    @staticmethod
    def _slot(w, s: int, rise: int, fall: int, flags: int) -> bool:
        """A laser pulse for window ``w``; several: keep the widest complete one (reflections). False: not
        in the window."""
        if not (w.open and w.start <= rise < w.end):
            return False
        width = fall - rise if fall >= 0 else -1  # a pulse without its fall ranks below any complete one
        w.slot_count[s] += 1
        w.slot_flags[s] |= flags
        if w.slot_count[s] == 1 or width > w.slot_width[s]:
            w.slot_rise[s] = rise
            w.slot_fall[s] = fall
            w.slot_width[s] = width
        return True
