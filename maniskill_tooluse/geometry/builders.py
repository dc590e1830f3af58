"""One builder per kind of tool or object, registered by name for the configs' ``builder:`` key.

Each builder reads its ``params`` node (quantities with units), calls ``params.done()`` so a misspelt
key is an error naming the key and the file, and returns the links plus the frames it can compute.

Frames (tool frame; see COMMON frames contract):

- TapePulling tools (``cloth_hanger``, ``umbrella``, ``mug_tree``): origin on the table plane directly
  below the work point, every piece at z >= 0, +x away from the robot; the working part catches the
  roll (radius 5.5 cm) from its +x side. ``work`` = the roll centre's place (at ``work_height``), axes
  of the tool frame; ``grasp`` = the held point (between the Panda's fingertips), z = approach
  direction, y = finger closing direction.
- FishScooping tools (``fish_slice``, ``flat_shovel``, ``trough_shovel``): origin at the lowest point
  of the blade's underside (its centre), +x = leading edge, handle rising toward -x; ``work`` = centre
  of the blade's (belly's) top surface; ``grasp`` near the handle's end, hand above the handle.
- Hooks (``hook``): origin at the centre of the wall plate's back face (wall = plane x = 0), wire
  protruding along +x, z up; ``work`` = the top of the wire at the lowest point of the work prong
  (its x axis along that prong), ``grasp`` = identity (fixed on the wall).
- Objects: ``tape_roll`` one link, frame at its centre, axis z. ``fish``: link 0 = head, frame at the
  head segment's centre (mid-length, mid-thickness), body along -x, belly toward -z; joints bend
  about the fish's local y so that +angle lowers the tail (droops). ``scissors``: link 0 = blade A,
  frame at its finger ring's centre, long axis +x, plane x-y; link 1 = blade B, revolute about the
  scissors' z at the pivot, 0 = closed, + = open.
"""
from __future__ import annotations

from typing import Any as Any_

import numpy as np

from ..config import ConfigNode
from ..config import parse_quantity as _q
from .pieces import Joint, Link, Piece, capsule_between, hull
from .registry import Build, BuildContext, pose_from_node, register_builder, single_link
from .shapes import (annulus_sectors, disc, frustum_x, lofted_hull, lowest_point, plate, polyline_capsules,
                     ring_capsules, shell_strips, slotted_plate, transformed, trough_profile, wall_strips,
                     wire_path)
from .transforms import euler_to_quat, invert, make_pose


# --- helpers ----------------------------------------------------------------------------------
def hand_frame(point, approach, closing) -> np.ndarray:
    """4x4 grasp frame at ``point``: z = ``approach`` (unit), y = finger ``closing`` direction."""
    z = np.asarray(approach, float) / np.linalg.norm(approach)
    y = np.asarray(closing, float)
    y = y - z * (y @ z)
    y /= np.linalg.norm(y)
    t = np.eye(4)
    t[:3, 0], t[:3, 1], t[:3, 2], t[:3, 3] = np.cross(y, z), y, z, point
    return t


def translation(p) -> np.ndarray:
    return make_pose(p)


def _rz(angle: float) -> np.ndarray:
    return make_pose((0, 0, 0), euler_to_quat(0.0, 0.0, angle))


def _ry(angle: float) -> np.ndarray:
    return make_pose((0, 0, 0), euler_to_quat(0.0, angle, 0.0))


def read_wire_steps(node: ConfigNode, key: str) -> list[tuple]:
    """Wire steps from a YAML list: ``- line: 4 cm`` or ``- arc: {radius: 1.5 cm, angle: 120 deg}``."""
    steps = []
    for s in node.nodes(key):
        kinds = [k for k in ("line", "arc") if k in s]
        if len(kinds) != 1:
            raise s.error("", "each wire step needs exactly one of 'line' or 'arc'")
        if kinds[0] == "line":
            steps.append(("line", s.req("line", float, min=0, dim="length")))
        else:
            a = s.node("arc")
            steps.append(("arc", a.req("radius", float, min=1e-4, dim="length"), a.req("angle", float, dim="angle")))
            a.done()
        s.done()
    return steps


