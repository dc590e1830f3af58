"""How much the disturbance protocol's reading matters: the same plans, the same force sequences, with
each step's force acting for the whole plan step (``pulse: plan_step``, the shipped reading) or for one
physics substep at its start (``physics_step``). Paired by construction; prints deviations per method
and pulse, the lost fractions, and the ratio of the two readings. Never gates anything.

    python bench/disturbance_pulse.py [--task FishScooping] [--methods mee,norob] [--episodes 20]
                                      [--budget-scale 0.3] [--workers 2] [--seed 0]
"""
from __future__ import annotations

import argparse
import platform
import time


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="FishScooping")
    ap.add_argument("--methods", default="mee,norob")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--budget-scale", type=float, default=0.3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    from maniskill_tooluse.machine import machine_info
    from maniskill_tooluse.evaluation.study import MethodRun, evaluate_plan
    from maniskill_tooluse.execution.sim import PlanCheck
    from maniskill_tooluse.planning.planner import Planner

    m = machine_info()
    print(f"machine: {m['cpu']}, {m['cores']} cores, {platform.python_implementation()} {m['python']}; "
          f"task {args.task}, VP-STO budget x{args.budget_scale}, {args.episodes} episodes per cell")
    pulses = ["plan_step", "physics_step"]
    rows = []
    for method in args.methods.split(","):
        t0 = time.perf_counter()
        with PlanCheck(args.task, args.seed, "direct") as check:
            plan = Planner(args.task, method, seed=args.seed, workers=args.workers, budget_scale=args.budget_scale,
                           check=check).plan()
        print(f"{method}: planned with {plan.tool} in {time.perf_counter() - t0:.0f} s", flush=True)
        # the same mechanism as `tooluse-eval --pulses`: one reference, every reading on the same forces
        run = evaluate_plan(MethodRun(method), plan, episodes=args.episodes, seed=args.seed, pulses=pulses)
        cells = {pulses[0]: run.summary, **{p: r["summary"] for p, r in run.readings.items()}}
        for pulse in pulses:
            s = cells[pulse]
            print(f"  {pulse:12s} end deviation {s['end_deviation_mean_m']:.3f} ± {s['end_deviation_std_m']:.3f} m, "
                  f"lost {s['escaped_fraction']:.0%}", flush=True)
        rows.append((method, plan.tool, cells))
    print("\nratio plan_step / physics_step of the mean end deviation:")
    for method, tool, cells in rows:
        a, b = (cells[p]["end_deviation_mean_m"] for p in ("plan_step", "physics_step"))
        print(f"  {method:6s} ({tool}): {a / b if b > 0 else float('inf'):.1f}x")


if __name__ == "__main__":
    main()
