"""What a job is (:class:`Work`) and how it fails (:class:`EngineError`, :class:`WorkersLost`), apart from
the engines that run it so that they import it one way; stages import these names from
:mod:`maniskill_tooluse.engines`."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

INSTALL_RAY = "pip install -e '.[ray]' (or pip install 'ray[default]==2.61.0')"


class EngineError(ValueError):
    """A job cannot run on the engine as asked (Ray missing, no cluster at the address, a worker with
    other code): one line for the user, exit code 2."""


class WorkersLost(RuntimeError):
    """Workers died and took items with them (the local pool broke, or Ray ran out of retries); the
    results handed back so far are good and the missing items can be run again."""


@dataclass(frozen=True)
class Work:
    """What a job asks of its workers.

    ``setup(*args, shared)`` runs once per worker and returns its state (an escape problem, a simulator
    scene); ``run(state, item)`` returns one item's result. Both are module-level functions (they are
    sent by reference). ``shared`` is the large input every worker needs (a route library, the plans of
    a study): the local pool sends it to each process once, Ray puts it in the object store once.
    ``num_cpus``: CPUs one item keeps busy (a plan with a pool of rollout processes keeps several); ``name``
    names the Ray tasks (``ray::<name>_chunk`` in ``ps``)."""

    setup: Callable
    run: Callable
    args: tuple = ()
    shared: Any = None
    num_cpus: int = 1
    name: str = "work"
    chunk: int | None = None   # items per Ray task for this work (None: the engine's); plans of minutes take 1
