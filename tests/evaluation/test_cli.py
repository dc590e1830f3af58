"""`tooluse-eval`: user errors are clear (exit 2, no traceback); a reduced run writes the report; and
(slow, needs the learned models) MEE's plan is more robust than NoRob's on FishScooping."""
import json

import pytest

from maniskill_tooluse.evaluation.cli import main


@pytest.mark.parametrize("argv,message", [
    (["--task", "Juggling"], "unknown task 'Juggling'; allowed: FishScooping, ScissorsHanging, TapePulling"),
    (["--task", "TapePulling", "--methods", "mee,vibes"], "unknown method 'vibes'; allowed: mee, pcc, norob"),
    (["--task", "TapePulling", "--methods", ","], "--methods needs at least one of mee, pcc, norob"),
    (["--task", "TapePulling", "--episodes", "0"], "--episodes must be at least 1, got 0"),
    (["--task", "FishScooping", "--runs", "-1"], "--runs must be 0 or more"),
    (["--task", "FishScooping", "--budget-scale", "0"], "--budget-scale must be positive"),
    (["--task", "TapePulling", "--threshold"], "--threshold is the ScissorsHanging test"),
    (["--task", "TapePulling", "--notes", "/nonexistent/notes.md"], "--notes: no file at"),
    (["--task", "TapePulling", "--pulses", "plan_step,forever"],
     "unknown timing 'forever' in --pulses; allowed: physics_step, control_period, plan_step, or a time such as '10 ms'"),
    (["--task", "TapePulling", "--durations", "5 cm"], "unknown timing '5 cm' in --durations"),
    (["--task", "FishScooping", "--pulses", "plan_step,plan_step"], "--pulses lists a timing twice"),
    (["--task", "FishScooping", "--durations", "plan_step", "--pulses", "plan_step"], "give one of them"),
    (["--task", "ScissorsHanging", "--pulses", "plan_step"], "--pulses belongs to the disturbed episodes"),
    (["--task", "ScissorsHanging", "--sweep"], "--sweep belongs to the disturbed episodes"),
    (["--task", "ScissorsHanging", "--no-ramp", "--no-impulse"], "leave no threshold protocol"),
    (["--task", "TapePulling", "--plan-seeds", "3-1"], "--plan-seeds: '3-1' is not a seed or a range such as 0-7"),
    (["--task", "TapePulling", "--plan-seeds", "0-2,2"], "--plan-seeds lists a seed twice"),
    (["--task", "TapePulling", "--plans", "2", "--plan-seed", "1"], "give one of --plan-seed, --plan-seeds, --plans"),
    (["--task", "TapePulling", "--plans", "0"], "--plans must be at least 1"),
    (["--task", "TapePulling", "--sweep-episodes", "0"], "--sweep-episodes must be at least 1"),
    (["--task", "TapePulling", "--methods", "pcc,norob", "--beta-ablation"], "include mee in --methods"),
])
def test_bad_input_is_a_clear_error(argv, message, capsys, tmp_path):
    assert main(argv + ["--no-progress", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert "Traceback" not in err
    assert not any(tmp_path.iterdir())               # nothing written


def test_missing_models_are_a_clear_error_before_any_work(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("TOOLUSE_MODELS_DIR", str(tmp_path / "no-models"))
    from maniskill_tooluse.metric import query

    query._cached.cache_clear()
    assert main(["--task", "FishScooping", "--methods", "mee", "--no-progress", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "no model file at" in err and "--methods norob" in err
    assert not (tmp_path / "r").exists()


def test_argparse_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--task", "TapePulling", "--episodes", "many"])
    assert e.value.code == 2
    assert "invalid int value" in capsys.readouterr().err


@pytest.mark.slow
def test_reduced_study_writes_the_report(tmp_path, capsys):
    out, logs = tmp_path / "reports", tmp_path / "logs"
    code = main(["--task", "TapePulling", "--methods", "norob", "--runs", "1", "--episodes", "3", "--budget-scale", "0.2",
                 "--workers", "1", "--out", str(out), "--logs-dir", str(logs), "--record", "1", "--no-progress",
                 "--durations", "control_period,plan_step,physics_step"])
    assert code == 0, capsys.readouterr()
    d = out / "TapePulling"
    for f in ("README.md", "results.json", "trajectories.png", "deviations.png", "trajectories.npz"):
        assert (d / f).is_file(), f
    res = json.loads((d / "results.json").read_text())
    plan = res["methods"]["norob"]["plans"][0]
    assert len(plan["readings"][plan["primary"]]["episodes"]) == 3 and plan["plan"]["undisturbed_repeat_max_deviation_m"] == 0.0
    assert plan["primary"] == "control_period-x1" and len(plan["readings"]["physics_step-x1"]["episodes"]) == 3
    assert (logs / "eval-TapePulling-norob-e000.rrd").is_file()
    text = (d / "README.md").read_text()
    assert "0.261 ± 0.136" in text and "Where we differ from the paper" in text
    assert "Ours, push for one physics step: end-point deviation (m)" in text


def _models_missing(task, methods):
    from maniskill_tooluse.metric.train import model_path
    from maniskill_tooluse.tasks.spec import load_task

    return [str(model_path(task, t, m)) for m in methods for t in load_task(task).tools if not model_path(task, t, m).exists()]


@pytest.mark.slow
def test_fish_mee_plan_deviates_less_than_norob_with_the_same_forces():
    """Issue 6, acceptance 2: reduced budgets, the same scene (plan seed 0) and the same 20 force
    sequences for both methods. The comparison is read with each plan step's force acting for one
    physics step: with the force held for the whole plan step (the reports' primary reading) the fish's
    weight pushes sideways for ≈ 30 ms at every step and every method loses the fish in ≈ 90 % of the
    episodes (reports/FishScooping), so that deviation measures where a lost fish lands, not how well a
    plan holds it. Both readings are computed; the plan_step one is printed for the record."""
    missing = _models_missing("FishScooping", ["mee"])
    if missing:
        pytest.skip("needs the learned FishScooping MEE models (tooluse-train); missing: " + ", ".join(missing))
    from maniskill_tooluse.evaluation.study import run_method

    runs = {m: run_method("FishScooping", m, runs=0, episodes=20, seed=0, budget_scale=0.5, workers=2, plan_seed=0,
                          durations=["physics_step", "plan_step"]) for m in ("mee", "norob")}
    for m, r in runs.items():
        assert r.first_error is None, f"{m}: {r.first_error}"
    mee, norob = (runs[m].summary["end_deviation_mean_m"] for m in ("mee", "norob"))
    held = {m: runs[m].readings["plan_step"]["summary"]["end_deviation_mean_m"] for m in runs}
    print(f"physics_step: MEE {mee:.3f} m, NoRob {norob:.3f} m; plan_step: MEE {held['mee']:.3f} m, "
          f"NoRob {held['norob']:.3f} m")
    assert mee < norob, f"MEE {mee:.3f} m vs NoRob {norob:.3f} m (tools {runs['mee'].plan['tool']}, {runs['norob'].plan['tool']})"


def test_finished_parts_of_a_study_are_resumed_not_recomputed(tmp_path):
    """An interrupted study resumes after its last finished part: the same options load the saved part;
    other options (here another seed) compute afresh."""
    from maniskill_tooluse.evaluation.cli import _Partial

    opts = {"task": "TapePulling", "runs": 2, "episodes": 3, "seed": 0, "plan_seed": None, "budget_scale": 0.1}
    calls = []

    def compute():
        calls.append(1)
        return {"value": len(calls)}

    assert _Partial(tmp_path, opts).get("method-mee", compute) == {"value": 1}
    assert _Partial(tmp_path, opts).get("method-mee", compute) == {"value": 1}
    assert len(calls) == 1
    assert _Partial(tmp_path, dict(opts, seed=1)).get("method-mee", compute) == {"value": 2}
