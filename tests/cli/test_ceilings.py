"""Every count has a stated ceiling, and a command run at its ceiling stays within bounded memory (issue
23, acceptance 3: ``--n 1000000000000`` allocated 4 GB before labelling a row, ``--workers 1000``
started a process per row). The ceilings can be lowered for a test (``TOOLUSE_CEILINGS``), so a run *at*
the ceiling finishes here; what grows with a count (the rows held in memory) is measured per item and
multiplied by the real ceiling."""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from bad_input_helpers import ROOT, command_env, fingerprint, changed
from maniskill_tooluse.cli.args import CEILINGS, ArgumentError, ceiling, count, cores

TINY = (Path(__file__).resolve().parents[1] / "data" / "tiny_labels.yaml").read_text()
#: Peak resident memory any one process of a command may reach (the labeller, a worker, the trainer):
#: what numpy, numba, torch and the scene need, with room; 4 GB was the issue's failure.
PEAK_BYTES = 1.5e9
#: What the rows of a dataset at the ceiling may take in the labeller's memory.
ROWS_BYTES = 1.0e9

PEAK = """
import resource, subprocess, sys
code = subprocess.run(sys.argv[1:]).returncode
print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024)   # bytes, largest process of the tree
sys.exit(code)
"""


def _peak(argv: list[str], env: dict, timeout=600) -> tuple[int, int, str]:
    """(exit code, peak resident bytes of the largest process the command started, stderr)."""
    p = subprocess.run([sys.executable, "-c", PEAK, sys.executable, *argv], capture_output=True, text=True, env=env,
                       timeout=timeout, cwd=ROOT)
    return p.returncode, int(p.stdout.strip().splitlines()[-1]), p.stderr


@pytest.fixture
def tiny(tmp_path):
    p = tmp_path / "labels.yaml"
    p.write_text(TINY)
    return p


def test_ceilings_are_stated_and_lowered_by_the_environment(monkeypatch):
    assert ceiling("n") == CEILINGS["n"] == 100_000
    monkeypatch.setenv("TOOLUSE_CEILINGS", "n=50, epochs=3")
    assert count("n")("50") == 50 and count("epochs")("3") == 3
    with pytest.raises(argparse.ArgumentTypeError, match="at most 50 .*TOOLUSE_CEILINGS"):
        count("n")("51")
    monkeypatch.setenv("TOOLUSE_CEILINGS", "rows=5")
    with pytest.raises(ArgumentError, match="TOOLUSE_CEILINGS.*rows"):
        ceiling("n")
    monkeypatch.setenv("TOOLUSE_CEILINGS", "n=nan")
    with pytest.raises(ArgumentError, match="positive"):
        ceiling("n")


def test_a_seed_list_is_counted_before_it_is_expanded():
    from maniskill_tooluse.cli.args import seed_list

    parse = seed_list("plans")
    assert parse("0-3,8") == [0, 1, 2, 3, 8]
    tracemalloc.start()
    with pytest.raises(argparse.ArgumentTypeError, match="at most 100 seeds"):
        parse("0-1000000000")
    assert tracemalloc.get_traced_memory()[1] < 1e6   # refused without listing a billion seeds
    tracemalloc.stop()
    for bad, says in (("3-1", "ranges such as 0-7"), ("0,0", "each seed once"), (f"{2**32}", "numpy's range"),
                      ("", "at least one seed"), ("-1", "ranges such as 0-7")):
        with pytest.raises(argparse.ArgumentTypeError, match=says):
            parse(bad)


def test_labelling_at_the_ceiling_stays_in_bounded_memory(tmp_path, tiny):
    """A dataset of exactly its (lowered) ceiling labels to the end, its largest process within
    PEAK_BYTES, and one row more is refused by the parser."""
    env = command_env(TOOLUSE_CEILINGS="n=24", TOOLUSE_CACHE_DIR=tmp_path / "cache")
    argv = ["-m", "maniskill_tooluse.robustness.cli", "--task", "TapePulling", "--tool", "umbrella", "--metric", "mee",
            "--workers", "1", "--out", str(tmp_path), "--label-config", str(tiny), "--no-progress"]
    code, peak, err = _peak([*argv, "--n", "24"], env)
    assert code == 0, err
    assert pq.read_metadata(tmp_path / "TapePulling" / "umbrella" / "mee.parquet").num_rows == 24
    assert peak < PEAK_BYTES, f"peak {peak / 1e6:.0f} MB"
    p = subprocess.run([sys.executable, *argv, "--n", "25", "--overwrite"], capture_output=True, text=True, env=env, cwd=ROOT)
    assert p.returncode == 2 and "at most 24" in p.stderr


