"""Worker processes that do not outlive their parent.

A spawned pool worker blocks on its task queue; when the parent is killed (SIGKILL, an OOM kill, a
closed terminal), nothing tells the worker, and it keeps its last task's CPU. Pool initializers call
:func:`exit_with_parent`.
"""
from __future__ import annotations

import os
import threading
import time


def exit_with_parent(period: float = 0.5) -> None:
    """Start a daemon thread that ends this process once its parent is gone (it gets reparented)."""
    parent = os.getppid()

    def watch():
        while True:
            time.sleep(period)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()
