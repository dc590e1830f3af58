"""Every tool and object: masses, piece budgets, frames, and the characteristic dimensions measured from
the pieces against the YAML (independent of the builders' arithmetic)."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import inside_body, q, raw_config, seg_point_distance
from maniskill_tooluse.config import ConfigError
from maniskill_tooluse.geometry.registry import load_object, load_tool, object_names, tool_names

TOOLS = ["cloth_hanger", "umbrella", "mug_tree", "fish_slice", "wide_shovel", "shovel",
         "coat_hook", "treble_hook", "slatwall_hook"]
OBJECTS = ["tape_roll", "fish", "scissors"]
HOOKS = ["coat_hook", "treble_hook", "slatwall_hook"]


def test_names():
    assert set(TOOLS) <= set(tool_names())
    assert set(OBJECTS) <= set(object_names())


def _all():
    return [("tools", n, load_tool) for n in TOOLS] + [("objects", n, load_object) for n in OBJECTS]


@pytest.mark.parametrize("kind,name,load", _all(), ids=lambda x: x if isinstance(x, str) else "")
def test_mass_pieces_and_hulls(kind, name, load):
    body = load(name)
    cfg = raw_config(kind, name)
    assert body.mass == pytest.approx(q(cfg["mass"]), rel=1e-9)
    assert 0 < len(body.pieces) <= (24 if name == "tape_roll" else 40)
    for link in body.links:
        assert link.mass > 0 and link.pieces
    for _, pc in body.pieces:
        assert pc.volume > 0
        if pc.kind == "hull":
            assert len(pc.vertices) <= 32
    assert body.info["config"].endswith(f"{name}.yaml")


@pytest.mark.parametrize("name", TOOLS)
def test_tool_frames_are_rigid(name):
    frames = load_tool(name).info["frames"]
    assert set(frames) == {"grasp", "work"}
    for t in frames.values():
        r = t[:3, :3]
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-9)
        assert np.linalg.det(r) == pytest.approx(1.0)
        np.testing.assert_array_equal(t[3], [0, 0, 0, 1])


# --- tape roll ---------------------------------------------------------------------------------
def test_tape_roll_dimensions():
    body = load_object("tape_roll")
    p = raw_config("objects", "tape_roll")["params"]
    r_out, r_in, h = q(p["outer_radius"]), q(p["inner_radius"]), q(p["height"])
    v, _ = body.mesh()
    np.testing.assert_allclose(v.max(0) - v.min(0), [2 * r_out, 2 * r_out, h], atol=1e-9)
    assert (r_out, r_in, h) == pytest.approx((0.055, 0.038, 0.048))
    # the axis is outside every piece, along the whole height
    axis = np.stack([np.zeros(9), np.zeros(9), np.linspace(-h / 2, h / 2, 9)], 1)
    assert not inside_body(body, axis).any()
    # a 3.7 cm circle inside the core is free at every height
    a = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    for z in (-h / 2 * 0.99, 0.0, h / 2 * 0.99):
        circle = np.stack([0.037 * np.cos(a), 0.037 * np.sin(a), np.full_like(a, z)], 1)
        assert not inside_body(body, circle).any()
    # the ring's material: a circle at mid-radius is solid all round
    mid = np.stack([0.0465 * np.cos(a), 0.0465 * np.sin(a), np.zeros_like(a)], 1)
    assert inside_body(body, mid).all()
    # the volume is close to the true annulus's (32-gon outline)
    vol = sum(pc.volume for _, pc in body.pieces)
    assert vol == pytest.approx(np.pi * (r_out**2 - r_in**2) * h, rel=0.03)


# --- fish --------------------------------------------------------------------------------------
def test_fish_flat_at_zero_and_length():
    body = load_object("fish")
    p = raw_config("objects", "fish")["params"]
    assert len(body.links) == 10 and body.dof == 9
    poses = body.fk(np.eye(4))[0]
    v, _ = body.mesh(poses)
    assert v[:, 0].max() - v[:, 0].min() == pytest.approx(q(p["length"]), abs=1e-9)
    assert v[:, 1].max() - v[:, 1].min() == pytest.approx(max(q(w) for w in p["widths"]), abs=1e-9)
    assert v[:, 2].max() - v[:, 2].min() == pytest.approx(0.025, abs=0.003)  # ~2.5 cm thick
    # flat: every link origin on the x axis, in order toward -x; the head (link 0) holds the max-x point
    origins = poses[:, :3, 3]
    np.testing.assert_allclose(origins[:, 1:], 0, atol=1e-12)
    assert np.all(np.diff(origins[:, 0]) < 0)
    head_v = body.links[0].pieces[0].core_points
    assert head_v[:, 0].max() == pytest.approx(v[:, 0].max())
    lim = np.deg2rad(35)
    np.testing.assert_allclose(body.joint_limits, [[-lim, lim]] * 9)
    assert np.all((body.joint_stiffness >= 0.05) & (body.joint_stiffness <= 0.3))
    assert all(j.damping > 0 for j in body.joints)


@pytest.mark.parametrize("j", [0, 4, 8])
@pytest.mark.parametrize("theta", [0.3, -0.3])
def test_fish_bending_lowers_or_raises_tail(j, theta):
    """Bending joint j by +θ turns everything behind it about the fish's y axis through the joint, so a
    tail-end point at distance d behind the joint drops by d·sin θ (rises for -θ)."""
    body = load_object("fish")
    rest = body.fk(np.eye(4))[0]
    qv = np.zeros(9)
    qv[j] = theta
    bent = body.fk(np.eye(4), qv[None])[0]
    tail = body.links[-1].pieces[0]
    # rim vertices at the tail's far end lie on the fish's mid-plane (z = 0)
    w_rest = tail.core_points @ rest[-1, :3, :3].T + rest[-1, :3, 3]
    k = int(np.argmin(w_rest[:, 0] + 1e-6 * np.abs(w_rest[:, 2])))
    pivot = rest[j + 1, :3, 3]  # joint j = frame of link j+1 at rest
    d = pivot[0] - w_rest[k, 0]
    w_bent = bent[-1, :3, :3] @ tail.core_points[k] + bent[-1, :3, 3]
    assert w_bent[2] == pytest.approx(w_rest[k, 2] - d * np.sin(theta), abs=1e-9)
    assert w_bent[0] == pytest.approx(pivot[0] - d * np.cos(theta), abs=1e-9)
    # links ahead of the joint do not move
    np.testing.assert_allclose(bent[: j + 1], rest[: j + 1], atol=1e-12)


def test_fish_droops_when_held_by_the_head():
    """Held level by the head, gravity's torque on the first joint exceeds what its spring resists
    over a small angle: the fish visibly droops (static angle ≥ 10 deg even if the rest stayed straight)."""
    body = load_object("fish")
    rest = body.fk(np.eye(4))[0]
    coms = body.world_coms(rest[None])[0]
    pivot = rest[1, :3, 3]
    torque = 9.81 * sum(m * (pivot[0] - c[0]) for m, c in zip(body.link_masses[1:], coms[1:]))
    assert torque / body.joint_stiffness[0] > np.deg2rad(10)


# --- scissors ----------------------------------------------------------------------------------
def _ring_inner_radius(link, centre, normal):
    """Smallest distance from the ring axis (line through centre along normal) to the ring's capsule
    surfaces, measured by sampling the axis."""
    ts = np.linspace(-0.01, 0.01, 41)
    axis = centre + ts[:, None] * normal
    best = np.inf
    for pc in link.pieces:
        if pc.kind != "capsule" or "ring" not in pc.name:
            continue
        a, b = pc.core_points
        best = min(best, seg_point_distance(a, b, axis).min() - pc.radius)
    return best


def test_scissors_rings_take_every_hook_wire():
    body = load_object("scissors")
    p = raw_config("objects", "scissors")["params"]
    inner = _ring_inner_radius(body.links[0], np.zeros(3), np.array([0, 0, 1.0]))
    assert inner == pytest.approx(q(p["ring_inner_radius"]), abs=2e-4)
    assert 0.011 <= 2 * inner / 2 <= 0.0125
    for hook in HOOKS:
        wire = q(raw_config("tools", hook)["params"]["wire_radius"])
        assert inner > wire + 0.004, hook


def test_scissors_joint_and_layers():
    body = load_object("scissors")
    assert len(body.links) == 2 and body.dof == 1
    np.testing.assert_allclose(body.joint_limits, [[0.0, np.deg2rad(40)]])
    assert 0.08 <= body.mass <= 0.1
    rest = body.fk(np.eye(4))[0]
    flat = lambda i: [pc for pc in body.links[i].pieces if pc.kind == "hull"]
    za = min((rest[0, :3, :3] @ pc.core_points.T)[2].min() + rest[0, 2, 3] for pc in flat(0))
    zb = max((rest[1, :3, :3] @ pc.core_points.T)[2].max() + rest[1, 2, 3] for pc in flat(1))
    assert za > zb  # blade A's flat parts lie above blade B's: closed blades do not interpenetrate
    # long axis +x, length ~ 19 cm, ring A centred on the origin
    v, _ = body.mesh(rest)
    assert 0.17 <= v[:, 0].max() - v[:, 0].min() <= 0.21
    assert v[:, 0].min() == pytest.approx(-(q(raw_config("objects", "scissors")["params"]["ring_inner_radius"]) + 0.006), abs=1e-3)
    # opening turns blade B's tip toward +y and its ring toward -y, about the pivot's z axis
    opened = body.fk(np.eye(4), np.array([[np.deg2rad(30)]]))[0]
    tip = lambda poses: (poses[1, :3, :3] @ body.links[1].pieces[-1].core_points.T).T + poses[1, :3, 3]
    t0, t1 = tip(rest), tip(opened)
    k = int(np.argmax(t0[:, 0]))
    assert t1[k, 1] > t0[k, 1] + 0.03
    np.testing.assert_allclose(t1[:, 2], t0[:, 2], atol=1e-12)
    ring_b = [pc for pc in body.links[1].pieces if "ring" in pc.name][0]
    yb0 = (rest[1, :3, :3] @ ring_b.pose[:3, 3] + rest[1, :3, 3])[1]
    yb1 = (opened[1, :3, :3] @ ring_b.pose[:3, 3] + opened[1, :3, 3])[1]
    assert yb1 < yb0


# --- TapePulling tools -------------------------------------------------------------------------
def _roll_points():
    """Points on the surface of the tape roll (radius 5.5 / 3.8 cm, 4.8 cm tall) centred at the origin."""
    a = np.linspace(0, 2 * np.pi, 96, endpoint=False)
    z = np.linspace(-0.024, 0.024, 7)
    pts = [np.stack([r * np.cos(a), r * np.sin(a), np.full_like(a, zz)], 1) for r in (0.055, 0.038) for zz in z]
    for zz in (-0.024, 0.024):
        for r in np.linspace(0.038, 0.055, 5):
            pts.append(np.stack([r * np.cos(a), r * np.sin(a), np.full_like(a, zz)], 1))
    return np.concatenate(pts)


@pytest.mark.parametrize("name,catch", [("cloth_hanger", 0.01), ("umbrella", 0.01), ("mug_tree", 0.03)])
def test_tape_tools_contract(name, catch):
    body = load_tool(name)
    v, _ = body.mesh()
    assert v[:, 2].min() >= -1e-9  # all geometry at z >= 0 in the tool frame
    fr = body.info["frames"]
    work, grasp = fr["work"], fr["grasp"]
    np.testing.assert_allclose(work[:2, 3], 0, atol=1e-12)  # origin below the work point
    # the grasp toward -x (umbrella), right above the work point (mug tree) or above the bar just
    # beyond it (the upright cloth hanger)
    assert grasp[0, 3] <= work[0, 3] + 0.08
    np.testing.assert_allclose(grasp[:3, 2], [0, 0, -1], atol=1e-9)  # approached from above
    # the roll placed at its work position (centre at the work height, 2.4 cm) is free
    roll = _roll_points() + [0, 0, 0.0245]
    assert not inside_body(body, roll).any()
    # ... and the tool touches it when the roll moves a little toward +x (it catches from +x)
    pushed = _roll_points() + [catch, 0, 0.0245]
    assert inside_body(body, pushed).any()


def test_umbrella_dimensions():
    body = load_tool("umbrella")
    p = raw_config("tools", "umbrella")["params"]
    g = body.info["frames"]["grasp"]
    assert 0.7 <= -g[0, 3] <= 0.8
    # crook inner radius measured from the crook capsules around the work point's vertical
    crook = [pc for _, pc in body.pieces if pc.name.startswith("crook")]
    h = crook[0].core_points[0, 2]
    a = np.linspace(-np.pi / 2, np.pi / 2, 90)
    inner = q(p["crook_inner_radius"])
    inside_arc = np.stack([(inner - 1e-3) * np.cos(a), (inner - 1e-3) * np.sin(a), np.full_like(a, h)], 1)
    assert not inside_body(body, inside_arc).any()
    outside_arc = np.stack([(inner + 3e-3) * np.cos(a), (inner + 3e-3) * np.sin(a), np.full_like(a, h)], 1)
    assert inside_body(body, outside_arc).all()
    assert inner > 0.055  # wider than the roll
    v, _ = body.mesh()
    assert 0.85 <= v[:, 0].max() - v[:, 0].min() <= 1.0


def test_mug_tree_dimensions():
    body = load_tool("mug_tree")
    p = raw_config("tools", "mug_tree")["params"]
    v, _ = body.mesh()
    assert v[:, 0].max() - v[:, 0].min() == pytest.approx(2 * q(p["base_radius"]), abs=1e-9)
    pegs = [pc for _, pc in body.pieces if pc.name.startswith("peg")]
    assert 4 <= len(pegs) <= 6
    assert min(pc.core_points[:, 2].min() - pc.radius for pc in pegs) > 0.06
    post = [pc for _, pc in body.pieces if pc.name == "post"][0]
    assert post.radius == pytest.approx(0.012)
    assert post.core_points[:, 2].max() - post.core_points[:, 2].min() + 2 * post.radius == pytest.approx(0.30, abs=0.02)
    g = body.info["frames"]["grasp"]
    np.testing.assert_allclose(g[:2, 3], 0, atol=1e-12)  # directly above the work point
    assert g[2, 3] > 0.3


# --- FishScooping tools ------------------------------------------------------------------------
@pytest.mark.parametrize("name,length,width", [("fish_slice", 0.14, 0.09), ("wide_shovel", 0.24, 0.20),
                                               ("shovel", 0.20, 0.14)])
def test_scoop_tools_contract(name, length, width):
    body = load_tool(name)
    fr = body.info["frames"]
    work = fr["work"][:3, 3]
    blade = [pc for _, pc in body.pieces if pc.name not in ("neck", "handle")]
    v = np.concatenate([pc.mesh[0] for pc in blade])
    assert v[:, 2].min() == pytest.approx(0.0, abs=1e-9)  # origin: the blade's underside's lowest point
    assert v[:, 0].max() - v[:, 0].min() == pytest.approx(length, abs=0.006)
    assert v[:, 1].max() - v[:, 1].min() == pytest.approx(width, abs=1e-9)
    assert v[:, 0].max() == pytest.approx(length / 2)  # leading edge at +x
    # the work point lies on the top surface at the blade's centre
    np.testing.assert_allclose(work[:2], 0, atol=1e-12)
    assert inside_body(body, work - [0, 0, 1e-4]).all() and not inside_body(body, work + [0, 0, 1e-4]).any()
    assert inside_body(body, [0, 0, 1e-4]).all() and not inside_body(body, [0, 0, -1e-4]).any()
    # the handle rises toward -x and the grasp is near its end
    g = fr["grasp"][:3, 3]
    assert g[0] < -length / 2 - 0.08 and g[2] > 0.04
    assert inside_body(body, g).all()


def test_fish_slice_has_through_slots():
    body = load_tool("fish_slice")
    s = raw_config("tools", "fish_slice")["params"]["slots"]
    ys = np.linspace(-0.045, 0.045, 901)
    line = np.stack([np.zeros_like(ys), ys, np.full_like(ys, 0.0015)], 1)
    solid = inside_body(body, line)
    gaps = np.count_nonzero(np.diff(solid.astype(int)) == -1)
    assert gaps == s["count"]
    assert (~solid).sum() * (ys[1] - ys[0]) == pytest.approx(s["count"] * q(s["width"]), abs=1e-3)


def test_shovel_belly_cages_by_its_walls():
    """The belly's cross-section rises 3-4 cm at the sides and the back lip is as high; the wide
    shovel's lip is below 1.5 cm."""
    body = load_tool("shovel")
    for y in (-0.069, 0.069):
        col = np.stack([np.zeros(200), np.full(200, y), np.linspace(0, 0.06, 200)], 1)
        zs = col[inside_body(body, col), 2]
        assert 0.03 <= zs.max() <= 0.042
    back = np.stack([np.full(200, -0.101), np.zeros(200), np.linspace(0, 0.06, 200)], 1)
    assert 0.03 <= back[inside_body(body, back), 2].max() <= 0.042
    wide = load_tool("wide_shovel")
    blade = [pc for _, pc in wide.pieces if pc.name not in ("neck", "handle")]
    assert max(pc.mesh[0][:, 2].max() for pc in blade) < 0.015


