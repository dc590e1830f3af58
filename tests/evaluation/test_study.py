"""Statistics over plans against hand-computed answers, Eq. (4)'s term breakdown, and a many-plan study
with a sweep that resumes after an interruption without recomputing its finished parts."""
from types import SimpleNamespace

import numpy as np
import pytest

from maniskill_tooluse.evaluation import study, study_parts
from maniskill_tooluse.evaluation.disturbance import Reading
from maniskill_tooluse.evaluation.parts import Parts
from maniskill_tooluse.evaluation.study import (MethodRun, PlanRun, over_plans, paired, paired_difference,
                                                t_interval, term_shares)
from maniskill_tooluse.motion import TimedTrajectory
from maniskill_tooluse.planning.planner import Plan
from maniskill_tooluse.tasks.spec import load_task


def test_t_interval_hand_computed():
    # x = 1, 2, 3, 4: mean 2.5, s² = 5/3, t(0.975, 3) = 3.182446; half-width = t s / √4
    st = t_interval([1.0, 2.0, 3.0, 4.0])
    assert st["n"] == 4 and st["mean"] == pytest.approx(2.5)
    assert st["std"] == pytest.approx(np.sqrt(5 / 3))
    assert st["ci"] == pytest.approx(3.182446 * np.sqrt(5 / 3) / 2, rel=1e-6)
    # 90 %: t(0.95, 3) = 2.353363
    assert t_interval([1.0, 2.0, 3.0, 4.0], 0.90)["ci"] == pytest.approx(2.353363 * np.sqrt(5 / 3) / 2, rel=1e-6)
    one = t_interval([0.3, float("nan")])
    assert one["n"] == 1 and one["mean"] == pytest.approx(0.3) and np.isnan(one["ci"])


def test_paired_difference_constructed():
    a = {0: 0.1, 1: 0.3, 2: 0.2, 5: 1.0}
    b = {0: 0.2, 1: 0.5, 2: 0.2, 3: 9.0}
    d = paired_difference(a, b)
    assert d["seeds"] == [0, 1, 2]                            # only seeds both have
    np.testing.assert_allclose(d["differences"], [-0.1, -0.2, 0.0])
    assert d["mean"] == pytest.approx(-0.1)
    # s = 0.1, t(0.975, 2) = 4.302653
    assert d["ci"] == pytest.approx(4.302653 * 0.1 / np.sqrt(3), rel=1e-6)


def _plan_run(method, seed, end, lost):
    pr = PlanRun(method, seed, plan={"tool": "umbrella"}, primary="control_period-x1")
    pr.readings["control_period-x1"] = {"reading": Reading().to_json(), "episodes": [],
                                        "summary": {"end_deviation_mean_m": end, "mean_deviation_mean_m": end / 2,
                                                    "escaped_fraction": lost, "episodes": 10}}
    return pr


def test_over_plans_and_paired_methods():
    mee = MethodRun("mee", plans=[_plan_run("mee", s, e, l) for s, e, l in ((0, 0.01, 0.0), (1, 0.03, 0.1), (2, 0.02, 0.0))])
    norob = MethodRun("norob", plans=[_plan_run("norob", s, e, l) for s, e, l in ((0, 0.05, 0.2), (1, 0.04, 0.1), (2, 0.06, 0.3))])
    norob.plans.append(PlanRun("norob", 3, error="planning failed"))
    o = over_plans(mee)
    assert o["end"]["mean"] == pytest.approx(0.02) and o["end"]["ci"] == pytest.approx(4.302653 * 0.01 / np.sqrt(3), rel=1e-6)
    assert over_plans(norob)["end"]["n"] == 3                        # the failed plan is left out
    p = paired(mee, norob)
    np.testing.assert_allclose(p["end"]["differences"], [-0.04, -0.01, -0.04])
    np.testing.assert_allclose(p["lost"]["differences"], [-0.2, 0.0, -0.3])
    assert norob.shown.seed == 0 and norob.first_error is None


