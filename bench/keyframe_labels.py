"""Does the planner's keyframe hold the object? The labeller's answer on the keyframes themselves, with
and without settled keyframes (prints a table, gates nothing).

Keyframe optimization maximizes the network's prediction, so it seeks the network's errors: wherever
it extrapolates upward, the search goes. This bench asks the labeller (the ground truth the network
was trained on) about the keyframes the planner actually picks. For each seed, the keyframe is
optimized twice with the same CMA-ES run: unsettled (the configured search alone) and settled (the
task's ``planner.keyframe.settle``: each tool's best candidates dropped onto it in the simulator and
scored again). The chosen keyframe of each is labelled with the shipped label budget by two search
generators, and the lower value (both are upper bounds) is the reference. Reported for both variants:

- the share of keyframes the labeller calls held (Q_mee above 1 mJ);
- median predicted and labelled value, and the median |prediction - label|;
- the chosen tools.

A task without ``settle`` in its planner config reports the unsettled variant only.

    python bench/keyframe_labels.py                           # FishScooping, seeds 0-9
    python bench/keyframe_labels.py --seeds 20
"""
from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from maniskill_tooluse.machine import machine_line  # noqa: E402
from maniskill_tooluse.planning.planner import Planner  # noqa: E402
from maniskill_tooluse.robustness.labels.dataset import load_label_config  # noqa: E402
from maniskill_tooluse.robustness.labels.label import label_mee  # noqa: E402
from maniskill_tooluse.robustness.problem import EscapeProblem  # noqa: E402

HELD = 1e-3   # J


def keyframes(task: str, seed: int, settle: bool):
    p = Planner(task, "mee", seed=seed)
    if not settle:
        p.kc.settle = None
    env = p.scene(p.tools[0])
    t0 = time.perf_counter()
    key = p.keyframe(env)
    env.close()
    return p, key, time.perf_counter() - t0


def label(p: Planner, key, cfg, seed: int) -> float:
    pr = EscapeProblem(p.spec, p.obj_body, p.tool_bodies[key.tool])
    pr.set_tool(key.tool_values)
    return min(label_mee(pr, key.obj_state, cfg.search, np.random.default_rng([seed, g])).value for g in (0, 1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="FishScooping")
    ap.add_argument("--seeds", type=int, default=10, help="keyframe seeds 0 .. N-1")
    args = ap.parse_args()
    cfg = load_label_config(args.task)
    has_settle = Planner(args.task, "mee").kc.settle is not None
    variants = ["unsettled", "settled"] if has_settle else ["unsettled"]
    rows = {v: [] for v in variants}
    from tqdm import tqdm

    for seed in tqdm(range(args.seeds), desc="keyframes", unit="seed"):
        for v in variants:
            p, key, secs = keyframes(args.task, seed, v == "settled")
            if not key.feasible:
                rows[v].append((key.tool, np.nan, np.nan, secs))
                continue
            rows[v].append((key.tool, float(key.value), label(p, key, cfg, seed), secs))
    print(f"{args.task}: the chosen MEE keyframe of seeds 0-{args.seeds - 1}, labelled (min of two generators)")
    print(f"{'keyframe':10s} {'held':>9s} {'pred (mJ)':>10s} {'label (mJ)':>11s} {'|err| (mJ)':>11s} {'s/keyframe':>11s}  tools")
    held = {}
    for v, rs in rows.items():
        pred = np.array([r[1] for r in rs])
        lab = np.array([r[2] for r in rs])
        ok = np.isfinite(pred) & np.isfinite(lab)
        held[v] = int((lab[ok] > HELD).sum())
        tools = ", ".join(f"{t} {n}" for t, n in Counter(r[0] for r in rs).most_common())
        print(f"{v:10s} {held[v]:>4d}/{len(rs):<4d} {np.median(pred[ok]) * 1e3:10.1f} {np.median(lab[ok]) * 1e3:11.1f} "
              f"{np.median(np.abs(pred[ok] - lab[ok])) * 1e3:11.1f} {np.median([r[3] for r in rs]):11.1f}  {tools}")
        for seed, (t, q, lb, _) in enumerate(rs):
            print(f"  seed {seed:2d} {t:12s} predicted {q * 1e3:6.1f} mJ  labelled {lb * 1e3:6.1f} mJ")
    if has_settle:
        print(f"held keyframes, settled / unsettled: {held['settled']} / {held['unsettled']} of {args.seeds}")
    print(f"machine: {machine_line()}")


if __name__ == "__main__":
    main()
