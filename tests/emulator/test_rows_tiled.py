"""Constants laid out at full size (emulator.rows.Tiled) are the broadcast values, whatever sizes are
asked in whatever order; the trajectories that use them give the positions of their formulas, written
out here with numpy's broadcasting, to the bit."""
import numpy as np
import pytest

from emulator import trajectory, trajectory_config as tc
from emulator.rows import Tiled


def test_tiled_is_the_broadcast_value_for_any_size_in_any_order():
    value = np.arange(6.0).reshape(2, 1, 3)
    tiled = Tiled(value, 1)
    for n in (4, 1, 7, 0, 7, 3):   # grows, shrinks (a slice), grows again, empty
        got = tiled(n)
        assert got.shape == (2, n, 3)
        assert np.array_equal(got, np.broadcast_to(value, (2, n, 3)))
        assert not got.flags.writeable   # shared between calls: nobody may write into it
    assert tiled(7).flags.c_contiguous


def test_tiled_past_its_limit_is_a_view_and_keeps_no_copy():
    tiled = Tiled(np.array([[1.0, 2.0, 3.0]]), 0, keep=10)
    big = tiled(11)
    assert big.shape == (11, 3) and big.strides[0] == 0 and np.array_equal(big, np.tile([1.0, 2.0, 3.0], (11, 1)))
    assert tiled._full is None
    assert tiled(5).flags.c_contiguous


def test_tiled_wants_size_one_along_its_axis():
    with pytest.raises(ValueError, match="size 1 along axis 0"):
        Tiled(np.zeros((2, 3)), 0)


LISSAJOUS = tc.Lissajous(center_m=(0.1, 1.2, -0.3), amplitude_m=(0.15, 0.1, 0.05), frequency_hz=(0.1, 0.07, 0.13),
                         phase_rad=(0.0, 1.0, 2.0))
CIRCLE = tc.Circle(center_m=(-0.2, 1.6, 0.0), radius_m=0.15, period_s=3.0, axis=(0.2, 0.1, 1.0), phase_rad=0.4)


@pytest.mark.parametrize("sizes", [(1, 384, 768, 5, 0, 1000), (2000, 3)])
def test_lissajous_and_circle_positions_are_their_formulas_to_the_bit(sizes):
    rng = np.random.default_rng(9)
    liss = trajectory.build(LISSAJOUS, rng)
    circle = trajectory.build(CIRCLE, rng)
    for m in sizes:
        t = rng.uniform(-5.0, 3600.0, m)
        want = liss.c + liss.a * np.sin(t[:, None] * liss.w + liss.ph)
        assert liss.positions(t).tobytes() == want.tobytes()
        a = circle.omega * t + circle.phase
        want = circle.c + circle.radius * (np.cos(a)[:, None] * circle.u + np.sin(a)[:, None] * circle.v)
        assert circle.positions(t).tobytes() == want.tobytes()
    assert np.allclose(np.linalg.norm(circle.positions(np.linspace(0, 3, 7)) - circle.c, axis=1), 0.15)