def test_the_rows_of_a_dataset_at_the_real_ceiling_fit_in_memory(tmp_path, tiny):
    """The labeller holds every row (a dict per row, as read back on --resume); at the real ceiling of
    --n they take at most ROWS_BYTES. Before any row exists, --n itself costs nothing: the indices to
    label are drawn lazily (the old list of 10^12 indices was the 4 GB)."""
    from maniskill_tooluse.datasets.labels import read_dataset
    from maniskill_tooluse.robustness.labels.dataset import LabelJob

    table, _ = read_dataset(ROOT / "data" / "labels" / "FishScooping" / "shovel" / "mee.parquet")  # a wide row
    tracemalloc.start()
    rows = {r["index"]: r for r in table.to_pylist()}
    held, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    per_row = held / len(rows)
    assert per_row * CEILINGS["n"] < ROWS_BYTES, f"{per_row:.0f} B/row"

    job = LabelJob("TapePulling", "umbrella", "mee", CEILINGS["n"], out=tmp_path, label_config=tiny, progress=False)
    try:
        tracemalloc.start()
        remaining = job._remaining()
        first = next(job._todo())
        used = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert (remaining, first) == (CEILINGS["n"], 0) and used < 1e6
    finally:
        job.close()


def test_forced_workers_never_outnumber_the_rows(tmp_path, tiny):
    """--workers above the cores needs --force-workers, and even then the pool has no more processes than
    rows left to label."""
    env = command_env(TOOLUSE_CACHE_DIR=tmp_path / "cache")
    argv = [sys.executable, "-m", "maniskill_tooluse.robustness.cli", "--task", "TapePulling", "--tool", "umbrella",
            "--metric", "mee", "--n", "2", "--out", str(tmp_path), "--label-config", str(tiny), "--no-progress"]
    many = str(max(8, cores() + 1))
    p = subprocess.run([*argv, "--workers", many], capture_output=True, text=True, env=env, cwd=ROOT)
    assert p.returncode == 2 and "--force-workers" in p.stderr
    proc = subprocess.Popen([*argv, "--workers", many, "--force-workers"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    most = 0
    while proc.poll() is None:
        kids = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
        workers = [k for k in kids if "spawn_main" in _cmdline(k)]
        most = max(most, len(workers))
        time.sleep(0.05)
    out, err = proc.communicate()
    assert proc.returncode == 0, err
    assert 1 <= most <= 2


def _cmdline(pid: str) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read().replace(b"\0", b" ").decode(errors="ignore")
    except OSError:
        return ""


def test_training_at_the_epoch_ceiling_stays_in_bounded_memory_and_writes_only_its_models_dir(tmp_path):
    env = command_env(TOOLUSE_CEILINGS="epochs=2", TOOLUSE_MODELS_DIR=tmp_path / "models",
                      TOOLUSE_CACHE_DIR=tmp_path / "cache")
    argv = ["-m", "maniskill_tooluse.metric.cli", "--task", "TapePulling", "--tool", "umbrella", "--metric", "mee",
            "--no-progress"]
    repo = fingerprint(*(ROOT / d for d in ("data", "models", "reports", "configs")))
    code, peak, err = _peak([*argv, "--epochs", "2"], env)
    assert code == 0, err
    assert (tmp_path / "models" / "TapePulling" / "umbrella" / "mee.pt").is_file()
    assert peak < PEAK_BYTES, f"peak {peak / 1e6:.0f} MB"
    p = subprocess.run([sys.executable, *argv, "--epochs", "3"], capture_output=True, text=True, env=env, cwd=ROOT)
    assert p.returncode == 2 and "at most 2" in p.stderr
    assert not changed(repo, fingerprint(*(ROOT / d for d in ("data", "models", "reports", "configs"))))


def test_the_model_report_goes_where_TOOLUSE_MODELS_DIR_points(tmp_path):
    """Issue 23, item 7: `tooluse-train --report` wrote the repository's models/README.md whatever
    TOOLUSE_MODELS_DIR said."""
    import shutil

    shutil.copytree(ROOT / "models", tmp_path / "models")
    (tmp_path / "models" / "README.md").unlink()
    env = command_env(TOOLUSE_MODELS_DIR=tmp_path / "models", TOOLUSE_CACHE_DIR=tmp_path / "cache")
    repo = fingerprint(*(ROOT / d for d in ("data", "models", "reports", "configs")))
    p = subprocess.run([sys.executable, "-m", "maniskill_tooluse.metric.cli", "--report"], capture_output=True,
                       text=True, env=env, cwd=ROOT, timeout=600)
    assert p.returncode == 0, p.stderr
    readme = tmp_path / "models" / "README.md"
    assert p.stdout.strip() == str(readme) and "| TapePulling | umbrella | MEE |" in readme.read_text()
    assert not changed(repo, fingerprint(*(ROOT / d for d in ("data", "models", "reports", "configs"))))