def test_term_shares():
    s = term_shares({"goal": 0.3, "robustness": -0.1, "bounds": 0.0, "key_obj": 0.6})
    assert s == pytest.approx({"goal": 0.3, "robustness": 0.1, "bounds": 0.0, "key_obj": 0.6})


def test_cost_terms_sum_to_the_cost():
    """Eq. (4)'s summands (weights and the sign of −β'ΣQ̊ applied) add up to each candidate's cost."""
    from maniskill_tooluse.geometry.registry import load_object
    from maniskill_tooluse.planning.rollout import RolloutResult
    from maniskill_tooluse.planning.trajectory import TrajectoryOptimizer, TrajectorySetup
    from maniskill_tooluse.robustness.cspace import ObjectCSpace

    spec = load_task("TapePulling")
    os_ = spec.object_space
    space = ObjectCSpace(load_object(spec.object), os_.base, os_.z, os_.joint_bounds)

    class FakeRollouts:
        def run(self, start, values, dt):
            p, s = values.shape[:2]
            roots = np.tile(np.eye(4), (p, s + 1, 1, 1))
            roots[:, 1:, 0, 3] = values[:, :, 0] + 0.1          # the roll 10 cm ahead of the tool
            roots[:, 0, 0, 3] = 0.7
            roots[:, :, 2, 3] = 0.0245
            return RolloutResult(roots, np.zeros((p, s + 1, 0)), np.zeros((p, s + 1, values.shape[2])))

    lo, hi = np.array([0.25, -0.3, -1.0]), np.array([0.95, 0.3, 1.0])
    setup = TrajectorySetup(q0=np.array([0.6, 0.0, 0.0]), qT=np.array([0.4, 0.0, 0.0]), free_end=True,
                            v_max=np.array([0.3, 0.3, 0.8]), a_max=np.array([1.0, 1.0, 3.0]), scale=hi - lo,
                            goal=lambda roots, joints: np.linalg.norm(roots[:, :2, 3] - [0.4, 0.0], axis=1),
                            keyframe_phase=0.5, keyframe_tool=np.array([0.5, 0.0, 0.0]), keyframe_obj=np.array([0.6, 0, 0]),
                            popsize=6, iterations=2, steps=10, beta=0.01, w_goal=1.0, w_key_tool=0.5, w_key_obj=2.0,
                            low=lo, high=hi, w_bounds=10.0, reach=lambda tv: np.abs(tv[:, 1]), w_reach=3.0, sigma0=0.8)
    opt = TrajectoryOptimizer(setup, FakeRollouts(), {}, space, robustness=lambda tv, st: 1.0 + tv[:, 0])
    traj = opt.vp.ask()
    cost, terms, _, _ = opt.evaluate(traj)
    for i in range(len(cost)):
        parts = opt.cost_terms({k: float(np.asarray(v)[i]) for k, v in terms.items()})
        assert set(parts) == {"goal", "key_tool", "key_obj", "robustness", "bounds", "reach"}
        assert sum(parts.values()) == pytest.approx(cost[i], rel=1e-12)
        assert parts["robustness"] == pytest.approx(-0.01 * terms["robustness"][i])
        assert parts["key_obj"] == pytest.approx(2.0 * terms["key_obj"][i])
    best = opt.run()
    assert sum(best.cost_terms.values()) == pytest.approx(best.cost, rel=1e-12)


