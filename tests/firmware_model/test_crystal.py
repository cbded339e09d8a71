"""The crystal's integer ps <-> cycle maps: exact inverses of each other, the batched forms equal to the
single ones, with drift and across one-second segments, in any lookup order."""
import math
import random
from fractions import Fraction

from firmware_model.crystal import SEGMENT_PS, Crystal


def drifting() -> Crystal:
    # 100 ppm drift over a 7 s period on a -30 ppm crystal: every segment has its own frequency
    return Crystal(72_000_000, -30.0, 100.0, 7.0, 0.4)


def test_segment_counts_follow_the_ppm_and_drift():
    c = drifting()
    total = 0
    for k in range(12):
        ppm = -30.0 + 100.0 * math.sin(2 * math.pi * (k + 0.5) / 7.0 + 0.4)
        hz = round(72e6 * (1 + ppm * 1e-6))
        assert c.segment_hz(k) == hz
        assert c.cycle_at(k * SEGMENT_PS) == total  # edges in (0, k s]
        total += hz
    assert len({c.segment_hz(k) for k in range(7)}) == 7


def test_cycle_at_and_edge_ps_are_inverse_in_random_order():
    c = drifting()
    rng = random.Random(5)
    times = [rng.randrange(0, 12 * SEGMENT_PS) for _ in range(3000)]
    times += [k * SEGMENT_PS + d for k in range(1, 12) for d in (-2, -1, 0, 1, 2)]  # segment edges
    rng.shuffle(times)
    for t in times:
        n = c.cycle_at(t)
        # edge n is at or before t, edge n + 1 after it: n counts the edges in (0, t]
        assert c.edge_ps(n) <= t < c.edge_ps(n + 1)
        assert c.cycle_at(c.edge_ps(n + 1)) == n + 1
        assert c.cycle_at(c.edge_ps(n + 1) - 1) == n


def test_batched_maps_equal_the_single_ones():
    c, single = drifting(), drifting()
    rng = random.Random(9)
    for _ in range(400):
        start = rng.randrange(0, 11 * SEGMENT_PS)
        width = rng.choice([10**6, 10**9, 2 * 10**12])  # within one segment, or across several
        times = sorted(rng.randrange(start, start + width) for _ in range(rng.randrange(1, 20)))
        assert c.cycles_at(times) == [single.cycle_at(t) for t in times]
        # UART stop bits: every step sub-cycles (1/scale cycle) from a start bit
        first, step, scale = single.cycle_at(start) * 2 + rng.randrange(2), rng.choice([12480, 1441, 7]), 2
        count = rng.randrange(1, 17)
        want = [single.edge_ps(math.ceil(Fraction(first + i * step, scale))) for i in range(1, count + 1)]
        assert c.spaced_edges_ps(first, step, scale, count) == want
    assert c.cycles_at([]) == []
    # stop bits straddling a segment boundary
    first = (c.cycle_at(3 * SEGMENT_PS) - 5 * 6240) * 2
    assert c.spaced_edges_ps(first, 12480, 2, 16) == [single.edge_ps(first // 2 + i * 6240) for i in range(1, 17)]
