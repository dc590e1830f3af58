"""Labelling and studies on Ray (issue 28): the rows and the study of the local engine, value for value; a
worker killed mid-job loses and duplicates nothing; Ctrl-C on the driver leaves a resumable file; shared
input travels once per worker; bad input is one line. One Ray instance (2 CPUs) serves every test.
The studies on Ray (acceptance 1's second half) take minutes and are marked slow: ``pytest -m slow tests/engines``."""
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from ray_helpers import ray_address, tasks_named, tiny_labels  # noqa: F401  (fixtures)

pytest.importorskip("ray")

from maniskill_tooluse.engines import EngineError, make_engine, probe  # noqa: E402
from maniskill_tooluse.engines.local import LocalEngine  # noqa: E402
from maniskill_tooluse.robustness.cli import main as label_main  # noqa: E402
from maniskill_tooluse.datasets.labels import read_dataset  # noqa: E402
from maniskill_tooluse.robustness.labels.dataset import LabelJob  # noqa: E402

TASK, TOOL, N = "TapePulling", "umbrella", 120
ROOT = Path(__file__).resolve().parents[2]


def rows_of(table):
    """Rows without their wall time, NaN-safe (compared by repr)."""
    return [{k: repr(v) for k, v in r.items() if k != "seconds"} for r in table.to_pylist()]


