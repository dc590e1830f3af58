"""A ball and a cube in an open cup of boxes escape over the rim: their minimum escape energy is the
lift to the rim, Q_mee = m g (rim − floor − 1 mm) = 44 mJ for a 1 N object (``cup_cases``).

Every task's label budgets must find it (a budget whose walks starve the roadmap once called the ball
caged, the most robust value there is); the sampling box must hold the escape over the rim (BIT*
samples only there); a label that runs out of budget says so instead of calling the object caged.
"""
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from cup_cases import EXPECTED, HEIGHT, INNER, WALL, closed_cup, problem, problem_r3, start
from maniskill_tooluse.robustness.search.bottleneck import BottleneckSearch, SearchParams
from maniskill_tooluse.robustness.cspace import Box
from maniskill_tooluse.robustness.labels.dataset import load_label_config
from maniskill_tooluse.robustness.labels.label import label_mee, label_pcc

TASKS = ["TapePulling", "ScissorsHanging", pytest.param("FishScooping", marks=pytest.mark.slow)]


def within(value: float, expected: float = EXPECTED, rel: float = 0.02) -> None:
    """An escape's checked path is an upper bound (to the edges' check spacing, under 0.1 mJ here) and
    within ``rel`` of the analytic value."""
    assert expected - 1e-4 <= value <= expected * (1 + rel), (value, expected)


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("obj", ["ball", "cube"])
def test_every_tasks_label_budget_lifts_the_object_over_the_rim(task, obj):
    """With the task's search budgets (configs/labels.yaml: walks, restarts, descent; its routes and
    simulator pushes belong to its own pair and do not apply here) the label is the lift to the rim.
    FishScooping's walks (48 batches of 480 steps) spent more than its budget left the roadmap: one
    round, and the ball came out caged on every seed (issue 24).

    The cube's cheapest escape crosses the wall at exactly rim + a, flat face down; before the
    descent's `drop` and `densify` moves its labels lay 0.7-5.3 % above (a vertex tilted by a few
    degrees sits a millimetre higher, its long edges held it up). Measured with them (2026-12-18):
    cube tape budget at most +1.1 % over 16 seeds, scissors +0.04 % over 8, fish +0.21 % over 4; the
    ball at most +0.02 %."""
    cfg = load_label_config(task)
    lab = label_mee(problem(obj), start(obj), cfg.search, np.random.default_rng(0))
    assert not lab.caged and not lab.budget_out
    within(lab.value)


@pytest.mark.parametrize("seed", [1, 2, 5, 12])
def test_the_cube_is_within_2_percent_on_other_seeds_with_the_tape_budget(seed):
    """The seeds whose cube labels lay highest before the descent's new moves (tape budget: +1.1 to
    +3.1 %), now within 2 % (measured +0.6 / +0.4 / +0.8 / +1.1 %)."""
    lab = label_mee(problem("cube"), start("cube"), load_label_config("TapePulling").search,
                    np.random.default_rng(seed))
    within(lab.value)


def test_a_dropped_candidate_rests_just_above_what_supports_it():
    """`drop` lowers a free candidate along -z by the most of the depth that stays free: the cube 5 mm
    above the cup's floor (flat) comes to rest within the bisection's step (depth / 2^6) above it, its
    orientation unchanged, and so does the start (1 mm above it); one inside the wall is not moved."""
    pr = problem("cube")
    s = BottleneckSearch(pr.space, pr.mee_field(), pr.escaped, pr.search_box(), start("cube"),
                         load_label_config("TapePulling").search, np.random.default_rng(0))
    x = start("cube").copy()
    floor_rest = x[2] - 1e-3                       # the start is 1 mm above the floor (cup_cases.GAP)
    above = x.copy()
    above[2] = floor_rest + 5e-3
    inside = x.copy()
    inside[0] = INNER / 2 + WALL / 2               # the cube's centre in the wall: colliding
    depth = 8e-3
    out = s._drop(np.stack([above, x, inside]), depth)
    assert floor_rest <= out[0, 2] <= floor_rest + depth / 2 ** 6 + 1e-12
    np.testing.assert_array_equal(out[0, 3:], above[3:])
    assert floor_rest <= out[1, 2] <= floor_rest + depth / 2 ** 6 + 1e-12   # its 1 mm of room taken
    np.testing.assert_array_equal(out[2], inside)


