"""The numba collision checker against hand-computed distances (metres) between simple pieces."""
import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from maniskill_tooluse.geometry.pieces import Body, Joint, Link, box, capsule, hull, sphere
from maniskill_tooluse.geometry.transforms import make_pose
from maniskill_tooluse.robustness.collision.numba_checker import CollisionChecker

S2 = np.sqrt(2.0)


def body(*pieces, name="b"):
    return Body(name, [Link("l0", list(pieces), 1.0)])


def dist(obj_piece, tool_piece, obj_pose=np.eye(4), tool_pose=np.eye(4)):
    """Distance between one object piece and one tool piece, both placed by their body poses."""
    c = CollisionChecker(body(obj_piece), body(tool_piece))
    return float(c.distance(np.asarray(obj_pose)[None, None], tool_pose)[0])


def q_axis(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return (np.cos(angle / 2), *(np.sin(angle / 2) * axis))


def test_sphere_sphere():
    assert dist(sphere(0.1, (0.5, 0, 0)), sphere(0.2)) == pytest.approx(0.2, abs=1e-9)
    assert dist(sphere(0.1), sphere(0.2), make_pose((0.3, 0.4, 0.0))) == pytest.approx(0.2, abs=1e-9)


def test_box_box_along_axis_and_diagonal():
    b1 = box((0.1, 0.1, 0.1))
    assert dist(box((0.1, 0.1, 0.1), (0.25, 0.03, -0.02)), b1) == pytest.approx(0.05, abs=1e-9)
    # Corner (0.1, 0.1, 0.1) to corner (0.2, 0.2, 0.2).
    assert dist(box((0.1, 0.1, 0.1), (0.3, 0.3, 0.3)), b1) == pytest.approx(0.1 * np.sqrt(3), abs=1e-9)
    # Edge to edge: x-parallel edges at (y, z) = (0.1, 0.1) and (0.15, 0.2).
    assert dist(box((0.1, 0.05, 0.1), (0.0, 0.2, 0.3)), b1) == pytest.approx(np.hypot(0.05, 0.1), abs=1e-9)


def test_capsule_capsule_skew():
    a = capsule(0.01, 0.1)  # segment (s, 0, 0), |s| <= 0.1
    d = (0.0, 1 / S2, 1 / S2)
    # Segment (0.05, u/√2, 0.2 + u/√2): closest at s = 0.05, u = -0.1√2 → points 0.1√2 apart.
    b = capsule(0.02, 0.2, (0.05, 0.0, 0.2), q_axis(np.cross((1, 0, 0), d), np.pi / 2))
    assert dist(b, a) == pytest.approx(0.1 * S2 - 0.03, abs=1e-9)
    # Same line through x = 0.3: A's end point (0.1, 0, 0) is closest, squared distance 0.04 + 0.02.
    b2 = capsule(0.02, 0.2, (0.3, 0.0, 0.2), q_axis(np.cross((1, 0, 0), d), np.pi / 2))
    assert dist(b2, a) == pytest.approx(np.sqrt(0.06) - 0.03, abs=1e-9)


def test_capsule_box():
    b = box((0.1, 0.1, 0.1))
    assert dist(capsule(0.02, 0.3, (0.0, 0.0, 0.2)), b) == pytest.approx(0.08, abs=1e-9)
    # Capsule parallel to y above the box edge (0.1, y, 0.1).
    cap_y = capsule(0.02, 0.3, (0.2, 0.0, 0.2), q_axis((0, 0, 1), np.pi / 2))
    assert dist(cap_y, b) == pytest.approx(0.1 * S2 - 0.02, abs=1e-9)


def test_tetrahedron_vs_sphere():
    tet = hull(0.1 * np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]))
    # Face x + y + z = 0.1: foot of (a, a, a) is the face centroid; distance (3a - 0.1)/√3.
    assert dist(sphere(0.02, (0.1, 0.1, 0.1)), tet) == pytest.approx(0.2 / np.sqrt(3) - 0.02, abs=1e-9)
    # Nearest to the vertex at the origin.
    assert dist(sphere(0.02, (-0.05, -0.05, -0.05)), tet) == pytest.approx(0.05 * np.sqrt(3) - 0.02, abs=1e-9)
    # Nearest to the edge from (0.1, 0, 0) to (0, 0.1, 0), at its midpoint, from (0.05, 0.05, -0.1).
    assert dist(sphere(0.02, (0.05, 0.05, -0.1)), tet) == pytest.approx(0.08, abs=1e-9)


