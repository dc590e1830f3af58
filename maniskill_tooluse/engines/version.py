"""What a worker must share with the driver for its results to be the driver's: the package's code, the
configs, and the versions of the libraries that compute them.

Rows carry the driver's code version in their provenance (``code_version``: the git revision, ``+dirty``
with uncommitted changes), so a row computed by a worker running other code would be mislabelled. The
git revision alone cannot tell two dirty trees apart, nor a copy without git; the digest can: SHA-256
of every ``maniskill_tooluse/**/*.py`` and every ``configs/**/*.yaml`` (``config_dir()``), each file's
relative name then its bytes, in name order.
"""
from __future__ import annotations

import hashlib
import os
import platform
import socket
import subprocess
import sys
from functools import lru_cache
from importlib import metadata
from pathlib import Path

#: Libraries whose versions can change a result (random streams, physics, geometry, numerics).
LIBRARIES = ("numpy", "scipy", "numba", "sapien", "mani-skill", "torch", "ompl", "python-fcl", "trimesh", "coacd",
             "cma", "pyarrow")


def code_version() -> str:
    """The git revision of the checkout (short), ``+dirty`` when the package or the configs have
    uncommitted changes; ``unknown`` outside git."""
    from ..config import REPO_ROOT

    try:
        rev = subprocess.run(["git", "-C", str(REPO_ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(REPO_ROOT), "status", "--porcelain", "--", "maniskill_tooluse", "configs"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return (rev or "unknown") + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def code_digest() -> str:
    """16 hex digits of SHA-256 over the package's code and the configs (see the module docstring)."""
    from ..config import config_dir

    package = Path(__file__).resolve().parents[1]
    configs = Path(config_dir()).resolve()
    files = [(f"maniskill_tooluse/{f.relative_to(package)}", f) for f in package.rglob("*.py")]
    files += [(f"configs/{f.relative_to(configs)}", f) for f in configs.rglob("*.yaml")]
    h = hashlib.sha256()
    for name, f in sorted(files):
        h.update(name.encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()[:16]


@lru_cache(maxsize=1)
def identity() -> dict:
    """This process's code digest, git version, Python and library versions, host and pid (computed once
    per process: a worker's code does not change under it)."""
    libs = {}
    for name in LIBRARIES:
        try:
            libs[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            libs[name] = None
    return {"digest": code_digest(), "code_version": code_version(), "python": platform.python_version(),
            "libraries": libs, "host": socket.gethostname(), "pid": os.getpid(),
            "package": str(Path(__file__).resolve().parents[1]), "executable": sys.executable}


def mismatch(worker: dict, driver: dict) -> str | None:
    """Why a worker's results would not be the driver's (one line), or None when they would."""
    where = f"the worker on {worker['host']} (pid {worker['pid']}, {worker['package']})"
    if worker["digest"] != driver["digest"]:
        return (f"{where} runs code version {worker['code_version']} (code and configs digest {worker['digest']}), "
                f"this driver {driver['code_version']} ({driver['digest']}): its rows would carry the driver's "
                "version in their provenance; install the same checkout and configs on every node")
    if worker["python"] != driver["python"]:
        return f"{where} runs Python {worker['python']}, this driver {driver['python']}: use the same on every node"
    for lib, v in driver["libraries"].items():
        if worker["libraries"].get(lib) != v:
            return (f"{where} has {lib} {worker['libraries'].get(lib)}, this driver {v}: install the same "
                    "versions on every node (pip install -e '.[ray]' from the same checkout)")
    return None
