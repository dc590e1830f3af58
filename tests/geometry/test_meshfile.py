"""Bring-your-own tool from a mesh file (CoACD, cached), YAML primitives, export and the CLI."""
from __future__ import annotations

import time

import numpy as np
import pytest
import trimesh
import yaml

from conftest import inside_body, write_l_obj
from maniskill_tooluse.config import ConfigError
from maniskill_tooluse.geometry import meshfile
from maniskill_tooluse.geometry.export import export_body
from maniskill_tooluse.geometry.registry import load_body_file, load_object, load_tool


def _mesh_tool(cfg_dir, mesh_rel="meshes/l.obj", name="l_tool", extra=""):
    (cfg_dir / "tools" / name).with_suffix(".yaml").write_text(
        f"builder: mesh_file\nmass: 250 g\nparams:\n  path: {mesh_rel}\n  scale: 1.0\n{extra}"
        "frames:\n  grasp: {p: [0.05, 0, 0.015], rpy: [3.141592653589793, 0, 0]}\n  work: {p: [0.185, 0, 0.05]}\n")


def test_mesh_file_tool_decomposes_and_caches(tmp_configs):
    (tmp_configs / "tools" / "meshes").mkdir()
    vol = write_l_obj(tmp_configs / "tools" / "meshes" / "l.obj")
    _mesh_tool(tmp_configs)
    t0 = time.perf_counter()
    body = load_tool("l_tool")
    first = time.perf_counter() - t0
    assert body.mass == pytest.approx(0.25, rel=1e-9)
    assert not body.info["coacd_cached"]
    assert len(body.pieces) >= 2  # an L is not convex
    assert all(pc.kind == "hull" and len(pc.vertices) <= 32 for _, pc in body.pieces)
    # the parts cover the L: its bounding box, its volume within 10 %, and its notch stays empty
    v = np.concatenate([pc.vertices for _, pc in body.pieces])
    np.testing.assert_allclose(v.min(0), [0, -0.015, 0], atol=2e-3)
    np.testing.assert_allclose(v.max(0), [0.2, 0.015, 0.1], atol=2e-3)
    assert sum(pc.volume for _, pc in body.pieces) == pytest.approx(vol, rel=0.10)
    assert inside_body(body, [[0.1, 0, 0.015], [0.185, 0, 0.08]]).all()
    assert not inside_body(body, [[0.08, 0, 0.07]]).any()
    np.testing.assert_allclose(body.info["frames"]["work"][:3, 3], [0.185, 0, 0.05])
    assert len(list((tmp_configs.parent / "cache" / "coacd").glob("*.npz"))) == 1
    # a second build (fresh, not the lru cache) reads the decomposition from the cache
    t0 = time.perf_counter()
    again = load_body_file(tmp_configs / "tools" / "l_tool.yaml")
    second = time.perf_counter() - t0
    assert again.info["coacd_cached"] and len(again.pieces) == len(body.pieces)
    assert second < first / 3
    # another threshold is another decomposition
    assert meshfile.decomposition_key(tmp_configs / "tools" / "meshes" / "l.obj", 1.0, 0.05, 32) != \
        meshfile.decomposition_key(tmp_configs / "tools" / "meshes" / "l.obj", 1.0, 0.1, 32)


def test_mesh_file_errors(tmp_configs):
    _mesh_tool(tmp_configs, mesh_rel="meshes/missing.obj", name="ghost")
    with pytest.raises(ConfigError, match="params.path"):
        load_tool("ghost")
    (tmp_configs / "tools" / "meshes").mkdir()
    write_l_obj(tmp_configs / "tools" / "meshes" / "l.obj")
    _mesh_tool(tmp_configs, name="typo", extra="  treshold: 0.1\n")
    with pytest.raises(ConfigError, match="treshold"):
        load_tool("typo")


