"""An infeasible keyframe says why (issue 24): per tool, which constraint rejected its best candidates,
in the optimizer's result, `tooluse-run`'s summary and error, and the recording."""
import numpy as np

from maniskill_tooluse.planning.keyframe import KeyframeOptimizer, KeyframeSpace, tool_lines
from maniskill_tooluse.planning.objective import CONSTRAINTS
from test_keyframe import TOOLS, FakeSpace, FakeSpec


class Objective:
    """Tool a is fine; tool b's object always sits in the tool (collision 0.01 m); tool c is out of
    reach wherever x < 2 (never, in x's bounds [-1, 1]), and in collision where y > 0."""

    def __call__(self, idx, tv, obj):
        n = len(idx)
        self.last_parts = {c: np.zeros(n) for c in CONSTRAINTS}
        b, c = idx == 1, idx == 2
        self.last_parts["collision"][b] = 0.01
        self.last_parts["reach"][c] = 2.0 - tv[c, 0]
        self.last_parts["collision"][c] = np.maximum(tv[c, 1], 0.0)
        score = np.where(idx == 0, 1.0 - np.sum(tv ** 2, axis=1), 0.0)
        return score, sum(self.last_parts.values())


def test_the_optimizer_says_which_constraint_rejected_each_infeasible_tool():
    space = KeyframeSpace(FakeSpec, TOOLS, FakeSpace, {t: np.eye(4) for t in TOOLS}, object_state=np.zeros(3))
    r = KeyframeOptimizer(space, Objective(), popsize=40, sigma0=0.3, seed=0).run(8)
    assert r.tool == "a" and r.feasible
    a, b, c = (r.per_tool[t] for t in TOOLS)
    assert a.reason() == "" and a.rejected is None
    assert b.rejected["collision"] == b.rejected_of == 20 and sum(b.rejected.values()) == 20
    assert b.reason() == "collision 20/20 of its best candidates"
    # every candidate of c is out of reach (x < 2 throughout x's bounds); CMA-ES soon stops drawing c,
    # so it may have fewer than 20 candidates to explain it, but reach rejected each of them and comes first
    assert 0 < c.rejected_of == min(20, c.evaluations) and c.rejected["reach"] == c.rejected_of
    assert c.reason().startswith(f"reach {c.rejected_of}/{c.rejected_of}")
    lines = tool_lines(r, "mee")
    assert lines[0].startswith("tools       a: ") and "b: infeasible (collision 20/20 of its best candidates)" in lines[0]
    assert f"c: infeasible (reach {c.rejected_of}/{c.rejected_of}" in lines[0]
    assert lines[1].startswith("chosen      a  (keyframe robustness ") and "the only tool with a feasible keyframe" in lines[1]


def test_tooluse_run_without_a_tool_that_reaches_says_reach_in_its_error_and_its_recording(tmp_path, capsys):
    """TapePulling's roll lies beyond the Panda's reach with the cloth hanger and the mug tree (the
    paper: only the umbrella reaches it): no feasible keyframe, and the error and the recording say that
    reach rejected every tool's best candidates."""
    from maniskill_tooluse.recording.replay import read_recording
    from maniskill_tooluse.run import main as run_main

    code = run_main(["--task", "TapePulling", "--method", "norob", "--tools", "cloth_hanger,mug_tree",
                     "--budget-scale", "0.05", "--no-progress", "--workers", "1", "--logs-dir", str(tmp_path),
                     "--run-id", "noreach"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "no feasible keyframe" in err and "cloth_hanger: reach 20/20" in err and "mug_tree: reach 20/20" in err
    rec = read_recording(tmp_path / "noreach.rrd")
    ev = [e for e in rec.events if e.kind == "keyframe_infeasible"]
    assert len(ev) == 1
    rejected = ev[0].data["rejected"]
    assert rejected["mug_tree"]["rejected"]["reach"] == 20 and rejected["mug_tree"]["of"] == 20
