"""The numba collision checker agrees with the simulator's PhysX contacts (and with FCL) on random
object configurations around each tool's work frame.

PhysX's contact generation is approximate (see the report in ``physx_checker``): near contact its
capsule separations can be off by ~1 mm, and its PCM capsule/box–convex path misses some penetrations
entirely. So besides the ≥ 99 % agreement with PhysX, every PhysX disagreement is refereed by FCL
(exact primitives, GJK/EPA hulls), which must side with the numba checker.
"""
from __future__ import annotations

import numpy as np
import pytest

from collision_cases import TOOL_POSE, load_pair, pick_scale, sample_configs, synthetic_pairs, task_pairs
from maniskill_tooluse.robustness.collision.numba_checker import CollisionChecker
from maniskill_tooluse.robustness.collision.fcl_checker import FclCollisionChecker
from maniskill_tooluse.robustness.collision.physx_checker import PhysxCollisionChecker

PAIRS = [f"{o}/{t}" for o, t in task_pairs()] + [name for name, _, _ in synthetic_pairs()]
_SYNTHETIC = {name: (o, t) for name, o, t in synthetic_pairs()}


def bodies(pair: str):
    if pair in _SYNTHETIC:
        return _SYNTHETIC[pair]
    got = load_pair(*pair.split("/"))
    if isinstance(got, str):
        pytest.skip(f"{pair} not available: {got}")
    return got


def check_agreement(pair: str, n: int, margin: float = 0.0, seed: int = 0) -> dict:
    obj, tool = bodies(pair)
    rng = np.random.default_rng(seed)
    nb = CollisionChecker(obj, tool)
    scale = pick_scale(nb, obj, tool, rng, margin=margin)
    poses = sample_configs(obj, tool, n, rng, scale)
    ours = nb.collides(poses, TOOL_POSE, margin)
    dist = nb.distance(poses, TOOL_POSE)
    ref = PhysxCollisionChecker(obj, tool).collides(poses, TOOL_POSE, margin)
    bad = np.nonzero(ours != ref)[0]
    fcl_verdict = FclCollisionChecker(obj, tool).collides(poses[bad], TOOL_POSE, margin)
    stats = dict(pair=pair, n=n, margin=margin, scale=scale, rate=ours.mean(), agree=1 - len(bad) / n,
                 bad=len(bad), fcl_sides_with_numba=int((fcl_verdict == ours[bad]).sum()),
                 bad_dist_mm=np.round((dist[bad] - margin) * 1e3, 3))
    print(f"\n{pair}: margin {margin * 1e3:.0f} mm, collide rate {stats['rate']:.2f}, "
          f"agreement {stats['agree'] * 100:.2f} % ({len(bad)} of {n}), FCL sides with numba on "
          f"{stats['fcl_sides_with_numba']}; disagreements' distance - margin (mm): {stats['bad_dist_mm'][:12]}")
    return stats


def assert_agreement(stats: dict) -> None:
    assert 0.15 <= stats["rate"] <= 0.65, "sampling did not land near the tool's surface"
    assert stats["agree"] >= 0.99
    # Every disagreement is PhysX's: FCL (independent, exact) gives the numba checker's answer.
    assert stats["fcl_sides_with_numba"] == stats["bad"]


@pytest.mark.parametrize("pair", PAIRS)
def test_agreement_with_physx(pair):
    assert_agreement(check_agreement(pair, 10000))


@pytest.mark.parametrize("pair", PAIRS)
def test_agreement_with_physx_margin(pair):
    """Partial-caging clearance: PhysX contacts with separation < 5 mm vs numba distance < 5 mm."""
    assert_agreement(check_agreement(pair, 2000, margin=0.005, seed=1))


@pytest.mark.slow
@pytest.mark.parametrize("pair", PAIRS)
def test_agreement_with_physx_many(pair):
    assert_agreement(check_agreement(pair, 50000, seed=2))


