"""Escape searches on problems whose answers are computed by hand (SPEC §2 reference cases).

The obstacles here are analytic (boxes, a hemispherical shell) so that the expected values are exact;
the ring-around-a-loop case uses the real convex-piece collision checker.
"""
import numpy as np
import pytest

from maniskill_tooluse.geometry.pieces import Body, Link, capsule_between, sphere
from maniskill_tooluse.geometry.transforms import make_pose
from maniskill_tooluse.robustness.search.bottleneck import BottleneckSearch, CostField, DescentParams, SearchParams
from maniskill_tooluse.robustness.cspace import Box, ObjectCSpace

G = 9.81


def ball(radius, mass=1.0 / G):
    """A sphere whose weight is 1 N, so its gravitational energy in joules equals its height in metres."""
    return Body("ball", [Link("ball", [sphere(radius)], mass=mass)])


def box_distance(points, lo, hi):
    """Distance (m) from points (B, 3) to the nearest of several axis-aligned boxes (K, 3)."""
    p = points[:, None, :3]
    return np.linalg.norm(np.maximum(np.maximum(lo - p, p - hi), 0.0), axis=2).min(axis=1)


def search(space, cost, lower, escaped, box, start, seed=0, **kw):
    params = SearchParams(**{"time_budget": 20.0, "resolution": 0.01, **kw})
    return BottleneckSearch(space, CostField(cost, lower), escaped, box, np.asarray(start, float), params,
                            np.random.default_rng(seed)).run()


#: The path descent as the tape labels use it, as the scissors' labels do, and with two restarts as the fish's
#: do (configs/labels.yaml).
SPLIT = DescentParams(fails=3, sweeps=3, split=True)
DESCENTS = {"plain": {}, "split": {"descent": SPLIT}, "split, 2 restarts": {"descent": SPLIT, "restarts": 2}}


def three_walls(r=0.02):
    """A 1 N ball of radius r in a corridor with walls 0.5, 0.85 and 0.6 high ahead of it and a 2 m wall
    behind: (C-space, cost, sampling box, start); escaped beyond x = 3 m."""
    walls = [((-0.3, -1, 0), (-0.1, 1, 2.0)), ((0.45, -1, 0), (0.55, 1, 0.5)), ((1.45, -1, 0), (1.55, 1, 0.85)),
             ((2.45, -1, 0), (2.55, 1, 0.6)), ((-1, -1, -1), (4, 1, 0))]
    lo, hi = np.array([w[0] for w in walls]), np.array([w[1] for w in walls])

    def cost(s):
        return np.where(box_distance(s, lo, hi) > r, s[:, 2], np.inf)

    box = Box(np.array([-0.1, -0.02, 0.0]), np.array([3.2, 0.02, 1.2]))
    return ObjectCSpace(ball(r), "r3"), cost, box, np.array([0.2, 0.0, r + 1e-3])


@pytest.mark.parametrize("descent", sorted(DESCENTS))
def test_point_over_three_walls(descent):
    """A ball in a corridor must pass over walls 0.5, 0.85 and 0.6 high (a 2 m wall behind it): its
    minimum escape energy is the highest wall, 0.85 J for a 1 N ball (centre rises by 0.85 m)."""
    space, cost, box, start = three_walls()
    values = [search(space, cost, lambda s: s[:, 2], lambda s: s[:, 0] > 3.0, box, start, seed, **DESCENTS[descent]).value
              for seed in range(3)]
    # start centre at r + 1 mm, the crossing centre at 0.85 + r: Q = 0.85 - 0.001
    for v in values:
        assert v == pytest.approx(0.849, rel=0.02)
        assert v >= 0.849 - 1e-9  # every answer is a checked path: an upper bound


def shell_distance(points, centre, r_in, thickness):
    """Distance (m) from points to a hemispherical shell (inner radius r_in, open upward, rim at the
    centre's height)."""
    v = points[:, :3] - centre
    rho = np.linalg.norm(v[:, :2], axis=1)
    norm = np.linalg.norm(v, axis=1)
    below = np.maximum(np.maximum(r_in - norm, norm - (r_in + thickness)), 0.0)
    rim = np.hypot(np.clip(rho, r_in, r_in + thickness) - rho, v[:, 2])
    return np.where(v[:, 2] <= 0, np.minimum(below, rim), rim)


