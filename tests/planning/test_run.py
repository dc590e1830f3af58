"""`tooluse-run` end to end in the simulator, read back by `tooluse-replay`; and its user errors."""
import numpy as np
import pytest

from maniskill_tooluse.recording.replay import analyse, read_recording
from maniskill_tooluse.run import main as run_main


def test_scissors_run_succeeds_and_its_recording_tells_the_story(tmp_path, capsys):
    code = run_main(["--task", "ScissorsHanging", "--method", "norob", "--budget-scale", "0.3", "--no-progress",
                     "--workers", "1", "--logs-dir", str(tmp_path), "--run-id", "scissors"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "success     True" in out
    rec = read_recording(tmp_path / "scissors.rrd")
    kinds = [e.kind for e in rec.events]
    for k in ("run_started", "tool_selected", "keyframe", "plan_ready", "execution_started", "suction_on",
              "suction_off", "success", "run_finished"):
        assert k in kinds, k
    assert kinds.index("suction_on") < kinds.index("suction_off") < kinds.index("success")
    report = analyse(rec)
    assert report["success"]["value"] is True
    assert report["tool"]["chosen"] in ("coat_hook", "treble_hook", "slatwall_hook")
    # Poses of the object were logged every step, and it ended up hanging (not escaped after release).
    assert any(path.startswith("world/object/") for path in rec.poses)
    assert report["escape"] is None or report["escape"].get("step") is None
    assert report["verdict"] == "success"


# FishScooping runs NoRob here, as the scissors run does, with the wide shovel alone: NoRob takes
# whichever tool its search finds feasible first, and at a reduced trajectory budget a plan may drop
# the fish during the lift (seed 0: the fish slice and, given only the two scoops, the shovel do since
# keyframes are settled). The fish gets 0.3 of the budget: at 0.2 (10 VP-STO iterations of 20
# candidates) the best plans end with the fish's centre of mass at 6.6 cm, below the 8 cm goal, and none
# of the 8 checked candidates succeeds with the robot. The full-budget MEE run is in README.md. This test
# is about the robot holding the tool and following a plan.
@pytest.mark.parametrize("task,method,tools,budget", [("TapePulling", "mee", ("umbrella",), 0.2),
                                                      ("FishScooping", "norob", ("wide_shovel",), 0.3)])
def test_tool_task_run_succeeds_with_the_robot_holding_the_tool(task, method, tools, budget, tmp_path, capsys):
    """The Panda holds the selected tool and follows the plan (reduced budgets); the recording tells it."""
    extra = ["--tools", ",".join(tools)] if task == "FishScooping" else []
    code = run_main(["--task", task, "--method", method, "--budget-scale", str(budget), "--no-progress", "--workers", "1",
                     "--logs-dir", str(tmp_path), "--run-id", "run", *extra])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "success     True" in out
    report = analyse(read_recording(tmp_path / "run.rrd"))
    assert report["success"]["value"] is True and report["verdict"] == "success"
    assert report["tool"]["chosen"] in tools


@pytest.mark.parametrize("argv,message", [
    (["--task", "Juggling"], "unknown task 'Juggling'; allowed: FishScooping, ScissorsHanging, TapePulling"),
    (["--task", "TapePulling", "--tools", "umbrella,spoon"], "unknown tool 'spoon' for TapePulling; allowed: cloth_hanger, umbrella, mug_tree"),
    (["--task", "TapePulling", "--method", "vibes"], "unknown method 'vibes'; allowed: mee, pcc, norob"),
    (["--task", "TapePulling", "--backend", "sim", "--budget-scale", "0"], "--budget-scale must be above 0, got 0"),
    (["--task", "TapePulling", "--replans", "-1"], "--replans must be at least 0, got -1"),
])
def test_bad_input_is_a_clear_error(argv, message, capsys):
    assert run_main(argv + ["--no-progress"]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert "Traceback" not in err


def test_missing_model_file_is_a_clear_error(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("TOOLUSE_MODELS_DIR", str(tmp_path))
    from maniskill_tooluse.metric import query

    query._cached.cache_clear()
    assert run_main(["--task", "ScissorsHanging", "--method", "mee", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "no model file at" in err and "tooluse-train" in err


def test_unreachable_goal_is_a_clear_error(tmp_path, capsys):
    # The mug tree cannot reach the roll where it lies (paper setup): no feasible keyframe.
    code = run_main(["--task", "TapePulling", "--method", "norob", "--tools", "mug_tree", "--budget-scale", "0.2",
                     "--no-progress", "--logs-dir", str(tmp_path)])
    assert code == 2
    assert "no feasible keyframe for any of mug_tree" in capsys.readouterr().err


def test_replan_seeds_keep_the_earlier_formula_in_range_and_fold_beyond():
    """Issue 23: ``seed * 1000 + attempt`` passed 2**32 for run seeds above 4 294 967; where it stays in
    range (every earlier run, `make run`'s seed 0 included) the re-plans keep their seeds."""
    from maniskill_tooluse.cli.args import SEED_MAX
    from maniskill_tooluse.run import replan_seed

    assert replan_seed(0, 0) is None and replan_seed(2**32 - 1, 0) is None    # the first plan: the run seed
    assert [replan_seed(0, a) for a in (1, 2)] == [1, 2] and replan_seed(4_294_967, 20) == 4_294_967_020
    folded = {replan_seed(s, a) for s in (4_294_968, 2**32 - 1) for a in range(1, 21)}
    assert len(folded) == 40 and all(0 <= v <= SEED_MAX for v in folded)
    assert replan_seed(2**32 - 1, 3) == replan_seed(2**32 - 1, 3)
