"""The Ray engine: a job's items as Ray tasks of ``chunk`` items each, on a cluster or on a Ray instance
started for the job.

* **Where.** ``address`` None: a Ray instance on this machine with ``workers`` CPUs, shut down when the
  job ends (``$RAY_ADDRESS``, when set, is used instead, as Ray does). ``auto``: the cluster this machine
  belongs to (``ray start`` was run here). ``HOST:PORT``: the head node's GCS address (what ``ray start
  --head`` prints). An address where nothing answers is refused within ``connect_timeout`` seconds.
  A driver already connected (``ray.init`` called by the caller) uses that connection and leaves it open.
* **Same code everywhere.** On connecting, one probe task per node reports that node's code and configs
  digest, git version and library versions (:mod:`.version`); any difference from the driver refuses the
  job before it starts, and each task checks again when its worker first sees the job (a node that joins
  later). Workers import the package installed on their node; the driver does not ship code.
* **Shared input once per worker.** The work (its setup, arguments and ``shared``) is put in the object
  store once per :meth:`map`; tasks get a reference to it, and each worker process deserializes it and
  runs ``setup`` the first time it sees the job, then reuses the state for every later chunk.
* **Lost workers.** A task whose worker process or node dies is run again by Ray (``max_retries``);
  results come back to the driver once per task, so nothing is handed back twice. Exceptions raised by
  the work itself are not retried: they propagate to the driver as themselves.
* **Chunks.** A task costs a few milliseconds of scheduling (``bench/engines.py`` measures it here): give
  items that take milliseconds in chunks of tens, items of seconds (labels of the shipped budgets,
  plans, episodes) in chunks of a few. At most two tasks per CPU are in flight.
"""
from __future__ import annotations

import itertools
import logging
import os
import socket
import threading
from typing import Callable, Iterable

from .work import INSTALL_RAY, EngineError, Work, WorkersLost
from .version import identity, mismatch

DEFAULT_CHUNK = 4
#: Seconds an address may take to answer (``$TOOLUSE_RAY_CONNECT_TIMEOUT`` changes it).
CONNECT_TIMEOUT = 20.0


class CodeMismatch(Exception):
    """Raised in a worker whose code, configs or libraries differ from the driver's."""


def _import_ray():
    try:
        import ray
    except ImportError:
        raise EngineError(f"--engine ray needs the ray package, which is not installed here: {INSTALL_RAY}") from None
    return ray


# --- in the workers ---------------------------------------------------------------------------
_JOB: dict = {"key": None, "state": None, "run": None}


def _state_of(box: list):
    """The job's state in this worker: built from the object store the first time a task of the job
    runs here (one ``setup`` per worker and job), reused by every later chunk."""
    ref = box[0]
    key = ref.hex()
    if _JOB["key"] != key:
        import ray

        ctx = ray.get(ref)
        why = mismatch(identity(), ctx["driver"])
        if why:
            raise CodeMismatch(why)
        _JOB.update(key=None, state=None, run=None)   # free the previous job's state first
        _JOB.update(key=key, state=ctx["setup"](*ctx["args"], ctx["shared"]), run=ctx["run"])
    return _JOB["state"], _JOB["run"]


def run_chunk(box: list, items: list) -> list:
    """One task: the results of ``items``, in their order."""
    state, run = _state_of(box)
    return [run(state, i) for i in items]


def node_identity() -> dict:
    return identity()


# --- in the driver ----------------------------------------------------------------------------
def _bounded(fn: Callable, timeout: float, what: str):
    """``fn()`` in a thread, given up after ``timeout`` seconds (ray.init retries an address for a
    minute or more before it fails)."""
    box: dict = {}

    def target():
        try:
            box["value"] = fn()
        except BaseException as e:   # noqa: BLE001 — handed to the caller
            box["error"] = e

    t = threading.Thread(target=target, name="ray-connect", daemon=True)
    t.start()
    t.join(timeout)
    if t.is_alive():
        raise EngineError(f"{what} did not answer within {timeout:g} s")
    if "error" in box:
        raise box["error"]
    return box.get("value")


def _host_port(address: str) -> tuple[str, int]:
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise EngineError(f"--address {address!r}: expected HOST:PORT of the cluster's head (what `ray start --head` "
                          "prints, e.g. 10.0.0.5:6379) or auto")
    return host.strip("[]"), int(port)