def test_densify_halves_the_long_edges_at_the_peak_only():
    """Midpoints go into the edges within two of the highest vertex that are longer than twice the
    resolution; a path without such an edge there is left alone (None)."""
    pr = problem("ball")
    params = load_label_config("TapePulling").search
    s = BottleneckSearch(pr.space, pr.mee_field(), pr.escaped, pr.search_box(), start("ball"), params,
                         np.random.default_rng(0))
    x0 = start("ball")
    z = [0.02, 0.03, 0.045, 0.055, 0.045, 0.03, 0.02, 0.019]   # peak at vertex 3 (free: above the rim
    path = np.repeat(x0[None], len(z), 0)                       # at x = 0.08, outside the cup)
    path[:, 0] = 0.08
    path[:, 2] = z
    dense = s._densify_at_peak(path, s.field.cost(path))
    # edges 1-2, 2-3, 3-4, 4-5 (within two of vertex 3) are 10-15 mm > 2 x 3 mm: four midpoints
    assert len(dense) == len(path) + 4
    np.testing.assert_allclose(dense[[0, 1, 3, 5, 7, 9, 10, 11]], path)
    np.testing.assert_allclose(dense[2, 2], (z[1] + z[2]) / 2)
    short = path.copy()
    short[:, 2] = 0.02 + 1e-3 * np.arange(len(z))              # every edge 1 mm
    assert s._densify_at_peak(short, s.field.cost(short)) is None


def test_walks_that_spend_the_budget_leave_the_roadmap_its_whole_budget():
    """Walks that spend more than the roadmap's share (here 24 batches of 200 steps against TapePulling's
    150 k evaluations) leave the roadmap its whole budget after them: the ball escapes at the rim. Before,
    the roadmap stopped after its first round with the ball 'caged'."""
    pr = problem("ball")
    tape = load_label_config("TapePulling").search
    base = dataclasses.replace(tape, walk=dataclasses.replace(tape.walk, batches=24, steps=200))
    share = base.max_evals * (1 - base.descent.share)
    s = BottleneckSearch(pr.space, pr.mee_field(), pr.escaped, pr.search_box(), start("ball"), base,
                         np.random.default_rng(0))
    r = s.run()
    assert s._pre_evals > (1 - base.roadmap_share) * share     # the walks alone overspent the share
    assert r.escaped and r.rounds >= base.min_rounds
    within(r.value)
    assert r.cost_evals - s._pre_evals >= base.roadmap_share * share


def test_walks_within_the_share_leave_the_budget_as_it_was():
    """The rule acts only where the walks would starve the roadmap: a search whose walks spent less than
    (1 - roadmap_share) of the budget stops where it always did, whatever roadmap_share is."""
    pr = problem("ball")
    base = load_label_config("ScissorsHanging").search
    out = []
    for share in (0.05, 0.5):
        p = dataclasses.replace(base, roadmap_share=share, restarts=1)
        s = BottleneckSearch(pr.space, pr.mee_field(), pr.escaped, pr.search_box(), start("ball"), p,
                             np.random.default_rng(3))
        r = s.run()
        assert s._pre_evals <= (1 - 0.5) * p.max_evals * (1 - p.descent.share)
        out.append((r.value, r.cost_evals, r.nodes, r.rounds))
    assert out[0] == out[1]


@pytest.mark.parametrize("metric", ["mee", "pcc"])
def test_a_label_cut_short_by_the_time_cap_is_out_of_budget_not_caged(metric):
    """A ball shut in the cup (a lid on it) is caged: with its budget the label says so (MEE q_c = 1;
    PCC a complete cage, hence a partial one). Stopped by the time cap after one round, before its
    roadmap had its share, the same search proves nothing: the label is ``budget_out``, not caged, its
    value NaN."""
    pr = problem("ball", closed_cup())
    label = label_mee if metric == "mee" else label_pcc
    full = dataclasses.replace(load_label_config("TapePulling").search, max_evals=40000, max_nodes=8000)
    lab = label(pr, start("ball"), full, np.random.default_rng(0))
    assert lab.caged and "budget_out" not in lab.as_row()
    assert np.isinf(lab.value) if metric == "mee" else lab.value == 0.0
    cut = dataclasses.replace(full, time_budget=1e-4)
    lab = label(pr, start("ball"), cut, np.random.default_rng(0))
    assert lab.budget_out is True and not lab.caged and np.isnan(lab.value)
    assert lab.as_row()["budget_out"] is True


def old_box(pr) -> Box:
    """The sampling box before issue 24: the tool's box grown by the object's radius (down to the escape
    depth)."""
    r = pr.space.radius
    low, high = pr.tool_low - r, pr.tool_high + r
    low[2] = min(low[2], pr.tool_low[2] - pr.spec.escape.below - r)
    return Box(low, high)