def split_mass_by_volume(total: float, volumes) -> list[float]:
    """Masses proportional to ``volumes`` summing to ``total`` exactly (the last one absorbs rounding)."""
    v = np.asarray(volumes, dtype=float)
    m = list(total * v / v.sum())
    m[-1] = total - sum(m[:-1])
    return m


def check_nonnegative_z(ctx: BuildContext, pieces, what: str, tol: float = 1e-9) -> None:
    zmin = min(p.core_points[:, 2].min() - p.core_radius for p in pieces)
    if zmin < -tol:
        raise ctx.params.error("", f"{what} reaches below the tool frame's z = 0 plane (z = {zmin:.4f} m)")


# --- objects ----------------------------------------------------------------------------------
@register_builder("tape_roll")
def build_tape_roll(ctx: BuildContext) -> Build:
    """A roll of tape lying flat: a thick ring of convex hull sectors, frame at its centre, axis z."""
    p = ctx.params
    r_out = p.req("outer_radius", float, min=1e-3, dim="length")
    r_in = p.req("inner_radius", float, min=1e-3, max=r_out, dim="length")
    height = p.req("height", float, min=1e-3, dim="length")
    n = p.req("sectors", int, min=3, max=64)
    sub = p.opt("chords_per_sector", 2, int, min=1, max=7)
    p.done()
    pieces = annulus_sectors(r_in, r_out, height, n, sub)
    return Build(single_link("roll", pieces, ctx.mass),
                 info={"outer_radius": r_out, "inner_radius": r_in, "height": height})


@register_builder("fish")
def build_fish(ctx: BuildContext) -> Build:
    """A fish lying on its side: ``len(widths) - 1`` links of equal length along -x joined by compliant
    revolute joints bending in the vertical plane.

    Each link is a frustum between two similar hexagonal cross-sections (sharp rims at ±y, flat top and
    bottom) spanning the stations' full ``widths``; its thickness/width ratio is the mean of its two
    stations', so the stations' thicknesses are matched on average. Similar sections keep every face
    planar, so PhysX cooks exactly these hulls (nearly-but-not-quite planar faces get merged by its
    cooking tolerance, changing shape and mass)."""
    p = ctx.params
    length = p.req("length", float, min=1e-2, dim="length")
    widths = p.req("widths", "vec", min=1e-3, dim="length")
    thick = p.req("thicknesses", "vec", min=1e-3, dim="length")
    if len(widths) != len(thick) or len(widths) < 2:
        raise p.error("thicknesses", f"needs as many stations as widths ({len(widths)}), at least 2")
    sides = p.opt("section_sides", 6, int, min=4, max=16)
    j = p.node("joints")
    k = j.req("stiffness", float, min=0, dim="angular_stiffness")
    damping = j.req("damping", float, min=0, dim="angular_damping")
    limit = j.req("limit", float, min=0, max=np.pi, dim="angle")
    j.done()
    p.done()
    n = len(widths) - 1
    seg = length / n
    # Pieces are made in a "segment frame" (x = toward the head, origin at the link's front joint);
    # link 0's frame is at its segment's middle, the other links' frames are their joint frames,
    # turned by -90 deg about z so the joint axis (local x) is the fish's -y.
    to_child = _rz(np.pi / 2)  # segment frame → joint/child frame
    # the n-gon's vertices are on the ellipse; scale it so its flat top sits at the half thickness
    z_top = np.sin(2 * np.pi * np.arange(sides) / sides).max()
    pieces, vols, thick_max = [], [], 0.0
    for i in range(n):
        rho = (thick[i] + thick[i + 1]) / (widths[i] + widths[i + 1])
        thick_max = max(thick_max, rho * max(widths[i], widths[i + 1]))
        sec = [(x, w / 2, rho * w / 2 / z_top) for x, w in ((0.0, widths[i]), (-seg, widths[i + 1]))]
        piece = lofted_hull(sec, sides, phase=0.0, name=f"seg{i}")
        frame = translation((seg / 2, 0, 0)) if i == 0 else to_child
        pieces.append(Piece(piece.kind, frame @ piece.pose, vertices=piece.vertices, name=piece.name))
        vols.append(piece.volume)
    masses = split_mass_by_volume(ctx.mass, vols)
    out = [Link("head", (pieces[0],), masses[0])]
    for i in range(1, n):
        # joint i-1 sits at the rear face of link i-1
        origin = (translation((-seg / 2, 0, 0)) @ _rz(-np.pi / 2)) if i == 1 else translation((0, -seg, 0))
        joint = Joint(origin, -limit, limit, stiffness=k, damping=damping)
        out.append(Link(f"seg{i}" if i < n - 1 else "tail", (pieces[i],), masses[i], parent=i - 1, joint=joint))
    return Build(out, info={"length": length, "max_width": max(widths), "max_thickness": thick_max,
                            "segment_length": seg})