class RayEngine:
    name = "ray"

    def __init__(self, address: str | None = None, workers: int = 2, chunk: int | None = None, *,
                 connect_timeout: float | None = None, probe_timeout: float = 300.0, max_retries: int = 3,
                 runtime_env: dict | None = None, temp_dir: str | None = None,
                 object_store_memory: int | None = 256 * 2**20):
        if workers < 1:
            raise ValueError(f"--workers must be at least 1, got {workers}")
        if chunk is not None and chunk < 1:
            raise ValueError(f"--chunk must be at least 1, got {chunk}")
        self.address, self.workers, self.chunk = address, workers, chunk or DEFAULT_CHUNK
        if connect_timeout is None:
            text = os.environ.get("TOOLUSE_RAY_CONNECT_TIMEOUT", "")
            try:
                connect_timeout = float(text) if text.strip() else CONNECT_TIMEOUT
            except ValueError:
                raise EngineError(f"$TOOLUSE_RAY_CONNECT_TIMEOUT must be a number of seconds, got {text!r}") from None
        self.connect_timeout, self.probe_timeout, self.max_retries = connect_timeout, probe_timeout, max_retries
        self.runtime_env, self.temp_dir, self.object_store_memory = runtime_env, temp_dir, object_store_memory
        self.cancel_timeout = 30.0       # seconds the driver waits for cancelled tasks to answer
        self.ray = None
        self._owns = False
        self.nodes: list[dict] = []      # identities of the nodes checked on connecting
        self.cpus = 0.0
        self.largest_node_cpus = 0.0
        self.puts = 0                     # works put in the object store (one per map)
        self.tasks = 0                    # tasks submitted

    # ------------------------------------------------------------------------------------------ #
    def __enter__(self) -> "RayEngine":
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def describe(self) -> str:
        where = "a Ray instance started for the job" if self._owns and not self.address else f"the Ray cluster at {self.address or 'RAY_ADDRESS'}"
        return f"{where}: {len(self.nodes)} node(s), {self.cpus:g} CPUs, {self.chunk} items per task"

    def connect(self) -> "RayEngine":
        if self.ray is not None:
            return self
        ray = _import_ray()
        if ray.is_initialized():
            self._owns = False
        else:
            address = self.address or os.environ.get("RAY_ADDRESS") or None
            common = dict(log_to_driver=False, logging_level=logging.WARNING)
            if address is None:
                kw = dict(common, address="local", num_cpus=self.workers, include_dashboard=False)
                if self.temp_dir:
                    kw["_temp_dir"] = str(self.temp_dir)
                if self.object_store_memory:
                    kw["object_store_memory"] = int(self.object_store_memory)
                ray.init(**kw)
            elif address.startswith("ray://"):
                raise EngineError(f"--address {address}: Ray Client addresses (ray://) are not supported; run the "
                                  "driver on a node of the cluster with --address HOST:PORT (or auto)")
            elif address == "auto":
                try:
                    ray.init(address="auto", **common)
                except ConnectionError:
                    raise EngineError("--address auto: no Ray cluster runs on this machine; start one with "
                                      "`ray start --head` or give --address HOST:PORT") from None
            else:
                self._reachable(address)
                quiet = logging.getLogger("ray")
                level = quiet.level
                quiet.setLevel(logging.ERROR)   # "SIGTERM handler is not set ... not the main thread": harmless here
                try:
                    _bounded(lambda: ray.init(address=address, **common), self.connect_timeout,
                             f"--address {address}: the Ray cluster there")
                except ConnectionError as e:
                    raise EngineError(f"--address {address}: no Ray cluster there ({' '.join(str(e).split())})") from None
                finally:
                    quiet.setLevel(level)
            self._owns = True
        self.ray = ray
        try:
            self._check_nodes()
        except BaseException:
            self.close()
            raise
        return self

    def _reachable(self, address: str) -> None:
        host, port = _host_port(address)
        try:
            with socket.create_connection((host, port), timeout=min(self.connect_timeout, 10.0)):
                pass
        except OSError as e:
            reason = "timed out" if isinstance(e, (socket.timeout, TimeoutError)) else (e.strerror or str(e))
            raise EngineError(f"--address {address}: no Ray cluster answers there ({reason}); start one with "
                              "`ray start --head` on that machine, or check the address") from None

    def _check_nodes(self) -> None:
        """One probe per live node: refuse the job if any node's code, configs or libraries differ."""
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        ray = self.ray
        alive = [n for n in ray.nodes() if n.get("Alive")]
        self.cpus = float(sum(n.get("Resources", {}).get("CPU", 0.0) for n in alive))
        self.largest_node_cpus = float(max((n.get("Resources", {}).get("CPU", 0.0) for n in alive), default=0.0))
        if self.cpus <= 0:
            raise EngineError("the Ray cluster has no CPUs to run tasks on")
        probe = ray.remote(node_identity)
        refs = [probe.options(num_cpus=0, scheduling_strategy=NodeAffinitySchedulingStrategy(n["NodeID"], soft=False),
                              **self._task_env()).remote() for n in alive]
        ready, late = ray.wait(refs, num_returns=len(refs), timeout=self.probe_timeout)
        if late:
            raise EngineError(f"{len(late)} of the cluster's {len(refs)} nodes did not start a worker within "
                              f"{self.probe_timeout:g} s")
        me = identity()
        self.nodes = ray.get(ready)
        for node in self.nodes:
            why = mismatch(node, me)
            if why:
                raise EngineError(f"--engine ray: {why}")

    def _task_env(self) -> dict:
        return {"runtime_env": self.runtime_env} if self.runtime_env else {}

    def close(self) -> None:
        if self.ray is not None and self._owns:
            self.ray.shutdown()
        self.ray = None
        self._owns = False

    # ------------------------------------------------------------------------------------------ #
    def map(self, work: Work, items: Iterable, on_result: Callable, on_tick: Callable | None = None, *,
            remaining: int | None = None) -> None:
        """``on_result(item, result)`` for every item, as chunks finish (any order), in this process;
        ``on_tick()`` at least once a second. On any exception (Ctrl-C included) the tasks in flight are
        cancelled before it propagates."""
        self.connect()
        ray = self.ray
        if work.num_cpus > self.largest_node_cpus:
            raise EngineError(f"one {work.name} item needs {work.num_cpus} CPUs and the largest node of the cluster has "
                              f"{self.largest_node_cpus:g}")
        ctx = {"setup": work.setup, "run": work.run, "args": work.args, "shared": work.shared, "driver": identity()}
        box = [ray.put(ctx)]
        self.puts += 1
        task = ray.remote(run_chunk).options(num_cpus=work.num_cpus, max_retries=self.max_retries,
                                             retry_exceptions=False, name=f"{work.name}_chunk", **self._task_env())
        window = 2 * max(1, int(self.cpus // work.num_cpus))
        it = iter(items)
        size = work.chunk or self.chunk
        chunks = iter(lambda: list(itertools.islice(it, size)), [])
        pending: dict = {}

        def submit():
            c = next(chunks, None)
            if c is not None:
                pending[task.remote(box, c)] = c
                self.tasks += 1

        try:
            for _ in range(window):
                submit()
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
                if ready:
                    more, _ = ray.wait(list(pending), num_returns=len(pending), timeout=0)
                    ready = list(dict.fromkeys(ready + more))
                for ref in ready:
                    c = pending.pop(ref)
                    results = self._get(ref)
                    for i, r in zip(c, results):
                        on_result(i, r)
                    submit()
                if on_tick is not None:
                    on_tick()
        except BaseException:
            self._cancel(list(pending))
            raise

    def _cancel(self, refs: list) -> None:
        """Stop the tasks of ``refs`` that are still running and wait until each has settled.

        The cancel is cooperative (``force=False``: a KeyboardInterrupt inside the task), never a kill of its
        worker: Ray 2.61 aborts the driver (``task_manager.cc``: "Tried to complete task that was not
        pending") when a force-cancelled task's worker dies while its reply is on the way. Finished tasks
        are left alone, and the driver returns only once every cancelled task has answered (or
        ``cancel_timeout`` has passed), so nothing of the job still runs when the caller goes on."""
        if not refs:
            return
        ray = self.ray
        _, running = ray.wait(refs, num_returns=len(refs), timeout=0)
        for ref in running:
            try:
                ray.cancel(ref, force=False)
            except Exception:   # noqa: BLE001 — a task that finished in between cannot be cancelled
                pass
        if running:
            ray.wait(running, num_returns=len(running), timeout=self.cancel_timeout)

    def _get(self, ref):
        ray = self.ray
        from ray import exceptions as rex

        try:
            return ray.get(ref)
        except rex.RayTaskError as e:
            cause = getattr(e, "cause", None)
            if isinstance(cause, CodeMismatch):
                raise EngineError(f"--engine ray: {cause}") from None
            if isinstance(cause, BaseException):
                raise cause from e
            raise
        except (rex.WorkerCrashedError, rex.NodeDiedError, rex.ObjectLostError, rex.OwnerDiedError) as e:
            raise WorkersLost(f"a task was lost {self.max_retries + 1} times with its worker or node "
                              f"({type(e).__name__})") from None

