"""Sync lock, one per base station: decoded sync pairs against each station's expected sequence of
azimuth and elevation syncs, its cycle (time division), its measured periods, missed syncs coasted
over, its sweep index, and each sync's data bit into its broadcast receiver (part of the firmware)."""
from __future__ import annotations

from protocol.broadcast import decode_payload

from .broadcast import BroadcastReceiver

U32 = 0xFFFFFFFF
ACQUIRE_TOLERANCE_PCT = 5  # while unlocked, sync spacing may be off its nominal value by this much
MAX_STATIONS = 4           # sync codes 0..3 (protocol/sync_code.py STATION_SPACING_S)
MAX_CYCLE = 4              # time division: a station active one revolution in at most 4


class StationLock:
    """One base station's lock state (the C core's struct station_lock)."""

    def __init__(self) -> None:
        self.ev_time = -1                    # its last sync, for the merge of one sync seen by several sensors
        self.locked = False
        self.good = 0
        self.misses = 0
        self.cand_time = -1
        self.cand_axis = -1
        self.cycle = 0                       # revolutions from one active revolution to its next; 0 = not seen yet
        self.true_time = [-1, -1]            # last captured sync per axis
        self.revs_since = [0, 0]             # cycles since true_time (coasted syncs count)
        self.pred_time = [-1, -1]            # last sync per axis, captured or coasted
        self.period = [0, 0]                 # ticks per ROTOR revolution, by axis
        self.expect_axis = 0
        self.late = 0                        # when its expected sync is late (MR3 is armed for the earliest)
        self.index = 0                       # sweep_index: +1 per window of either axis, parity = axis
        self.index_axis = -1
        self.receiver = BroadcastReceiver()  # bits of its syncs in sequence only: a lost sync loses a bit


def cycle_of(gap: int, half: int) -> int:
    """The cycle c (1..MAX_CYCLE) an elevation -> azimuth sync spacing of ``gap`` ticks shows: (2c - 1)
    nominal half periods within ACQUIRE_TOLERANCE_PCT; 0 when it is none of them."""
    for c in range(1, MAX_CYCLE + 1):
        nominal = (2 * c - 1) * half
        if abs(gap - nominal) * 100 <= nominal * ACQUIRE_TOLERANCE_PCT:
            return c
    return 0


