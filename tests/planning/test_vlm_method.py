"""The VLM method through the commands (issue 29): `tooluse-run --method vlm` and `tooluse-eval --methods
vlm` against the loopback chat-completions server, at reduced budgets; without an endpoint both exit 2
with one line before any work. The model only chooses the tool: NoRob plans it."""
import json

import pytest

from maniskill_tooluse.recording.replay import read_recording
from vlm_helpers import SCISSORS_TOOLS, answer, server  # noqa: F401  (server: a fixture)


@pytest.fixture
def endpoint(server, tmp_path, monkeypatch):
    """The loopback server as the configured endpoint; the VLM's records and cache (``storage`` in
    configs/vlm.yaml: relative to the working directory) go to ``tmp_path/logs/vlm``."""
    monkeypatch.setenv("TOOLUSE_VLM_BASE_URL", server.url)
    monkeypatch.setenv("TOOLUSE_VLM_MODEL", "test-vlm")
    monkeypatch.setenv("OPENAI_API_KEY", "sk-test")
    monkeypatch.chdir(tmp_path)
    return server


@pytest.fixture
def no_endpoint(tmp_path, monkeypatch):
    for var in ("TOOLUSE_VLM_BASE_URL", "TOOLUSE_VLM_MODEL"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.chdir(tmp_path)


def _one_error_line(capsys, prog):
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith(f"{prog}: error: ") and "Traceback" not in err[0], err
    return err[0]


def test_tooluse_run_without_an_endpoint_is_one_line_before_any_work(no_endpoint, tmp_path, capsys):
    from maniskill_tooluse.run import main

    assert main(["--task", "ScissorsHanging", "--method", "vlm", "--no-progress", "--logs-dir", str(tmp_path / "logs")]) == 2
    line = _one_error_line(capsys, "tooluse-run")
    assert "no VLM endpoint configured" in line and "TOOLUSE_VLM_BASE_URL" in line
    assert not (tmp_path / "logs").exists()


def test_tooluse_eval_without_an_endpoint_is_one_line_before_any_work(no_endpoint, tmp_path, capsys):
    from maniskill_tooluse.evaluation.cli import main

    out = tmp_path / "reports"
    assert main(["--task", "TapePulling", "--methods", "norob,vlm", "--no-progress", "--out", str(out)]) == 2
    assert "no VLM endpoint configured" in _one_error_line(capsys, "tooluse-eval")
    assert not out.exists()
    assert main(["--task", "ScissorsHanging", "--methods", "vlm", "--runs", "2", "--no-progress", "--out", str(out)]) == 2
    assert "no VLM endpoint configured" in _one_error_line(capsys, "tooluse-eval")
    assert not out.exists()


def test_tooluse_run_refuses_tools_with_the_vlm(capsys):
    from maniskill_tooluse.run import main

    assert main(["--task", "ScissorsHanging", "--method", "vlm", "--tools", "coat_hook"]) == 2
    assert "--tools does not apply to --method vlm" in _one_error_line(capsys, "tooluse-run")


def test_tooluse_run_method_vlm_plans_the_models_tool_as_norob(endpoint, tmp_path, capsys):
    """The model's tool, and only it, is planned as NoRob plans (β = 0: any feasible keyframe). The fake
    model picks the slatwall hook: NoRob's plan for the treble hook (the paper VLM's choice) drops the
    scissors at seed 0, even at the full budget, which is NoRob's story, not this test's."""
    from maniskill_tooluse.run import main

    endpoint.answer(answer("slatwall_hook", (0.2, 0.2, 0.6), tools=SCISSORS_TOOLS))
    code = main(["--task", "ScissorsHanging", "--method", "vlm", "--budget-scale", "0.3", "--workers", "1",
                 "--no-progress", "--logs-dir", str(tmp_path / "logs"), "--run-id", "vlm"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert ("vlm         test-vlm chose slatwall_hook (coat_hook 0.20, treble_hook 0.20, slatwall_hook 0.60); "
            "planned as norob") in out
    assert "tools       slatwall_hook: 0\n" in out and "chosen      slatwall_hook" in out and "success     True" in out
    assert len(endpoint.requests) == 1
    sent = endpoint.requests[0]["json"]
    assert sent["model"] == "test-vlm" and all(t in sent["messages"][0]["content"][0]["text"] for t in SCISSORS_TOOLS)
    rec = read_recording(tmp_path / "logs" / "vlm.rrd")
    ev = next(e for e in rec.events if e.kind == "vlm_answer")
    assert ev.data["tool"] == "slatwall_hook" and ev.data["model"] == "test-vlm" and not ev.data["cached"]
    assert ev.data["confidences"] == {"coat_hook": 0.2, "treble_hook": 0.2, "slatwall_hook": 0.6}
    started = next(e for e in rec.events if e.kind == "run_started")
    assert started.data["method"] == "vlm" and started.data["tools"] == ["slatwall_hook"]
    assert (tmp_path / "logs" / "vlm" / "cache").is_dir()   # the answer is cached: a replay needs no server


def test_threshold_study_reports_the_vlm_as_table_one(endpoint, tmp_path, monkeypatch, capsys):
    """`tooluse-eval --task ScissorsHanging --methods vlm --runs 2`: the VLM's selection is asked first and
    reported as Table I beside the threshold tests (these replaced by a stand-in: minutes of physics)."""
    from maniskill_tooluse.evaluation import threshold
    from maniskill_tooluse.evaluation.cli import main

    def run_threshold(**kw):
        return {"method": kw["method"], "seed": kw["seed"], "config": {"tries": 1, "settle": 1.0, "max_force": 50.0},
                "impulse_config": {}, "protocols": [], "hooks": {}}

    monkeypatch.setattr(threshold, "run_threshold", run_threshold)
    endpoint.answer(answer("treble_hook", (0.2, 0.6, 0.2), tools=SCISSORS_TOOLS)).answer(
        answer("treble_hook", (0.1, 0.7, 0.2), tools=SCISSORS_TOOLS))
    out = tmp_path / "reports"
    code = main(["--task", "ScissorsHanging", "--methods", "vlm", "--runs", "2", "--threshold-method", "norob",
                 "--no-progress", "--out", str(out), "--logs-dir", str(tmp_path / "logs")])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "treble_hook     0.65 ± 0.05 *  0.64 ±" in printed and "chosen per run  0: treble_hook, 1: treble_hook" in printed
    text = (out / "ScissorsHanging" / "README.md").read_text()
    assert "### VLM: the model's confidence per tool (paper Table I)" in text
    assert "| treble_hook | **0.65 ± 0.05** | 0.64 ±" in text
    sel = json.loads((out / "ScissorsHanging" / "results.json").read_text())["selection"]["vlm"]
    assert sel["chosen"] == "treble_hook" and sel["frequency"]["treble_hook"] == 2 and len(endpoint.requests) == 2


def test_every_plan_seed_plans_the_vlms_tool_as_norob(endpoint, tmp_path, monkeypatch):
    """run_method("vlm"): the selection from the model, then per plan seed a NoRob plan of the chosen tool
    only, saved under a part named after that tool (a later model may choose another). Planning and
    episodes are stand-ins here; the slow test below runs them."""
    from maniskill_tooluse.evaluation import study, study_parts
    from maniskill_tooluse.evaluation.parts import Parts

    planned = []

    def make_plan(task, method, seed, **kw):
        planned.append((method, study.METHOD_BASE[method], seed, kw.get("tools")))
        return f"plan {seed}"

    def evaluate_plan_run(pr, plan, **kw):
        pr.plan, pr.primary = {"tool": "umbrella", "plan": plan}, "p"
        pr.readings["p"] = {"summary": {"end_deviation_mean_m": 0.01}, "episodes": []}
        return pr

    monkeypatch.setattr(study_parts, "make_plan", make_plan)
    monkeypatch.setattr(study, "evaluate_plan_run", evaluate_plan_run)
    endpoint.answer(answer("umbrella", (0.40, 0.45, 0.15))).answer(answer("mug_tree", (0.1, 0.2, 0.7))).answer(
        answer("umbrella", (0.3, 0.5, 0.2)))
    parts = Parts(tmp_path / "out", {"task": "TapePulling", "budget_scale": 1.0}, quiet=True)
    run = study.run_method("TapePulling", "vlm", runs=3, episodes=2, seed=0, plan_seeds=[0, 1], parts=parts)
    assert run.selection["chosen"] == "umbrella" and run.selection["frequency"]["mug_tree"] == 1
    assert planned == [("vlm", "norob", 0, ["umbrella"]), ("vlm", "norob", 1, ["umbrella"])]
    assert [p.plan["plan"] for p in run.plans] == ["plan 0", "plan 1"] and len(endpoint.requests) == 3
    assert {p.name for p in parts.dir.iterdir()} == {"plan-vlm-umbrella-s0.pkl", "plan-vlm-umbrella-s1.pkl"}
    # one plan: the plan seed is the first run index that chose the tool; answers replay from the VLM's cache
    planned.clear()
    endpoint.close()
    run = study.run_method("TapePulling", "vlm", runs=3, episodes=2, seed=0)
    assert planned == [("vlm", "norob", 0, ["umbrella"])] and all(r["cached"] for r in run.selection["runs"])


@pytest.mark.slow
def test_tooluse_eval_methods_vlm_plans_and_evaluates_the_models_tool(endpoint, tmp_path, capsys):
    """The planning study end to end at tiny budgets: two requests choose the umbrella, NoRob plans it with
    the first run index that chose it as plan seed, two disturbed episodes; the report has Table I. (10-20
    s: a plan and its episodes; the fast test above checks the wiring.)"""
    from maniskill_tooluse.evaluation.cli import main

    endpoint.answer(answer("umbrella", (0.40, 0.45, 0.15))).answer(answer("umbrella", (0.42, 0.47, 0.11)))
    out = tmp_path / "reports"
    code = main(["--task", "TapePulling", "--methods", "vlm", "--runs", "2", "--episodes", "2", "--budget-scale", "0.2",
                 "--workers", "1", "--record", "0", "--no-progress", "--out", str(out), "--logs-dir", str(tmp_path / "logs")])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "umbrella        0.46 ± 0.01 *  0.46 ± 0.17 *" in printed
    d = out / "TapePulling"
    text = (d / "README.md").read_text()
    assert "### VLM: the model's confidence per tool (paper Table I)" in text
    assert "| umbrella | **0.46 ± 0.01** | 0.46 ± 0.17 |" in text
    res = json.loads((d / "results.json").read_text())["methods"]["vlm"]
    assert res["selection"]["chosen"] == "umbrella" and res["selection"]["planner_method"] == "norob"
    plan = res["plans"][0]
    assert plan["seed"] == 0 and plan["plan"]["tool"] == "umbrella" and plan["plan"]["method"] == "norob"
    assert len(plan["readings"][plan["primary"]]["episodes"]) == 2
    assert not (d / "FAILED.md").exists() and len(endpoint.requests) == 2
    assert any(p.name.startswith("plan-vlm-umbrella-s0") for p in (d / ".partial").rglob("*.pkl"))
