"""``tooluse-label``: robustness-label datasets (and single labels) from the command line.

    tooluse-label --task ScissorsHanging --tool treble_hook --metric mee --n 2000 --workers 2
    tooluse-label --task ScissorsHanging --tool treble_hook --metric mee --n 2000 --resume
    tooluse-label --all --n 1000 --resume                  # every pair of every task, both metrics
    tooluse-label --task TapePulling --tool mug_tree --metric mee --at 0.55,0,0.3 --tool-at 0.55,0,0
    tooluse-label --summary                                # data/labels/README.md from the datasets
    tooluse-label --task ScissorsHanging --tool coat_hook --routes   # the pair's route library (MEE labels search with it)
    tooluse-label --all --n 1000 --resume --engine ray --address 10.0.0.5:6379   # rows as Ray tasks on a cluster

With ``--engine ray`` the rows are Ray tasks of ``--chunk`` rows each (README, "Labelling on a cluster");
the driver writes the dataset exactly as the local engine does, and the rows are the same.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from ..cli.args import (Parser, add_engine, add_workers, count, exclusive, existing_file, only_with, output_dir, real,
                        reals, requires, seed, task_name)
from ..config import USER_ERRORS, user_error

METRICS = ("mee", "pcc")   # as in .labels.label (not imported here: it imports the search, ~1 s before any check)


def check_start(problem, spec, state: np.ndarray, tool: np.ndarray) -> None:
    """Refuse a ``--at`` / ``--tool-at`` outside what the escape problem covers, naming the bound: the tool
    outside its variables' bounds, the object's root outside the search's box around the tool (world, m),
    a joint beyond its limits, a zero quaternion, a start in collision, or one already in the escaped
    region (whose label would be 0 without any search)."""
    for v, x in zip(spec.tool_space.variables, tool):
        if not v.low - 1e-12 <= x <= v.high + 1e-12:
            raise ValueError(f"--tool-at: {v.name} = {x:g} is outside {spec.name}'s tool bound [{v.low:g}, {v.high:g}]")
    space = problem.space
    if space.base == "se3":
        n = float(np.linalg.norm(state[3:7]))
        if n < 1e-9:
            raise ValueError("--at: the quaternion qw,qx,qy,qz has zero length")
        state[3:7] /= n
    box = problem.search_box()
    names = ("x", "y", "z")
    pos = space.root_poses(state[None])[0][:3, 3]
    for i in range(3 if space.base == "se3" else 2):
        if not box.low[i] <= pos[i] <= box.high[i]:
            raise ValueError(f"--at: {names[i]} = {pos[i]:g} m is outside the escape search's box "
                             f"[{box.low[i]:.4g}, {box.high[i]:.4g}] m around the tool")
    joints = state[space.n_root:]
    for j, (q, (lo, hi)) in enumerate(zip(joints, space.joint_bounds)):
        if not lo - 1e-12 <= q <= hi + 1e-12:
            raise ValueError(f"--at: joint j{j} = {q:g} rad is outside its limits [{lo:g}, {hi:g}] rad")
    if bool(problem.collides(state[None])[0]):
        raise ValueError("--at: the start is in collision with the tool (or a fixture); labels need a collision-free start")
    if bool(problem.escaped(state[None])[0]):
        raise ValueError("--at: the start is already in the task's escaped region (nothing holds it)")


def _single(args) -> int:
    from ..geometry.registry import load_object, load_tool
    from ..tasks.spec import load_task
    from ..datasets.labels import column_names
    from .labels.dataset import label_start, load_label_config, routes_for
    from .problem import EscapeProblem

    spec = load_task(args.task)
    problem = EscapeProblem(spec, load_object(spec.object), load_tool(spec.check_tool(args.tool)))
    tool_cols, obj_cols = column_names(spec, problem.space)
    tool = np.array(args.tool_at or [], float)
    if len(tool) != len(tool_cols):
        raise ValueError(f"--tool-at needs {len(tool_cols)} values ({', '.join(tool_cols) or 'none'}), got {len(tool)}")
    state = np.array(args.at, float)
    if len(state) != len(obj_cols):
        raise ValueError(f"--at needs {len(obj_cols)} values ({', '.join(obj_cols)}), got {len(state)}")
    problem.set_tool(tool)
    check_start(problem, spec, state, tool)
    cfg = load_label_config(spec.name, args.label_config)
    rng = np.random.default_rng(args.seed)
    lab = label_start(problem, cfg, args.metric, state, rng,
                      routes=routes_for(spec.name, spec.check_tool(args.tool), cfg, args.metric, args.out))
    for k, v in lab.as_row().items():
        print(f"{k:>12}: {v}")
    return 0


def parser(argv=None) -> Parser:
    ap = Parser(prog="tooluse-label", description=__doc__.split("\n")[0],
                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--task", type=task_name, help="TapePulling, tape_pulling or TapePulling-v1")
    ap.add_argument("--tool")
    ap.add_argument("--metric", choices=METRICS)
    ap.add_argument("--n", type=count("n"), default=2000, help="rows wanted (default 2000)")
    add_workers(ap, 2, "labelling processes")
    ap.add_argument("--seed", type=seed, default=0)
    ap.add_argument("--resume", action="store_true", help="continue an existing dataset up to --n rows")
    ap.add_argument("--overwrite", action="store_true",
                    help="replace an existing dataset (it stays until the first new rows are saved)")
    ap.add_argument("--all", action="store_true", help="every tool of every task (or of --task), both metrics (or --metric)")
    ap.add_argument("--out", type=output_dir,
                    help="dataset root (default data/labels); route libraries are read from and built into it too")
    ap.add_argument("--label-config", type=existing_file, help="search budgets YAML (default configs/labels.yaml)")
    ap.add_argument("--at", type=reals(what="state values"),
                    help="label one object state instead of a dataset (comma-separated state vector)")
    ap.add_argument("--tool-at", type=reals(what="tool values"), help="with --at: the tool's configuration (comma-separated)")
    ap.add_argument("--summary", action="store_true", help="write data/labels/README.md from the datasets")
    ap.add_argument("--compare", metavar="REV",
                    help="with --summary: a before/after table against the datasets committed at git revision REV")
    ap.add_argument("--routes", action="store_true",
                    help="build the (--task, --tool) pair's route library instead of a dataset (see robustness/labels/routes.py)")
    ap.add_argument("--save-every", type=real(0.1, 3600, unit="s"), default=5.0,
                    help="seconds between saves (default 5)")
    ap.add_argument("--no-progress", action="store_true")
    add_engine(ap, argv, "rows")
    exclusive(ap, argv, "--resume", "--overwrite")
    exclusive(ap, argv, "--address", "--workers")   # --workers: the CPUs of the Ray instance started without one
    exclusive(ap, argv, "--summary", "--routes", "--at", "--all")
    requires(ap, argv, "--tool-at", "--at")
    requires(ap, argv, "--force-workers", "--workers")
    only_with(ap, argv, ("--summary",), "--summary", ("--out", "--compare"))
    requires(ap, argv, "--compare", "--summary")
    only_with(ap, argv, ("--at",), "a single label (--at)",
              ("--task", "--tool", "--metric", "--tool-at", "--seed", "--out", "--label-config"))
    only_with(ap, argv, ("--routes",), "--routes",
              ("--task", "--tool", "--seed", "--resume", "--overwrite", "--out", "--label-config"))

    @ap.check
    def _modes(a):
        if a.all and a.tool:
            return "--all labels every tool of the task(s); --tool does not apply"
        if a.routes and not (a.task and a.tool):
            return "--routes needs --task and --tool"
        if a.at is not None and not (a.task and a.tool and a.metric):
            return "--at needs --task, --tool and --metric"
        if not (a.summary or a.routes or a.all or a.at is not None) and not (a.task and a.tool and a.metric):
            return "give --task, --tool and --metric (or --all, --summary)"
        return None

    return ap


def main(argv=None) -> int:
    ap = parser(argv)
    try:
        args = ap.parse_args(argv)
    except SystemExit as e:   # a bad argument (printed in one line) or --help
        return int(e.code or 0)
    try:
        if args.summary:
            from .labels.summary import write_summary

            print(write_summary(args.out, compare=args.compare))
            return 0
        if args.routes:
            from .labels.route_builder import build_routes

            path = build_routes(args.task, args.tool, seed=args.seed, resume=args.resume, overwrite=args.overwrite, root=args.out,
                                label_config=args.label_config, progress=not args.no_progress)
            print(f"{path}: built")
            return 0
        if args.at is not None:
            return _single(args)
        from ..tasks.spec import load_task, task_names
        from .labels.dataset import LabelJob, load_label_config

        if args.all:
            tasks = [args.task] if args.task else task_names()
            jobs = [(t, tool, m) for t in tasks for tool in load_task(t).tools
                    for m in ([args.metric] if args.metric else METRICS)]
        else:
            jobs = [(args.task, args.tool, args.metric)]
        from ..engines import make_engine

        # one engine for every job (a cluster is connected to, and its nodes checked, once)
        with make_engine(args.engine, workers=args.workers, address=args.address, chunk=args.chunk) as engine:
            for task, tool, metric in jobs:
                if args.all and metric == "mee" and load_label_config(task, args.label_config).routes is not None:
                    from .labels.route_builder import build_routes   # the labels search with the pair's routes: build them first

                    build_routes(task, tool, seed=args.seed, resume=True, root=args.out, label_config=args.label_config,
                                 progress=not args.no_progress)
                # --all continues what is there unless told to replace it
                job = LabelJob(task, tool, metric, args.n, seed=args.seed, workers=args.workers,
                               resume=args.resume or (args.all and not args.overwrite), overwrite=args.overwrite,
                               out=args.out, routes_root=args.out, label_config=args.label_config,
                               save_every=args.save_every, progress=not args.no_progress, engine=engine)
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