class SyncLock:
    """The firmware's sync lock: acquisition, tracking, coasting and unlocking, per base station."""

    def _init_lock(self) -> None:
        self.stations = [StationLock() for _ in range(MAX_STATIONS)]

    def _sync(self, s: int, t: int, code: tuple[int, int, int], frames: list) -> None:
        axis, station, bit = code
        st = self.stations[station]
        if st.ev_time >= 0 and abs(t - st.ev_time) <= self.merge:
            w = self.windows[station]
            if w.open and w.sync == st.ev_time:
                w.sync_rise[s] = t  # the same sync, seen by another sensor
            return
        st.ev_time = t
        if st.locked and self._too_early(st, axis, t):
            # seen more often than its cycle says: the cycle was learned across lost syncs; learn it again
            self._unlock(station)
        if st.locked:
            e = st.expect_axis
            predicted = st.pred_time[e] + st.cycle * st.period[e]
            if axis != e or abs(t - predicted) > self.tolerance:
                self.syncs_rejected += 1
                return
            self._accept(station, axis, t)
        else:
            half = self.period_nominal // 2
            consistent = False
            cycle = st.cycle
            if st.cand_time >= 0 and axis != st.cand_axis:
                gap = t - st.cand_time
                if axis == 1:  # azimuth -> elevation: half a revolution, whatever the cycle
                    consistent = abs(gap - half) * 100 <= half * ACQUIRE_TOLERANCE_PCT
                else:  # elevation -> azimuth: (c - 1/2) revolutions, and the same c all along
                    cycle = cycle_of(gap, half)
                    consistent = cycle > 0 and st.cycle in (0, cycle)
            if consistent:
                st.good += 1
                st.cycle = cycle
            else:
                if st.good > 1:
                    self.syncs_rejected += 1
                st.good = 1
                st.cycle = 0
                st.receiver.reset()  # not the sync after the last one: the bits in between are lost
            st.cand_time, st.cand_axis = t, axis
            if st.true_time[axis] >= 0 and consistent:
                c = st.cycle or 1
                gap = t - st.true_time[axis]
                if abs(gap - c * self.period_nominal) * 100 <= c * self.period_nominal * ACQUIRE_TOLERANCE_PCT:
                    st.period[axis] = gap // c
            st.true_time[axis], st.pred_time[axis], st.revs_since[axis] = t, t, 0
            if st.good < self.cfg.lock_syncs:
                self.syncs_ok += 1
                self._data_bit(station, bit, frames)
                return
            st.locked = True
            st.misses = 0
            if st.cycle == 0:  # locked before any elevation -> azimuth spacing (lock_syncs < 3): one station's
                st.cycle = 1
            self._next_index(st, axis)
            for a in (0, 1):
                if st.period[a] == 0:
                    st.period[a] = st.period[1 - a] or self.period_nominal
            self.syncs_ok += 1
            self._arm_next(station, axis)
        if self.windows[station].open:  # the station's previous window is over when its next sync comes
            self._close_window(station, frames)
        self._open_window(station, s, axis, t, frames)
        self._data_bit(station, bit, frames)

    def _too_early(self, st: StationLock, axis: int, t: int) -> bool:
        """Whether a sync of a station locked with cycle c > 1 lies m < c periods after its last of that axis."""
        for m in range(1, st.cycle):
            if abs(t - st.pred_time[axis] - m * st.period[axis]) <= self.tolerance:
                return True
        return False

    def _data_bit(self, station: int, bit: int, frames: list) -> None:
        """The sync's data bit into its station's receiver; a complete, intact record goes to the host."""
        payload = self.stations[station].receiver.push(bit)
        if payload is None or not self.cfg.forward_broadcast:
            return
        info = decode_payload(payload)  # None: wrong version or CRC-8
        if info is not None and info.base_station == station:  # the record of the station whose syncs carried it
            frames.append(self._frame(info))

    def _accept(self, station: int, axis: int, t: int) -> None:
        st = self.stations[station]
        revs = st.revs_since[axis] + 1
        st.period[axis] = (t - st.true_time[axis]) // (st.cycle * revs)
        st.true_time[axis], st.pred_time[axis], st.revs_since[axis] = t, t, 0
        st.misses = 0
        self.syncs_ok += 1
        self._next_index(st, axis)
        self._arm_next(station, axis)

    @staticmethod
    def _next_index(st: StationLock, axis: int) -> None:
        """The next window's sweep_index: the next number whose parity is the axis (never repeats)."""
        if st.index_axis < 0:
            st.index = axis
        else:
            st.index = (st.index + (1 if axis != st.index_axis else 2)) & U32
        st.index_axis = axis

    def _arm_next(self, station: int, axis: int) -> None:
        """Expect the other axis' sync next, c periods after the last of that axis; it is late beyond
        tolerance (and decoding) at ``late``."""
        st = self.stations[station]
        e = 1 - axis
        st.expect_axis = e
        st.late = st.pred_time[e] + st.cycle * st.period[e] + 2 * self.tolerance + self.spec.span
        self.timeout_due = False
        self._arm_timeout(self._locked_count() > 1)

    def _locked_count(self) -> int:
        return sum(st.locked for st in self.stations)

    def _first_late(self) -> int:
        """The locked station whose expected sync is due first (lowest id on a tie), or -1."""
        best = -1
        for k, st in enumerate(self.stations):
            if st.locked and (best < 0 or st.late < self.stations[best].late):
                best = k
        return best

    def _arm_timeout(self, check: bool) -> None:
        """MR3 at the earliest sync timeout over the locked stations; ``check``: one already past is due now."""
        k = self._first_late()
        if k < 0:
            return
        late = self.stations[k].late
        self.chip.set_match(0, 3, late & U32, True, self.x)
        if check and late <= self._now(self.x):
            self.timeout_due = True

    def _unlock(self, station: int) -> None:
        st = self.stations[station]
        st.locked = False
        st.good = 0
        st.cand_time = -1
        st.cycle = 0
        self._arm_timeout(True)  # the other locked stations' timeouts

    def _sync_missed(self, x: int) -> None:
        """MR3 fired: the expected sync of every locked station whose timeout has passed is missed."""
        count = self._locked_count()
        if count == 0:
            return
        if count == 1:  # MR3 was armed for its sync
            self._miss(self._first_late())
            return
        now = self._now(x)
        while (k := self._first_late()) >= 0 and self.stations[k].late <= now:
            self._miss(k)

    def _miss(self, station: int) -> None:
        st = self.stations[station]
        e = st.expect_axis
        st.misses += 1
        st.receiver.reset()
        st.pred_time[e] += st.cycle * st.period[e]  # coast on the predicted time
        st.revs_since[e] += 1
        self._next_index(st, e)  # the missed window still takes its index
        if st.misses >= self.cfg.unlock_misses:
            self._unlock(station)
            return
        self._arm_next(station, e)