# ---------------------------------------------------------------------------------------------- #
# Resuming a many-plan study with a sweep
# ---------------------------------------------------------------------------------------------- #
def _fake_plan(task: str, method: str, seed: int, **_):
    """A short TapePulling plan (the umbrella pulled 4 cm toward the goal in 10 steps of 25 ms), its
    speed varying with the seed so that plans differ."""
    spec = load_task(task)
    names = spec.tool_space.names
    nominal = spec.tool_space.nominal
    q0 = np.array([{"x": nominal[0, 3], "y": nominal[1, 3]}.get(n, 0.0) for n in names])
    steps, dt = 10, 0.025 + 0.005 * seed
    values = np.repeat(q0[None], steps + 1, 0)
    values[:, names.index("x")] -= 0.04 * np.linspace(0, 1, steps + 1)
    timed = TimedTrajectory.from_tool_values(spec, np.arange(steps + 1) * dt, values)
    key = SimpleNamespace(value=0.1 * seed, tool_values=q0, obj_state=None,
                          per_tool={"umbrella": SimpleNamespace(value=0.1 * seed)})
    traj = SimpleNamespace(cost=1.0, terms={"goal": 0.9, "robustness": 5.0},
                           cost_terms={"goal": 0.9, "robustness": -0.01 * 5.0, "bounds": 0.15})
    return Plan(task, study.METHOD_BASE[method], seed, "umbrella", key, timed, traj, None, {"cost": 1.0}, {})


def test_many_plans_with_a_sweep_resume_without_recomputing(tmp_path, monkeypatch):
    from maniskill_tooluse.evaluation import episodes

    planned, evaluated = [], []
    monkeypatch.setattr(study_parts, "make_plan", lambda task, method, seed, **kw: planned.append((method, seed))
                        or _fake_plan(task, method, seed))
    orig = episodes.DisturbedEpisodes.run_many
    budget = {"left": None}

    def counted(self, n, *, reading=None, **kw):
        if budget["left"] is not None:
            if budget["left"] == 0:
                raise KeyboardInterrupt
            budget["left"] -= 1
        evaluated.append((self.scene_seed, reading.key, n))
        return orig(self, n, reading=reading, **kw)
    monkeypatch.setattr(episodes.DisturbedEpisodes, "run_many", counted)

    grid = [Reading("physics_step", 2.0), Reading("control_period", 1.0), Reading("plan_step", 0.5)]

    def run():
        parts = Parts(tmp_path, {"task": "TapePulling", "budget_scale": 0.01}, quiet=True)
        return study.run_method("TapePulling", "norob", runs=0, episodes=3, seed=0, plan_seeds=[0, 1],
                                durations=["control_period", "plan_step"], sweep=grid, sweep_episodes=2, parts=parts)

    budget["left"] = 3          # plan 0's two readings and one grid point, then Ctrl-C
    with pytest.raises(KeyboardInterrupt):
        run()
    assert planned == [("norob", 0)] and len(evaluated) == 3
    budget["left"] = None
    planned.clear()
    evaluated.clear()
    r = run()
    # plan 0 is not planned again, nor its finished readings; the grid point equal to the primary reading
    # takes the primary's first 2 episodes
    assert planned == [("norob", 1)]
    assert evaluated == [(0, "plan_step-x0.5", 2), (1, "control_period-x1", 3), (1, "plan_step-x1", 3),
                         (1, "physics_step-x2", 2), (1, "plan_step-x0.5", 2)]
    assert [p.seed for p in r.evaluated] == [0, 1]
    for p in r.plans:
        assert set(p.sweep) == {g.key for g in grid}
        assert p.sweep["control_period-x1"]["episodes"] == p.readings["control_period-x1"]["episodes"][:2]
        assert p.plan["cost_terms"]["robustness"] == pytest.approx(-0.05)
        assert p.plan["undisturbed_repeat_max_deviation_m"] == 0.0
    # a third run computes nothing
    planned.clear()
    evaluated.clear()
    again = run()
    assert planned == [] and evaluated == []
    assert over_plans(again)["end"]["mean"] == pytest.approx(over_plans(r)["end"]["mean"])
    assert over_plans(again, "physics_step-x2", sweep=True)["end"]["n"] == 2