def test_reference_checkers_on_analytic_cases():
    """PhysX and FCL backends themselves: sphere vs box (both exact for it), margin, moved tool,
    obstacles."""
    from maniskill_tooluse.geometry.pieces import Body, Link, box, sphere
    from maniskill_tooluse.geometry.transforms import make_pose

    ball = Body("ball", [Link("l", [sphere(0.05)], 1.0)])
    block = Body("block", [Link("l", [box((0.1, 0.1, 0.1))], 1.0)])
    slab = Body("slab", [Link("l", [box((1.0, 1.0, 0.05))], 1.0)])
    obstacles = [(slab, make_pose((0, 0, -1.0)))]  # top face at z = -0.95
    xs = np.array([0.14, 0.149, 0.151, 0.158, 0.162, 0.3])  # sphere centre; contact at x = 0.15
    poses = make_pose(np.stack([xs, 0 * xs, 0 * xs], 1))[:, None]
    gap = xs - 0.15
    for cls in (PhysxCollisionChecker, FclCollisionChecker):
        c = cls(ball, block, obstacles)
        np.testing.assert_array_equal(c.collides(poses, np.eye(4)), gap < 0, err_msg=cls.__name__)
        np.testing.assert_array_equal(c.collides(poses, np.eye(4), 0.01), gap < 0.01, err_msg=cls.__name__)
        # The same configurations with tool and object shifted together; then the tool moved away.
        shift = make_pose((0.0, 0.3, 0.2))
        np.testing.assert_array_equal(c.collides(shift @ poses, shift), gap < 0, err_msg=cls.__name__)
        np.testing.assert_array_equal(c.collides(poses, make_pose((0, 2.0, 0))), np.zeros(6, bool))
        # Down into the slab, the tool far away.
        low = make_pose(np.array([[0, 0, -0.89], [0, 0, -0.91]]))[:, None]
        np.testing.assert_array_equal(c.collides(low, make_pose((0, 2.0, 0))), [False, True])


def _qp_distance(pa, pb):
    """Distance between conv(pa) and conv(pb) by a QP over barycentric weights (scipy), independent of GJK."""
    from scipy.optimize import minimize

    na = len(pa)

    def f(x):
        d = x[:na] @ pa - x[na:] @ pb
        return d @ d, np.concatenate([2 * pa @ d, -2 * pb @ d])

    cons = [{"type": "eq", "fun": lambda x: x[:na].sum() - 1}, {"type": "eq", "fun": lambda x: x[na:].sum() - 1}]
    x0 = np.concatenate([np.full(na, 1 / na), np.full(len(pb), 1 / len(pb))])
    res = minimize(f, x0, jac=True, bounds=[(0, 1)] * len(x0), constraints=cons, method="SLSQP",
                   options={"ftol": 1e-16, "maxiter": 300})
    return np.sqrt(max(res.fun, 0.0))


def _single(piece):
    from maniskill_tooluse.geometry.pieces import Body, Link

    return Body("one", [Link("l", [piece], 1.0)])


@pytest.mark.parametrize("pair", PAIRS)
def test_distance_against_fcl_qp_and_brute_force(pair):
    """Separated configurations: numba's distance is never above FCL's (FCL's GJK stops early and
    reports distances up to ~0.2 mm long); it equals the brute-force minimum over every piece pair (no
    broadphase), and that nearest pair's distance equals a QP's."""
    import fcl

    obj, tool = bodies(pair)
    rng = np.random.default_rng(5)
    nb = CollisionChecker(obj, tool)
    poses = sample_configs(obj, tool, 300, rng, pick_scale(nb, obj, tool, rng))
    ours = nb.distance(poses, TOOL_POSE)
    ref = FclCollisionChecker(obj, tool)
    theirs = np.empty(len(poses))
    for i in range(len(poses)):
        ref._place(poses[i], TOOL_POSE)
        data = fcl.DistanceData(fcl.DistanceRequest())
        ref._moving.distance(ref._fixed, data, fcl.defaultDistanceCallback)
        theirs[i] = data.result.min_distance
    sep = ours > 1e-4
    assert sep.sum() > 50
    assert np.all(ours[sep] <= theirs[sep] + 1e-9)
    assert np.median(theirs[sep] - ours[sep]) < 1e-6

    # Brute force over piece pairs on the 20 samples where FCL and numba differ most.
    worst = np.argsort(np.where(sep, theirs - ours, -1.0))[-20:]
    tool_links = tool.fk(TOOL_POSE)[0]
    pair_d = np.empty((len(worst), len(obj.pieces), len(tool.pieces)))
    for a, (li, p) in enumerate(obj.pieces):
        for b, (lj, q) in enumerate(tool.pieces):
            one = CollisionChecker(_single(p), _single(q), warmup=False)
            pair_d[:, a, b] = one.distance(poses[worst][:, li:li + 1], tool_links[lj])
    np.testing.assert_allclose(pair_d.min(axis=(1, 2)), ours[worst], atol=1e-12)
    for k in range(len(worst))[-3:]:
        a, b = np.unravel_index(np.argmin(pair_d[k]), pair_d[k].shape)
        (li, p), (lj, q) = obj.pieces[a], tool.pieces[b]
        pa = p.core_points @ poses[worst[k], li, :3, :3].T + poses[worst[k], li, :3, 3]
        pb = q.core_points @ tool_links[lj, :3, :3].T + tool_links[lj, :3, 3]
        qp = _qp_distance(pa, pb) - p.core_radius - q.core_radius
        assert ours[worst[k]] == pytest.approx(qp, abs=1e-6)
