"""A world told how far it will run makes its light in fewer, larger batches, and the same light to the bit:
every edge and crossing of the world without a horizon, up to the horizon and past it."""
import pytest

from emulator import World
from tests.helpers.world import advance_all, crossing_key, mixed_rig, preset_table
from emulator import WorldConfig

CHUNK_PS = 64 * 10**12 // 15        # a chunk of 64 revolutions at 15 Hz (to the ps: what the world rounds to)
STEP_PS = 300_000_000_000


def _paper_one_object() -> WorldConfig:
    table = preset_table("paper")
    table["objects"] = table["objects"][:1]
    return WorldConfig.from_table(table)


@pytest.mark.parametrize("preset", ["paper", "two-stations"])
@pytest.mark.parametrize("horizon_s", [0.5, 4.2, 10.0, 31.0])
def test_a_horizon_changes_no_edge_nor_crossing(preset, horizon_s):
    cfg = mixed_rig(preset, count=2)
    horizon = int(horizon_s * 1e12)
    ends = list(range(STEP_PS, horizon, STEP_PS)) + [horizon, horizon + 6 * 10**12]   # and past the horizon
    ref_edges, ref_crossings = advance_all(World(cfg, 4), ends)
    edges, crossings = advance_all(World(cfg, 4, horizon_ps=horizon), ends)
    assert edges == ref_edges and len(edges) > 100
    assert [crossing_key(c) for c in crossings] == [crossing_key(c) for c in ref_crossings]


def test_the_first_batch_holds_every_chunk_the_run_reaches():
    cfg = _paper_one_object()   # 3 sensors: up to 2048 // (64 x 3) = 10 chunks a batch
    plain = World(cfg, 1)
    assert plain._batch_max == 10
    assert [plain._batch_size(c) for c in (0, 1, 3, 7)] == [1, 2, 4, 8]          # doubling, without a horizon
    # chunk k is made 76.7 ms (two guards and a revolution) before its origin, 1 ms + k chunks: a 10 s run
    # reaches chunks 0, 1 and 2 (2's origin is 8.53 s), a 4.2 s run chunks 0 and 1 (1's origin is 4.27 s)
    assert World(cfg, 1, horizon_ps=10 * 10**12)._batch_size(0) == 3
    assert World(cfg, 1, horizon_ps=int(4.2e12))._batch_size(0) == 2
    assert World(cfg, 1, horizon_ps=int(4.1e12))._batch_size(0) == 1
    long = World(cfg, 1, horizon_ps=60 * 10**12)             # 15 chunks: 10, then the other 5
    assert (long._batch_size(0), long._batch_size(10)) == (10, 5)
    assert long._batch_size(15) == 1                          # advanced past its horizon: one chunk at a time


def test_a_horizon_before_zero_is_refused():
    with pytest.raises(ValueError, match=r"horizon_ps = -1: allowed None or a time >= 0 ps"):
        World(_paper_one_object(), 1, horizon_ps=-1)