@register_builder("scissors")
def build_scissors(ctx: BuildContext) -> Build:
    """Scissors: two halves (finger ring of capsules, flat shank and tapered flat blade) stacked in z,
    blade A (link 0) above blade B (link 1), one revolute joint at the pivot about the scissors' z."""
    p = ctx.params
    ring_in = p.req("ring_inner_radius", float, min=1e-3, dim="length")
    wire = p.req("ring_wire_radius", float, min=1e-4, dim="length")
    ring_n = p.req("ring_segments", int, min=6, max=24)
    spacing = p.req("ring_spacing", float, min=2 * (ring_in + 2 * wire), dim="length")
    pivot_x = p.req("pivot_x", float, min=ring_in + 2 * wire, dim="length")
    blade_len = p.req("blade_length", float, min=1e-2, dim="length")
    blade_w = p.req("blade_width", float, min=1e-3, dim="length")
    tip_w = p.req("tip_width", float, min=1e-4, dim="length")
    shank_w = p.req("shank_width", float, min=1e-3, dim="length")
    t = p.req("thickness", float, min=1e-4, dim="length")
    gap = p.req("layer_gap", float, min=0, dim="length")
    open_max = p.req("max_opening", float, min=0, max=np.pi / 2, dim="angle")
    damping = p.opt("joint_damping", 0.0, float, min=0, dim="angular_damping")
    p.done()
    axis_y = -spacing / 2
    pivot = np.array([pivot_x, axis_y])

    def half(ring_y: float, z_mid: float, name: str) -> list[Piece]:
        ring_c = np.array([0.0, ring_y])
        pieces = ring_capsules(ring_in, wire, ring_n, (0.0, ring_y, z_mid), name=f"{name}_ring")
        d = (pivot - ring_c) / np.linalg.norm(pivot - ring_c)
        start = ring_c + d * (ring_in + wire)  # on the ring's wire centre line
        pieces.append(_flat_bar(start, shank_w, pivot, shank_w, z_mid, t, f"{name}_shank"))
        pieces.append(_flat_bar(pivot - [shank_w / 2, 0], blade_w, pivot + [blade_len, 0], tip_w, z_mid, t,
                                f"{name}_blade"))
        return pieces

    z_a = gap / 2 + t / 2
    a = half(0.0, z_a, "a")
    b = half(-spacing, -z_a, "b")
    # joint frame at the pivot with its x along the scissors' z
    origin = translation((pivot_x, axis_y, 0.0)) @ _ry(-np.pi / 2)
    b = transformed(b, invert(origin))
    ma, mb = split_mass_by_volume(ctx.mass, [sum(x.volume for x in a), sum(x.volume for x in b)])
    links = [Link("blade_a", tuple(a), ma),
             Link("blade_b", tuple(b), mb, parent=0, joint=Joint(origin, 0.0, open_max, damping=damping))]
    return Build(links, info={"ring_inner_radius": ring_in, "ring_wire_radius": wire,
                              "length": pivot_x + blade_len + ring_in + 2 * wire})


