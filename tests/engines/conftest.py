"""One Ray instance for the engine tests (Ray's start costs seconds): 2 CPUs, its files in the tests'
temporary folder, no dashboard, no auth token written to ~/.ray, shut down (with its processes) at the end."""
import os
import time
from pathlib import Path

import pytest
from ray_helpers import ray_processes

# Before anything imports ray (it reads this at import): no token written to ~/.ray/auth_token, and the
# drivers these tests start (subprocesses inherit it) connect without one.
os.environ["RAY_AUTH_MODE"] = "disabled"

TINY = """
search: {resolution: 5 mm, k: 8, initial_uniform: 150, initial_local: 80, round_samples: 150, patience: 2,
         min_rounds: 1, tol_rel: 0.01, max_evals: 40000, max_nodes: 8000, time_cap: 60 s}
walk: {steps: 20, walkers: 4, candidates: 8, down: 0.1}
pcc: {tol: 0.5 mm}
sampling: {max_draws: 5000}
tasks: {}
"""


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
    ray.init(num_cpus=2, include_dashboard=False, _temp_dir=str(temp), log_to_driver=False,
             object_store_memory=128 * 2**20, logging_level=logging.WARNING)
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