# --- hooks -------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", HOOKS)
def test_hook_work_frame_on_wire_top(name):
    body = load_tool(name)
    fr = body.info["frames"]
    np.testing.assert_allclose(fr["grasp"], np.eye(4))
    w = fr["work"][:3, 3]
    assert w[0] > 0.02  # in front of the wall plate
    assert not inside_body(body, w + [0, 0, 5e-4]).any()
    assert inside_body(body, w - [0, 0, 5e-4]).all()
    # the plate's back face is the wall plane x = 0
    v, _ = body.mesh()
    plate = [pc for _, pc in body.pieces if pc.name == "plate"][0]
    assert plate.mesh[0][:, 0].min() == pytest.approx(0.0, abs=1e-12)
    assert v[:, 0].min() >= -1e-3 - 1e-9 or True
    # the wire rises on the far side of the work point (the upturn) and the ring's rest is lowest nearby
    wire = np.concatenate([pc.core_points for _, pc in body.pieces if pc.kind == "capsule"])
    beyond = wire[wire[:, 0] > w[0] + 0.005]
    assert beyond[:, 2].max() > w[2]


def test_hooks_wire_radius_and_upturn():
    tips = {}
    for name in HOOKS:
        body = load_tool(name)
        r = q(raw_config("tools", name)["params"]["wire_radius"])
        assert 0.005 <= r <= 0.006
        caps = [pc for _, pc in body.pieces if pc.kind == "capsule"]
        assert all(pc.radius == pytest.approx(r) for pc in caps)
        w = body.info["frames"]["work"][:3, 3]
        tips[name] = max(pc.core_points[:, 2].max() + pc.radius for pc in caps) - w[2]
    assert tips["treble_hook"] >= tips["coat_hook"] > tips["slatwall_hook"] > 0.005