def test_penetrating_cases_collide():
    cases = [
        (box((0.1, 0.1, 0.1), (0.15, 0.0, 0.0)), box((0.1, 0.1, 0.1))),  # boxes overlap by 5 cm
        (sphere(0.01), box((0.1, 0.1, 0.1))),  # sphere deep inside a box
        (sphere(0.05, (0.13, 0, 0)), box((0.1, 0.1, 0.1))),  # sphere through a face
        (capsule(0.01, 0.5), hull(0.1 * np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]) - 0.01)),
        (box((0.1, 0.1, 0.1), (0.2, 0.0, 0.0)), box((0.1, 0.1, 0.1))),  # face-to-face touching
    ]
    for a, b in cases:
        c = CollisionChecker(body(a), body(b))
        assert c.distance(np.eye(4)[None, None], np.eye(4))[0] <= 0.0
        assert c.collides(np.eye(4)[None, None], np.eye(4))[0]


def test_margin_semantics():
    c = CollisionChecker(body(sphere(0.05)), body(sphere(0.05)))
    pose = make_pose((0.11, 0.0, 0.0))[None, None]  # 1 cm apart
    assert not c.collides(pose, np.eye(4))[0]
    assert c.collides(pose, np.eye(4), margin=0.011)[0]
    assert not c.collides(pose, np.eye(4), margin=0.009)[0]
    # Same with boxes (radius 0), and the margin does not depend on which side is dilated.
    c = CollisionChecker(body(box((0.05, 0.05, 0.05))), body(box((0.05, 0.05, 0.05))))
    pose = make_pose((0.0, 0.11, 0.0))[None, None]
    assert c.collides(pose, np.eye(4), margin=0.011)[0] and not c.collides(pose, np.eye(4), margin=0.009)[0]


def test_rotation_handling():
    # A long box turned 45° about z reaches the point (0.2, 0.2) along its axis: in its frame the point
    # is (0.2√2, 0), 0.2√2 - 0.2 beyond the end face.
    rot_box = box((0.2, 0.05, 0.05), q=q_axis((0, 0, 1), np.pi / 4))
    assert dist(sphere(0.01, (0.2, 0.2, 0.0)), rot_box) == pytest.approx(0.2 * S2 - 0.2 - 0.01, abs=1e-9)
    # The same box unrotated: (0.2, 0.2) is 0.15 above its top face.
    assert dist(sphere(0.01, (0.2, 0.2, 0.0)), box((0.2, 0.05, 0.05))) == pytest.approx(0.14, abs=1e-9)
    # Rotation through the tool pose and the object link pose instead of the piece pose.
    rz = make_pose((0, 0, 0), q_axis((0, 0, 1), np.pi / 4))
    assert dist(sphere(0.01), box((0.2, 0.05, 0.05)), make_pose((0.2, 0.2, 0.0)), rz) == pytest.approx(
        0.2 * S2 - 0.2 - 0.01, abs=1e-9)


def test_random_rigid_motion_invariance_and_box_sphere_closed_form():
    """Sphere vs rotated box: distance = |p - clamp(p_box)| - r (closed form), under random poses."""
    rng = np.random.default_rng(0)
    half = np.array([0.08, 0.03, 0.05])
    tool = body(box(half))
    obj = body(sphere(0.01))
    c = CollisionChecker(obj, tool)
    n = 500
    rot = Rotation.random(n, random_state=1)
    tool_poses = make_pose(rng.uniform(-1, 1, (n, 3)), rot.as_quat(scalar_first=True))
    local = rng.uniform(-0.2, 0.2, (n, 3))  # sphere centre in the box frame
    world = np.einsum("bij,bj->bi", tool_poses[:, :3, :3], local) + tool_poses[:, :3, 3]
    expect = np.linalg.norm(local - np.clip(local, -half, half), axis=1) - 0.01
    got = c.distance(make_pose(world)[:, None], tool_poses)
    outside = np.any(np.abs(local) > half, axis=1)
    np.testing.assert_allclose(got[outside], expect[outside], atol=1e-8)
    assert np.all(got[~outside] <= 0)
    np.testing.assert_array_equal(c.collides(make_pose(world)[:, None], tool_poses), expect < 0)


