"""With MEE, keyframe optimization picks the paper's tools (issue 5, acceptance 2), on the shipped
networks. The keyframe search is cheap (≈1.5 s a run), so it runs with the paper's budget (20 × 100, plus
5 polish iterations); only the number of runs is reduced for TapePulling."""
from collections import Counter

import pytest

from maniskill_tooluse.metric.train import model_path
from maniskill_tooluse.planning.planner import Planner
from maniskill_tooluse.tasks.spec import load_task


KEYFRAME_BUDGET = 1.0


def have_models(task):
    spec = load_task(task)
    return all(model_path(spec.name, t, "mee").exists() for t in spec.tools)


def choices(task, runs, use_reach=True):
    p = Planner(task, "mee", seed=0, budget_scale=KEYFRAME_BUDGET, use_reach=use_reach)
    env = p.scene(p.tools[0])
    out = Counter()
    for seed in range(runs):
        p.seed = seed
        out[p.keyframe(env).tool] += 1
    env.close()
    return out


@pytest.mark.parametrize("task,tool", [("FishScooping", "shovel"), ("ScissorsHanging", "treble_hook")])
def test_mee_picks_the_paper_tool_in_18_of_20_runs(task, tool):
    if not have_models(task):
        pytest.skip(f"no shipped MEE models for {task} (tooluse-train --task {task} --all)")
    picked = choices(task, 20)
    assert picked[tool] >= 18, dict(picked)


def test_tape_pulling_umbrella_with_reach_mug_tree_without():
    if not have_models("TapePulling"):
        pytest.skip("no shipped MEE models for TapePulling")
    with_reach = choices("TapePulling", 5)
    assert with_reach["umbrella"] == 5, dict(with_reach)    # the only tool that reaches the roll
    without = choices("TapePulling", 5, use_reach=False)
    assert without["mug_tree"] >= 4, dict(without)          # the post through the core cages it
