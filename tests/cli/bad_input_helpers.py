"""Running the installed commands as a new user would: a fresh process per call, the repository's code,
TOOLUSE_* variables pointing at scratch copies, and a fingerprint of every file a command must not touch."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: Each command's module (``python -m <module>`` is what its console script runs).
MODULES = {
    "tooluse-label": "maniskill_tooluse.robustness.cli",
    "tooluse-train": "maniskill_tooluse.metric.cli",
    "tooluse-add-tool": "maniskill_tooluse.cli.add_tool",
    "tooluse-replay": "maniskill_tooluse.recording.cli",
    "tooluse-demo": "maniskill_tooluse.tasks.demo",
    "tooluse-run": "maniskill_tooluse.run",
    "tooluse-eval": "maniskill_tooluse.evaluation.cli",
}
#: Folders of the repository that no bad input may change.
PROTECTED = ("data", "models", "reports", "configs")
# SAPIEN warns on import that it found no system Vulkan (a CPU machine); it is not the command's output.
QUIET = "ignore:Failed to find system libvulkan:UserWarning"


def command_env(**extra) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["PYTHONWARNINGS"] = QUIET
    env.pop("TOOLUSE_CEILINGS", None)
    env.update({k: str(v) for k, v in extra.items()})
    return env


def run_command(prog: str, argv: list[str], env: dict, timeout: float = 120, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", MODULES[prog], *argv], capture_output=True, text=True,
                          timeout=timeout, env=env, cwd=cwd or ROOT)


def fingerprint(*folders: Path) -> dict:
    """{path: (size, mtime_ns, inode)} of every file under ``folders``: a write, a replacement (a new
    inode) or a new or removed file changes it."""
    out = {}
    for d in folders:
        d = Path(d)
        if not d.exists():
            out[str(d)] = None
            continue
        for p in sorted(d.rglob("*")):
            if p.is_file() or p.is_symlink():
                st = p.lstat()
                out[str(p)] = (st.st_size, st.st_mtime_ns, st.st_ino)
    return out


def changed(before: dict, after: dict) -> list[str]:
    keys = set(before) | set(after)
    return sorted(k for k in keys if before.get(k) != after.get(k))


HOLDER = """
import sys
from maniskill_tooluse.datasets.files import OutputLock
lock = OutputLock(sys.argv[1], "test").acquire()
print("held", flush=True)
sys.stdin.read()          # hold until the test closes our stdin
lock.release()
"""


class LockHolder:
    """Another process holding an output's lock until :meth:`stop`."""

    def __init__(self, output: Path, env: dict):
        self.proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(output)], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, env=env)
        line = self.proc.stdout.readline()
        assert line.strip() == "held", line
        self.pid = self.proc.pid

    def stop(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=30)
