"""Wall time of each stage of a plan (scene, keyframe, trajectory) and of its execution, per task, with
the paper's budgets (keyframe 20 × 100, VP-STO 50 × 100 × 100 steps) unless --budget-scale says
otherwise; and the time spent in robustness queries. Targets (issue 5): a whole plan within 5 min for
TapePulling and ScissorsHanging and 15 min for FishScooping on 2 cores; the ≈ 5·10^5 queries of one plan
within 1 s. Prints figures labelled with this machine; never gates anything.

    python bench/planner_stages.py [--tasks TapePulling,FishScooping,ScissorsHanging] [--method mee]
                                   [--budget-scale 1.0] [--workers 2]
"""
from __future__ import annotations

import argparse
import os
import platform
import time

TARGET_MIN = {"TapePulling": 5, "ScissorsHanging": 5, "FishScooping": 15}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", default="TapePulling,FishScooping,ScissorsHanging")
    ap.add_argument("--method", default="mee")
    ap.add_argument("--budget-scale", type=float, default=1.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    from maniskill_tooluse.execution.sim import PlanCheck
    from maniskill_tooluse.planning.planner import Planner

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; budget scale {args.budget_scale}")
    for task in args.tasks.split(","):
        p = Planner(task, args.method, seed=args.seed, workers=args.workers, budget_scale=args.budget_scale,
                    check=PlanCheck(task, args.seed, "direct"))
        calls = {"n": 0, "s": 0.0}
        models = p.models()
        if models:
            p._models = {t: Timed(m, calls) for t, m in models.items()}
        t0 = time.perf_counter()
        plan = p.plan()
        total = time.perf_counter() - t0
        p.check.close()
        stages = ", ".join(f"{k} {v:.1f} s" for k, v in plan.timings.items())
        print(f"{task:16s} tool {plan.tool:14s} {stages}; whole plan {total / 60:.2f} min "
              f"(target {TARGET_MIN[task]} min: {'met' if total / 60 <= TARGET_MIN[task] else 'missed'}); "
              f"{calls['n']:.2e} robustness queries in {calls['s']:.2f} s")


class Timed:
    """A model wrapper counting queries and their time."""

    def __init__(self, model, calls):
        self.model, self.calls = model, calls

    def __call__(self, tv, st):
        t0 = time.perf_counter()
        out = self.model(tv, st)
        self.calls["s"] += time.perf_counter() - t0
        self.calls["n"] += len(st)
        return out


if __name__ == "__main__":
    main()