def test_the_sampling_box_holds_the_escape_over_the_rim_and_beside_the_cup():
    """For the ball (radius r) the box reaches r + max(r, 5 mm) beyond the cup on every side and above
    the rim: room to pass over the rim and down beside the wall with r to spare. The old box ended at
    the rim plus r and at the outer wall plus r, exactly where the ball's centre touches the cup."""
    pr = problem("ball")
    r = pr.space.radius
    assert pr.pass_depth() == pytest.approx(r, abs=1e-12)
    box = pr.search_box()
    outer = INNER / 2 + WALL
    assert box.high[2] == pytest.approx(HEIGHT + 2 * r)
    np.testing.assert_allclose(box.high[:2], [outer + 2 * r] * 2)
    np.testing.assert_allclose(box.low[:2], [-outer - 2 * r] * 2)
    assert box.low[2] == pytest.approx(-0.05 - r)
    assert old_box(pr).high[2] == pytest.approx(HEIGHT + r)
    # the cube: its least extent below its centre is its half-size (a face down)
    cube = problem("cube")
    assert cube.pass_depth() == pytest.approx(0.012, abs=1e-9)


@pytest.mark.parametrize("task", ["TapePulling", "FishScooping", "ScissorsHanging"])
def test_the_shipped_objects_keep_their_sampling_box(task):
    """The tape roll, the fish and the scissors lying flat pass far inside the old box: the rule leaves
    their box (hence their labels' roadmaps) as it was, for every tool and a few tool configurations."""
    from maniskill_tooluse.geometry.registry import load_object, load_tool
    from maniskill_tooluse.robustness.problem import EscapeProblem
    from maniskill_tooluse.tasks.spec import load_task

    spec = load_task(task)
    rng = np.random.default_rng(0)
    for tool in spec.tools:
        pr = EscapeProblem(spec, load_object(spec.object), load_tool(tool))
        for values in pr.sample_tool_values(3, rng):
            pr.set_tool(values)
            r = pr.space.radius
            old_low, old_high = pr.tool_low - r, pr.tool_high + r
            box = pr.search_box()
            np.testing.assert_array_equal(box.high[2], old_high[2])
            if not (pr.space.base == "se2" or pr.floor_blocks_fall()):
                np.testing.assert_array_equal(box.high[:2], old_high[:2])
                np.testing.assert_array_equal(box.low[:2], old_low[:2])


def test_bitstar_escapes_the_cup_within_5_percent_at_3_s():
    """The paper's method on the ball (its C-space the centre's position: a ball's turns change
    nothing): within 5 % of the lift to the rim in 3 s (measured 0.8-1.7 %). In the old box it never got
    out: the box ended where the ball's centre touches the cup."""
    from maniskill_tooluse.robustness.search.bitstar import bitstar_search

    pr = problem_r3()
    s0 = start("ball")[:3]
    for seed in range(2):
        r = bitstar_search(pr.space, pr.mee_field(), pr.escaped, pr.search_box(), s0, time_budget=3.0,
                           resolution=3e-3, seed=seed)
        assert r.escaped
        within(r.value, rel=0.05)
        assert np.isfinite(pr.mee_cost(r.path)).all()
    r = bitstar_search(pr.space, pr.mee_field(), pr.escaped, old_box(pr), s0, time_budget=1.0, resolution=3e-3, seed=5)
    assert not r.escaped


def test_out_of_budget_rows_are_saved_counted_by_the_summary_and_left_out_of_training(tmp_path):
    """A dataset whose rows mix labels with a verdict and one out of budget: the column survives the
    save whichever row comes first, the summary counts the row, and training never sees it."""
    from maniskill_tooluse.metric.train import load_arrays
    from maniskill_tooluse.datasets.labels import dataset_path, read_dataset, write_dataset
    from maniskill_tooluse.robustness.labels.summary import summary_rows, write_summary

    rng = np.random.default_rng(0)
    rows = {}
    for i in range(6):
        rows[i] = {"index": i, "tool_x": 0.55, "tool_y": 0.0, "tool_yaw": 0.0, "obj_x": 0.55 + rng.uniform(-0.05, 0.05),
                   "obj_y": rng.uniform(-0.05, 0.05), "obj_yaw": 0.0, "caged": False, "value": 0.0, "seconds": 0.1,
                   "start_cost": 0.0, "bottleneck": 0.0, "nodes": 1, "edges": 0, "evals": 1, "rounds": 0}
    rows[3].update(value=float("nan"), budget_out=True)
    path = dataset_path("TapePulling", "umbrella", "mee", tmp_path)
    path.parent.mkdir(parents=True)
    write_dataset(path, rows, {"task": "TapePulling"})
    table, _ = read_dataset(path)
    assert table.column("budget_out").to_pylist() == [None, None, None, True, None, None]
    row = next(r for r in summary_rows(tmp_path) if r["tool"] == "umbrella")
    assert row["mee"]["budget_out"] == 1 and row["mee"]["caged"] == 0
    assert "| out of budget |" in write_summary(tmp_path).read_text()
    _, x, caged, value, _ = load_arrays("TapePulling", "umbrella", "mee", tmp_path)
    assert len(x) == 5 and np.isfinite(value).all()


