"""Wall time of each stage of a plan (scene, keyframe, trajectory, execution check) per task, today's
code against this tree's in one run, and how close the rollouts come to PhysX's own stepping cost.

For every task the plan is made twice, alternating: once with the package of a baseline revision
(``--baseline``, default ``main``; exported with ``git archive`` into a temporary directory and
imported from there in a subprocess) and once with this tree's, at the paper's budgets (keyframe
20 × 100, VP-STO 50 × 100 × 100 steps) unless ``--budget-scale`` says otherwise. Each run reports its
stage times, the time inside ``Rollouts.run`` and inside robustness queries, and the plan it made
(tool, cost): the same seed must give the same plan in both.

The physics limit: the first VP-STO population of this tree's run is played again in one process,
interleaved, three ways, CPU time of this process (the machine is shared, wall time is not trusted):
``step_physics`` per plan step (the rollouts' loop before issue 27), ``rollout.play`` (now), and the
floor, a loop that does nothing but set each substep's precomputed kinematic target and step PhysX.
Prints figures labelled with this machine and its load; never gates anything.

    python bench/planner_stages.py [--tasks TapePulling,FishScooping] [--method mee]
                                   [--budget-scale 1.0] [--workers 2] [--baseline main]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TARGET_MIN = {"TapePulling": 2, "ScissorsHanging": 5, "FishScooping": 5}
ROOT = Path(__file__).resolve().parents[1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", default="TapePulling,FishScooping")
    ap.add_argument("--method", default="mee")
    ap.add_argument("--budget-scale", type=float, default=1.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--baseline", default="main", help="git revision of today's code ('' to skip it)")
    ap.add_argument("--floor-candidates", type=int, default=10)
    ap.add_argument("--no-warmup", dest="warmup", action="store_false",
                    help="skip the small unmeasured plan per tree that compiles the numba kernels first")
    ap.add_argument("--keyframe-scale", type=float, default=1.0, help=argparse.SUPPRESS)
    ap.add_argument("--one", help=argparse.SUPPRESS)        # internal: plan one task, print JSON
    ap.add_argument("--floor", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print("RESULT " + json.dumps(plan_once(args)), flush=True)
        return
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; load average "
          f"{os.getloadavg()[0]:.1f}; budget scale {args.budget_scale}; {args.workers} rollout workers")
    trees = {}
    if args.baseline:
        rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", args.baseline], check=True,
                             capture_output=True, text=True).stdout.strip()
        trees[f"today ({args.baseline} {rev})"] = baseline_tree(rev)
    trees["new (this tree)"] = ROOT
    for task in args.tasks.split(","):
        if args.warmup:   # numba compiles on first use (its cache is per source path): not a stage's time
            for tree in trees.values():
                try:
                    run_tree(tree, task, argparse.Namespace(**{**vars(args), "budget_scale": 0.02}), floor=False,
                             keyframe_scale=0.25)
                except RuntimeError:   # a small keyframe search may find nothing feasible: compiled all the same
                    pass
        res = {}
        for label, tree in trees.items():
            res[label] = run_tree(tree, task, args, floor=tree == ROOT)
            r = res[label]
            stages = ", ".join(f"{k} {v:.1f} s" for k, v in r["timings"].items())
            print(f"{task:14s} {label:22s} tool {r['tool']:12s} cost {r['cost']:.6g}; {stages}; rollouts "
                  f"{r['rollout_s']:.1f} s, {r['queries']:.2e} queries in {r['query_s']:.2f} s; whole plan "
                  f"{r['total_s'] / 60:.2f} min (target {TARGET_MIN[task]} min: "
                  f"{'met' if r['total_s'] / 60 <= TARGET_MIN[task] else 'missed'}); load {r['load']:.1f}", flush=True)
        if len(res) == 2:
            old, new = res.values()
            ratios = ", ".join(f"{k} {old['timings'][k] / max(new['timings'][k], 1e-9):.2f}×"
                               for k in new["timings"] if k in old["timings"])
            print(f"{task:14s} today / new: {ratios}; rollouts {old['rollout_s'] / max(new['rollout_s'], 1e-9):.2f}×; "
                  f"queries {old['query_s'] / max(new['query_s'], 1e-9):.2f}×; whole plan "
                  f"{old['total_s'] / new['total_s']:.2f}×; same plan: "
                  f"{old['tool'] == new['tool'] and old['cost'] == new['cost']}")
        f = res["new (this tree)"].get("floor")
        if f:
            print(f"{task:14s} physics limit on {f['candidates']} candidates of the first population "
                  f"({f['substeps']} substeps, CPU time): step_physics loop {f['old_us']:.1f} µs/substep, play "
                  f"{f['new_us']:.1f}, floor {f['floor_us']:.1f} (set target + PhysX step only); play reaches "
                  f"{f['floor_us'] / f['new_us']:.0%} of the floor's speed (the old loop {f['floor_us'] / f['old_us']:.0%}); "
                  f"floor {1e6 / f['floor_us']:.0f} substeps/s per core", flush=True)


def baseline_tree(rev: str) -> Path:
    """The package and configs of git revision ``rev`` exported once to a fixed temporary directory (a
    fixed path keeps numba's on-disk cache of its kernels across runs); models and data are this tree's
    (they are not in git)."""
    base = Path(tempfile.gettempdir()) / f"tooluse-baseline-{rev}"
    if not (base / "maniskill_tooluse").exists():
        base.mkdir(parents=True, exist_ok=True)
        tar = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "maniskill_tooluse", "configs"],
                             check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(base)], input=tar, check=True)
    for d in ("models", "data"):
        if (ROOT / d).exists() and not (base / d).exists():
            (base / d).symlink_to(ROOT / d)
    return base


def run_tree(tree: Path, task: str, args, floor: bool, keyframe_scale: float = 1.0) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--one", task, "--method", args.method,
           "--budget-scale", str(args.budget_scale), "--workers", str(args.workers), "--seed", str(args.seed),
           "--floor-candidates", str(args.floor_candidates), "--keyframe-scale", str(keyframe_scale)] + (["--floor"] if floor else [])
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run(cmd, env=env, cwd=str(tree), capture_output=True, text=True)
    line = [x for x in out.stdout.splitlines() if x.startswith("RESULT ")]
    if out.returncode or not line:
        raise RuntimeError(f"{tree}: planning {task} failed:\n{out.stdout[-2000:]}\n{out.stderr[-4000:]}")
    return json.loads(line[-1][7:])


def plan_once(args) -> dict:
    """Plan ``args.one`` with whichever ``maniskill_tooluse`` is importable (the tree under test)."""
    from maniskill_tooluse.execution.sim import PlanCheck
    from maniskill_tooluse.planning import rollout
    from maniskill_tooluse.planning.planner import Planner

    task = args.one
    p = Planner(task, args.method, seed=args.seed, workers=args.workers, budget_scale=args.budget_scale,
                keyframe_scale=args.keyframe_scale, check=PlanCheck(task, args.seed, "direct"))
    calls = {"n": 0, "s": 0.0, "rollout_s": 0.0, "first": None}
    models = p.models()
    if models:
        p._models = {t: Timed(m, calls) for t, m in models.items()}
    run = rollout.Rollouts.run

    def timed_run(self, start, values, dt, extra=None):
        if calls["first"] is None:
            calls["first"] = (self.task, self.tool, self.seed, self.env.sim_freq, start, np.asarray(values, float),
                              np.broadcast_to(np.asarray(dt, float), (len(values),)).copy())
        t0 = time.perf_counter()
        out = run(self, start, values, dt, extra)
        calls["rollout_s"] += time.perf_counter() - t0
        return out

    rollout.Rollouts.run = timed_run
    t0 = time.perf_counter()
    plan = p.plan()
    total = time.perf_counter() - t0
    p.check.close()
    out = dict(tool=plan.tool, cost=float(plan.info.get("cost", float("nan"))), timings=plan.timings, total_s=total,
               rollout_s=calls["rollout_s"], queries=calls["n"], query_s=calls["s"], load=os.getloadavg()[0])
    if args.floor and calls["first"] is not None:
        out["floor"] = physics_floor(*calls["first"], n=args.floor_candidates)
    return out


def physics_floor(task, tool, seed, sim_freq, start, values, dt, n: int, reps: int = 2) -> dict:
    """CPU µs per substep of the old loop, ``play`` and the floor on ``n`` candidates, interleaved."""
    from maniskill_tooluse.planning.rollout import play
    from maniskill_tooluse.tasks.direct import make_direct_env

    env = make_direct_env(task, tool, seed, sim_freq, robot=False)
    idx = np.linspace(0, len(values) - 1, min(n, len(values))).round().astype(int)
    values, dt = values[idx], dt[idx]
    counts = [np.maximum(np.diff(np.concatenate([[0], np.round(np.arange(1, values.shape[1] + 1) * d * env.sim_freq)])), 1)
              .astype(int) for d in dt]
    substeps = int(sum(c.sum() for c in counts))

    def old():
        for v, c in zip(values, counts):
            env.set_state_dict(start)
            env.set_driven_path(v, c)
            for k in c:
                env.step_physics(int(k))
                env.object_state()

    def new():
        play(env, start, values, dt)

    def floor():
        for v, c in zip(values, counts):
            env.set_state_dict(start)
            env.set_driven_path(v, c)
            targets = list(env._plan)
            env._plan.clear()
            tool_body, step = env._driven.root, env.scene.px.step
            t0 = time.thread_time()
            for pose in targets:
                tool_body.set_kinematic_target(pose)
                step()
            spent[0] += time.thread_time() - t0

    spent = [0.0]
    cpu = {"old": 0.0, "new": 0.0}
    for _ in range(reps):
        for name, f in (("old", old), ("new", new)):
            t0 = time.thread_time()
            f()
            cpu[name] += time.thread_time() - t0
        floor()
    env.close()
    k = 1e6 / (reps * substeps)
    return dict(candidates=len(idx), substeps=substeps, old_us=cpu["old"] * k, new_us=cpu["new"] * k, floor_us=spent[0] * k)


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