@pytest.mark.parametrize("descent", sorted(DESCENTS))
def test_sphere_in_hemispherical_bowl(descent):
    """A ball resting at the bottom of a bowl must climb to the rim: its centre rises from
    c_z - R + r to c_z + r, so Q_mee = m g R (here R = 0.12 m, weight 1 N: 0.12 J, minus the 1 mm gap)."""
    R, t, r = 0.12, 0.01, 0.03
    c = np.array([0.0, 0.0, 0.2])
    space = ObjectCSpace(ball(r), "r3")

    def cost(s):
        return np.where(shell_distance(s, c, R, t) > r, s[:, 2], np.inf)

    def escaped(s):
        return s[:, 2] < c[2] - R - t - r

    box = Box(c - [0.25, 0.25, 0.25], c + [0.25, 0.25, 0.12])
    start = c - [0, 0, R - r - 1e-3]
    expected = R - 1e-3
    for seed in range(2):
        res = search(space, cost, lambda s: s[:, 2], escaped, box, start, seed, resolution=0.005, **DESCENTS[descent])
        assert res.escaped
        assert res.value == pytest.approx(expected, rel=0.03)


def test_peg_in_slot_clearance():
    """A ball (r = 1 cm) in a 10 cm square chamber whose only exit is a slot 3 cm wide: the escape that
    keeps the most clearance runs down the slot's centre line with clearance w/2 - r = 5 mm (the start,
    at the chamber's centre, has 4 cm), so ε_min = 5 mm and Q_pcc = -5 mm."""
    r, w = 0.01, 0.03
    walls = np.array([
        [(-0.06, -0.06, -1), (-0.05, 0.06, 1)],     # back
        [(-0.06, 0.05, -1), (0.05, 0.06, 1)],       # left
        [(-0.06, -0.06, -1), (0.05, -0.05, 1)],     # right
        [(0.05, w / 2, -1), (0.06, 0.06, 1)],       # front, above the slot
        [(0.05, -0.06, -1), (0.06, -w / 2, 1)],     # front, below the slot
        [(0.06, w / 2, -1), (0.2, 0.06, 1)],        # slot side walls, 14 cm long
        [(0.06, -0.06, -1), (0.2, -w / 2, 1)],
    ])
    lo, hi = walls[:, 0], walls[:, 1]
    space = ObjectCSpace(ball(r), "r3")

    def cost(s):
        d = box_distance(s, lo, hi) - r
        return np.where(d > 0, -d, np.inf)

    box = Box(np.array([-0.05, -0.05, -1e-4]), np.array([0.26, 0.05, 1e-4]))
    res = search(space, cost, None, lambda s: s[:, 0] > 0.22, box, [0.0, 0.0, 0.0], resolution=0.002)
    assert res.escaped
    eps_col = -cost(np.zeros((1, 3)))[0]
    assert eps_col == pytest.approx(0.04)
    assert -res.bottleneck == pytest.approx(w / 2 - r, rel=0.05)


def loop_pieces(radius, wire, n, centre=(0, 0, 0), axis="z"):
    ang = np.linspace(0, 2 * np.pi, n + 1)
    c, s = np.cos(ang) * radius, np.sin(ang) * radius
    pts = np.stack([c, s, np.zeros_like(c)], 1) if axis == "z" else np.stack([c, np.zeros_like(c), s], 1)
    pts = pts + np.asarray(centre)
    return [capsule_between(pts[i], pts[i + 1], wire) for i in range(n)]


