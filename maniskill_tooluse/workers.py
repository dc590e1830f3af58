"""Worker processes that do not outlive their parent.

A spawned pool worker blocks on its task queue; when the parent is killed (SIGKILL, an OOM kill, a
closed terminal), nothing tells the worker, and it keeps its last task's CPU. Pool initializers call
:func:`exit_with_parent`.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import threading
import time


def _parent_pid() -> int:
    """The pid of the process that started this one: multiprocessing records it for its children, so a
    worker whose parent died before this ran (it is then the child of init) still knows it."""
    parent = mp.parent_process()
    return parent.pid if parent is not None and parent.pid else os.getppid()


def exit_with_parent(period: float = 0.5) -> None:
    """Start a daemon thread that ends this process once its parent is gone (it gets reparented). A
    parent already gone (killed while the worker was starting) ends it at once."""
    parent = _parent_pid()
    if os.getppid() != parent:
        os._exit(1)

    def watch():
        while True:
            time.sleep(period)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()