def test_per_tool_plans_have_parts_of_their_own(tmp_path, monkeypatch):
    """The Fig. 5 study's plans (one per tool, seed 0) do not resume the main study's plan of seed 0."""
    from maniskill_tooluse.evaluation import episodes

    monkeypatch.setattr(study_parts, "make_plan", lambda task, method, seed, **kw: _fake_plan(task, method, seed))
    calls = []
    orig = episodes.DisturbedEpisodes.run_many
    monkeypatch.setattr(episodes.DisturbedEpisodes, "run_many",
                        lambda self, n, **kw: calls.append(kw["reading"].key) or orig(self, n, **kw))
    parts = Parts(tmp_path, {"task": "TapePulling", "budget_scale": 0.01}, quiet=True)
    study.run_method("TapePulling", "mee", runs=0, episodes=1, seed=0, plan_seeds=[0], parts=parts)
    out = study.run_per_tool("TapePulling", episodes=1, seed=0, parts=parts)
    assert len(calls) == 1 + len(out) == 4
    names = {p.stem for p in parts.dir.glob("*.pkl")}
    for tool in out:
        assert {f"plan-pertool-mee-{tool}-s0", f"reference-pertool-mee-{tool}-s0",
                f"eval-pertool-mee-{tool}-s0-control_period-x1-n1-d0"} <= names


def test_a_share_is_reported_with_its_interval_inside_0_and_1():
    """Two plans losing 0 and 1 of their episodes: the t-interval's half-width (12.7 · 0.707 / √2 = 6.35)
    reaches far past both ends; the text gives the share's possible range instead."""
    from maniskill_tooluse.evaluation.report import share_interval
    from maniskill_tooluse.evaluation.study import t_interval

    st = t_interval([0.0, 1.0])
    assert st["ci"] == pytest.approx(6.353, abs=1e-3)
    assert share_interval(st) == "50% [0%, 100%]"
    assert share_interval(t_interval([0.2, 0.3, 0.25])) == "25% [13%, 37%]"
    assert share_interval(t_interval([0.4])) == "40%"


def test_the_parts_key_follows_the_networks_contents_not_their_file_times(tmp_path, monkeypatch):
    """A fresh clone (new file times, the same networks) finds the committed parts; a retrained network
    (new bytes) does not."""
    import os

    net = tmp_path / "models" / "TapePulling" / "umbrella" / "mee.pt"
    net.parent.mkdir(parents=True)
    net.write_bytes(b"weights v1")
    monkeypatch.setenv("TOOLUSE_MODELS_DIR", str(tmp_path / "models"))
    options = {"task": "TapePulling", "budget_scale": 1.0}
    first = Parts(tmp_path / "out", options, quiet=True).dir
    os.utime(net, ns=(1_000_000_000, 1_000_000_000))          # as a checkout would leave it: another time
    assert Parts(tmp_path / "out", options, quiet=True).dir == first
    net.write_bytes(b"weights v2")
    os.utime(net, ns=(1_000_000_000, 1_000_000_000))
    assert Parts(tmp_path / "out", options, quiet=True).dir != first


def test_a_crashed_plan_is_planned_again_by_the_next_run_a_planning_failure_is_not(tmp_path, monkeypatch):
    """A crash (here a worker pool lost, as a killed worker leaves it) is not kept as a part: resuming
    plans that seed again; a PlanningError (the seed has no feasible plan) is kept and not retried."""
    from concurrent.futures.process import BrokenProcessPool

    from maniskill_tooluse.planning.errors import PlanningError

    calls, outcome = [], {0: "crash", 1: "infeasible"}

    def make_plan(task, method, seed, **kw):
        calls.append(seed)
        if outcome.get(seed) == "crash":
            raise BrokenProcessPool("A process in the process pool was terminated abruptly")
        raise PlanningError(f"seed {seed}: no feasible keyframe")
    monkeypatch.setattr(study_parts, "make_plan", make_plan)

    def run():
        parts = Parts(tmp_path, {"task": "TapePulling", "budget_scale": 0.01}, quiet=True)
        return study.run_method("TapePulling", "norob", runs=0, episodes=2, seed=0, plan_seeds=[0, 1], parts=parts)

    first = run()
    assert calls == [0, 1]
    assert "planning crashed: BrokenProcessPool" in first.plans[0].error
    assert "no feasible keyframe" in first.plans[1].error
    calls.clear()
    run()
    assert calls == [0]                     # the crash is retried, the deterministic failure resumed
