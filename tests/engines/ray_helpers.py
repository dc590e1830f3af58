"""Helpers of the engine tests: one Ray instance for them all (Ray's start costs seconds): 2 CPUs, its files
in the tests' temporary folder, no dashboard, no auth token written to ~/.ray, shut down (with its processes)
at the end; the Ray processes alive, and the workers running a given task.

Not a conftest.py: tests/geometry's test modules import their conftest by name (``from conftest import``),
and a second conftest module in the suite would shadow it."""
import os
import time
from pathlib import Path

import pytest

# Before anything imports ray (it reads this at import): no token written to ~/.ray/auth_token, and the
# drivers these tests start (subprocesses inherit it) connect without one.
os.environ["RAY_AUTH_MODE"] = "disabled"

TINY = (Path(__file__).resolve().parents[1] / "data" / "tiny_labels.yaml").read_text()


@pytest.fixture(scope="session")
def tiny_labels(tmp_path_factory):
    p = tmp_path_factory.mktemp("cfg") / "labels.yaml"
    p.write_text(TINY)
    return p


@pytest.fixture(scope="session")
def ray_address(tmp_path_factory):
    """The GCS address of a Ray instance this process started (the tests' drivers connect to it)."""
    ray = pytest.importorskip("ray")
    import logging

    temp = tmp_path_factory.mktemp("ray")
    for attempt in range(3):
        try:
            ray.init(num_cpus=2, include_dashboard=False, _temp_dir=str(temp), log_to_driver=False,
                     object_store_memory=128 * 2**20, logging_level=logging.WARNING)
            break
        except Exception as e:   # noqa: BLE001 — Ray gives its raylet 30 s to register, too little on a loaded machine
            ray.shutdown()
            if "timed out during startup" not in str(e) or attempt == 2:
                raise
    address = ray.get_runtime_context().gcs_address
    try:
        yield address
    finally:
        ray.shutdown()
        # nothing of the instance may outlive the tests
        t0 = time.time()
        while time.time() - t0 < 20 and ray_processes(temp):
            time.sleep(0.2)
        left = ray_processes(temp)
        assert not left, f"Ray processes left behind: {left}"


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
