"""Convex decompositions that keep a concave tool's shape (issue 24), checked against the mesh itself.

The figures (:mod:`maniskill_tooluse.geometry.decomposition`) are first checked on cases computed by
hand; then decompositions of a cup and of a bowl on a handle are checked by points whose place is known
from the analytic shape: points in the hollow, clear of the inner surface by the tolerance, must lie in
no piece (a filled hollow fails here), points in the walls must lie in one.
"""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
import yaml
from scipy.spatial import ConvexHull

from conftest import CUP_HEIGHT, CUP_INNER, CUP_WALL, cup_mesh, grid_mesh, write_obj
from maniskill_tooluse.geometry import meshfile
from maniskill_tooluse.geometry.decomposition import measure, point_triangle_distance, winding_number


@pytest.fixture(scope="module")
def coacd_cache(tmp_path_factory):
    """One CoACD cache for the module: each mesh is decomposed once."""
    return tmp_path_factory.mktemp("coacd_cache")


@pytest.fixture
def cache(coacd_cache, monkeypatch):
    monkeypatch.setenv("TOOLUSE_CACHE_DIR", str(coacd_cache))
    return coacd_cache


def inside_any(pieces, pts, tol=0.0):
    out = np.zeros(len(pts), bool)
    for hv in pieces:
        eq = ConvexHull(hv).equations
        out |= np.all(pts @ eq[:, :3].T + eq[:, 3] <= tol, axis=1)
    return out


def test_point_triangle_distance_and_winding_number_on_known_points():
    a, b, c = (np.array(x, float) for x in ((0, 0, 0), (1, 0, 0), (0, 1, 0)))
    p = np.array([[0.2, 0.2, 0.5], [2, 0, 0], [-1, -1, 0], [0.5, 0.5, 0], [1, 1, 0], [0.5, -2, 3]])
    want = [0.5, 1.0, np.sqrt(2), 0.0, np.sqrt(0.5), np.sqrt(13)]
    n = len(p)
    np.testing.assert_allclose(point_triangle_distance(p, np.tile(a, (n, 1)), np.tile(b, (n, 1)), np.tile(c, (n, 1))),
                               want, atol=1e-12)
    box = trimesh.creation.box(extents=(1, 1, 1))
    w = winding_number(np.array([[0, 0, 0], [0.4, -0.4, 0.4], [0.6, 0, 0], [3, 3, 3]]), box.vertices, box.faces)
    np.testing.assert_allclose(w, [1, 1, 0, 0], atol=1e-9)


def test_figures_of_a_filled_hollow_and_of_shrunk_pieces():
    """One hull around the cup fills its hollow: its top face lies over the opening, 30 mm from the
    nearest wall at its centre, and its volume is the outer box's, 2.95x the cup's. Five boxes that
    each stop 2 mm short of the cup's surface leave it 2 mm outside them, and reach nowhere outside it."""
    v, f = cup_mesh()
    q = measure([(v, f)], [v])
    assert 0.0295 <= q.excess <= 0.030 + 1e-9
    outer = (CUP_INNER + 2 * CUP_WALL) ** 2 * CUP_HEIGHT
    cup_volume = outer - CUP_INNER ** 2 * (CUP_HEIGHT - CUP_WALL)
    assert q.volume_ratio == pytest.approx(outer / cup_volume, rel=1e-9)
    assert q.deficit == pytest.approx(0.0, abs=1e-9)
    a, w, d = CUP_INNER / 2, CUP_WALL, 0.002
    boxes = [((-a - w, -a - w, 0), (a + w, a + w, w)), ((-a - w, -a - w, w), (-a, a + w, CUP_HEIGHT)),
             ((a, -a - w, w), (a + w, a + w, CUP_HEIGHT)), ((-a, -a - w, w), (a, -a, CUP_HEIGHT)),
             ((-a, a, w), (a, a + w, CUP_HEIGHT))]
    shrunk = []
    for lo, hi in boxes:
        lo, hi = np.array(lo) + d / 2, np.array(hi) - d / 2   # every face 1 mm in
        shrunk.append(np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]))
    q = measure([(v, f)], shrunk)
    assert q.excess <= 1e-4
    # the cup's outer faces are 1 mm from the pieces; its outer edges sqrt(2) mm, its corners sqrt(3) mm
    assert np.sqrt(3) * 1e-3 * 0.95 <= q.deficit <= np.sqrt(3) * 1e-3 + 1e-9