def _hull_distance_qp(pa, pb):
    """Distance between conv(pa) and conv(pb) by a small QP over barycentric weights (scipy)."""
    na = len(pa)

    def f(x):
        d = x[:na] @ pa - x[na:] @ pb
        return d @ d, np.concatenate([2 * pa @ d, -2 * pb @ d])

    cons = [{"type": "eq", "fun": lambda x: x[:na].sum() - 1}, {"type": "eq", "fun": lambda x: x[na:].sum() - 1}]
    x0 = np.concatenate([np.full(na, 1 / na), np.full(len(pb), 1 / len(pb))])
    res = minimize(f, x0, jac=True, bounds=[(0, 1)] * len(x0), constraints=cons, method="SLSQP",
                   options={"ftol": 1e-16, "maxiter": 500})
    return np.sqrt(max(res.fun, 0.0))


def test_random_hulls_against_qp():
    rng = np.random.default_rng(3)
    for k in range(15):
        va = rng.normal(size=(12, 3)) * 0.03
        vb = rng.normal(size=(10, 3)) * 0.03
        a = hull(va)
        b = hull(vb)
        pose = make_pose(rng.uniform(-0.12, 0.12, 3), Rotation.random(random_state=k).as_quat(scalar_first=True))
        got = dist(a, b, pose)
        pa = a.core_points @ pose[:3, :3].T + pose[:3, 3]
        ref = _hull_distance_qp(pa, b.core_points)
        if ref > 1e-5:
            assert got == pytest.approx(ref, abs=2e-6)
        elif ref < 1e-7:
            assert got <= 0


def test_articulated_object_tool_pose_batches_and_obstacles():
    # Two-link object: a bar along x, and a second bar along y hinged at its end; the joint turns
    # about x, so positive angles lift the child's tip (0.2, 0.2, 0) toward +z.
    child_joint = Joint(make_pose((0.2, 0, 0)), -1.0, 1.0)
    obj = Body("o", [Link("a", [box((0.1, 0.01, 0.01), (0.1, 0, 0))], 1.0),
                     Link("b", [box((0.01, 0.1, 0.01), (0.0, 0.1, 0))], 1.0, parent=0, joint=child_joint)])
    tool = body(sphere(0.02))
    table = body(box((1.0, 1.0, 0.05)))
    c = CollisionChecker(obj, tool, obstacles=[(table, make_pose((0, 0, -0.5)))])
    tool_pose = make_pose((0.2, 0.15, 0.05))  # sphere 5 cm above the child bar
    q = np.array([[0.0], [0.32], [-0.5]])  # 0.32 rad ≈ atan(0.05 / 0.15) swings the bar into it
    poses = obj.fk(np.tile(np.eye(4), (3, 1, 1)), q)
    d = c.distance(poses, tool_pose)
    # Rest: the child's top face (z = 0.01) is 5 cm - 1 cm below the sphere's centre.
    assert d[0] == pytest.approx(0.05 - 0.01 - 0.02, abs=1e-9)
    assert d[1] < 0 and d[2] > 0.02
    np.testing.assert_array_equal(c.collides(poses, tool_pose), d < 0)
    # Per-sample tool poses give the same answers as the broadcast one.
    np.testing.assert_allclose(c.distance(poses, np.tile(tool_pose, (3, 1, 1))), d)
    # The table slab (top at z = -0.45) is the nearest thing once the tool is far away.
    far = make_pose((5.0, 0, 0))
    assert c.distance(poses[:1], far)[0] == pytest.approx(0.45 - 0.01, abs=1e-9)
    assert c.collides(obj.fk(make_pose((0, 0, -0.445))), far)[0]
    with pytest.raises(ValueError, match="obj_link_poses"):
        c.distance(np.eye(4)[None, None], tool_pose)
