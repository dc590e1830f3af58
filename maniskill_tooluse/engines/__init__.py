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

from .work import INSTALL_RAY, EngineError, Work, WorkersLost  # noqa: F401  (the engines' API)

ENGINES = ("local", "ray")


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
