"""``tooluse-train``: train the learned robustness metric.

    tooluse-train --task ScissorsHanging --tool treble_hook --metric mee
    tooluse-train --all                 # all 18 models (every tool of every task, MEE and PCC)
    tooluse-train --report              # models/README.md and the violin plots
"""
from __future__ import annotations

import argparse
import sys

from ..config import USER_ERRORS, user_error


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="tooluse-train", description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--task")
    ap.add_argument("--tool")
    ap.add_argument("--metric", choices=("mee", "pcc"))
    ap.add_argument("--all", action="store_true")
    ap.add_argument("--report", action="store_true")
    ap.add_argument("--epochs", type=int, help="override the config's epochs")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    try:
        from ..tasks.spec import load_task, task_names
        from .train import load_train_config, train_pair

        if args.all or (args.task and args.tool and args.metric):
            load_train_config()   # a bad config fails before any training
            if args.epochs is not None and args.epochs < 1:
                raise ValueError(f"--epochs must be at least 1, got {args.epochs}")
            if args.all:
                tasks = [load_task(args.task).name] if args.task else task_names()
                jobs = [(t, tool, m) for t in tasks for tool in load_task(t).tools for m in ([args.metric] if args.metric else ("mee", "pcc"))]
            else:
                jobs = [(args.task, args.tool, args.metric)]
            for task, tool, metric in jobs:
                cfg = load_train_config(task=task)   # the task's overrides (configs/metric.yaml, tasks)
                if args.epochs:
                    cfg.epochs = args.epochs
                path = train_pair(task, tool, metric, cfg, progress=not args.no_progress)
                import torch

                s = torch.load(path, weights_only=False)["info"]["scores"]["test"]
                print(f"{path}: test status acc {s['status_accuracy']:.3f}, value MAE {s['value_mae']:.4g} "
                      f"(label std {s['value_std']:.4g}, n={s['value_n']})")
        elif not args.report:
            ap.error("give --task, --tool and --metric, or --all, or --report")
        if args.report:
            from .report import write_report

            print(write_report())
        return 0
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        return 130
    except USER_ERRORS as e:
        return user_error("tooluse-train", e)


if __name__ == "__main__":
    sys.exit(main())