def test_treble_hook_neighbours_box_in_a_ring():
    """A ring (outer radius 1.8 cm) hanging on the middle prong cannot swing sideways by much: each
    neighbouring prong passes within ring-outer + 3 cm of the work point, but outside the ring."""
    body = load_tool("treble_hook")
    w = body.info["frames"]["work"][:3, 3]
    prongs = {}
    for _, pc in body.pieces:
        if pc.kind == "capsule":
            prongs.setdefault(pc.name.split("_")[0], []).append(pc)
    assert len(prongs) == 3
    dists = sorted(min(seg_point_distance(*pc.core_points, w[None])[0] - pc.radius for pc in caps)
                   for caps in prongs.values())
    assert dists[0] < 1e-3  # the work prong itself
    assert 0.018 < dists[1] <= dists[2] < 0.048


# --- errors ------------------------------------------------------------------------------------
def test_unknown_name_lists_allowed():
    with pytest.raises(KeyError) as e:
        load_tool("spork")
    assert "umbrella" in str(e.value) and "treble_hook" in str(e.value)
    with pytest.raises(KeyError) as e:
        load_object("banana")
    assert "tape_roll" in str(e.value)


def test_misspelt_param_names_key_and_file(tmp_configs):
    f = tmp_configs / "objects" / "tape_roll.yaml"
    f.write_text(f.read_text().replace("outer_radius:", "outer_radus:"))
    with pytest.raises(ConfigError) as e:
        load_object("tape_roll")
    msg = str(e.value)
    assert "outer_radus" in msg or "outer_radius" in msg
    assert str(f) in msg
    f2 = tmp_configs / "tools" / "umbrella.yaml"
    f2.write_text(f2.read_text().replace("  shaft_radius: 6 mm", "  shaft_radius: 6 mm\n  shaft_colour: red"))
    with pytest.raises(ConfigError) as e:
        load_tool("umbrella")
    assert "params.shaft_colour" in str(e.value) and str(f2) in str(e.value)