def _flat_bar(p0, w0, p1, w1, z_mid, t, name) -> Piece:
    """A flat tapered bar (hull) in the x-y plane from 2-D point p0 (width w0) to p1 (width w1),
    thickness t centred at z_mid."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = (p1 - p0) / np.linalg.norm(p1 - p0)
    nrm = np.array([-d[1], d[0]])
    xy = np.array([p0 + nrm * w0 / 2, p0 - nrm * w0 / 2, p1 + nrm * w1 / 2, p1 - nrm * w1 / 2])
    v = np.concatenate([np.c_[xy, np.full(4, z_mid + s * t / 2)] for s in (-1, 1)])
    return hull(v, name=name)


# --- TapePulling tools --------------------------------------------------------------------------
@register_builder("cloth_hanger")
def build_cloth_hanger(ctx: BuildContext) -> Build:
    """A wire clothes hanger held upright by its hook, its triangle in the tool's y-z plane: the bottom
    bar runs along y on the table plane just beyond (+x of) the roll's place and pulls the roll toward
    -x; the shoulders rise from the bar's ends to the neck, far above the roll, so in the roll's plane
    only the straight bar (and its corners 20 cm out) holds it — the paper's "minimal constraint".
    Tool origin = the roll centre's place (``catch_radius`` + ``clearance`` from the bar's wire); the hand
    holds the stem from above."""
    p = ctx.params
    width = p.req("width", float, min=1e-2, dim="length")
    height = p.req("shoulder_height", float, min=1e-2, dim="length")
    r = p.req("wire_radius", float, min=1e-4, dim="length")
    stem = p.req("stem_length", float, min=0, dim="length")
    hook_r = p.req("hook_radius", float, min=r, dim="length")
    hook_angle = p.req("hook_angle", float, min=0, max=2 * np.pi, dim="angle")
    catch_r = p.req("catch_radius", float, min=1e-3, dim="length")
    clearance = p.req("clearance", float, min=0, dim="length")
    work_h = p.req("work_height", float, min=0, dim="length")
    step = p.opt("arc_step", np.deg2rad(30), float, min=np.deg2rad(5), dim="angle")
    p.done()
    bar_x = catch_r + clearance + r
    corners = np.array([[bar_x, -width / 2, r], [bar_x, width / 2, r], [bar_x, 0.0, r + height]])
    frame = polyline_capsules(np.array([corners[0], corners[1], corners[2], corners[0]]), r, name="frame")
    # Stem straight up from the neck, then the hook curling over in the same (y-z) plane.
    hook_pts = wire_path([("line", stem), ("arc", hook_r, hook_angle)], start=corners[2], heading=np.pi / 2,
                         plane=((0, 1, 0), (0, 0, 1)), max_arc_step=step)
    pieces = frame + polyline_capsules(hook_pts, r, name="hook")
    check_nonnegative_z(ctx, pieces, "the hanger")
    grasp = hand_frame(corners[2] + np.array([0.0, 0.0, stem / 2]), (0, 0, -1), (0, 1, 0))
    work = translation((0.0, 0.0, work_h))
    return Build(single_link("hanger", pieces, ctx.mass), {"grasp": grasp, "work": work},
                 {"width": width + 2 * r, "bar_x": bar_x})


@register_builder("umbrella")
def build_umbrella(ctx: BuildContext) -> Build:
    """A closed stick umbrella lying on its side: a J-shaped crook handle curling in the table plane
    around the tool origin (the roll's place), the shaft running from the crook toward -x and the closed
    canopy as a thin truncated cone around it. Shaft axis height = the widest radius (canopy touches
    the table plane)."""
    p = ctx.params
    crook_in = p.req("crook_inner_radius", float, min=1e-3, dim="length")
    crook_r = p.req("crook_wire_radius", float, min=1e-3, dim="length")
    crook_angle = p.req("crook_angle", float, min=0, max=1.5 * np.pi, dim="angle")
    crook_tip = p.opt("crook_tip_length", 0.0, float, min=0, dim="length")
    shaft_r = p.req("shaft_radius", float, min=1e-3, dim="length")
    shaft_len = p.req("shaft_length", float, min=1e-2, dim="length")
    can = p.node("canopy")
    c0 = can.req("start", float, min=0, dim="length")
    c1 = can.req("end", float, min=c0, dim="length")
    r0 = can.req("radius_start", float, min=shaft_r, dim="length")
    r1 = can.req("radius_end", float, min=shaft_r, dim="length")
    sides = can.opt("sides", 12, int, min=6, max=16)
    can.done()
    if c1 > shaft_len:
        raise can.error("end", f"canopy ends beyond the shaft ({shaft_len} m)")
    grasp_at = p.req("grasp_distance", float, min=0, max=shaft_len, dim="length")
    work_h = p.req("work_height", float, min=0, dim="length")
    step = p.opt("arc_step", np.deg2rad(30), float, min=np.deg2rad(5), dim="angle")
    p.done()
    h = max(r0, r1, crook_r, shaft_r)
    rc = crook_in + crook_r
    pts = wire_path([("arc", rc, crook_angle)] + ([("line", crook_tip)] if crook_tip > 0 else []),
                    start=(0.0, -rc, h), heading=0.0, plane=((1, 0, 0), (0, 1, 0)), max_arc_step=step)
    pieces = polyline_capsules(pts, crook_r, name="crook")
    pieces.append(capsule_between((0.0, -rc, h), (-shaft_len, -rc, h), shaft_r, name="shaft"))
    pieces.append(frustum_x(-c0, r0, -c1, r1, sides, (-rc, h), name="canopy"))
    check_nonnegative_z(ctx, pieces, "the umbrella")
    grasp = hand_frame((-grasp_at, -rc, h), (0, 0, -1), (0, 1, 0))
    work = translation((0.0, 0.0, work_h))
    return Build(single_link("umbrella", pieces, ctx.mass), {"grasp": grasp, "work": work},
                 {"crook_inner_radius": crook_in, "axis_height": h, "length": shaft_len + rc + crook_r})


@register_builder("mug_tree")
def build_mug_tree(ctx: BuildContext) -> Build:
    """A mug tree held inverted: the post points down (its tip touching the table plane at the tool
    origin), the round base on top with a short knob the robot grips, pegs angled downward whose lowest
    points stay above ``min_peg_height`` (clear of the roll's top)."""
    p = ctx.params
    post_len = p.req("post_length", float, min=1e-2, dim="length")
    post_r = p.req("post_radius", float, min=1e-3, dim="length")
    base_r = p.req("base_radius", float, min=post_r, dim="length")
    base_t = p.req("base_thickness", float, min=1e-3, dim="length")
    base_sides = p.opt("base_sides", 16, int, min=6, max=16)
    knob_r = p.req("knob_radius", float, min=1e-3, dim="length")
    knob_len = p.req("knob_length", float, min=1e-3, dim="length")
    pegs = p.node("pegs")
    peg_n = pegs.req("count", int, min=1, max=8)
    peg_r = pegs.req("radius", float, min=1e-3, dim="length")
    peg_len = pegs.req("length", float, min=1e-3, dim="length")
    peg_angle = pegs.req("angle_down", float, min=-np.pi / 2, max=np.pi / 2, dim="angle")
    heights = pegs.req("attach_heights", "vec", min=0, max=post_len, dim="length")
    min_h = pegs.req("min_height", float, min=0, dim="length")
    pegs.done()
    work_h = p.req("work_height", float, min=0, dim="length")
    p.done()
    pieces = [capsule_between((0, 0, post_r), (0, 0, post_len), post_r, name="post"),
              disc(base_r, base_t, base_sides, (0, 0, post_len + base_t / 2), name="base"),
              capsule_between((0, 0, post_len + base_t), (0, 0, post_len + base_t + knob_len), knob_r, name="knob")]
    for i in range(peg_n):
        phi = 2 * np.pi * i / peg_n
        z = heights[i % len(heights)]
        d = np.array([np.cos(phi) * np.cos(peg_angle), np.sin(phi) * np.cos(peg_angle), -np.sin(peg_angle)])
        end = np.array([0, 0, z]) + peg_len * d
        if end[2] - peg_r < min_h:
            raise pegs.error("length", f"peg {i} reaches down to z = {end[2] - peg_r:.3f} m < min_height {min_h} m")
        pieces.append(capsule_between((0, 0, z), end, peg_r, name=f"peg{i}"))
    grasp = hand_frame((0, 0, post_len + base_t + knob_len / 2), (0, 0, -1), (0, 1, 0))
    work = translation((0.0, 0.0, work_h))
    return Build(single_link("mug_tree", pieces, ctx.mass), {"grasp": grasp, "work": work},
                 {"post_radius": post_r, "post_length": post_len, "base_radius": base_r})


# --- FishScooping tools -------------------------------------------------------------------------
def _handle(p: ConfigNode, attach: np.ndarray) -> tuple[list[Piece], np.ndarray]:
    """A neck and a handle rising from ``attach`` toward -x at ``angle`` above horizontal; the grasp
    sits ``grasp_from_end`` before the handle's end, the hand above the handle, fingers closing along y."""
    h = p.node("handle")
    angle = h.req("angle", float, min=0, max=np.pi / 2, dim="angle")
    neck_len = h.req("neck_length", float, min=0, dim="length")
    neck_r = h.req("neck_radius", float, min=1e-3, dim="length")
    length = h.req("length", float, min=1e-2, dim="length")
    radius = h.req("radius", float, min=1e-3, dim="length")
    from_end = h.req("grasp_from_end", float, min=0, max=length, dim="length")
    h.done()
    d = np.array([-np.cos(angle), 0.0, np.sin(angle)])
    a = np.asarray(attach, float)
    b = a + neck_len * d
    c = b + length * d
    pieces = []
    if neck_len > 0:
        pieces.append(capsule_between(a, b, neck_r, name="neck"))
    pieces.append(capsule_between(b, c, radius, name="handle"))
    grasp = hand_frame(c - from_end * d, (-np.sin(angle), 0.0, -np.cos(angle)), (0, 1, 0))
    return pieces, grasp


@register_builder("fish_slice")
def build_fish_slice(ctx: BuildContext) -> Build:
    """A slotted fish slice: a flat thin blade with parallel slots along x, and a handle."""
    p = ctx.params
    length = p.req("blade_length", float, min=1e-2, dim="length")
    width = p.req("blade_width", float, min=1e-2, dim="length")
    t = p.req("thickness", float, min=1e-4, dim="length")
    slots = p.node("slots")
    n = slots.req("count", int, min=0, max=12)
    sw = slots.req("width", float, min=1e-4, dim="length")
    sl = slots.req("length", float, min=1e-3, max=length, dim="length")
    slots.done()
    pieces = slotted_plate(length, width, t, n, sw, sl, (0, 0, t / 2))
    hp, grasp = _handle(p, np.array([-length / 2, 0.0, 0.0]))
    # lift the attach point so the neck's capsule does not dip below the blade's underside
    lift = max(hp[0].radius, t / 2)
    hp = transformed(hp, translation((0, 0, lift)))
    grasp = translation((0, 0, lift)) @ grasp
    p.done()
    pieces += hp
    check_nonnegative_z(ctx, pieces, "the fish slice")
    return Build(single_link("fish_slice", pieces, ctx.mass), {"grasp": grasp, "work": translation((0, 0, t))},
                 {"blade_length": length, "blade_width": width, "thickness": t})


@register_builder("flat_shovel")
def build_flat_shovel(ctx: BuildContext) -> Build:
    """A flat shovel: a wide flat blade with a low lip along its back and sides, and a handle."""
    p = ctx.params
    length = p.req("blade_length", float, min=1e-2, dim="length")
    width = p.req("blade_width", float, min=1e-2, dim="length")
    t = p.req("thickness", float, min=1e-4, dim="length")
    lip_h = p.req("lip_height", float, min=0, dim="length")
    lip_t = p.req("lip_thickness", float, min=1e-4, dim="length")
    pieces = [plate((length, width, t), (0, 0, t / 2), name="blade")]
    if lip_h > 0:
        zc = t + lip_h / 2
        pieces += [plate((lip_t, width, lip_h), (-length / 2 + lip_t / 2, 0, zc), name="lip_back"),
                   plate((length - lip_t, lip_t, lip_h), (lip_t / 2, width / 2 - lip_t / 2, zc), name="lip_left"),
                   plate((length - lip_t, lip_t, lip_h), (lip_t / 2, -width / 2 + lip_t / 2, zc), name="lip_right")]
    hp, grasp = _handle(p, np.array([-length / 2, 0.0, 0.0]))
    lift = max(hp[0].radius, t / 2)
    hp = transformed(hp, translation((0, 0, lift)))
    grasp = translation((0, 0, lift)) @ grasp
    p.done()
    pieces += hp
    check_nonnegative_z(ctx, pieces, "the shovel")
    return Build(single_link("flat_shovel", pieces, ctx.mass), {"grasp": grasp, "work": translation((0, 0, t))},
                 {"blade_length": length, "blade_width": width, "lip_height": lip_h})


@register_builder("trough_shovel")
def build_trough_shovel(ctx: BuildContext) -> Build:
    """A shovel with a concave belly: a trough-shaped shell (z = side_height·|y/half-width|^exponent)
    of hull strips open at the front, closed at the back by a lip wall up to ``back_height``."""
    p = ctx.params
    length = p.req("blade_length", float, min=1e-2, dim="length")
    width = p.req("blade_width", float, min=1e-2, dim="length")
    side_h = p.req("side_height", float, min=0, dim="length")
    expo = p.req("exponent", float, min=1.0)
    strips = p.req("strips", int, min=2, max=24)
    if strips % 2:
        raise p.error("strips", "must be even so the belly's lowest line is a strip edge")
    t = p.req("thickness", float, min=1e-4, dim="length")
    back_h = p.req("back_height", float, min=t, dim="length")
    back_t = p.req("back_thickness", float, min=1e-4, dim="length")
    prof = trough_profile(width / 2, side_h, expo, strips)
    shell, top = shell_strips(prof, -length / 2, length / 2, t, name="belly")
    back = wall_strips(top, back_h, -length / 2 - back_t, -length / 2 + 1e-9, name="back")
    # the wall's outside face continues the shell underneath, so the back is closed below the belly too
    hp, grasp = _handle(p, np.array([-length / 2 - back_t / 2, 0.0, 0.0]))
    lift = max(hp[0].radius, back_h / 2)
    hp = transformed(hp, translation((0, 0, lift)))
    grasp = translation((0, 0, lift)) @ grasp
    p.done()
    pieces = shell + back + hp
    check_nonnegative_z(ctx, pieces, "the shovel")
    return Build(single_link("trough_shovel", pieces, ctx.mass), {"grasp": grasp, "work": translation((0, 0, t))},
                 {"blade_length": length, "blade_width": width, "side_height": side_h})


# --- hooks --------------------------------------------------------------------------------------
@register_builder("hook")
def build_hook(ctx: BuildContext) -> Build:
    """A wall hook: a plate (back face on the wall plane x = 0) and one or more wire prongs, each a
    planar wire path (line/arc steps in its vertical plane, turned by ``yaw`` about z) starting inside
    the plate. ``work`` = top of the work prong's wire at its lowest point."""
    p = ctx.params
    pl = p.node("plate")
    size = pl.req("size", "vec", length=3, min=1e-3, dim="length")  # x (thickness), y (width), z (height)
    pl.done()
    r = p.req("wire_radius", float, min=1e-4, dim="length")
    step = p.opt("arc_step", np.deg2rad(30), float, min=np.deg2rad(5), dim="angle")
    pieces = [plate(size, (size[0] / 2, 0, 0), name="plate")]
    lows, yaws = [], []
    for i, pr in enumerate(p.nodes("prongs")):
        yaw = pr.opt("yaw", 0.0, float, dim="angle")
        start = pr.opt("start", [size[0] / 2, 0.0, 0.0], "vec", length=3, dim="length")
        pitch = pr.opt("pitch", 0.0, float, min=-np.pi / 2, max=np.pi / 2, dim="angle")
        steps = read_wire_steps(pr, "path")
        pr.done()
        u = (np.cos(yaw), np.sin(yaw), 0.0)
        pts = wire_path(steps, start=start, heading=pitch, plane=(u, (0, 0, 1)), max_arc_step=step)
        pieces += polyline_capsules(pts, r, name=f"prong{i}_")
        lows.append(lowest_point(_clip_front(pts, size[0])))
        yaws.append(yaw)
    if not lows:
        raise p.error("prongs", "needs at least one prong")
    wp = p.opt("work_prong", 0, int, min=0, max=len(lows) - 1)
    p.done()
    work = translation(lows[wp] + [0, 0, r]) @ _rz(yaws[wp])
    return Build(single_link("hook", pieces, ctx.mass), {"grasp": np.eye(4), "work": work},
                 {"wire_radius": r, "prongs": len(lows)})


def _clip_front(pts: np.ndarray, x_face: float) -> np.ndarray:
    """The part of a polyline in front of the plate's face (x >= x_face): a ring can only rest there."""
    out = []
    for a, b in zip(pts[:-1], pts[1:]):
        if a[0] >= x_face:
            out.append(a)
        if (a[0] - x_face) * (b[0] - x_face) < 0:
            out.append(a + (x_face - a[0]) / (b[0] - a[0]) * (b - a))
    if pts[-1][0] >= x_face:
        out.append(pts[-1])
    return np.array(out)


# --- user tools from YAML primitives ------------------------------------------------------------
@register_builder("primitives")
def build_primitives(ctx: BuildContext) -> Build:
    """A rigid tool from a list of primitives::

        pieces:
          - {kind: box, size: [10 cm, 2 cm, 1 cm], pose: {p: [...], rpy: [...]}}
          - {kind: capsule, radius: 5 mm, length: 8 cm, pose: {...}}     # segment length along x
          - {kind: capsule, radius: 5 mm, from: [...], to: [...]}
          - {kind: sphere, radius: 1 cm, pose: {...}}
          - {kind: hull, vertices: [[x, y, z], ...], pose: {...}}

    Frames (grasp, work) come from the config's ``frames`` section."""
    p = ctx.params
    pieces = []
    for i, node in enumerate(p.nodes("pieces")):
        kind = node.req("kind", str, choices=("box", "capsule", "sphere", "hull"))
        pose_node = node.node("pose", optional=True)
        pose = pose_from_node(pose_node) if pose_node is not None else np.eye(4)
        if kind == "box":
            size = node.req("size", "vec", length=3, min=1e-5, dim="length")
            pc = Piece("box", pose, half_size=tuple(0.5 * np.asarray(size)), name=f"p{i}")
        elif kind == "sphere":
            pc = Piece("sphere", pose, radius=node.req("radius", float, min=1e-5, dim="length"), name=f"p{i}")
        elif kind == "capsule":
            rad = node.req("radius", float, min=1e-5, dim="length")
            if "from" in node:
                a, b = node.req("from", "vec", length=3, dim="length"), node.req("to", "vec", length=3, dim="length")
                pc = transformed([capsule_between(a, b, rad, name=f"p{i}")], pose)[0]
            else:
                pc = Piece("capsule", pose, radius=rad, half_length=node.req("length", float, min=1e-5, dim="length") / 2,
                           name=f"p{i}")
        else:
            raw = node.req("vertices", Any_)
            try:
                v = np.array([[_q(x, "length") for x in row] for row in raw], dtype=float)
                pc = Piece("hull", pose, vertices=v, name=f"p{i}")
            except (TypeError, ValueError) as e:
                raise node.error("vertices", f"expected a list of [x, y, z] points forming a solid: {e}") from None
        node.done()
        pieces.append(pc)
    p.done()
    if not pieces:
        raise p.error("pieces", "needs at least one piece")
    return Build(single_link(ctx.name, pieces, ctx.mass))

