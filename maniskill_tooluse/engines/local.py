"""The local engine: a pool of spawned processes on this machine, the default of every command.

Each process runs the work's ``setup`` once (its initializer) and then one item at a time; at most two
items per process are in flight, so a stream of a million indices is never materialized. A process that
dies breaks the pool (``BrokenProcessPool``): the items in flight are lost, the results already handed
back are good, and :class:`~maniskill_tooluse.engines.WorkersLost` tells the caller to save and start a
new pool for what is left. On any exception (Ctrl-C included) the pool's processes are terminated
before it propagates.
"""
from __future__ import annotations

import signal
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Callable, Iterable

from .work import Work, WorkersLost

_STATE: dict = {}


def _init(setup: Callable, args: tuple, shared, run: Callable) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the parent handles Ctrl-C and saves
    from ..workers import exit_with_parent

    exit_with_parent()
    _STATE.update(state=setup(*args, shared), run=run)


def _run(item):
    return _STATE["run"](_STATE["state"], item)


class LocalEngine:
    """``workers`` spawned processes (never more than the items left)."""

    name = "local"

    def __init__(self, workers: int = 2):
        if workers < 1:
            raise ValueError(f"--workers must be at least 1, got {workers}")
        self.workers = workers

    def __enter__(self) -> "LocalEngine":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        pass

    def describe(self) -> str:
        return f"{self.workers} local processes"

    def map(self, work: Work, items: Iterable, on_result: Callable, on_tick: Callable | None = None, *,
            remaining: int | None = None) -> None:
        """``on_result(item, result)`` for every item, as they finish (any order), in this process;
        ``on_tick()`` at least once a second. ``remaining``: how many items there are (fewer processes
        when fewer)."""
        import multiprocessing as mp

        n = self.workers if remaining is None else max(1, min(self.workers, remaining))
        ctx = mp.get_context("spawn")
        with ProcessPoolExecutor(n, mp_context=ctx, initializer=_init,
                                 initargs=(work.setup, work.args, work.shared, work.run)) as ex:
            pending = {}
            it = iter(items)
            try:
                for _ in range(self.workers * 2):
                    i = next(it, None)
                    if i is not None:
                        pending[ex.submit(_run, i)] = i
                while pending:
                    done, _ = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
                    for f in done:
                        i = pending.pop(f)
                        on_result(i, f.result())
                        j = next(it, None)
                        if j is not None:
                            pending[ex.submit(_run, j)] = j
                    if on_tick is not None:
                        on_tick()
            except BrokenProcessPool:
                _stop(ex, pending)
                raise WorkersLost("a worker process died") from None
            except BaseException:
                _stop(ex, pending)
                raise


def _stop(ex: ProcessPoolExecutor, pending) -> None:
    for f in pending:
        f.cancel()
    for p in list(getattr(ex, "_processes", {}).values()):
        p.terminate()