def test_a_cup_is_decomposed_within_a_millimetre_and_keeps_its_hollow(tmp_path, cache):
    """A box cup (concave: 6 cm inside, 5 mm walls): every point of its hollow more than 1 mm from the
    inner surface is in no piece, every point of its walls more than 1 mm inside them is in one, and the
    pieces' volume is the cup's within 10 %."""
    path = write_obj(tmp_path / "cup.obj", *cup_mesh())
    dec = meshfile.decompose(path)
    rng = np.random.default_rng(0)
    a, w, h, tol = CUP_INNER / 2, CUP_WALL, CUP_HEIGHT, 1e-3
    hollow = rng.uniform([-a + tol, -a + tol, w + tol], [a - tol, a - tol, h + 0.02], (20000, 3))
    assert not inside_any(dec.pieces, hollow).any()
    wall = rng.uniform([a + tol, -a - w + tol, tol], [a + w - tol, a + w - tol, h - tol], (3000, 3))
    floor = rng.uniform([-a - w + tol, -a - w + tol, tol], [a + w - tol, a + w - tol, w - tol], (3000, 3))
    # (within 0.1 mm: CoACD's cut planes leave gaps of a few micrometres between neighbouring pieces)
    assert inside_any(dec.pieces, np.concatenate([wall, floor]), tol=1e-4).all()
    cup_volume = (2 * (a + w)) ** 2 * h - (2 * a) ** 2 * (h - w)
    assert sum(ConvexHull(p).volume for p in dec.pieces) == pytest.approx(cup_volume, rel=0.10)
    fig = dec.report[0]["tries"][-1]["quality"]
    assert fig["surface_error"] <= 1e-3 and abs(fig["volume_ratio"] - 1) <= 0.1


def test_a_mesh_no_threshold_brings_within_the_tolerance_is_refused_with_the_figures(tmp_path, cache, monkeypatch):
    """Asked for 0.01 mm with one CoACD run allowed, the cup is refused, and the refusal gives that
    run's figures (threshold, pieces, volume, distances)."""
    path = write_obj(tmp_path / "cup.obj", *cup_mesh())
    monkeypatch.setattr(meshfile, "MAX_TRIES", 1)
    with pytest.raises(meshfile.DecompositionError, match=r"threshold 0\.05: \d+ pieces, volume 1\.\d+x the mesh's, "
                                                          r"pieces up to [\d.]+ mm outside the mesh"):
        meshfile.decompose(path, tolerance=1e-5)


def test_several_closed_parts_are_decomposed_part_by_part_and_a_part_inside_another_is_refused(tmp_path, cache):
    """Two boxes apart (a tool in two pieces of one body) come out as two pieces, each its box; an
    inside-out box is turned outward; a box inside another (a cavity, or a duplicate shell) is refused,
    naming the part."""
    big, small = trimesh.creation.box(extents=(0.1, 0.04, 0.02)), trimesh.creation.box(extents=(0.02, 0.02, 0.01))
    far = small.copy()
    far.apply_translation((0.2, 0, 0))
    far.faces = far.faces[:, ::-1]                       # inside out
    two = trimesh.util.concatenate([big, far])
    path = write_obj(tmp_path / "two.obj", two.vertices, two.faces)
    dec = meshfile.decompose(path)
    assert len(dec.report) == 2 and len(dec.pieces) == 2
    vols = sorted(ConvexHull(p).volume for p in dec.pieces)
    np.testing.assert_allclose(vols, [0.02 * 0.02 * 0.01, 0.1 * 0.04 * 0.02], rtol=1e-6)
    nested = trimesh.util.concatenate([big, small])
    path = write_obj(tmp_path / "nested.obj", nested.vertices, nested.faces)
    with pytest.raises(meshfile.MeshError, match="part 2 of 2 .* lies inside part 1: a cavity or a duplicate shell"):
        meshfile.decompose(path)


def bowl_on_handle(R=0.06, t=0.004, arcs=12, sections=24):
    """A hemispherical bowl (outer radius R, wall t, open upward, rim at z = R) and a 15 cm bar poking
    into its wall at the rim: two closed parts that overlap."""
    ang = np.linspace(0, np.pi / 2, arcs)
    outer = np.stack([R * np.sin(ang), R - R * np.cos(ang)], 1)
    inner = np.stack([(R - t) * np.sin(ang[::-1]), R - (R - t) * np.cos(ang[::-1])], 1)
    bowl = trimesh.creation.revolve(np.concatenate([outer, inner]), sections=sections)
    bar = trimesh.creation.box(extents=(0.15, 0.02, 0.012))
    bar.apply_translation((-(R + 0.075) + 0.01, 0, R - 0.006))
    return bowl, bar


