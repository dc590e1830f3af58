"""The walks below the start's energy that MEE labels try first (``BottleneckSearch._walk``).

A walk's escape is a proof that Q_mee = 0, so it must be a real one: here each is re-checked
independently — by hand-written geometry on an analytic case, and on the tasks by FCL (exact
primitives, not the numba checker the search used) at a quarter of the search's resolution, with the
energy recomputed by the task's EnergyField. Walks must also leave held starts to the roadmap.
"""
import dataclasses

import numpy as np
import pytest

from maniskill_tooluse.geometry.registry import load_object, load_tool
from maniskill_tooluse.robustness.search.bottleneck import BottleneckSearch, CostField, SearchParams, WalkParams
from maniskill_tooluse.robustness.cspace import Box, ObjectCSpace
from maniskill_tooluse.robustness.labels.dataset import load_label_config, sample_start
from maniskill_tooluse.robustness.collision.fcl_checker import FclCollisionChecker
from maniskill_tooluse.robustness.problem import EscapeProblem
from maniskill_tooluse.tasks.spec import load_task
from test_reference_cases import ball, box_distance, shell_distance

WALKS = dict(steps=80, walks=8, candidates=16, down=0.1)


def dense(space, path, step):
    """The path's states at most ``step`` metres of displacement apart (ends included)."""
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        n = int(np.ceil(space.displacement_bound(a[None], b[None])[0] / step)) + 1
        t = np.arange(1, n + 1) / n
        out.append(space.interpolate(np.repeat(a[None], n, 0), np.repeat(b[None], n, 0), t))
    return np.concatenate(out)


def test_a_ball_on_a_table_rolls_off_the_edge_at_zero_energy():
    """A 1 N ball resting on a 40 cm square table top: it can leave at its own height, so Q_mee = 0
    exactly, and a walk proves it before any roadmap round (walk steps are at most half the ball's
    radius, 1 cm: the walks get 200 steps for the 35 cm)."""
    r, res = 0.02, 0.005
    lo, hi = np.array([[-0.2, -0.2, -0.05]]), np.array([[0.2, 0.2, 0.0]])
    space = ObjectCSpace(ball(r), "r3")

    def cost(s):
        return np.where(box_distance(s, lo, hi) > r, s[:, 2], np.inf)

    def escaped(s):
        return np.hypot(s[:, 0], s[:, 1]) > 0.35

    start = np.array([0.05, -0.03, r + 1e-3])
    box = Box(np.array([-0.5, -0.5, -0.3]), np.array([0.5, 0.5, 0.3]))
    for seed in range(3):
        params = SearchParams(resolution=res, time_budget=20.0, walk=WalkParams(**dict(WALKS, steps=200)))
        field = CostField(cost, lambda s: s[:, 2], lambda s: box_distance(s, lo, hi) - r, walkable=True)
        res_ = BottleneckSearch(space, field, escaped, box, start, params, np.random.default_rng(seed)).run()
        assert res_.escaped and res_.rounds == 0          # the walks answered
        assert res_.value <= params.tol_abs
        pts = dense(space, res_.path, res / 4)
        assert np.all(box_distance(pts, lo, hi) > r)      # never inside the table (hand-written distance)
        assert np.all(pts[:, 2] <= start[2] + params.tol_abs)
        assert escaped(res_.path[-1:])[0]


def test_walks_leave_a_ball_in_a_bowl_to_the_roadmap():
    """The bowl of the reference cases with walks on: no walk can climb out, and the answer stays the
    analytic lift to the rim (0.12 J minus the 1 mm gap, ± 3 %)."""
    R, t, r = 0.12, 0.01, 0.03
    c = np.array([0.0, 0.0, 0.2])
    space = ObjectCSpace(ball(r), "r3")

    def cost(s):
        return np.where(shell_distance(s, c, R, t) > r, s[:, 2], np.inf)

    box = Box(c - [0.25, 0.25, 0.25], c + [0.25, 0.25, 0.12])
    start = c - [0, 0, R - r - 1e-3]
    params = SearchParams(resolution=0.005, time_budget=20.0, walk=WalkParams(**WALKS))
    s = BottleneckSearch(space, CostField(cost, lambda s: s[:, 2], walkable=True), lambda s: s[:, 2] < c[2] - R - t - r,
                         box, start, params, np.random.default_rng(0))
    res = s.run()
    assert res.rounds > 0
    assert res.value == pytest.approx(R - 1e-3, rel=0.03)


@pytest.mark.parametrize("task,tool", [("TapePulling", "umbrella"), ("FishScooping", "shovel"),
                                       ("ScissorsHanging", "treble_hook")])
def test_walk_escapes_in_the_tasks_are_collision_free_and_never_climb(task, tool):
    spec = load_task(task)
    cfg = load_label_config(spec.name)
    pr = EscapeProblem(spec, load_object(spec.object), load_tool(tool))
    fcl = FclCollisionChecker(pr.obj, pr.tool)
    params = dataclasses.replace(cfg.search, walk=dataclasses.replace(cfg.search.walk, **WALKS))
    proved = 0
    for i in range(12):
        rng = np.random.default_rng([7, i])
        _, start, _ = sample_start(pr, rng, cfg.max_draws)
        s = BottleneckSearch(pr.space, pr.mee_field(), pr.escaped, pr.search_box(), start, params, rng)
        walk = s._walk()
        if walk is None:
            continue
        proved += 1
        path = s.states[walk[0]]
        pts = dense(pr.space, path, params.resolution / 4)
        lp = pr.obj.fk(pr.space.root_poses(pts), pr.space.joints(pts) if pr.space.dof else None)
        assert not fcl.collides(lp, pr.tool_pose).any()
        e = pr.energy_field(lp, pr.space.joints(pts) if pr.space.dof else None)
        assert e.max() <= e[0] + params.tol_abs
        assert pr.escaped(path[-1:])[0]
    assert proved >= 3   # most random starts are not held: the test must have checked some walks


