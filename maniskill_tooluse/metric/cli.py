"""``tooluse-train``: train the learned robustness metric.

    tooluse-train --task ScissorsHanging --tool treble_hook --metric mee
    tooluse-train --all                 # all 18 models (every tool of every task, MEE and PCC)
    tooluse-train --report              # models/README.md and the violin plots
    tooluse-train --report --compare cbc1653   # ... and a before/after table of the networks changed since
"""
from __future__ import annotations

import argparse
import sys

from ..cli.args import Parser, count, task_name
from ..config import USER_ERRORS, user_error


def parser(argv=None) -> Parser:
    ap = Parser(prog="tooluse-train", description=__doc__.split("\n")[0],
                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--task", type=task_name, help="TapePulling, tape_pulling or TapePulling-v1")
    ap.add_argument("--tool")
    ap.add_argument("--metric", choices=("mee", "pcc"))
    ap.add_argument("--all", action="store_true")
    ap.add_argument("--report", action="store_true",
                    help="models/README.md and the violin plots ($TOOLUSE_MODELS_DIR/README.md when it is set)")
    ap.add_argument("--compare", metavar="REV",
                    help="with --report: a before/after table of the networks that differ from git revision REV")
    ap.add_argument("--epochs", type=count("epochs"), help="override the config's epochs")
    ap.add_argument("--no-progress", action="store_true")

    @ap.check
    def _modes(a):
        training = a.all or (a.task and a.tool and a.metric)
        if a.compare and not a.report:
            return "--compare applies to --report"
        if a.all and a.tool:
            return "--all trains every tool of the task(s); --tool does not apply"
        if not training and (a.task or a.tool or a.metric or not a.report):
            return "give --task, --tool and --metric, or --all, or --report"
        if a.epochs is not None and not training:
            return "--epochs applies to training (--task, --tool and --metric, or --all)"
        return None

    return ap


def main(argv=None) -> int:
    try:
        args = parser(argv).parse_args(argv)
    except SystemExit as e:   # a bad argument (printed in one line) or --help
        return int(e.code or 0)
    try:
        from ..tasks.spec import load_task, task_names

        if args.task and args.tool:
            load_task(args.task).check_tool(args.tool)   # an unknown tool fails before torch is imported
        from .train import load_train_config, read_checkpoint, train_pair

        if args.all or (args.task and args.tool and args.metric):
            load_train_config()   # a bad config fails before any training
            if args.all:
                tasks = [args.task] if args.task else task_names()
                jobs = [(t, tool, m) for t in tasks for tool in load_task(t).tools for m in ([args.metric] if args.metric else ("mee", "pcc"))]
            else:
                jobs = [(args.task, args.tool, args.metric)]
            for task, tool, metric in jobs:
                cfg = load_train_config(task=task)   # the task's overrides (configs/metric.yaml, tasks)
                if args.epochs:
                    cfg.epochs = args.epochs
                path = train_pair(task, tool, metric, cfg, progress=not args.no_progress)
                s = read_checkpoint(path)["info"]["scores"]["test"]
                print(f"{path}: test status acc {s['status_accuracy']:.3f}, value MAE {s['value_mae']:.4g} "
                      f"(label std {s['value_std']:.4g}, n={s['value_n']})")
        if args.report:
            from .report import write_report

            print(write_report(compare=args.compare))
        return 0
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        return 130
    except USER_ERRORS as e:
        return user_error("tooluse-train", e)


if __name__ == "__main__":
    sys.exit(main())
