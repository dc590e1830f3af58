"""β' of Eq. (4) by the rule written in docs/protocol.md ("the β' ablation"), from the shipped labels:

    β' = d_ref / (T_held · Q_ref),   d_ref = 1 cm,
    T_held = steps · (1 − keyframe_phase)   (the plan steps during which the tool carries the object),
    Q_ref  = the median held label (Q_mee > 0.1 mJ) of the task's paper tool's MEE dataset, over the rows
             not drawn in a focus box placed at the fixtures.

    python bench/beta_rule.py                  # every task with a trajectory stage
    python bench/beta_rule.py FishScooping

Prints the figures the rule uses and the β' they give beside the configured ``planner.trajectory.beta``;
setting it is a config edit (configs/tasks/<task>.yaml), made by hand so that the value's history stays
in git. ScissorsHanging plans an insertion path, which has no β'."""
from __future__ import annotations

import sys

import numpy as np

from maniskill_tooluse.planning.planner import TrajectoryConfig, load_planner_config
from maniskill_tooluse.datasets.labels import dataset_path, read_dataset
from maniskill_tooluse.tasks.spec import load_task

D_REF = 0.01          # m: one centimetre of goal or keyframe error
HELD = 1e-4           # J: a label above 0.1 mJ counts as held
# the tool the paper uses in each task, whose labels set the task's energy scale
PAPER_TOOL = {"TapePulling": "umbrella", "FishScooping": "shovel"}
# focus boxes (index in configs/labels.yaml `tasks.<task>.focus`) drawn where the fixtures hold the object:
# the fish pinned against the block is a cage the trajectory has only at its keyframe, not while it carries
AT_FIXTURES = {"FishScooping": (1,)}


def rule(task: str) -> dict:
    spec = load_task(task)
    _, tc = load_planner_config(spec)
    if not isinstance(tc, TrajectoryConfig):
        raise SystemExit(f"{task}: its planner has no trajectory stage (no β')")
    table, _ = read_dataset(dataset_path(spec.name, PAPER_TOOL[spec.name], "mee"))
    value = np.asarray(table.column("value").to_numpy(zero_copy_only=False), float)
    keep = np.isfinite(value) & (value > HELD)
    if "focus_box" in table.schema.names and AT_FIXTURES.get(spec.name):
        box = np.asarray(table.column("focus_box").to_numpy(zero_copy_only=False))
        keep &= ~np.isin(box, AT_FIXTURES[spec.name])
    t_held = tc.steps * (1.0 - tc.keyframe_phase)
    q_ref = float(np.median(value[keep]))
    return {"task": spec.name, "tool": PAPER_TOOL[spec.name], "rows": len(value), "held_used": int(keep.sum()),
            "T_held": t_held, "Q_ref_mJ": 1e3 * q_ref, "beta": D_REF / (t_held * q_ref), "configured": tc.beta}


def main(argv: list[str]) -> int:
    for task in argv or list(PAPER_TOOL):
        r = rule(task)
        print(f"{r['task']}: {r['tool']} MEE, {r['held_used']} held rows of {r['rows']} (outside the boxes at the "
              f"fixtures), Q_ref {r['Q_ref_mJ']:.1f} mJ, T_held {r['T_held']:g} steps -> beta' {r['beta']:.4g} "
              f"(configured {r['configured']:g})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
