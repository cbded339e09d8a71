"""The emulated rig's chain, advanced as one: the world's edges, split per object, into each object's board.

`Chain.advance(until_ps)` is the one driver every loop uses (`dualsweep run`, `emulate`, `edges`, the
``dualsweep://`` port); `steps` gives the times to advance to, paced to the wall clock when asked.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Callable, Iterator, Sequence

import numpy as np

from emulator import World
from firmware_model import Board

from .pacer import RealTimePacer


@dataclass(frozen=True)
class Step:
    """What one advance produced: the world's edges and crossings, and each board's USB packets."""

    until_ps: int
    edges: object      # the world's edges, time-ordered, every object: emulator.Edge objects for a chain
                       # without boards (what `dualsweep edges` writes), else emulator.EdgeColumns
    crossings: object  # ground truth since the last step: emulator.Crossing objects for a chain without
                       # boards (what `dualsweep edges` writes), else emulator.CrossingTimes (what scoring reads)
    packets: list      # per board: [(arrival ps at the host, bytes)]


class Chain:
    """A world and one board per object (or none: edges only), advanced to the same emulated time."""

    def __init__(self, world, boards: Sequence = ()) -> None:
        self.world = world
        self.boards = list(boards)
        self.now_ps = 0
        # board i is the world's object i, whose id may be any (a world of some of a rig's objects)
        ids = [obj.object_id for obj in world.objects]
        self._slot_of = np.zeros(max(ids, default=0) + 1, np.int64)
        self._slot_of[ids] = np.arange(len(ids))

    @classmethod
    def for_rig(cls, rig, board_config=None, *, trace: bool = False, object_ids=None,
                horizon_ps: int | None = None) -> Chain:
        """A rig's world and one board per object (``board_config`` instead of the rig's ``[board]``;
        ``object_ids``: only those objects, default all; ``horizon_ps``: the run's end if known, see World)."""
        config = rig.world
        if object_ids is not None:  # those objects, keeping their ids: their light is the whole world's
            config = dataclasses.replace(config, objects=tuple(config.objects[i] for i in object_ids))
        world = World(config, rig.seed, object_ids=object_ids, horizon_ps=horizon_ps)
        return cls(world, [Board(board_config or rig.board, sensor_count=o.constellation.size, device_id=o.object_id,
                                 seed=rig.seed, nominal_rotor_hz=rig.world.rotor_rate_hz, trace=trace)
                           for o in world.objects])

    def advance(self, until_ps: int) -> Step:
        """Run world and boards to ``until_ps``; every board gets its own object's edges."""
        if not self.boards:  # the edges are the product (`dualsweep edges`): as Edge objects
            self.now_ps = until_ps
            return Step(until_ps, self.world.advance(until_ps), self.world.take_crossings(), [])
        # boards take the edges as columns: an Edge object per edge would cost more than the board
        cols = self.world.advance_columns(until_ps)
        if len(self.boards) == 1:
            parts = [(cols.time_ps, cols.sensor, cols.rising)]
        else:  # each board its object's rows, in time order (a stable sort by board)
            slots = self._slot_of[cols.object_id]
            order = np.argsort(slots, kind="stable")
            cuts = np.cumsum(np.bincount(slots, minlength=len(self.boards)))[:-1]
            parts = zip(*(np.split(column[order], cuts) for column in (cols.time_ps, cols.sensor, cols.rising)))
        packets = [board.advance_arrays(until_ps, t, s, r)
                   for board, (t, s, r) in zip(self.boards, parts)]
        self.now_ps = until_ps
        return Step(until_ps, cols, self.world.take_crossing_times(), packets)

    def write(self, index: int, time_ps: int, data: bytes) -> None:
        """Host-to-board bytes for board ``index``, sent at emulated ``time_ps``."""
        self.boards[index].write(time_ps, data)


def steps(chain: Chain, end_ps: int | None, step_ps: int | Callable[[], int], pacer: RealTimePacer | None = None,
          wait: Callable[[float], object] = time.sleep, stop: Callable[[], bool] = lambda: False) -> Iterator[int]:
    """The times to advance ``chain`` to, ``step_ps`` apart (or what ``step_ps()`` says before each step), up
    to ``end_ps`` (None: until ``stop()``).

    Paced, each is given once the wall clock has reached the chain's present, so the step's packets can
    be delivered at their own arrival times; a chain behind the wall clock catches up in one longer step.
    """
    while (end_ps is None or chain.now_ps < end_ps) and not stop():
        size = step_ps() if callable(step_ps) else step_ps
        target = chain.now_ps + size
        if pacer is not None:
            pacer.wait_until(chain.now_ps, wait)
            target = max(target, pacer.now_ps() // size * size)
        yield target if end_ps is None else min(target, end_ps)