def test_ring_around_closed_loop_is_caged():
    """A ring linked through a closed loop (two chain links) can never escape: q_c = 1."""
    from maniskill_tooluse.robustness.collision.numba_checker import CollisionChecker

    ring = Body("ring", [Link("ring", loop_pieces(0.04, 0.006, 12), mass=0.05)])
    loop = Body("loop", [Link("loop", loop_pieces(0.04, 0.006, 12, centre=(0.04, 0, 0), axis="y"), mass=1.0)])
    checker = CollisionChecker(ring, loop)
    space = ObjectCSpace(ring, "se3")

    def cost(s):
        lp = space.link_poses(s)
        com_z = lp[:, 0, 2, 3]
        return np.where(checker.collides(lp, np.eye(4)), np.inf, 0.05 * G * com_z)

    start = space.from_pose(make_pose((0, 0, 0)))
    assert np.isfinite(cost(start[None]))[0]
    box = Box(np.array([-0.2, -0.2, -0.2]), np.array([0.25, 0.2, 0.2]))
    far = lambda s: np.linalg.norm(s[:, :3] - [0.04, 0, 0], axis=1) > 0.15  # noqa: E731
    res = search(space, cost, lambda s: 0.05 * G * s[:, 2], far, box, start, resolution=0.003,
                 time_budget=3.0, max_evals=300000)
    assert not res.escaped
    # Unlinked (loop moved 10 cm away) the same ring escapes freely.
    loop2 = Body("loop", [Link("loop", loop_pieces(0.04, 0.006, 12, centre=(0.14, 0, 0), axis="y"), mass=1.0)])
    checker = CollisionChecker(ring, loop2)
    far2 = lambda s: np.linalg.norm(s[:, :3] - [0.14, 0, 0], axis=1) > 0.25  # noqa: E731
    res = search(space, cost, lambda s: 0.05 * G * s[:, 2], far2, Box(np.array([-0.2, -0.2, -0.2]), np.array([0.4, 0.2, 0.2])),
                 start, resolution=0.003, time_budget=3.0)
    assert res.escaped and res.value == pytest.approx(0.0, abs=0.05 * G * 0.01)


def test_planar_ball_over_three_walls_with_the_split_descent():
    """The three walls in a vertical plane, the ball's height being its y (SE(2): x, y, yaw): the split
    descent's turn-only moves leave a ball's cost unchanged and its translate-only moves do the work;
    the answer is still the highest wall, 0.85 (less the 1 mm start gap)."""
    r = 0.02
    walls = np.array([[(-0.3, 0.0), (-0.1, 2.0)], [(0.45, 0.0), (0.55, 0.5)], [(1.45, 0.0), (1.55, 0.85)],
                      [(2.45, 0.0), (2.55, 0.6)], [(-1.0, -1.0), (4.0, 0.0)]])
    lo, hi = walls[:, 0], walls[:, 1]
    space = ObjectCSpace(ball(r), "se2", z_fixed=0.0)

    def cost(s):
        p = s[:, None, :2]
        d = np.linalg.norm(np.maximum(np.maximum(lo - p, p - hi), 0.0), axis=2).min(axis=1)
        return np.where(d > r, s[:, 1], np.inf)

    box = Box(np.array([-0.1, 0.0, 0.0]), np.array([3.2, 1.2, 0.0]))
    start = [0.2, r + 1e-3, 0.0]
    for seed in range(2):
        res = search(space, cost, lambda s: s[:, 1], lambda s: s[:, 0] > 3.0, box, start, seed, **DESCENTS["split"])
        assert res.escaped
        assert res.value == pytest.approx(0.849, rel=0.02)
        assert res.value >= 0.849 - 1e-9


def test_bitstar_over_three_walls_is_an_upper_bound_near_the_highest_wall():
    """The paper's method (OMPL BIT*, minimax objective) on the three walls: within its time budget it
    finds an escape, whose value is a checked path's (never below the highest wall's 0.849 J) and, in
    8 s, within 40 % of it (BIT* converges far more slowly than the roadmap: 0.87-1.15 J after 3 s
    here, where the roadmap search reaches 2 % in well under a second)."""
    from maniskill_tooluse.robustness.search.bitstar import bitstar_search

    space, cost, box, start = three_walls()
    res = bitstar_search(space, CostField(cost, lambda s: s[:, 2]), lambda s: s[:, 0] > 3.0, box, start,
                         time_budget=8.0, resolution=0.01, seed=0)
    assert res.escaped
    assert res.value >= 0.849 - 1e-9
    assert res.value <= 0.849 * 1.4
    assert np.isfinite(cost(res.path)).all()
