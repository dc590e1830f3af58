"""The search's fast paths against slower, independent computations of the same quantities:

- the compiled FK / centre of mass / interpolation against ``Body.fk``, ``Body.com`` and numpy;
- the fused MEE cost against the task's EnergyField plus the collision checker;
- the displacement bound against the actual motion of the object's points along edges;
- the certified (margin-ball) edge check against a dense check at a quarter of the resolution.
"""
import numpy as np
import pytest

from maniskill_tooluse.geometry.registry import load_object, load_tool
from maniskill_tooluse.robustness.search.bottleneck import BottleneckSearch, SearchParams
from maniskill_tooluse.robustness.cspace import Box, ObjectCSpace
from maniskill_tooluse.robustness.problem import EscapeProblem
from maniskill_tooluse.tasks.spec import load_task

TASKS = ("TapePulling", "FishScooping", "ScissorsHanging")


def space_of(task):
    spec = load_task(task)
    obj = load_object(spec.object)
    os_ = spec.object_space
    return spec, obj, ObjectCSpace(obj, os_.base, os_.z, os_.joint_bounds)


def random_pairs(space, n, rng, half=0.1):
    box = Box(np.full(3, -half), np.full(3, half))
    return space.sample_uniform(n, box, rng), space.sample_uniform(n, box, rng)


@pytest.mark.parametrize("task", TASKS)
def test_compiled_kinematics_match_reference(task):
    _, obj, space = space_of(task)
    rng = np.random.default_rng(0)
    a, b = random_pairs(space, 300, rng)
    poses, com = space.link_poses_com(a)
    ref = obj.fk(space.root_poses(a), space.joints(a) if space.dof else None)
    np.testing.assert_allclose(poses, ref, atol=1e-12)
    np.testing.assert_allclose(com, obj.com(ref), atol=1e-12)
    t = rng.random(len(a))
    np.testing.assert_allclose(space.interpolate(a, b, t), space._interpolate_numpy(a, b, t), atol=1e-12)


@pytest.mark.parametrize("task", TASKS)
def test_fused_cost_matches_energy_field_and_checker(task):
    spec = load_task(task)
    pr = EscapeProblem(spec, load_object(spec.object), load_tool(spec.tools[0]))
    rng = np.random.default_rng(1)
    s = pr.sample_object_states(400, rng)
    lp = pr.obj.fk(pr.space.root_poses(s), pr.space.joints(s) if pr.space.dof else None)
    e_ref = pr.energy_field(lp, pr.space.joints(s) if pr.space.dof else None)
    np.testing.assert_allclose(pr.energy(s), e_ref, atol=1e-12)
    hit = pr.checker.collides(lp, pr.tool_pose)
    assert 0 < hit.sum() < len(s)  # both kinds present, so the test means something
    c = pr.mee_cost(s)
    assert np.array_equal(np.isinf(c), hit)
    np.testing.assert_allclose(c[~hit], e_ref[~hit], atol=1e-12)


@pytest.mark.parametrize("task", TASKS)
def test_displacement_bound_covers_point_motion(task):
    """No point of the object moves farther between fractions t and t' of an edge than
    bound · |t - t'| (checked on every core point, at 21 fractions, for long random edges)."""
    _, obj, space = space_of(task)
    rng = np.random.default_rng(2)
    a, b = random_pairs(space, 200, rng, half=0.2)
    bound = space.displacement_bound(a, b)
    assert np.all(bound >= space.distance(a, b) - 1e-12)
    ts = np.linspace(0, 1, 21)
    pts = []
    for t in ts:
        lp = space.link_poses(space.interpolate(a, b, np.full(len(a), t)))
        world = [np.einsum("bij,nj->bni", lp[:, li, :3, :3], p.core_points) + lp[:, li, None, :3, 3]
                 for li, p in obj.pieces]
        pts.append(np.concatenate(world, axis=1))
    pts = np.stack(pts)                                  # (T, B, P, 3)
    for i in range(len(ts)):
        for j in range(i + 1, len(ts)):
            moved = np.linalg.norm(pts[j] - pts[i], axis=2).max(axis=1)
            assert np.all(moved <= bound * (ts[j] - ts[i]) + 1e-9)


def test_certified_edge_check_agrees_with_dense_check():
    """Scissors around the coat hook: edges the certified check accepts are free at a quarter of the
    resolution (up to the tolerance any resolution-based check has), and it rejects what the dense
    check rejects, on edges from 2 mm to 20 cm long."""
    spec = load_task("ScissorsHanging")
    pr = EscapeProblem(spec, load_object(spec.object), load_tool("coat_hook"))
    rng = np.random.default_rng(3)
    starts = []
    while len(starts) < 300:
        s = pr.sample_object_states(256, rng)
        starts.extend(s[~pr.collides(s)])
    starts = np.array(starts[:300])
    scale = np.exp(rng.uniform(np.log(0.002), np.log(0.2), len(starts)))
    ends = pr.space.sample_near(starts, scale, rng, 2.0)
    ends = ends[~pr.collides(ends)]
    starts = starts[: len(ends)]
    nodes = np.concatenate([starts, ends])
    params = SearchParams(resolution=0.002)
    search = BottleneckSearch(pr.space, pr.mee_field(), pr.escaped, pr.search_box(), nodes[0], params, rng)
    search._add(nodes[1:], np.inf)
    n = len(starts)
    assert len(search.states) == 2 * n  # all collision-free
    us, vs = np.arange(n), np.arange(n, 2 * n)
    cert = search._check_edges_certified(us, vs)
    dense = search._check_edges_dense(us, vs)
    fine = search._check_edges_dense_at(us, vs, params.resolution / 4)
    free_c, free_d, free_f = np.isfinite(cert), np.isfinite(dense), np.isfinite(fine)
    assert 0.2 < free_d.mean() < 0.95
    assert np.mean(free_c == free_d) >= 0.98
    assert np.mean(~free_f[free_c]) <= 0.02
    np.testing.assert_allclose(cert[free_c & free_d], dense[free_c & free_d], atol=1e-12)
