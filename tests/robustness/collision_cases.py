"""Object–tool pairs and configuration sampling for the collision agreement test and benchmark.

The nine pairs come from ``configs/tasks/*.yaml`` (object × its three tools) and are loaded with
``geometry.registry``; pairs whose configs do not exist yet are reported missing. Three synthetic pairs
built here from ``geometry.pieces`` alone (a ring of hull sectors vs a capsule J-hook, a 10-link
fish-like chain vs a slotted plate, a two-blade scissors vs a wire hook) exercise the same piece kinds
and joint structure independently of the registry.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from maniskill_tooluse.geometry.pieces import Body, Joint, Link, box, capsule_between, hull
from maniskill_tooluse.geometry.transforms import euler_to_quat, make_pose

TASK_DIR = Path(__file__).resolve().parents[2] / "configs" / "tasks"


def task_pairs() -> list[tuple[str, str]]:
    """(object, tool) names of every task, from the task configs."""
    out = []
    for f in sorted(TASK_DIR.glob("*.yaml")):
        t = yaml.safe_load(f.read_text())
        out += [(t["object"], tool) for tool in t["tools"]]
    return out


def load_pair(obj_name: str, tool_name: str) -> tuple[Body, Body] | str:
    """The two bodies, or a string saying why they cannot be loaded (registry or config missing)."""
    try:
        from maniskill_tooluse.geometry.registry import load_object, load_tool
        return load_object(obj_name), load_tool(tool_name)
    except Exception as e:  # noqa: BLE001 — any failure here means "not available yet"
        return f"{type(e).__name__}: {e}"


# --- synthetic bodies -----------------------------------------------------------------------------
def _sector(r0, r1, a0, a1, z0, z1):
    pts = [(r * np.cos(a), r * np.sin(a), z) for r in (r0, r1) for a in (a0, a1) for z in (z0, z1)]
    return hull(np.array(pts))


def ring_roll(n=16) -> Body:
    """Tape-roll-like ring: 16 hull sectors, inner radius 2.2 cm, outer 5.5 cm, height 4.8 cm."""
    a = np.linspace(0, 2 * np.pi, n + 1)
    pieces = [_sector(0.022, 0.055, a[i], a[i + 1], -0.024, 0.024) for i in range(n)]
    return Body("syn_roll", [Link("roll", pieces, 0.15)])


def j_hook() -> Body:
    """Umbrella-like tool: a 0.75 m shaft along -x and a J crook at +x, capsules of radius 1 cm."""
    pts = [(-0.75 + 0.05 * i, 0.0, 0.02) for i in range(16)]
    ang = np.linspace(-np.pi / 2, np.pi / 2, 12)
    pts += [(0.05 + 0.05 * np.cos(t), 0.05 + 0.05 * np.sin(t), 0.02) for t in ang]
    pts = np.array(pts)
    pieces = [capsule_between(pts[i], pts[i + 1], 0.01) for i in range(len(pts) - 1)]
    body = Body("syn_jhook", [Link("tool", pieces, 0.45)],
                info={"frames": {"grasp": make_pose((-0.7, 0, 0.02)), "work": make_pose((0.05, 0.05, 0.02))}})
    return body


def chain_fish(n=10) -> Body:
    """Fish-like chain: 10 lofted-hull links along -x, joints bending about the fish's y axis."""
    links = []
    seg = 0.025
    for i in range(n):
        w = 0.03 * (1 - 0.6 * i / n)
        h = 0.012 * (1 - 0.5 * i / n)
        pts = np.array([[x, sy * w * s, z * h] for x, s in ((0.0, 1.0), (-seg, 0.85))
                        for sy in (-1, 1) for z in (0.0, 1.0)]
                       + [[-seg / 2, 0.0, 1.3 * h], [-seg / 2, 0.0, -0.2 * h]])
        pieces = [hull(pts)]
        if i == 0:
            pieces.append(box((0.01, 0.6 * w, 0.6 * h), (0.005, 0, 0.5 * h)))
        joint = None
        if i:
            # Joint frame: x axis = the fish's y axis (rotation about z by 90°), at the segment joint.
            origin = make_pose((-seg, 0, 0), euler_to_quat(0, 0, np.pi / 2))
            joint = Joint(origin, -0.6, 0.6)
        # The child frame is turned by the joint origin; undo the 90° so the geometry stays along -x.
        if i:
            back = make_pose((0, 0, 0), euler_to_quat(0, 0, -np.pi / 2))
            pieces = [type(p)(p.kind, back @ p.pose, p.half_size, p.radius, p.half_length, p.vertices) for p in pieces]
        links.append(Link(f"seg{i}", pieces, 0.02, parent=i - 1 if i else None, joint=joint))
    return Body("syn_fish", links)


def slotted_plate() -> Body:
    """Fish-slice-like tool: 8 slats 6 mm apart (3 mm thick) and a handle rising toward -x."""
    pieces = [box((0.06, 0.006, 0.0015), (0.06, -0.084 + 0.024 * i, 0.0015)) for i in range(8)]
    pieces.append(box((0.005, 0.09, 0.0015), (0.0, 0.0, 0.0015)))
    pieces.append(capsule_between((-0.005, 0, 0.003), (-0.25, 0, 0.12), 0.012))
    return Body("syn_slice", [Link("tool", pieces, 0.2)],
                info={"frames": {"grasp": make_pose((-0.2, 0, 0.1)), "work": make_pose((0.06, 0, 0.003))}})


