"""Hand-made comparator edges and a quiet board for the firmware model's cycle-level tests."""
from __future__ import annotations

import dataclasses

from emulator import Edge
from firmware_model import Board, BoardConfig

PCLK = 72_000_000
BOOT = 72_000        # BoardConfig.boot_cycles: CT32B0 starts here, the others 4, 8, 12 cycles later
US = 72              # cycles per microsecond
PERIOD_15HZ = PCLK // 15


# The handler costs the cycle-level tests are worked out with (the defaults before they were measured on
# the ARM image); the tests check the mechanism, so they name their own costs.
HAND_COSTS = {"capture_handler_cycles": 60, "match_handler_cycles": 20, "gpio_handler_cycles": 80,
              "uart_handler_cycles": 90}


def quiet_config(**changes) -> BoardConfig:
    """An exact 72 MHz crystal, no entry jitter and HAND_COSTS, so every cycle can be worked out by hand."""
    return dataclasses.replace(BoardConfig(), crystal_ppm=0.0, drift_ppm=0.0, irq_jitter_cycles=0,
                               **{**HAND_COSTS, **changes})


def ps(cycle: int) -> int:
    """The earliest time whose PCLK count (edges in (0, t]) is ``cycle`` at exactly 72 MHz."""
    return -(-cycle * 10**12 // PCLK)


def latch(cycle: int, config: BoardConfig | None = None) -> int:
    """The cycle at which an edge at ps(cycle) is latched: next PCLK edge, then the synchroniser."""
    return cycle + 1 + (config or quiet_config()).sync_delay_cycles


def board(config: BoardConfig | None = None, sensors: int = 4, rotor_hz: float = 15.0,
          native: bool | None = None) -> Board:
    """A board on the quiet config (``native``: as Board's; False for tests that look inside the Python chip)."""
    return Board(config or quiet_config(), sensor_count=sensors, device_id=0, seed=1, nominal_rotor_hz=rotor_hz,
                 native=native)


def pulse(start: int, width: int, sensors) -> list[tuple[int, int, bool]]:
    """A pulse of ``width`` cycles from cycle ``start`` on each of ``sensors``: (cycle, sensor, rising)."""
    return [(start, s, True) for s in sensors] + [(start + width, s, False) for s in sensors]


def sync_pair(start: int, axis: int, sensors, bit: int = 0, station: int = 0) -> list:
    """The base station's P1, P2 pair (protocol/sync_code.py) beginning at cycle ``start``."""
    from protocol import sync_code as sync
    w1 = round(sync.P1_WIDTH_S[axis] * PCLK)
    gap = round(sync.STATION_SPACING_S[station] * PCLK)
    w2 = round(sync.P2_WIDTH_S[bit] * PCLK)
    return pulse(start, w1, sensors) + pulse(start + gap, w2, sensors)


def to_edges(items, object_id: int = 0) -> list[Edge]:
    """Sorted Edges from (cycle, sensor, rising) tuples."""
    return [Edge(ps(c), object_id, s, r) for c, s, r in sorted(items)]


def run(b: Board, items, until_cycle: int, step_cycles: int = 720_000) -> list[tuple[int, bytes]]:
    """Feed the edges (those from where the board is on) in advance() steps of ``step_cycles`` up to
    ``until_cycle``; all USB packets."""
    edges = [e for e in to_edges(items) if e.time_ps >= b.now_ps]
    out, i, now = [], 0, b.now_ps
    target = ps(until_cycle)
    while now < target:
        now = min(target, now + ps(step_cycles))
        chunk = []
        while i < len(edges) and edges[i].time_ps < now:
            chunk.append(edges[i])
            i += 1
        out += b.advance(now, chunk)
    return out


def messages(packets) -> list:
    """Decode the board's USB packets; asserts that no frame was damaged."""
    from protocol import Decoder, DecodeError
    dec = Decoder()
    out = []
    for _, data in packets:
        out += dec.feed(data)
    assert not [m for m in out if isinstance(m, DecodeError)], out
    return out


# A revolution-by-revolution stream of a static object at 15 Hz, in the board's cycles.
T0 = 1_000_000          # first azimuth sync, cycles
HALF = PERIOD_15HZ // 2
LASER = [600_000 + 50_000 * s for s in range(5)]   # each sensor's crossing after its sync, cycles
WIDTH = 1_500


def revolution_edges(revs, sensors=range(4), skip=(), extra=(), lit=None):
    """Syncs k = 0, 1, ... (even azimuth, odd elevation) and one laser pulse per lit sensor per sweep."""
    items = []
    for k in range(2 * revs):
        if k in skip:
            continue
        start = T0 + k * HALF
        items += sync_pair(start, k % 2, sensors)
        for s in (sensors if lit is None else lit):
            items += pulse(start + LASER[s] + 7 * (k % 2), WIDTH, [s])
    return items + list(extra)


# Several base stations. A station's laser pulses come STATION_SHIFT cycles later per station id, so
# a pulse in a Sweep tells whose laser it was.
STATION_SHIFT = 11


def station_pulses(start: int, axis: int, station: int, sensors, width: int = WIDTH) -> list:
    """One sweep's laser pulse on each of ``sensors`` after a sync of ``station`` at cycle ``start``."""
    items = []
    for s in sensors:
        items += pulse(start + LASER[s] + 7 * axis + STATION_SHIFT * station, width, [s])
    return items


def tdm_edges(revs: int, stations=(0, 1), sensors=range(4), stop=None, bits=None, skip=(),
              period: int = PERIOD_15HZ) -> list:
    """Time division: the k-th of ``stations`` has revolutions r = k mod N (r = 0 .. revs - 1 from T0): its
    azimuth sync at T0 + r period, its elevation sync period // 2 later, each followed by its laser pulses.
    ``stop``: {station: r} goes dark from revolution r on; ``bits``: {station: data bits, one per sync};
    ``skip``: (r, axis) syncs that are not seen."""
    n = len(stations)
    items, sent = [], {st: 0 for st in stations}
    for r in range(revs):
        st = stations[r % n]
        if stop and r >= stop.get(st, revs):
            continue
        for axis in (0, 1):
            start = T0 + r * period + axis * (period // 2)
            stream = (bits or {}).get(st, ())
            bit = stream[sent[st]] if sent[st] < len(stream) else 0
            sent[st] += 1
            if (r, axis) not in skip:
                items += sync_pair(start, axis, sensors, bit=bit, station=st)
            items += station_pulses(start, axis, st, sensors)
    return items


def free_running_edges(revs: int, periods: dict, phases: dict, sensors=range(4)) -> list:
    """Free-running stations: station k's azimuth syncs at T0 + phases[k] + r periods[k], its elevation
    syncs half its period later, all of them always on, each followed by its laser pulses."""
    items = []
    for st, period in periods.items():
        for r in range(revs):
            for axis in (0, 1):
                start = T0 + phases[st] + r * period + axis * (period // 2)
                items += sync_pair(start, axis, sensors, station=st) + station_pulses(start, axis, st, sensors)
    return items


def tick(cycle: int) -> int:
    """The CT32B0 tick (quiet config) of an edge at ``cycle``: latched 3 cycles later, the timer started at BOOT."""
    return cycle + 3 - BOOT
