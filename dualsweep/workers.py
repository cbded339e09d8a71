"""A rig's objects spread over worker processes: each process runs one ObjectBlock (dualsweep/block.py).

Every step is sent to all workers before any answer is read, so the blocks run at once, and a run that
knows its next step asks for it before it scores this one, so the workers compute while the run's own
process scores; the answers are taken in block order, and the blocks are contiguous runs of object ids,
so the run sees the objects in the order one process would have given them. Same seed, same bytes and poses with any worker count.
A worker that fails sends its exception back and the run raises it; a run that ends (or is
interrupted) stops its workers.
"""
from __future__ import annotations

import multiprocessing
import signal
import traceback
from typing import Sequence

from .block import BlockStep, ObjectBlock
from .rig import Rig

_STEP, _START, _CLOSE = "step", "start", "close"


def split(count: int, workers: int) -> list[range]:
    """``count`` object ids in ``workers`` contiguous runs as equal as can be (none empty)."""
    workers = max(1, min(workers, count))
    base, extra = divmod(count, workers)
    runs, first = [], 0
    for k in range(workers):
        size = base + (k < extra)
        runs.append(range(first, first + size))
        first += size
    return runs


def _serve(conn, rig: Rig, object_ids: Sequence[int], trace: bool, keep_bytes: bool, horizon_ps: int | None) -> None:
    """A worker's loop: build the block, then answer each request until told to close."""
    # Ctrl-C reaches the whole process group: the run decides when to stop (it finishes its step and
    # writes its summary), so a worker must not die under it
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        block = ObjectBlock(rig, object_ids, trace=trace, keep_bytes=keep_bytes, compact=True, horizon_ps=horizon_ps)
        conn.send(None)
        while True:
            kind, arg = conn.recv()
            if kind == _CLOSE:
                break
            if kind == _START:
                block.start_clock()
            else:
                conn.send(block.step(arg))
    except EOFError:  # the run went away: nothing to answer
        pass
    except BaseException as exc:  # noqa: BLE001 - every failure goes back to the run, which raises it
        try:
            conn.send(_Failure(exc, traceback.format_exc()))
        except (OSError, EOFError):
            pass
    finally:
        conn.close()


class _Failure:
    """A worker's exception, with its traceback's text (a traceback does not cross processes)."""

    def __init__(self, exc: BaseException, text: str) -> None:
        self.exc, self.text = exc, text


class WorkerError(RuntimeError):
    """A worker process failed; the message has its traceback."""


class ProcessBlocks:
    """``workers`` worker processes, each with a contiguous block of the rig's objects."""

    def __init__(self, rig: Rig, workers: int, *, trace: bool = False, keep_bytes: bool = False,
                 horizon_ps: int | None = None) -> None:
        # fork where there is one: a child starts in milliseconds with the rig already in memory, and runs
        # from any main program (spawn re-imports the main module, which a script read from stdin lacks).
        # The child never touches what other threads of the run hold (outputs, the view): only its block.
        ctx = multiprocessing.get_context("fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn")
        self.blocks = split(len(rig.world.objects), workers)
        self._conns, self._procs = [], []
        try:
            for ids in self.blocks:
                mine, theirs = ctx.Pipe()
                proc = ctx.Process(target=_serve, args=(theirs, rig, list(ids), trace, keep_bytes, horizon_ps), daemon=True,
                                   name=f"dualsweep objects {ids.start}..{ids.stop - 1}")
                proc.start()
                theirs.close()
                self._conns.append(mine)
                self._procs.append(proc)
            for conn in self._conns:
                self._answer(conn)  # each block built (or its failure raised)
        except BaseException:
            self.close()
            raise

    def start_clock(self) -> None:
        """The run starts now (each block's wall-clock origin)."""
        for conn in self._conns:
            conn.send((_START, None))

    def send(self, until_ps: int) -> None:
        """Ask every block to advance to ``until_ps`` (they run at once; `receive` takes their steps)."""
        for conn in self._conns:
            conn.send((_STEP, until_ps))

    def receive(self) -> list[BlockStep]:
        """The steps asked for by the oldest unanswered `send`, in block order."""
        return [self._answer(conn) for conn in self._conns]

    def _answer(self, conn):
        try:
            answer = conn.recv()
        except EOFError:
            raise WorkerError("a worker process ended without an answer (killed, or out of memory?)") from None
        if isinstance(answer, _Failure):  # raised as itself, so callers catch what they would in one process
            answer.exc.add_note(f"(in a worker process)\n{answer.text}")
            raise answer.exc
        return answer

    def close(self) -> None:
        """Stop the workers (each ends its loop; one that does not is terminated)."""
        for conn in self._conns:
            try:
                conn.send((_CLOSE, None))
            except (OSError, BrokenPipeError):
                pass
            conn.close()
        for proc in self._procs:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.terminate()
                proc.join()
        self._conns, self._procs = [], []
