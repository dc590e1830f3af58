"""Keyframe CMA-ES on a synthetic problem with a known best tool and optimum."""
import numpy as np
import pytest

from maniskill_tooluse.planning.keyframe import KeyframeOptimizer, KeyframeSpace


class FakeSpec:
    """Two tool variables, no object variables (the object is pinned)."""

    class tool_space:
        variables = [type("V", (), {"name": "x", "low": -1.0, "high": 1.0}),
                     type("V", (), {"name": "y", "low": -1.0, "high": 1.0})]

    class object_space:
        bounds = []
        nominal = np.eye(4)


class FakeSpace:
    joint_bounds = np.zeros((0, 2))


TOOLS = ["a", "b", "c"]
# Tool b has the highest peak (1.0 at (0.3, -0.4)); a and c peak lower elsewhere. The disc
# x² + y² <= 0.6² is infeasible except... a reach-like constraint: x >= -0.5.
PEAKS = {0: (0.6, (-0.7, 0.7)), 1: (1.0, (0.3, -0.4)), 2: (0.8, (0.8, 0.8))}


def score(idx, tv, obj):
    s = np.zeros(len(idx))
    for i, (h, c) in PEAKS.items():
        m = idx == i
        s[m] = h * np.exp(-np.sum((tv[m] - c) ** 2, axis=1) / 0.1)
    violation = np.maximum(0.0, -0.5 - tv[:, 0])   # x must be >= -0.5: tool a's peak lies beyond it
    return s, violation


def run(seed):
    space = KeyframeSpace(FakeSpec, TOOLS, FakeSpace, {t: np.eye(4) for t in TOOLS}, object_state=np.zeros(3))
    return KeyframeOptimizer(space, score, popsize=100, sigma0=0.3, seed=seed).run(15, polish=5)


def test_finds_the_best_tool_and_its_optimum_in_19_of_20_runs():
    hits = 0
    for seed in range(20):
        r = run(seed)
        if r.tool == "b" and np.allclose(r.tool_values, [0.3, -0.4], atol=0.03) and r.feasible:
            hits += 1
    assert hits >= 19


def test_reports_every_tool_and_respects_the_constraint():
    r = run(0)
    assert set(r.per_tool) == set(TOOLS)
    assert all(b.evaluations > 0 for b in r.per_tool.values())
    assert r.per_tool["b"].value == pytest.approx(1.0, abs=0.01)
    # Tool a's best feasible configuration sits on the constraint x = -0.5, not at its peak.
    a = r.per_tool["a"]
    assert a.feasible and a.tool_values[0] >= -0.5 - 1e-9
    assert a.value < 0.6 * np.exp(-0.04 / 0.1) + 1e-6
    assert r.history == sorted(r.history)  # best so far never decreases


def test_tool_selector_splits_its_range_evenly():
    space = KeyframeSpace(FakeSpec, TOOLS, FakeSpace, {t: np.eye(4) for t in TOOLS}, object_state=np.zeros(3))
    np.testing.assert_array_equal(space.tool_index(np.array([0.0, 0.33, 0.34, 0.66, 0.67, 1.0])), [0, 0, 1, 1, 2, 2])


def test_anchored_keyframe_puts_the_object_within_the_anchor_and_encodes_back():
    """FishScooping anchors the fish where it lies: the tool's x and z coordinates of a keyframe vector
    place the fish's root inside the anchor box (unless the tool hits its bounds), and encoding the
    decoded keyframe gives back the vector's coordinates."""
    from maniskill_tooluse.geometry.registry import load_object, load_tool
    from maniskill_tooluse.planning.objective import Anchor
    from maniskill_tooluse.robustness.cspace import ObjectCSpace
    from maniskill_tooluse.tasks.spec import load_task

    spec = load_task("FishScooping")
    obj = load_object(spec.object)
    os_ = spec.object_space
    cs = ObjectCSpace(obj, os_.base, os_.z, os_.joint_bounds)
    work = {t: load_tool(t).info["frames"]["work"] for t in spec.tools}
    centre = np.array([0.486, 0.0, 0.01])
    anchor = Anchor((0, 1, 2), centre, np.array([0.03, 0.03, 0.05]))
    space = KeyframeSpace(spec, spec.tools, cs, work, anchor=anchor)
    assert sorted(space.anchored) == [0, 1]           # tool variables x and z; the tool has no y
    u = np.random.default_rng(0).random((500, space.dim))
    idx, tv, states = space.decode(u)
    root = cs.root_poses(states)[:, :3, 3]
    lo = np.array([b.low for b in space.tool_bounds])
    hi = np.array([b.high for b in space.tool_bounds])
    free = np.all((tv[:, [0, 1]] > lo[[0, 1]] + 1e-9) & (tv[:, [0, 1]] < hi[[0, 1]] - 1e-9), axis=1)
    assert free.mean() > 0.2                           # z clips at the table for the lower targets
    expect = centre[[0, 2]] + (2 * u[:, [1, 2]] - 1) * np.array([0.03, 0.05])
    np.testing.assert_allclose(root[free][:, [0, 2]], expect[free], atol=1e-9)
    i = int(np.flatnonzero(free)[0])
    x = space.low + u[i, 1:] * (space.high - space.low)
    x[:len(space.tool_bounds)] = tv[i]
    back = space.encode_anchored(x.copy(), states[i])
    np.testing.assert_allclose(back[[0, 1]], (space.low + u[i, 1:] * (space.high - space.low))[[0, 1]], atol=1e-9)


def test_candidates_are_feasible_best_first_and_spaced_apart():
    """The archive behind settled keyframes: tool b's candidates start at its best configuration (its
    peak 1.0 at (0.3, -0.4)), fall in score, keep x >= -0.5, and lie at least the spacing apart (a
    fraction of the bounds' width 2, in the larger coordinate)."""
    space = KeyframeSpace(FakeSpec, TOOLS, FakeSpace, {t: np.eye(4) for t in TOOLS}, object_state=np.zeros(3))
    opt = KeyframeOptimizer(space, score, popsize=100, sigma0=0.3, seed=0)
    r = opt.run(15, polish=5)
    cands = opt.candidates("b", 6, spacing=0.05)
    assert len(cands) == 6
    scores = [c[0] for c in cands]
    assert scores == sorted(scores, reverse=True)
    assert scores[0] == pytest.approx(r.per_tool["b"].value)
    tv = np.stack([c[1] for c in cands])
    s, viol = score(np.ones(6, int), tv, None)
    np.testing.assert_allclose(s, scores)                  # each score is its configuration's
    assert np.all(viol == 0)
    gaps = np.abs(tv[:, None] - tv[None]).max(axis=2) / 2.0
    assert gaps[~np.eye(6, dtype=bool)].min() >= 0.05
    assert opt.candidates("a", 0) == []


def test_optimizer_seeds_at_the_top_of_numpys_range_wrap_and_stay_deterministic():
    """A run seed may be any of numpy's [0, 2**32 - 1] (the argument layer); the optimizers seed CMA-ES with
    small offsets of it, which must not leave that range (numpy refuses 2**32), nor become 0 (CMA-ES: "from
    the clock"). In range nothing changes."""
    from maniskill_tooluse.planning.seeds import cma_seed

    assert [cma_seed(s, 1) for s in (0, 5, 2**32 - 2)] == [1, 6, 2**32 - 1]
    assert cma_seed(2**32 - 1, 1) == 1 and cma_seed(2**32 - 1, 7) == 7 and cma_seed(0) == 2**32 - 1
    top = run(2**32 - 1)
    assert top.feasible and top.tool_values.tolist() == run(2**32 - 1).tool_values.tolist()
