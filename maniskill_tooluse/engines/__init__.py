"""Where jobs run: a pool of local processes (the default) or a Ray cluster, for labelling and studies alike.

A job is a :class:`Work` (what each worker builds once, and what it does per item) and a stream of
items (row indices, episode chunks, plan seeds). An engine hands each item's result back to the driver,
in the driver's process, through ``on_result``; only the driver writes outputs (datasets, study parts),
so the same file, schema, provenance and resume rules hold whichever engine ran the items. A result must
depend on the item and the work's inputs only, never on which worker ran it or what it ran before: then
both engines give the same results, and an item lost with its worker can simply be run again.

    engine = make_engine("ray", workers=2, address="10.0.0.5:6379")
    with engine:
        engine.map(Work(setup, run, args, shared), items, on_result, on_tick)

* :class:`~.local.LocalEngine`: a spawned process pool on this machine (``--workers`` processes); a dead
  worker breaks the pool, the caller restarts it (:class:`WorkersLost`).
* :class:`~.ray_engine.RayEngine`: Ray tasks of ``chunk`` items each, on a cluster (``--address``) or a
  Ray instance started for the job; ``shared`` travels once per worker through the object store; a task
  lost with its worker or node is retried by Ray; workers whose code or configs differ from the
  driver's are refused (:mod:`.version`). Ray is an optional extra: ``pip install -e '.[ray]'``.

Nothing here imports a pipeline stage: the stages import the engines.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

ENGINES = ("local", "ray")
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


def make_engine(name: str = "local", *, workers: int = 2, address: str | None = None, chunk: int | None = None,
                **kwargs):
    """The engine ``name`` (:data:`ENGINES`). ``workers``: processes of the local pool, or CPUs of the Ray
    instance started for the job when no ``address`` is given; ``address``: a Ray cluster (``HOST:PORT``
    of its head, or ``auto``); ``chunk``: items per Ray task."""
    if name == "local":
        if address is not None or chunk is not None:
            raise EngineError("--address and --chunk apply to --engine ray")
        from .local import LocalEngine

        return LocalEngine(workers)
    if name == "ray":
        from .ray_engine import RayEngine

        return RayEngine(address=address, workers=workers, chunk=chunk, **kwargs)
    raise EngineError(f"unknown engine {name!r}; allowed: {', '.join(ENGINES)}")
