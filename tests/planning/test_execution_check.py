"""The planner's execution check: of the VP-STO candidates, lowest cost first, the first whose execution
succeeds becomes the plan; with none succeeding, the lowest-cost one (``passed`` None).

The check is a stand-in whose verdicts the test sets, so the selection rule is checked against a
hand-written expectation; ``test_run.py`` covers the robot check through ``tooluse-run``."""
import numpy as np
import pytest

from maniskill_tooluse.execution.sim import PlanCheck, SimExecutor
from maniskill_tooluse.motion import TimedTrajectory
from maniskill_tooluse.planning.planner import Planner
from maniskill_tooluse.planning.trajectory import DIVERGED_COST, TrajectoryOptimizer, TrajectoryPlan


def _candidate(cost: float, duration: float) -> TrajectoryPlan:
    times = np.linspace(0.0, duration, 11)
    values = np.tile([0.30, 0.0, 0.0], (11, 1))
    return TrajectoryPlan(values=values, times=times, duration=duration, cost=cost, terms={})


def _check(verdicts: dict, calls: list):
    """A check whose verdict on a trajectory is looked up by its duration."""
    def check(tool, start, timed):
        calls.append((tool, start, round(float(timed.duration), 3)))
        return verdicts[round(float(timed.duration), 3)]
    return check


def test_first_succeeding_candidate_in_cost_order_is_chosen():
    calls = []
    verdicts = {1.0: (False, ""), 2.0: (False, "tracking"), 3.0: (False, "unreachable"), 4.0: (True, ""), 5.0: (True, "")}
    planner = Planner("TapePulling", "norob", tools=["umbrella"], use_reach=False, check=_check(verdicts, calls))
    cands = [_candidate(0.1 * i, float(i)) for i in range(1, 6)]
    chosen, timed, info = planner.checked("umbrella", {"state": 1}, cands)
    assert chosen is cands[3]
    assert timed.duration == pytest.approx(4.0)
    assert info["passed"] == 3 and [t["success"] for t in info["tried"]] == [False, False, False, True]
    assert info["tried"][1]["reason"] == "tracking" and "reason" not in info["tried"][0]
    assert calls == [("umbrella", {"state": 1}, float(i)) for i in range(1, 5)]   # stops at the first success


def test_no_succeeding_candidate_falls_back_to_the_lowest_cost():
    planner = Planner("TapePulling", "norob", tools=["umbrella"], use_reach=False,
                      check=_check({1.0: (False, ""), 2.0: (False, "")}, []))
    cands = [_candidate(0.1, 1.0), _candidate(0.2, 2.0)]
    chosen, timed, info = planner.checked("umbrella", None, cands)
    assert chosen is cands[0] and info["passed"] is None and len(info["tried"]) == 2


def test_ranked_candidates_are_distinct_lowest_cost_first_without_diverged_ones():
    opt = TrajectoryOptimizer.__new__(TrajectoryOptimizer)
    opt.history, opt.mean_history = [3.0, 2.0], [4.0, 3.0]
    a, b, c, d = (_candidate(0.5, 1.0), _candidate(0.2, 2.0), _candidate(0.5, 1.0), _candidate(DIVERGED_COST, 3.0))
    opt.candidates = [a, b, c, d]
    ranked = opt.ranked(5)
    assert ranked == [b, a] and ranked[0].history == [3.0, 2.0]
    assert opt.ranked(1) == [b]


def test_direct_plan_check_fails_a_still_tool_and_repeats_its_verdict():
    """A tool that stays where it starts leaves the roll where it lies, away from the goal: a failure
    (the task's evaluation, not the check's code, decides). A pull's verdict is the same every time:
    each check runs in a freshly built scene (PhysX contact caches do not carry over)."""
    ex = SimExecutor("TapePulling", "umbrella", seed=0, control="direct")
    ex.connect()
    start, p0 = ex.env.get_state_dict(), ex.env.tool_pose()
    assert not ex.env.evaluate()["success"]
    ex.close()
    still = TimedTrajectory(np.linspace(0.0, 1.0, 11), np.repeat(p0[None], 11, axis=0), "tool")
    poses = np.repeat(p0[None], 41, axis=0)
    poses[:, 0, 3] += np.linspace(0.0, 0.10, 41)
    pull = TimedTrajectory(np.linspace(0.0, 2.0, 41), poses, "tool")
    with PlanCheck("TapePulling", seed=0, control="direct") as first:
        fresh = first("umbrella", start, pull)          # the pull in a check that ran nothing before
    with PlanCheck("TapePulling", seed=0, control="direct") as check:
        assert check("umbrella", start, still) == (False, "")
        # after other executions in the same check (a still tool, then the pull itself) the verdict and
        # its reason are the fresh check's: nothing of an earlier execution reaches a later one
        assert check("umbrella", start, pull) == fresh
        assert check("umbrella", start, pull) == fresh


def test_unknown_check_control_is_a_clear_error():
    with pytest.raises(ValueError, match="control 'camera' unknown; allowed: robot, direct"):
        PlanCheck("TapePulling", control="camera")
