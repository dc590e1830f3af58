"""The machine a run or a benchmark ran on, for reports and benchmark output (the machine is shared,
so its load is part of every figure)."""
from __future__ import annotations

import os
import platform
import time
from pathlib import Path


def machine_line() -> str:
    """One line for a benchmark's output: CPU, cores and the load average (the machine is shared)."""
    m = machine_info()
    try:
        load = "load %.2f %.2f %.2f" % os.getloadavg()
    except OSError:
        load = "load ?"
    return f"{m['cpu'] or platform.machine()}, {m['cores']} cores, {load} (shared machine)"


def machine_info() -> dict:
    """CPU, cores, OS and package versions of this run."""
    from importlib import metadata

    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {}
    for pkg in ("numpy", "torch", "sapien", "mani-skill", "cma", "maniskill-tooluse"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
            "versions": versions, "load_average_at_start": None if load is None else [round(x, 2) for x in load],
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z")}