def scissors() -> Body:
    """Scissors-like: blade A with a ring (capsules) and a hull blade; blade B on a z-axis pivot."""
    def blade(z, sign):
        ring = []
        a = np.linspace(0, 2 * np.pi, 11)
        for i in range(10):
            p0 = (0.02 * np.cos(a[i]), 0.02 * np.sin(a[i]) * 0.8, z)
            p1 = (0.02 * np.cos(a[i + 1]), 0.02 * np.sin(a[i + 1]) * 0.8, z)
            ring.append(capsule_between(p0, p1, 0.003))
        bl = hull(np.array([[0.02, 0.004 * sign, z - 0.001], [0.02, 0.004 * sign, z + 0.001],
                            [0.16, 0.0, z - 0.001], [0.16, 0.0, z + 0.001],
                            [0.06, 0.012 * sign, z - 0.001], [0.06, 0.012 * sign, z + 0.001]]))
        return ring + [bl]

    pivot = make_pose((0.06, 0, 0), euler_to_quat(0, -np.pi / 2, 0))  # joint x axis = scissors z
    back = np.linalg.inv(pivot)
    b_pieces = [type(p)(p.kind, back @ p.pose, p.half_size, p.radius, p.half_length, p.vertices)
                for p in blade(-0.004, -1)]
    return Body("syn_scissors", [Link("a", blade(0.004, 1), 0.03),
                                 Link("b", b_pieces, 0.03, parent=0, joint=Joint(pivot, 0.0, 0.7))])


def wire_hook() -> Body:
    """Coat-hook-like tool: a wall plate at x < 0 and a wire (r 4 mm) out along +x bending up."""
    pts = np.array([(0.0, 0, 0), (0.04, 0, 0), (0.07, 0, -0.01), (0.09, 0, 0.0), (0.1, 0, 0.03)])
    pieces = [box((0.004, 0.03, 0.05), (-0.004, 0, 0))]
    pieces += [capsule_between(pts[i], pts[i + 1], 0.004) for i in range(len(pts) - 1)]
    return Body("syn_hook", [Link("hook", pieces, 0.1)],
                info={"frames": {"grasp": np.eye(4), "work": make_pose((0.07, 0, -0.006))}})


def synthetic_pairs() -> list[tuple[str, Body, Body]]:
    return [("syn_roll/syn_jhook", ring_roll(), j_hook()),
            ("syn_fish/syn_slice", chain_fish(), slotted_plate()),
            ("syn_scissors/syn_hook", scissors(), wire_hook())]


# --- sampling ----------------------------------------------------------------------------------------
#: A fixed, non-trivial world pose for the tool (so both checkers see a rotated, translated tool).
TOOL_POSE = make_pose((0.45, -0.08, 0.004), euler_to_quat(0.0, 0.0, np.deg2rad(20.0)))


def bounding_radius(body: Body) -> float:
    """Radius (m) of a sphere about the root frame enclosing the body at rest."""
    poses = body.fk(np.eye(4))[0]
    r = 0.0
    for li, p in body.pieces:
        pts = p.core_points @ poses[li, :3, :3].T + poses[li, :3, 3]
        r = max(r, float(np.linalg.norm(pts, axis=1).max() + p.core_radius))
    return r


def sample_configs(obj: Body, tool: Body, n: int, rng: np.random.Generator, scale: float = 1.0,
                   tool_pose: np.ndarray = TOOL_POSE) -> np.ndarray:
    """Link poses (n, L, 4, 4): the object's root uniformly within ±scale·(bounding radius) of the tool's
    work point (world), uniformly random orientation, joint angles uniform within limits."""
    work = tool_pose @ tool.info["frames"]["work"]
    r = scale * bounding_radius(obj)
    p = work[:3, 3] + rng.uniform(-r, r, (n, 3))
    q = Rotation.random(n, random_state=rng).as_quat(scalar_first=True)
    lim = obj.joint_limits
    joints = rng.uniform(lim[:, 0], lim[:, 1], (n, obj.dof)) if obj.dof else None
    return obj.fk(make_pose(p, q), joints)


def pick_scale(checker, obj: Body, tool: Body, rng: np.random.Generator, target=(0.25, 0.55),
               margin: float = 0.0) -> float:
    """A sampling scale giving a collision rate inside ``target`` (by the fast checker; the rate only
    decides where the samples lie, not how agreement is judged)."""
    lo, hi = 0.05, 4.0
    scale = 1.0
    for _ in range(12):
        rate = checker.collides(sample_configs(obj, tool, 2000, rng, scale), TOOL_POSE, margin).mean()
        if target[0] <= rate <= target[1]:
            return scale
        if rate > target[1]:
            lo = scale
        else:
            hi = scale
        scale = np.sqrt(lo * hi)
    return scale
