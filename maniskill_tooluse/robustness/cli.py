"""``tooluse-label``: robustness-label datasets (and single labels) from the command line.

    tooluse-label --task ScissorsHanging --tool treble_hook --metric mee --n 2000 --workers 2
    tooluse-label --task ScissorsHanging --tool treble_hook --metric mee --n 2000 --resume
    tooluse-label --all --n 1000 --resume                  # every pair of every task, both metrics
    tooluse-label --task TapePulling --tool mug_tree --metric mee --at 0.55,0,0.3 --tool-at 0.55,0,0
    tooluse-label --summary                                # data/labels/README.md from the datasets
    tooluse-label --task ScissorsHanging --tool coat_hook --routes   # the pair's route library (MEE labels search with it)
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from ..config import USER_ERRORS, user_error
from .labels import METRICS


def _floats(text: str, what: str) -> np.ndarray:
    try:
        return np.array([float(x) for x in text.split(",") if x.strip()], float)
    except ValueError:
        raise ValueError(f"{what} must be comma-separated numbers, got {text!r}") from None


def _single(args) -> int:
    from ..geometry.registry import load_object, load_tool
    from ..tasks.spec import load_task
    from .dataset import column_names, label_start, load_label_config, routes_for
    from .problem import EscapeProblem

    spec = load_task(args.task)
    problem = EscapeProblem(spec, load_object(spec.object), load_tool(spec.check_tool(args.tool)))
    tool_cols, obj_cols = column_names(spec, problem.space)
    tool = _floats(args.tool_at or "", "--tool-at")
    if len(tool) != len(tool_cols):
        raise ValueError(f"--tool-at needs {len(tool_cols)} values ({', '.join(tool_cols) or 'none'}), got {len(tool)}")
    state = _floats(args.at, "--at")
    if len(state) != len(obj_cols):
        raise ValueError(f"--at needs {len(obj_cols)} values ({', '.join(obj_cols)}), got {len(state)}")
    if problem.space.base == "se3":
        state[3:7] /= np.linalg.norm(state[3:7])
    problem.set_tool(tool)
    cfg = load_label_config(spec.name, args.label_config)
    rng = np.random.default_rng(args.seed)
    lab = label_start(problem, cfg, args.metric, state, rng,
                      routes=routes_for(spec.name, spec.check_tool(args.tool), cfg, args.metric, args.out))
    for k, v in lab.as_row().items():
        print(f"{k:>12}: {v}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="tooluse-label", description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--task")
    ap.add_argument("--tool")
    ap.add_argument("--metric", choices=METRICS)
    ap.add_argument("--n", type=int, default=2000, help="rows wanted (default 2000)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--resume", action="store_true", help="continue an existing dataset up to --n rows")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing dataset")
    ap.add_argument("--all", action="store_true", help="every tool of every task (or of --task), both metrics (or --metric)")
    ap.add_argument("--out", help="dataset root (default data/labels); route libraries are read from and built into it too")
    ap.add_argument("--label-config", help="search budgets YAML (default configs/labels.yaml)")
    ap.add_argument("--at", help="label one object state instead of a dataset (comma-separated state vector)")
    ap.add_argument("--tool-at", help="with --at: the tool's configuration (comma-separated)")
    ap.add_argument("--summary", action="store_true", help="write data/labels/README.md from the datasets")
    ap.add_argument("--routes", action="store_true",
                    help="build the (--task, --tool) pair's route library instead of a dataset (see robustness/routes.py)")
    ap.add_argument("--save-every", type=float, default=5.0, help="seconds between saves (default 5)")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    try:
        if args.summary:
            from .summary import write_summary

            print(write_summary(args.out))
            return 0
        if args.routes:
            if not (args.task and args.tool):
                ap.error("--routes needs --task and --tool")
            from .routes import build_routes

            path = build_routes(args.task, args.tool, seed=args.seed, resume=args.resume, overwrite=args.overwrite, root=args.out,
                                label_config=args.label_config, progress=not args.no_progress)
            print(f"{path}: built")
            return 0
        if args.at is not None:
            if not (args.task and args.tool and args.metric):
                ap.error("--at needs --task, --tool and --metric")
            return _single(args)
        from ..tasks.spec import load_task, task_names
        from .dataset import LabelJob, load_label_config

        if args.all:
            tasks = [load_task(args.task).name] if args.task else task_names()
            jobs = [(t, tool, m) for t in tasks for tool in load_task(t).tools
                    for m in ([args.metric] if args.metric else METRICS)]
        else:
            if not (args.task and args.tool and args.metric):
                ap.error("give --task, --tool and --metric (or --all, --summary)")
            jobs = [(args.task, args.tool, args.metric)]
        for task, tool, metric in jobs:
            if args.all and metric == "mee" and load_label_config(task, args.label_config).routes is not None:
                from .routes import build_routes   # the labels search with the pair's routes: build them first

                build_routes(task, tool, seed=args.seed, resume=True, root=args.out, label_config=args.label_config,
                             progress=not args.no_progress)
            job = LabelJob(task, tool, metric, args.n, seed=args.seed, workers=args.workers,
                           resume=args.resume or args.all, overwrite=args.overwrite, out=args.out, routes_root=args.out,
                           label_config=args.label_config, save_every=args.save_every,
                           progress=not args.no_progress)
            path = job.run()
            print(f"{path}: {len(job.rows)} rows")
        return 0
    except KeyboardInterrupt:
        print("\ninterrupted: every finished label is saved; rerun with --resume to continue", file=sys.stderr)
        return 130
    except (*USER_ERRORS, RuntimeError) as e:
        return user_error("tooluse-label", e)


if __name__ == "__main__":
    sys.exit(main())