def test_primitives_tool(tmp_configs):
    (tmp_configs / "tools" / "stick.yaml").write_text("""
builder: primitives
mass: 100 g
params:
  pieces:
    - {kind: box, size: [20 cm, 2 cm, 2 cm], pose: {p: [10 cm, 0, 1 cm]}}
    - {kind: capsule, radius: 5 mm, from: [20 cm, 0, 1 cm], to: [20 cm, 6 cm, 1 cm]}
    - {kind: sphere, radius: 1 cm, pose: {p: [0, 0, 1 cm]}}
    - {kind: hull, vertices: [[0, 0, 0], [1 cm, 0, 0], [0, 1 cm, 0], [0, 0, 1 cm]], pose: {p: [0.3, 0, 0]}}
frames:
  grasp: {p: [2 cm, 0, 2 cm], rpy: [180 deg, 0, 0]}
  work: {p: [20 cm, 3 cm, 1 cm]}
""")
    body = load_tool("stick")
    assert [pc.kind for _, pc in body.pieces] == ["box", "capsule", "sphere", "hull"]
    assert body.mass == pytest.approx(0.1)
    assert inside_body(body, [[0.2, 0.059, 0.01], [0.19, 0, 0.019], [0.302, 0.002, 0.002]]).all()
    assert not inside_body(body, [[0.2, 0.07, 0.01], [0.31, 0.01, 0.01]]).any()
    np.testing.assert_allclose(body.info["frames"]["grasp"][:3, 2], [0, 0, -1], atol=1e-12)
    (tmp_configs / "tools" / "bad.yaml").write_text("builder: primitives\nmass: 1 kg\nparams:\n  pieces: []\n")
    with pytest.raises(ConfigError, match="frames|pieces"):
        load_tool("bad")


def test_export_obj_roundtrip(tmp_path):
    body = load_object("scissors")
    poses = body.fk(np.eye(4), np.array([[0.4]]))[0]
    path = export_body(body, tmp_path / "scissors.obj", poses)
    mesh = trimesh.load(str(path), force="mesh", process=False)
    v, f = body.mesh(poses)
    assert len(mesh.faces) == len(f)
    np.testing.assert_allclose(mesh.bounds, [v.min(0), v.max(0)], atol=1e-6)
    glb = export_body(load_tool("umbrella"), tmp_path / "u.glb", per_piece=True)
    scene = trimesh.load(str(glb))
    assert len(scene.geometry) == len(load_tool("umbrella").pieces)
    with pytest.raises(ValueError, match="allowed suffixes"):
        export_body(body, tmp_path / "x.fbx")


def test_cli_adds_tool_to_task(tmp_configs, capsys):
    from maniskill_tooluse.cli.add_tool import main

    mesh = tmp_configs.parent / "hook.obj"
    write_l_obj(mesh)
    task = tmp_configs / "tasks" / "tape_pulling.yaml"
    before = task.read_text().splitlines()
    assert main(["--task", "TapePulling", "--name", "my_hook", "--mesh", str(mesh), "--scale", "1.0",
                 "--grasp", "0.05,0,0.015,3.14159,0,0", "--work", "0.185,0,0.05,0,0,0"]) == 0
    out = capsys.readouterr().out
    assert "my_hook:" in out and "convex pieces" in out
    cfg = yaml.safe_load((tmp_configs / "tools" / "my_hook.yaml").read_text())
    assert cfg["builder"] == "mesh_file" and cfg["frames"]["work"]["p"] == [0.185, 0.0, 0.05]
    after = task.read_text().splitlines()
    changed = [i for i, (a, b) in enumerate(zip(before, after)) if a != b]
    assert len(before) == len(after) and len(changed) == 1
    assert yaml.safe_load(task.read_text())["tools"] == ["cloth_hanger", "umbrella", "mug_tree", "my_hook"]
    assert len(load_tool("my_hook").pieces) >= 2
    # running it again does not list the tool twice
    main(["--task", "tape_pulling", "--name", "my_hook", "--mesh", str(mesh), "--force"])
    assert yaml.safe_load(task.read_text())["tools"].count("my_hook") == 1
    assert main(["--task", "NoSuchTask", "--name", "x", "--mesh", str(mesh)]) == 2
    assert "unknown task 'NoSuchTask'" in capsys.readouterr().err
