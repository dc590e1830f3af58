"""`tooluse-eval`: user errors are clear (exit 2, no traceback); a reduced run writes the report; and
(slow, needs the learned models) MEE's plan is more robust than NoRob's on FishScooping."""
import json
from pathlib import Path

import pytest

from maniskill_tooluse.evaluation.cli import main

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("argv,message", [
    (["--task", "Juggling"], "unknown task 'Juggling'; allowed: FishScooping, ScissorsHanging, TapePulling"),
    (["--task", "TapePulling", "--methods", "mee,vibes"], "unknown method 'vibes'; allowed: mee, pcc, norob"),
    (["--task", "TapePulling", "--methods", ","], "--methods needs at least one of mee, pcc, norob"),
    (["--task", "TapePulling", "--episodes", "0"], "--episodes must be at least 1, got 0"),
    (["--task", "FishScooping", "--runs", "-1"], "--runs must be at least 0, got -1"),
    (["--task", "FishScooping", "--budget-scale", "0"], "--budget-scale must be above 0, got 0"),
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
    (["--task", "TapePulling", "--plan-seeds", "3-1"], "--plan-seeds must be seeds or ranges such as 0-7, got '3-1'"),
    (["--task", "TapePulling", "--plan-seeds", "0-2,2"], "--plan-seeds must list each seed once, got '0-2,2'"),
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
    assert main(["--task", "TapePulling", "--episodes", "many"]) == 2
    assert capsys.readouterr().err == "tooluse-eval: error: --episodes must be a whole number, got 'many'\n"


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


# --- the argument layer, the report's lock, FAILED.md, the resume key ---------------------------------------
LEAD_STUDY = ("--task TapePulling --methods mee,pcc,norob --runs 20 --episodes 100 --seed 0 --plan-seeds 0-7 --sweep "
              "--sweep-episodes 30 --beta-ablation --per-tool --workers 2 --notes reports/notes/TapePulling.md "
              "--out {out} --logs-dir {logs} --no-progress")


def test_a_long_study_command_parses_to_the_values_it_always_had(tmp_path, monkeypatch):
    """The TapePulling study of issue 21 resumes from its parts only if its options come out as before the
    argument layer (types included: the parts' key hashes the budget scale)."""
    from maniskill_tooluse.cli import args as layer
    from maniskill_tooluse.evaluation.cli import parser

    monkeypatch.setattr(layer, "cores", lambda: 2)     # the study's machine
    monkeypatch.chdir(ROOT)
    argv = LEAD_STUDY.format(out=tmp_path / "reports", logs=tmp_path / "logs").split()
    a = parser(argv).parse_args(argv)
    assert (a.task, a.methods, a.runs, a.episodes, a.seed) == ("TapePulling", "mee,pcc,norob", 20, 100, 0)
    assert a.plan_seeds == [0, 1, 2, 3, 4, 5, 6, 7] and a.plan_seed is None and a.plans is None
    assert a.sweep and a.sweep_episodes == 30 and a.beta_ablation and a.per_tool and not a.threshold
    assert a.workers == 2 and not a.force_workers and a.no_progress and a.record == 2
    assert type(a.budget_scale) is float and a.budget_scale == 1.0 and a.durations is None and a.pulses is None
    assert a.notes == Path("reports/notes/TapePulling.md") and a.notes.read_text()
    assert a.out == tmp_path / "reports" and a.logs_dir == tmp_path / "logs"
    assert not (tmp_path / "reports").exists()          # parsing writes nothing


def test_derived_seeds_stay_in_numpys_range(capsys, tmp_path):
    assert main(["--task", "TapePulling", "--seed", "4294967290", "--plans", "8", "--out", str(tmp_path)]) == 2
    assert "uses seeds up to 4294967297, beyond numpy's range" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())





def _digest_before_config_dir():
    """The resume key's source digest as parts.py computed it before it read config_dir()."""
    import hashlib

    from maniskill_tooluse.evaluation.parts import PRESENTATION

    package = ROOT / "maniskill_tooluse"
    sources = hashlib.sha1()
    for f in sorted([*package.rglob("*.py"), *(package.parent / "configs").rglob("*.yaml")]):
        if f.resolve() in PRESENTATION:
            continue
        sources.update(str(f.relative_to(package.parent)).encode() + f.read_bytes())
    return sources.hexdigest()


def test_resume_key_is_unchanged_for_the_repositorys_configs_and_follows_the_config_dir(tmp_path, monkeypatch):
    """Issue 23, item 7: the key hashes config_dir(), not the repository's configs/; for the default folder
    (and an identical copy) the digest is byte for byte the one running studies resume from."""
    import shutil

    from maniskill_tooluse.config import config_dir
    from maniskill_tooluse.evaluation.parts import Parts, sources_digest

    monkeypatch.delenv("TOOLUSE_CONFIG_DIR", raising=False)
    assert config_dir().resolve() == ROOT / "configs"
    before = _digest_before_config_dir()
    assert sources_digest() == before
    opts = {"task": "TapePulling", "budget_scale": 1.0}
    default_dir = Parts(tmp_path, opts, quiet=True).dir
    copy = tmp_path / "configs"
    shutil.copytree(ROOT / "configs", copy)
    monkeypatch.setenv("TOOLUSE_CONFIG_DIR", str(copy))
    assert sources_digest() == before and Parts(tmp_path, opts, quiet=True).dir == default_dir
    with open(copy / "tasks" / "tape_pulling.yaml", "a") as f:
        f.write("\n# a changed config starts afresh\n")
    assert sources_digest() != before and Parts(tmp_path, opts, quiet=True).dir != default_dir


def _fake_runs(monkeypatch, outcome):
    """Replace the study's planning and report writing by stand-ins: ``outcome`` is 'error', 'nan' or 'ok'."""
    from maniskill_tooluse.evaluation import report, study
    from maniskill_tooluse.evaluation.episodes import summarize_rows
    from maniskill_tooluse.evaluation.study import MethodRun, PlanRun

    def run_method(task, method, **kw):
        run = MethodRun(method)
        if outcome == "error":
            run.plans.append(PlanRun(method, 0, error="no feasible keyframe for any of umbrella"))
            return run
        rows = [{"end_m": float("nan") if outcome == "nan" else 0.05, "mean_m": 0.02, "escaped": False, "stopped": False}] * 3
        summary = summarize_rows(rows)
        run.plans.append(PlanRun(method, 0, plan={"tool": "umbrella"}, primary="p",
                                 readings={"p": {"summary": summary, "episodes": []}}))
        return run

    def write_study_report(task, runs, out_dir, **kw):
        (out_dir / "README.md").write_text("the new report\n")
        return out_dir / "README.md"

    monkeypatch.setattr(study, "run_method", run_method)
    monkeypatch.setattr(report, "write_study_report", write_study_report)


@pytest.mark.parametrize("outcome,says", [("error", "NoRob: plan seed 0: no feasible keyframe for any of umbrella"),
                                          ("nan", "NoRob, plan seed 0, reading p: summary holds NaN (end_deviation_mean_m")])
def test_a_failed_study_leaves_the_report_and_writes_failed_md_which_a_success_removes(outcome, says, tmp_path,
                                                                                      monkeypatch, capsys):
    out = tmp_path / "reports"
    folder = out / "TapePulling"
    folder.mkdir(parents=True)
    (folder / "README.md").write_text("the good report\n")
    argv = ["--task", "TapePulling", "--methods", "norob", "--runs", "0", "--episodes", "3", "--out", str(out),
            "--logs-dir", str(tmp_path / "logs"), "--no-progress"]
    _fake_runs(monkeypatch, outcome)
    assert main(argv) == 1
    assert (folder / "README.md").read_text() == "the good report\n"
    note = (folder / "FAILED.md").read_text()
    assert says in note and "tooluse-eval --task TapePulling --methods norob" in note
    assert says in capsys.readouterr().err
    assert not (folder / "README.md.lock").exists()
    _fake_runs(monkeypatch, "ok")
    assert main(argv) == 0
    assert (folder / "README.md").read_text() == "the new report\n" and not (folder / "FAILED.md").exists()


def test_a_second_study_of_the_same_report_is_refused(tmp_path, capsys):
    from maniskill_tooluse.datasets.files import OutputLock

    out = tmp_path / "reports"
    with OutputLock(out / "TapePulling" / "README.md", "report"):
        code = main(["--task", "TapePulling", "--methods", "norob", "--runs", "0", "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "being written by pid" in err[0] and "report" in err[0], err
    assert sorted(p.name for p in (out / "TapePulling").iterdir()) == []
