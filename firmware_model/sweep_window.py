"""Sweep windows, one per base station: from the end of a station's sync pair to where its rotor
reaches the other axis' zero, the best pulse per sensor, and the Sweep message when the window
closes (part of the firmware). Several stations' windows may be open at once (free-running
stations): a pulse belongs to every open window it lies in."""
from __future__ import annotations

from protocol import Crossing, PulseFlags, SensorPulse, StreamMode, Sweep, SweepStart

from .sync_lock import MAX_STATIONS

U32 = 0xFFFFFFFF
SEEN, MULTIPLE, NO_FALL, SOFTWARE = (int(f) for f in (PulseFlags.SEEN, PulseFlags.MULTIPLE, PulseFlags.NO_FALL,
                                                        PulseFlags.SOFTWARE))
PER_PULSE = int(StreamMode.PER_PULSE)
WIDTH_MAX = 0xFFFF  # Crossing.width saturates here


class Window:
    """One station's sweep window and its per-sensor slots (the C core's struct window)."""

    def __init__(self, n: int) -> None:
        self.open = False
        self.axis = 0
        self.sync = 0
        self.start = 0
        self.end = 0
        self.index = 0
        self.period = 0
        self.sync_rise = [-1] * n
        self.slot_rise = [0] * n
        self.slot_fall = [0] * n
        self.slot_width = [0] * n
        self.slot_count = [0] * n
        self.slot_flags = [0] * n
        self.held = None  # per-revolution mode: (azimuth Sweep, window end) waits for the elevation one


class SweepWindow:
    """The firmware's open sweep windows and their per-sensor slots."""

    def _init_window(self, n: int) -> None:
        self.windows = [Window(n) for _ in range(MAX_STATIONS)]

    @property
    def held(self):
        """The first held azimuth Sweep of any station (None: none)."""
        return next((w.held for w in self.windows if w.held is not None), None)

    @held.setter
    def held(self, value) -> None:
        # only ever set to None (SetStream): every station's held azimuth Sweep is dropped unsent
        for w in self.windows:
            w.held = value

    def _first_window(self) -> int:
        """The open window that ends first (lowest station on a tie), or -1."""
        best = -1
        for k, w in enumerate(self.windows):
            if w.open and (best < 0 or w.end < self.windows[best].end):
                best = k
        return best

    def _arm_window(self, check: bool) -> None:
        """MR1 at the earliest open window end; ``check``: one already past is due now."""
        k = self._first_window()
        if k < 0:
            return
        end = self.windows[k].end
        self.chip.set_match(0, 1, end & U32, True, self.x)
        if check and end <= self._now(self.x):
            self.window_due = True

    def _sweep_start(self, station: int) -> SweepStart:
        w = self.windows[station]
        return SweepStart(w.axis, station, w.index, w.sync, w.period & U32)

    def _crossing(self, station: int, s: int, rise: int, fall: int, flags: int) -> Crossing:
        """Per pulse: sensor ``s``'s pulse, just slotted into ``station``'s window, as its Crossing."""
        w = self.windows[station]
        ref = w.sync_rise[s] if w.sync_rise[s] >= 0 else w.sync
        flags |= SEEN | (SOFTWARE if s >= 4 else 0) | (MULTIPLE if w.slot_count[s] > 1 else 0)
        if fall >= 0:
            width = min(fall - rise, WIDTH_MAX)
        else:
            width = 0
            flags |= NO_FALL
        return Crossing(s, w.axis, station, flags, w.index & 0xFFFF, (rise - ref) & U32, width)

    def _announce_open(self, frames: list) -> None:
        """SetStream switched to per pulse: a SweepStart for each window already open (by station)."""
        for k, w in enumerate(self.windows):
            if w.open:
                frames.append(self._frame(self._sweep_start(k)))

    def _open_window(self, station: int, s: int, axis: int, t: int, frames: list) -> None:
        n = self.n
        st = self.stations[station]
        w = self.windows[station]
        w.open = True
        w.axis = axis
        w.sync = t
        w.index = st.index
        w.period = st.period[axis]
        w.start = t + self.spec.span
        # where the rotor reaches the other axis' zero: an azimuth window at the station's next elevation
        # sync (c periods after its last), an elevation window one period after this revolution's azimuth
        e = 1 - axis
        w.end = st.pred_time[e] + (st.cycle if axis == 0 else 1) * st.period[e] - self.tolerance
        if w.end <= w.start:  # no estimate of the other axis yet: half a nominal period
            w.end = t + self.period_nominal // 2 - self.tolerance
        w.sync_rise = [-1] * n
        w.sync_rise[s] = t
        w.slot_count = [0] * n
        w.slot_flags = [0] * n
        self.window_due = False
        self._arm_window(sum(o.open for o in self.windows) > 1)
        if self.stream == PER_PULSE:
            frames.append(self._frame(self._sweep_start(station)))

    def _window_ended(self, x: int, frames: list) -> None:
        """MR1 fired: close the windows that have ended."""
        count = sum(w.open for w in self.windows)
        if count == 1:  # MR1 was armed for it
            self._close_window(self._first_window(), frames)
            return
        if count == 0:
            return
        now = self._now(x)
        while (k := self._first_window()) >= 0 and self.windows[k].end <= now:
            self._close_window(k, frames)

    def _close_window(self, station: int, frames: list) -> None:
        w = self.windows[station]
        per_pulse = self.stream == PER_PULSE
        for s in range(self.n):  # the last pulse of each sensor, if it lies in this window
            if self.prev_rise[s] >= 0:
                if self._slot(w, s, self.prev_rise[s], self.prev_fall[s], self.prev_flags[s]) and per_pulse:
                    frames.append(self._frame(self._crossing(station, s, self.prev_rise[s], self.prev_fall[s],
                                                             self.prev_flags[s]), self.prev_fall[s]))
        w.open = False
        if self._first_window() >= 0:  # MR1 was armed for this one (or an earlier end): the next one's now
            self.window_due = False
            self._arm_window(True)
        pulses = []
        for s in range(self.n):
            ref = w.sync_rise[s] if w.sync_rise[s] >= 0 else w.sync
            soft = SOFTWARE if s >= 4 else 0
            if w.slot_count[s] == 0:
                pulses.append(SensorPulse(0, 0, w.slot_flags[s] | soft))
                continue
            flags = SEEN | soft | w.slot_flags[s] | (MULTIPLE if w.slot_count[s] > 1 else 0)
            fall = 0
            if w.slot_fall[s] >= 0:
                fall = (w.slot_fall[s] - ref) & U32
            else:
                flags |= NO_FALL
            pulses.append(SensorPulse((w.slot_rise[s] - ref) & U32, fall, flags))
        if self.stream == StreamMode.OFF or per_pulse:  # per pulse: the SweepStart and Crossings were the stream
            return
        sweep = Sweep(w.axis, w.index, w.sync, w.period & U32, tuple(pulses), station)
        if self.stream == StreamMode.PER_SWEEP:
            frames.append(self._frame(sweep, w.end))
        elif w.axis == 0:
            # held unnumbered: a frame takes its seq when it is sent, so one dropped unsent (its elevation
            # sync missed, a SetStream meanwhile) leaves no gap the host would count as lost on the link
            w.held = (sweep, w.end)
        else:
            if w.held is not None:
                frames.append(self._frame(*w.held))
                w.held = None
            frames.append(self._frame(sweep, w.end))