@pytest.fixture(scope="module")
def local_rows(tiny_labels, tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    job = LabelJob(TASK, TOOL, "mee", N, seed=3, out=out, label_config=tiny_labels, progress=False,
                   engine=LocalEngine(2))
    return read_dataset(job.run())


def test_ray_rows_equal_the_local_engines_and_the_workers_run_the_drivers_code(ray_address, local_rows, tiny_labels,
                                                                               tmp_path):
    import maniskill_tooluse

    with make_engine("ray", chunk=3) as engine:
        job = LabelJob(TASK, TOOL, "mee", N, seed=3, out=tmp_path, label_config=tiny_labels, progress=False,
                       engine=engine)
        table, meta = read_dataset(job.run())
        assert {n["package"] for n in engine.nodes} == {str(Path(maniskill_tooluse.__file__).parent)}
        assert engine.tasks == N // 3
    ref, ref_meta = local_rows
    assert table.schema.remove_metadata().equals(ref.schema.remove_metadata())
    assert rows_of(table) == rows_of(ref)
    assert {k for k in meta if meta[k] != ref_meta[k]} <= {"saved"}      # the same provenance
    assert not Path(str(job.path) + ".lock").exists()


def test_shared_input_travels_once_per_worker(ray_address, tmp_path):
    shared = bytes(4 * 2**20)
    got = {}
    with make_engine("ray", chunk=2) as engine:
        engine.map(probe.work(tmp_path, shared=shared), range(40), got.__setitem__)
        assert engine.puts == 1 and engine.tasks == 20
    assert got == {i: (i * i, got[i][1], len(shared)) for i in range(40)}
    pids = {r[1] for r in got.values()}
    setups = list(tmp_path.glob("setup-*"))
    assert len(setups) == len(pids) <= 2          # one setup (and one copy of the input) per worker process


def _cli(args, env=None):
    def default_sigint():
        signal.signal(signal.SIGINT, signal.SIG_DFL)
    return subprocess.Popen([sys.executable, "-m", "maniskill_tooluse.robustness.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint,
                            env=dict(os.environ, PYTHONUNBUFFERED="1", **(env or {})))


def _args(out, cfg, address, *extra):
    return ["--task", TASK, "--tool", TOOL, "--metric", "mee", "--n", str(N), "--seed", "3", "--out", str(out),
            "--label-config", str(cfg), "--no-progress", "--save-every", "0.1", "--engine", "ray", "--address", address,
            "--chunk", "2", *extra]


def _wait_rows(path: Path, proc, at_least=1, timeout=180):
    t0 = time.time()
    while time.time() - t0 < timeout:
        try:
            if pq.read_metadata(path).num_rows >= at_least:
                return
        except Exception:   # noqa: BLE001 — not there yet, or a rename in progress
            pass
        if proc.poll() is not None:
            raise AssertionError(f"labeller ended early: {proc.communicate()}")
        time.sleep(0.02)
    raise AssertionError("no rows saved in time")


def test_a_killed_worker_is_retried_and_no_row_is_lost_or_written_twice(ray_address, local_rows, tiny_labels, tmp_path):
    path = tmp_path / TASK / TOOL / "mee.parquet"
    proc = _cli(_args(tmp_path, tiny_labels, ray_address))
    _wait_rows(path, proc)
    t0 = time.time()
    while not tasks_named("label_chunk") and time.time() - t0 < 60:
        time.sleep(0.01)
    victims = tasks_named("label_chunk")
    assert victims and pq.read_metadata(path).num_rows < N      # the kill lands mid-job
    os.kill(victims[0], signal.SIGKILL)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    table, _ = read_dataset(path)
    assert table.column("index").to_pylist() == list(range(N))
    assert rows_of(table) == rows_of(local_rows[0])


def test_sigint_on_the_driver_leaves_a_resumable_file(ray_address, local_rows, tiny_labels, tmp_path):
    path = tmp_path / TASK / TOOL / "mee.parquet"
    proc = _cli(_args(tmp_path, tiny_labels, ray_address))
    _wait_rows(path, proc)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "--resume" in err and "Traceback" not in err
    assert 1 <= pq.read_metadata(path).num_rows < N
    t0 = time.time()                              # its tasks were cancelled: nobody labels for it any more
    while tasks_named("label_chunk") and time.time() - t0 < 30:
        time.sleep(0.1)
    assert not tasks_named("label_chunk")
    # resumed on the other engine: the rows of an uninterrupted run
    local = ["--task", TASK, "--tool", TOOL, "--metric", "mee", "--n", str(N), "--seed", "3", "--out", str(tmp_path),
             "--label-config", str(tiny_labels), "--no-progress", "--workers", "2", "--resume"]
    assert label_main(local) == 0
    assert rows_of(read_dataset(path)[0]) == rows_of(local_rows[0])


def test_a_worker_with_other_configs_or_code_is_refused_in_one_line(ray_address, tiny_labels, tmp_path, capsys,
                                                                     monkeypatch):
    """A node whose configs differ (its workers read a copy with one value changed, through
    $TOOLUSE_CONFIG_DIR) is refused on connecting, before any row; a worker whose code differs from the
    driver's is refused by its first task too (a node that joined after the check: here the driver's
    version is changed after connecting)."""
    configs = tmp_path / "configs"
    shutil.copytree(ROOT / "configs", configs)
    labels = configs / "labels.yaml"
    labels.write_text(labels.read_text() + "\n# tuned on another node\n")
    from maniskill_tooluse.engines import ray_engine, version

    env = {"runtime_env": {"env_vars": {"TOOLUSE_CONFIG_DIR": str(configs)}}}
    monkeypatch.setattr(ray_engine.RayEngine, "_task_env", lambda self: env)
    t0 = time.time()
    code = label_main(["--task", TASK, "--tool", TOOL, "--metric", "mee", "--n", "4", "--out", str(tmp_path / "d"),
                       "--label-config", str(tiny_labels), "--no-progress", "--engine", "ray"])
    err = capsys.readouterr().err
    assert code == 2 and time.time() - t0 < 120
    assert err.count("\n") == 1 and err.startswith("tooluse-label: error: --engine ray: the worker on "), err
    assert "runs code version" in err and "install the same checkout and configs on every node" in err
    assert version.code_digest() in err           # the driver's digest, beside the worker's
    assert not (tmp_path / "d").exists()          # refused before any row

    monkeypatch.setattr(ray_engine.RayEngine, "_task_env", lambda self: {})
    with make_engine("ray") as engine:
        other = dict(version.identity(), digest="0123456789abcdef", code_version="abc1234+dirty")
        monkeypatch.setattr(ray_engine, "identity", lambda: other)
        with pytest.raises(EngineError, match="this driver abc1234[+]dirty [(]0123456789abcdef[)]"):
            engine.map(probe.work(), range(4), lambda i, r: None)


def test_bad_engine_input_is_one_line(tiny_labels, tmp_path, monkeypatch, capsys):
    base = ["--task", TASK, "--tool", TOOL, "--metric", "mee", "--n", "4", "--out", str(tmp_path), "--label-config",
            str(tiny_labels), "--no-progress"]
    assert label_main(base + ["--address", "auto"]) == 2
    assert capsys.readouterr().err == "tooluse-label: error: --address applies to --engine ray\n"
    assert label_main(base + ["--engine", "ray", "--address", "auto", "--workers", "2"]) == 2
    assert "--address and --workers cannot be used together" in capsys.readouterr().err
    # Ray not installed: how to install it, before any work
    monkeypatch.setitem(sys.modules, "ray", None)
    assert label_main(base + ["--engine", "ray"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "needs the ray package" in err and "pip install -e '.[ray]'" in err
    from maniskill_tooluse.evaluation.cli import main as eval_main

    assert eval_main(["--task", "TapePulling", "--methods", "norob", "--engine", "ray", "--out", str(tmp_path / "r"),
                      "--no-progress"]) == 2
    assert "pip install -e '.[ray]'" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_an_address_without_a_cluster_is_refused_in_bounded_time(tiny_labels, tmp_path):
    """Nothing listening (refused at once), and a port that accepts but is no Ray cluster (given up after
    $TOOLUSE_RAY_CONNECT_TIMEOUT). Separate drivers: this process may already be connected to Ray."""
    silent = socket.socket()
    silent.bind(("127.0.0.1", 0))
    silent.listen(8)
    closed = socket.socket()
    closed.bind(("127.0.0.1", 0))
    dead = closed.getsockname()[1]
    closed.close()
    try:
        for port, timeout, what in ((dead, 30, "no Ray cluster answers there (Connection refused)"),
                                    (silent.getsockname()[1], 60, "did not answer within 3 s")):
            t0 = time.time()
            proc = subprocess.run([sys.executable, "-m", "maniskill_tooluse.robustness.cli", "--task", TASK, "--tool", TOOL,
                                   "--metric", "mee", "--n", "4", "--out", str(tmp_path), "--label-config", str(tiny_labels),
                                   "--engine", "ray", "--address", f"127.0.0.1:{port}", "--no-progress"],
                                  capture_output=True, text=True, timeout=timeout,
                                  env=dict(os.environ, TOOLUSE_RAY_CONNECT_TIMEOUT="3", RAY_AUTH_MODE="disabled"))
            lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("tooluse-label")]
            assert proc.returncode == 2, proc.stderr
            assert len(lines) == 1 and what in lines[0] and "Traceback" not in proc.stderr, proc.stderr
            assert time.time() - t0 < timeout
    finally:
        silent.close()
    assert not any(tmp_path.iterdir())


# ---------------------------------------------------------------------------------------------- #
# Studies
# ---------------------------------------------------------------------------------------------- #
TIMING = {"seconds", "wall_seconds", "timings_s"}


def _untimed(x):
    if isinstance(x, dict):
        return {k: _untimed(v) for k, v in x.items() if k not in TIMING}
    if isinstance(x, list):
        return [_untimed(v) for v in x]
    return repr(x) if isinstance(x, float) else x


def _study(tmp, engine=None, **kw):
    import numpy as np

    from maniskill_tooluse.evaluation import study
    from maniskill_tooluse.evaluation.disturbance import Reading
    from maniskill_tooluse.evaluation.parts import Parts
    from maniskill_tooluse.recording.recorder import Recorder

    def recorder_for(method, e):
        return Recorder(run_id=f"eval-{method}-e{e:03d}", logs_dir=tmp / "logs") if e < 1 else None

    r = study.run_method("TapePulling", "norob", runs=0, episodes=3, seed=0, plan_seeds=[0, 1], budget_scale=0.01,
                         workers=1, durations=["control_period", "plan_step"], sweep=[Reading("physics_step", 2.0),
                         Reading("control_period", 1.0)], sweep_episodes=2, recorder_for=recorder_for, recorded=1,
                         parts=Parts(tmp, {"task": "TapePulling", "budget_scale": 0.01}, quiet=True), engine=engine, **kw)
    figures = [(p.reference, np.stack(p.paths), p.tool_poses) for p in r.plans]
    return _untimed(r.to_json()), figures


@pytest.mark.slow   # 219 s here (2 cores at a load of 12–15): pytest -m slow tests/engines
def test_a_small_study_on_ray_equals_the_local_study(ray_address, tmp_path):
    """Two NoRob plans at a tiny budget, two readings and a sweep point of their own, the first episode
    recorded: every plan, reference, episode row, summary and figure array equal, value for value."""
    import numpy as np

    local, local_fig = _study(tmp_path / "local")
    with make_engine("ray", chunk=2) as engine:
        spread, spread_fig = _study(tmp_path / "ray", engine)
        assert engine.tasks >= 2 + 1                # the plans, then the episodes in chunks
    assert spread == local
    assert [p["plan"]["tool"] for p in local["plans"]] == ["umbrella", "umbrella"]
    assert len(local["plans"][1]["sweep"]["physics_step-x2"]["episodes"]) == 2
    for a, b in zip(spread_fig, local_fig):
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)
    for where in ("local", "ray"):                  # the recorded episode, written by the driver
        assert (tmp_path / where / "logs" / "eval-norob-e000.rrd").is_file()


def test_all_pairs_of_a_task_share_one_connection(ray_address, tiny_labels, tmp_path, monkeypatch):
    """``--all`` on Ray: every pair's dataset, its nodes checked once for all of them."""
    from maniskill_tooluse.engines import ray_engine

    checks = []
    orig = ray_engine.RayEngine._check_nodes
    monkeypatch.setattr(ray_engine.RayEngine, "_check_nodes", lambda self: checks.append(1) or orig(self))
    assert label_main(["--all", "--task", TASK, "--metric", "pcc", "--n", "4", "--out", str(tmp_path), "--label-config",
                       str(tiny_labels), "--no-progress", "--engine", "ray"]) == 0
    assert checks == [1]
    for tool in ("cloth_hanger", "umbrella", "mug_tree"):
        assert read_dataset(tmp_path / TASK / tool / "pcc.parquet")[0].column("index").to_pylist() == [0, 1, 2, 3]


@pytest.mark.slow
def test_the_per_tool_study_and_the_eval_command_on_ray_equal_the_local_run(ray_address, tmp_path):
    """The Fig. 5 study (an MEE plan per tool, reach off) spread over Ray, and ``tooluse-eval --engine ray``
    end to end (its results.json), against the local run."""
    import json

    from maniskill_tooluse.evaluation import study
    from maniskill_tooluse.evaluation.cli import main as eval_main
    from maniskill_tooluse.evaluation.parts import Parts

    def per_tool(where, engine=None):
        parts = Parts(tmp_path / where, {"task": "TapePulling", "budget_scale": 0.01}, quiet=True)
        out = study.run_per_tool("TapePulling", episodes=2, seed=0, budget_scale=0.01, workers=1, parts=parts,
                                 engine=engine)
        return {t: _untimed(r.to_json()) for t, r in out.items()}

    local = per_tool("local")
    with make_engine("ray", chunk=2) as engine:
        assert per_tool("ray", engine) == local

    def results(where, *extra):
        argv = ["--task", "TapePulling", "--methods", "norob", "--runs", "1", "--plans", "2", "--episodes", "2",
                "--budget-scale", "0.01", "--workers", "1", "--out", str(tmp_path / where), "--logs-dir",
                str(tmp_path / where / "logs"), "--record", "1", "--no-progress", *extra]
        assert eval_main(argv) == 0
        res = json.loads((tmp_path / where / "TapePulling" / "results.json").read_text())
        return _untimed(res["methods"])

    assert results("eval-ray", "--engine", "ray", "--chunk", "1") == results("eval-local")
