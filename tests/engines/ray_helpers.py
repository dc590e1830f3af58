"""Helpers of the engine tests: the Ray processes alive, and the workers running a given task."""
from pathlib import Path


def ray_processes(temp: Path | None = None) -> list[int]:
    """Pids of Ray's processes (raylet, gcs_server, workers), those of the instance in ``temp`` when given."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="ignore")
        except OSError:
            continue
        if ("ray::" in cmd or "raylet" in cmd or "gcs_server" in cmd or "default_worker.py" in cmd) and \
                (temp is None or str(temp) in cmd or cmd.startswith("ray::")):
            out.append(int(d.name))
    return out


def tasks_named(name: str) -> list[int]:
    """Pids of Ray workers running a task called ``name`` (Ray sets their title to ``ray::<name>``)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="ignore")
            except OSError:
                continue
            if cmd.startswith(f"ray::{name}"):
                out.append(int(d.name))
    return out