@pytest.fixture(scope="module")
def mesh_cup(tmp_path_factory):
    """The cup of boxes given as a mesh file and added through ``tooluse-add-tool`` (to a private copy
    of configs/), then loaded as any tool is: its convex pieces are CoACD's, checked against the mesh."""
    import os
    import shutil

    from cup_cases import write_cup_obj
    from maniskill_tooluse.config import REPO_ROOT
    from maniskill_tooluse.cli.add_tool import main as add_tool
    from maniskill_tooluse.geometry.registry import load_tool

    tmp = tmp_path_factory.mktemp("mesh_cup")
    shutil.copytree(REPO_ROOT / "configs", tmp / "configs")
    old = {k: os.environ.get(k) for k in ("TOOLUSE_CONFIG_DIR", "TOOLUSE_CACHE_DIR")}
    os.environ.update(TOOLUSE_CONFIG_DIR=str(tmp / "configs"), TOOLUSE_CACHE_DIR=str(tmp / "cache"))
    try:
        write_cup_obj(tmp / "cup.obj")
        assert add_tool(["--task", "ScissorsHanging", "--name", "mesh_cup", "--mesh", str(tmp / "cup.obj")]) == 0
        body = load_tool("mesh_cup")
    finally:
        for k, v in old.items():
            os.environ.pop(k, None) if v is None else os.environ.__setitem__(k, v)
    return body


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("obj", ["ball", "cube"])
def test_the_cup_added_from_a_mesh_is_labelled_as_the_cup_of_boxes(task, obj, mesh_cup):
    """The same cup through ``tooluse-add-tool``: its pieces lie within 1 mm of the mesh (so its rim
    within 1 mm of 5 cm: up to 1 mJ, 2.3 %, more for a 1 N object), and the labels with every task's
    budgets are the lift over the rim, within 2 % above the analytic 44 mJ (less the 1 mm the pieces
    may stand short of the rim) for the ball and the cube."""
    top = max(float(np.max(p.vertices[:, 2])) for _, p in mesh_cup.pieces)
    assert abs(top - HEIGHT) <= 1e-3
    cfg = load_label_config(task)
    lab = label_mee(problem(obj, mesh_cup), start(obj), cfg.search, np.random.default_rng(0))
    assert not lab.caged and not lab.budget_out
    expected = EXPECTED + (top - HEIGHT)     # the pieces' rim, where the mesh's is within the tolerance
    within(lab.value, expected)


def test_the_summary_names_the_budget_keys_a_dataset_was_not_labelled_with():
    """A dataset recorded with today's budget has no drift; one recorded before the descent's new moves
    (no ``drop``/``densify``) or with another ``max_evals`` is named with exactly those keys."""
    from maniskill_tooluse.robustness.labels.summary import budget_drift

    now = load_label_config("ScissorsHanging").raw
    assert budget_drift("ScissorsHanging", now) == []
    old = dict(now, descent={k: v for k, v in now["descent"].items() if k not in ("drop", "densify")},
               max_evals=now["max_evals"] // 2)
    assert budget_drift("ScissorsHanging", old) == ["descent.densify", "descent.drop", "max_evals"]
    assert budget_drift("ScissorsHanging", dict(now, routes={"digest": "another library"})) == []


@pytest.mark.parametrize("old, new, words", [("drop: 0.33", "drop: 1.5", ("drop", "1.5")),
                                              ("densify: true", "densify: 3", ("densify",)),
                                              ("drop: 0.33", "lift: 2", ("lift", "allowed", "drop, densify"))])
def test_a_bad_descent_key_is_refused_naming_it(tmp_path, old, new, words):
    """`descent.drop` is a share (0-1), `densify` a yes/no; an unknown key is named with the allowed ones."""
    src = (Path(__file__).resolve().parents[2] / "configs" / "labels.yaml").read_text()
    bad = src.replace(f"  {old} ", f"  {new} ", 1)
    assert bad != src
    path = tmp_path / "labels.yaml"
    path.write_text(bad)
    with pytest.raises(ValueError) as e:
        load_label_config("TapePulling", path)
    for w in words:
        assert w in str(e.value)