@pytest.mark.slow
def test_a_bowl_on_a_handle_keeps_its_hollow(tmp_path, cache):
    """At CoACD's default threshold the bowl's pieces reach ~3 mm into its hollow; the threshold is
    refined until they are within 1 mm (0.0137 here, ~185 pieces, ~2.5 min). Checked on the analytic
    shape: the revolved mesh's inner surface lies within 0.63 mm inside the sphere of radius R - t (its
    chords), so hollow points more than 1.63 mm inside that sphere are more than 1 mm from the mesh,
    and must be in no piece; shell points, and the bar's, must be in one."""
    R, t = 0.06, 0.004
    bowl, bar = bowl_on_handle(R, t)
    both = trimesh.util.concatenate([bowl, bar])
    path = write_obj(tmp_path / "bowl.obj", both.vertices, both.faces)
    dec = meshfile.decompose(path)
    tries = dec.report[0]["tries"]
    assert tries[0]["quality"]["excess"] > 1e-3            # the default threshold filled the hollow
    assert tries[-1]["quality"]["surface_error"] <= 1e-3
    rng = np.random.default_rng(1)
    c = np.array([0, 0, R])
    pts = rng.uniform(c - R, c + R, (200000, 3))
    r = np.linalg.norm(pts - c, axis=1)
    hollow = pts[(r < R - t - 1.63e-3) & (pts[:, 2] < R)]
    hollow = hollow[np.abs(hollow[:, 1]) > 0.011]          # clear of the bar where it pokes into the wall
    assert len(hollow) > 5000 and not inside_any(dec.pieces, hollow).any()
    sag = (R - t) * (1 - np.cos(np.pi / 24) * np.cos(np.pi / 4 / (12 - 1)))
    shell = pts[(r > R - t + 0.5e-3) & (r < R * np.cos(np.pi / 24) - 0.5e-3) & (pts[:, 2] < R - 0.5e-3)]
    assert sag < 0.7e-3 and len(shell) > 500 and inside_any(dec.pieces, shell, tol=1e-4).all()
    bar_pts = rng.uniform([-0.205, -0.009, R - 0.011], [-0.07, 0.009, R - 0.001], (2000, 3))
    assert inside_any(dec.pieces, bar_pts, tol=1e-4).all()
    vol = bowl.volume + bar.volume - 0.0   # the overlap is < 0.5 % of the bowl's; the pieces may count it twice
    assert sum(ConvexHull(p).volume for p in dec.pieces) == pytest.approx(vol, rel=0.10)


def test_add_tool_copies_the_mesh_into_the_project_with_a_relative_path(tmp_configs, cache, capsys, tmp_path):
    """The tool's config names the mesh relative to itself, the mesh copied to configs/tools/meshes/, so
    the configs folder moved elsewhere still builds the tool; the decomposition's figures are printed;
    the same name again is refused without --force, replaced with it."""
    import shutil

    from maniskill_tooluse.cli.add_tool import main
    from maniskill_tooluse.geometry.registry import load_body_file

    src = write_obj(tmp_path / "my cup.obj", *cup_mesh())
    assert main(["--task", "ScissorsHanging", "--name", "my_cup", "--mesh", str(src)]) == 0
    out = capsys.readouterr().out
    assert "my_cup: threshold 0.05:" in out and "outside the mesh" in out
    cfg = yaml.safe_load((tmp_configs / "tools" / "my_cup.yaml").read_text())
    assert cfg["params"]["path"] == "meshes/my_cup.obj"
    copied = tmp_configs / "tools" / "meshes" / "my_cup.obj"
    assert copied.read_bytes() == src.read_bytes()
    src.unlink()
    moved = tmp_path / "elsewhere"
    shutil.copytree(tmp_configs, moved)
    body = load_body_file(moved / "tools" / "my_cup.yaml")
    assert body.info["mesh"] == str((moved / "tools" / "meshes" / "my_cup.obj").resolve())
    assert not list((tmp_configs / "tools" / "meshes").glob(".*"))   # no scratch files left
    again = write_obj(tmp_path / "cup2.obj", *cup_mesh())
    assert main(["--task", "ScissorsHanging", "--name", "my_cup", "--mesh", str(again)]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["--task", "ScissorsHanging", "--name", "my_cup", "--mesh", str(again), "--force"]) == 0


def test_add_tool_refuses_a_cup_drawn_in_millimetres_and_one_with_a_cavity(tmp_configs, capsys, tmp_path):
    from maniskill_tooluse.cli.add_tool import main

    mm = write_obj(tmp_path / "cup_mm.obj", *cup_mesh(scale=1000.0))
    assert main(["--task", "ScissorsHanging", "--name", "mm_cup", "--mesh", str(mm)]) == 2
    assert "--scale 0.001" in capsys.readouterr().err
    v, f = cup_mesh()
    inner_v, inner_f = grid_mesh([-0.005, 0.005], [-0.005, 0.005], [0.001, 0.004], np.ones((1, 1, 1), bool))
    inner_v = inner_v + [0.032, 0.0, 0.01]                # a closed box inside the cup's wall: a cavity
    inner_v[:, 0] = 0.0325 + (inner_v[:, 0] - 0.032) * 0.1
    path = write_obj(tmp_path / "cavity.obj", np.concatenate([v, inner_v]), np.concatenate([f, inner_f + len(v)]))
    assert main(["--task", "ScissorsHanging", "--name", "cavity_cup", "--mesh", str(path)]) == 2
    assert "lies inside part 1" in capsys.readouterr().err
    assert not (tmp_configs / "tools" / "cavity_cup.yaml").exists()