@pytest.mark.parametrize("task,tool", [("TapePulling", "umbrella"), ("ScissorsHanging", "slatwall_hook")])
def test_pcc_walk_escapes_keep_the_start_clearance_less_the_tolerance(task, tool):
    """A PCC walk that gets out settles the label as no partial cage, so it must never come closer to
    the tool than the start's clearance less the tolerance: checked by FCL distances at a quarter of
    the search's resolution."""
    spec = load_task(task)
    cfg = load_label_config(spec.name)
    pr = EscapeProblem(spec, load_object(spec.object), load_tool(tool))
    fcl = FclCollisionChecker(pr.obj, pr.tool)
    params = dataclasses.replace(cfg.search, walk=dataclasses.replace(cfg.search.walk, **WALKS))
    field = pr.clearance_field(cfg.pcc_tol)
    assert field.walkable and not pr.clearance_field().walkable   # insertion paths take no walks
    proved = 0
    for i in range(12):
        rng = np.random.default_rng([8, i])
        _, start, _ = sample_start(pr, rng, cfg.max_draws)
        s = BottleneckSearch(pr.space, field, pr.escaped, pr.search_box(), start, params, rng)
        walk = s._walk()
        if walk is None:
            continue
        proved += 1
        pts = dense(pr.space, s.states[walk[0]], params.resolution / 4)
        lp = pr.obj.fk(pr.space.root_poses(pts), pr.space.joints(pts) if pr.space.dof else None)
        # No state closer to the tool than the start's clearance less the tolerance, by FCL's signed
        # distance (which agrees with the numba checker's to ~0.1 mm: test_collision_agreement).
        eps_col = float(pr.clearance(start[None])[0])
        assert not fcl.collides(lp, pr.tool_pose, margin=eps_col - cfg.pcc_tol - 2e-4).any()
        assert pr.escaped(pts[-1:])[0]
    assert proved >= 3


def test_a_pcc_label_that_a_walk_settles_is_no_partial_cage():
    """The slatwall hook's starts 29, 42 and 56 (dataset seed 0): walks get out keeping the start's
    clearance less the tolerance, to within the search's numeric slack — by definition no partial cage.
    Labelled with a test that ignored that slack, they had come out partially caged by a fraction of a
    micrometre (ε_col − ε_min − tol of 0.4, 0.01 and 0.2 µm). Those starts were drawn without the
    wall as a fixture of the escape problem, so the problem here leaves it out too."""
    from maniskill_tooluse.robustness.labels.dataset import label_row

    spec = load_task("ScissorsHanging")
    cfg = load_label_config(spec.name)
    pr = EscapeProblem(spec, load_object(spec.object), load_tool("slatwall_hook"), fixtures=[])
    for index in (29, 42, 56):
        row = label_row(pr, cfg, "pcc", 0, index)
        assert row["rounds"] == 0                      # the walks answered
        assert row["start_cost"] - row["bottleneck"] <= cfg.pcc_tol + cfg.search.tol_abs
        assert not row["caged"] and np.isnan(row["value"])


def test_a_given_escape_answers_when_the_walks_do_not_and_only_then():
    """``escape_source``: asked once, after walks that fail (a ball in a bowl cannot leave at its own
    height), its path is the answer with no roadmap round and no restart; when the walks settle the
    answer (a ball on a table top) it is never asked."""
    r = 0.02
    space = ObjectCSpace(ball(r), "r3")
    box = Box(np.array([-0.5, -0.5, -0.3]), np.array([0.5, 0.5, 0.3]))
    params = SearchParams(resolution=0.005, time_budget=20.0, restarts=2, walk=WalkParams(**dict(WALKS, steps=40)))
    asked = []

    def source(level):
        asked.append(level)
        return 0.3, np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.3], [0.6, 0.0, 0.3]])

    def escaped(s):
        return np.hypot(s[:, 0], s[:, 1]) > 0.35

    # At the bottom of a hemispherical bowl (inner radius 0.1 m, rim at z = 0): every move climbs.
    def bowl(s):
        return np.where(shell_distance(s, np.zeros(3), 0.1, 0.01) > r, s[:, 2], np.inf)
    field = CostField(bowl, lambda s: s[:, 2], walkable=True)
    start = np.array([0.0, 0.0, -0.1 + r + 1e-3])
    res = BottleneckSearch(space, field, escaped, box, start, params, np.random.default_rng(0), escape_source=source).run()
    assert res.source == "given" and res.bottleneck == 0.3 and res.rounds == 0
    assert asked == [pytest.approx(start[2] + params.tol_abs)]
    # A table top: the walks prove Q_mee = 0 and the source is not asked.
    lo, hi = np.array([[-0.2, -0.2, -0.05]]), np.array([[0.2, 0.2, 0.0]])
    table = CostField(lambda s: np.where(box_distance(s, lo, hi) > r, s[:, 2], np.inf), lambda s: s[:, 2], walkable=True)
    asked.clear()
    longer = dataclasses.replace(params, walk=dataclasses.replace(params.walk, steps=200))
    res = BottleneckSearch(space, table, escaped, box, np.array([0.05, -0.03, r + 1e-3]), longer,
                           np.random.default_rng(0), escape_source=source).run()
    assert res.source == "walk" and res.value <= params.tol_abs and asked == []
