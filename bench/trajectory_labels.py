"""Does the network see the robustness the trajectory term of Eq. (4) asks about? The labeller's answer
along an executed plan, beside the network's (prints a table, gates nothing).

VP-STO's robustness term sums the network's unified metric Q̊ over the states its rollouts produce, so
the term guides the plan only as far as the network is right about those states (a fish carried on a
lifted blade, a roll dragged by the handle), which are not the states it was trained on (starts drawn
in the task's bounds, some dropped onto a static tool). This bench executes a plan undisturbed (direct
control, as the evaluation does), takes every ``--every``-th control sample, raises the object in
0.5 mm steps until the labeller's checker finds it clear (PhysX leaves contacts slightly
penetrating, as the settled label starts are treated), and labels it with the task's shipped budget
(one search generator; an upper bound like every label). Printed per sample: time, tool
configuration, the network's Q̊, the label; then the rank correlation and the median |error|.

    python bench/trajectory_labels.py --plan reports/FishScooping/.partial/<key>/plan-mee-s0.pkl
    python bench/trajectory_labels.py --task FishScooping --seed 0 --budget-scale 0.2   # plan afresh
"""
from __future__ import annotations

import argparse
import pickle
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from maniskill_tooluse.machine import machine_line  # noqa: E402
from maniskill_tooluse.execution.sim import SimExecutor  # noqa: E402
from maniskill_tooluse.geometry.registry import load_object, load_tool  # noqa: E402
from maniskill_tooluse.metric.query import RobustnessModel  # noqa: E402
from maniskill_tooluse.robustness.cspace import states_from_poses  # noqa: E402
from maniskill_tooluse.robustness.labels.dataset import label_start, load_label_config, routes_for  # noqa: E402
from maniskill_tooluse.robustness.labels.physics_escape import physics_for  # noqa: E402
from maniskill_tooluse.robustness.problem import EscapeProblem  # noqa: E402
from maniskill_tooluse.tasks.spec import load_task  # noqa: E402

LIFT, MAX_LIFTS = 5e-4, 20


def load_plan(args):
    if args.plan:
        with open(args.plan, "rb") as f:
            d = pickle.load(f)
        return d["plan"] if isinstance(d, dict) else d
    from maniskill_tooluse.execution.sim import PlanCheck
    from maniskill_tooluse.planning.planner import Planner

    with PlanCheck(args.task, args.seed, "direct") as check:
        return Planner(args.task, args.method, seed=args.seed, budget_scale=args.budget_scale, check=check).plan()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plan", help="a pickled study part (plan-<method>-s<seed>.pkl) or Plan")
    ap.add_argument("--task", default="FishScooping")
    ap.add_argument("--method", default="mee")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--budget-scale", type=float, default=1.0)
    ap.add_argument("--every", type=int, default=10, help="label every N-th control sample (default 10)")
    args = ap.parse_args()
    plan = load_plan(args)
    spec = load_task(plan.task)
    obj, tool = load_object(spec.object), load_tool(plan.tool)
    ex = SimExecutor(spec.name, plan.tool, seed=plan.seed, control="direct")
    ex.connect()
    result = ex.run_plan(plan.timed, start_state=plan.start_state, keep_awake=True)
    env = ex.env
    pr = EscapeProblem(spec, obj, tool)
    cfg = load_label_config(spec.name)
    physics = physics_for(pr, cfg.physics)
    routes = routes_for(spec.name, plan.tool, cfg)
    model = RobustnessModel.for_pair(spec.name, plan.tool, "mee")
    achieved = np.asarray(result.achieved)
    from maniskill_tooluse.tasks.base import _pose_values

    print(machine_line())
    print(f"{spec.name} / {plan.tool} / {plan.method} plan, seed {plan.seed}: {len(result.times)} control samples")
    print(f"{'t (s)':>6s} {'tool':>24s} {'Q̊ net (mJ)':>11s} {'label (mJ)':>11s} {'raised':>7s} {'s':>5s}")
    pred, lab = [], []
    for k in range(0, len(result.times), args.every):
        tv = _pose_values(achieved[k], spec.tool_space.names)
        st = states_from_poses(pr.space, np.asarray(result.object_poses)[k:k + 1],
                               np.asarray(result.object_joints)[k:k + 1])[0]
        pr.set_tool(tv)
        lifts = 0
        while pr.space.base == "se3" and pr.collides(st[None])[0] and lifts < MAX_LIFTS:
            st[2] += LIFT        # the root's world z (a planar object lies on the table: not raised)
            lifts += 1
        q = float(model(tv[None], st[None]).unified[0])
        if pr.collides(st[None])[0]:
            print(f"{result.times[k]:6.2f} {np.array2string(tv, precision=3):>24s} {q * 1e3:11.2f} {'(collides)':>11s}")
            continue
        t0 = time.perf_counter()
        if pr.escaped(st[None])[0]:
            value = 0.0
        else:
            value = label_start(pr, cfg, "mee", st, np.random.default_rng([args.seed, k]), physics, routes=routes).value
        pred.append(q)
        lab.append(value)
        print(f"{result.times[k]:6.2f} {np.array2string(tv, precision=3):>24s} {q * 1e3:11.2f} {value * 1e3:11.2f} "
              f"{lifts * LIFT * 1e3:5.1f}mm {time.perf_counter() - t0:5.1f}", flush=True)
    ex.close()
    pred, lab = np.array(pred), np.array(lab)
    ok = np.isfinite(lab)
    if ok.sum() > 2:
        from scipy.stats import spearmanr

        rho = spearmanr(pred[ok], lab[ok]).statistic
        print(f"labelled {ok.sum()} samples: median |Q̊ - label| {np.median(np.abs(pred[ok] - lab[ok])) * 1e3:.2f} mJ, "
              f"Spearman {rho:.2f}, sum Q̊ {pred[ok].sum() * 1e3:.1f} mJ, sum label {lab[ok].sum() * 1e3:.1f} mJ")


if __name__ == "__main__":
    main()