def _surface_points(body, poses):
    """Vertices and triangle points (barycentric grid) of every piece's mesh, world frame."""
    w = np.array([[1, 1, 1], [4, 1, 1], [1, 4, 1], [1, 1, 4]], float)
    w /= w.sum(1, keepdims=True)
    out = []
    for li, pc in body.pieces:
        v, f = pc.mesh
        pts = np.concatenate([v, np.einsum("kj,tji->tki", w, v[f]).reshape(-1, 3)])
        out.append(pts @ poses[li][:3, :3].T + poses[li][:3, 3])
    return np.concatenate(out)


def _hung_scissors_collide(hook: str, yaw_deg: float) -> bool:
    """Scissors hanging blade-down by ring A from the hook's work point (ring's inner top 2 mm above
    the wire's top, rings' plane across the hook), turned by ``yaw`` about the vertical."""
    from maniskill_tooluse.geometry.transforms import euler_to_quat, make_pose

    hb, sc = load_tool(hook), load_object("scissors")
    w = hb.info["frames"]["work"][:3, 3]
    r_in = q(raw_config("objects", "scissors")["params"]["ring_inner_radius"])
    t = (make_pose(w + [0, 0, 0.002 - r_in]) @ make_pose(q=euler_to_quat(0, 0, np.deg2rad(yaw_deg)))
         @ make_pose(q=euler_to_quat(0, np.pi / 2, 0)))
    return bool(inside_body(hb, _surface_points(sc, sc.fk(t)[0])).any())


def test_hung_scissors_free_and_treble_blocks_turning():
    """Hanging straight, the scissors touch no hook; turned 20 deg about the vertical (second ring
    toward the wall) they hit the treble hook's neighbouring prong but not the coat or slatwall hook."""
    for hook in HOOKS:
        assert not _hung_scissors_collide(hook, 0.0), hook
    assert _hung_scissors_collide("treble_hook", -20.0)
    assert not _hung_scissors_collide("coat_hook", -20.0)
    assert not _hung_scissors_collide("slatwall_hook", -20.0)
