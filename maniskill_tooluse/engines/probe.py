"""Small works that exercise an engine without a pipeline stage: the tests' plumbing checks and the
per-task overhead of ``bench/engines.py``.

``setup`` records, in ``log_dir`` (when given), one file per worker process that built the state, so a
test can count how often the shared input was received; ``run`` returns the item's square with the pid
of the process that computed it, after ``sleep`` seconds.
"""
from __future__ import annotations

import os
import time
from pathlib import Path


def setup(log_dir: str | None, sleep: float, shared) -> dict:
    if log_dir:
        p = Path(log_dir) / f"setup-{os.getpid()}-{time.monotonic_ns()}"
        p.write_text(str(0 if shared is None else len(shared)))
    return {"sleep": float(sleep), "shared_size": 0 if shared is None else len(shared)}


def run(state: dict, item: int) -> tuple:
    if state["sleep"]:
        time.sleep(state["sleep"])
    return int(item) ** 2, os.getpid(), state["shared_size"]


def work(log_dir: str | None = None, sleep: float = 0.0, shared=None, name: str = "probe"):
    from . import Work

    return Work(setup, run, (None if log_dir is None else str(log_dir), float(sleep)), shared, name=name)
