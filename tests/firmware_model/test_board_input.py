"""Board.advance refuses edges it cannot take, naming the bad one, and keeps its state when it does."""
import numpy as np
import pytest

from emulator import Edge

from tests.helpers.firmware import board, ps

US_PS = 10**6


def test_edges_out_of_the_step_or_out_of_order_are_refused():
    b = board()
    b.advance(10 * US_PS, [])
    with pytest.raises(ValueError, match=r"edge at 5000000 ps is outside \[10000000, 20000000\)"):
        b.advance(20 * US_PS, [Edge(5 * US_PS, 0, 0, True)])       # before the previous until
    with pytest.raises(ValueError, match=r"edge at 20000000 ps is outside"):
        b.advance(20 * US_PS, [Edge(20 * US_PS, 0, 0, True)])      # at until: belongs to the next step
    with pytest.raises(ValueError, match=r"edge at 12000000 ps .* out of order"):
        b.advance(20 * US_PS, [Edge(15 * US_PS, 0, 0, True), Edge(12 * US_PS, 0, 0, False)])
    with pytest.raises(ValueError, match=r"time only moves forward"):
        b.advance(5 * US_PS, [])


@pytest.mark.parametrize("sensor", [-1, 4, 9])
def test_edges_of_sensors_the_board_lacks_are_refused(sensor):
    b = board(sensors=4)
    with pytest.raises(ValueError, match=rf"edge of sensor {sensor}: this board has 4 sensors"):
        b.advance(20 * US_PS, [Edge(ps(100), 0, 0, True), Edge(ps(200), 0, sensor, True)])


def test_a_refused_step_leaves_the_board_as_it_was():
    good = [Edge(ps(100_000 + 72 * k), 0, k % 4, k % 8 < 4) for k in range(8)]
    a, b = board(), board()
    with pytest.raises(ValueError):
        a.advance(ps(200_000), good + [Edge(ps(150_000), 0, 7, True)])
    assert a.advance(ps(200_000), good) == b.advance(ps(200_000), good)
    assert a.handler_cycles == b.handler_cycles > 0


def _as_lists(b, until, times, sensors, rising):
    return b.advance_columns(until, list(times), list(sensors), list(rising))


def _as_arrays(b, until, times, sensors, rising):
    return b.advance_arrays(until, np.array(times, np.int64), np.array(sensors, np.int64), np.array(rising, bool))


@pytest.mark.parametrize("native", [False, None])
@pytest.mark.parametrize("columns", [_as_lists, _as_arrays], ids=["advance_columns", "advance_arrays"])
def test_edges_as_columns_give_what_edge_objects_give(native, columns):
    """advance_columns (lists) and advance_arrays (numpy, as the world's EdgeColumns), the chain's ways with no
    Edge per edge, are advance, stream and errors alike, on either engine."""
    from tests.helpers.firmware import revolution_edges, to_edges
    edges = to_edges(revolution_edges(6))
    a, b = board(native=native), board(native=native)
    step, sent = ps(720_000), 0
    for k in range(1, 60):
        mine = [e for e in edges if (k - 1) * step <= e.time_ps < k * step]
        want = a.advance(k * step, mine)
        got = columns(b, k * step, [e.time_ps for e in mine], [e.sensor for e in mine], [e.rising for e in mine])
        assert got == want
        sent += len(got)
    assert sent > 10 and b.handler_cycles == a.handler_cycles > 0
    with pytest.raises(ValueError, match="edge of sensor 5: this board has 4 sensors"):
        columns(b, 61 * step, [60 * step + 10], [5], [True])
    with pytest.raises(ValueError, match="edge of sensor -1: this board has 4 sensors"):
        columns(b, 61 * step, [60 * step + 10, 60 * step + 20], [0, -1], [True, True])
    with pytest.raises(ValueError, match=r"edge at 10 ps is outside"):
        columns(b, 61 * step, [10], [0], [True])
    late, early = 60 * step + 50, 60 * step + 30
    with pytest.raises(ValueError, match=rf"edge at {early} ps .* out of order"):
        columns(b, 61 * step, [late, early], [0, 1], [True, True])
    assert columns(b, 61 * step, [], [], []) == a.advance(61 * step, [])    # no edges: the chip runs on
