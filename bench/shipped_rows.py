"""Do the shipped label datasets still come out of today's code? Relabels the first rows of each shipped
dataset with its own seed and today's configs, and compares every value (all columns but ``seconds``)
with the committed rows: issue 22's "labels unchanged" as one command.

    python bench/shipped_rows.py                          # 3 rows of every pair (≈ 10–30 min on 2 cores)
    python bench/shipped_rows.py --rows 5 --task TapePulling
    python bench/shipped_rows.py --task FishScooping --tool shovel --metric mee

A dataset whose recorded budget differs from today's configs (a pair awaiting its relabel) is reported as
such and not compared: its rows come from other budgets by construction. Prints one line per pair and a
total; the exit code is 1 if any compared row differs."""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from maniskill_tooluse.datasets.labels import dataset_path, read_dataset
from maniskill_tooluse.engines.local import LocalEngine
from maniskill_tooluse.machine import machine_line
from maniskill_tooluse.robustness.labels.dataset import LabelJob
from maniskill_tooluse.config import task_names
from maniskill_tooluse.tasks.spec import load_task


def rows_of(table, n: int) -> list[dict]:
    rows = sorted(table.to_pylist(), key=lambda r: r["index"])[:n]
    return [{k: repr(v) for k, v in r.items() if k != "seconds"} for r in rows]


def compare(task: str, tool: str, metric: str, n: int, workers: int) -> tuple[str, int, int]:
    path = dataset_path(task, tool, metric)
    if not path.exists():
        return "no shipped dataset", 0, 0
    shipped, meta = read_dataset(path)
    with tempfile.TemporaryDirectory() as out:
        job = LabelJob(task, tool, metric, n, seed=int(meta["seed"]), out=out, progress=False,
                       engine=LocalEngine(workers))
        if job.budget() != meta.get("budget"):
            job.close()
            return "recorded budget differs from today's configs (awaiting relabel): not compared", 0, 0
        ours, _ = read_dataset(job.run())
    a, b = rows_of(ours, n), rows_of(shipped, n)
    same = sum(x == y for x, y in zip(a, b))
    return ("identical" if same == len(a) == len(b) else "DIFFERENT"), same, len(a)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--task")
    ap.add_argument("--tool")
    ap.add_argument("--metric", choices=("mee", "pcc"))
    ap.add_argument("--rows", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    print(machine_line(), flush=True)
    bad = total = same_all = 0
    for task in [load_task(args.task).name] if args.task else task_names():
        spec = load_task(task)
        for tool in [spec.check_tool(args.tool)] if args.tool else spec.tools:
            for metric in [args.metric] if args.metric else ("mee", "pcc"):
                t0 = time.time()
                verdict, same, n = compare(task, tool, metric, args.rows, args.workers)
                total, same_all = total + n, same_all + same
                bad += verdict == "DIFFERENT"
                print(f"{task}/{tool}/{metric}: {verdict}" + (f", {same} of {n} rows" if n else "")
                      + f" ({time.time() - t0:.0f} s)", flush=True)
    print(f"total: {same_all} of {total} compared rows identical", flush=True)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
