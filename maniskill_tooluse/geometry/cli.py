"""``tooluse-add-tool``: add a user tool from a mesh file to a task in one command.

    tooluse-add-tool --task TapePulling --name my_hook --mesh path/to/hook.obj \\
        [--scale 1.0] [--mass 0.3] [--threshold 0.05] [--grasp x,y,z,r,p,y] [--work x,y,z,r,p,y]

Writes ``configs/tools/<name>.yaml`` (builder ``mesh_file``), runs the CoACD decomposition once (cached),
prints the piece count, and appends the tool to the ``tools: [...]`` line of
``configs/tasks/<task>.yaml`` (only that line is edited). Poses: metres and radians in the tool frame
(the mesh's frame after scaling).
"""
from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

import yaml

from ..config import config_dir
from .meshfile import MESH_SUFFIXES

_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
_TOOLS_LINE = re.compile(r"^(?P<head>tools:\s*\[)(?P<items>[^\]]*)(?P<tail>\].*)$")


def _pose(text: str, what: str) -> dict:
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        raise SystemExit(f"--{what}: expected six numbers x,y,z,roll,pitch,yaw, got {text!r}") from None
    if len(vals) != 6:
        raise SystemExit(f"--{what}: expected six numbers x,y,z,roll,pitch,yaw, got {len(vals)}")
    return {"p": vals[:3], "rpy": vals[3:]}


def task_file(task: str) -> Path:
    """configs/tasks/<snake_case>.yaml of a task given as ``TapePulling``, ``tape_pulling`` or ``TapePulling-v1``."""
    stem = re.sub(r"(?<!^)(?=[A-Z])", "_", task.split("-v")[0]).lower().replace("__", "_")
    path = config_dir() / "tasks" / f"{stem}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in (config_dir() / "tasks").glob("*.yaml"))
        raise SystemExit(f"unknown task {task!r}; known task files: {', '.join(known)}")
    return path


def add_to_task_tools(path: Path, name: str) -> bool:
    """Append ``name`` to the one-line ``tools: [a, b]`` list of a task YAML; False if already listed."""
    lines = path.read_text().splitlines(keepends=True)
    hits = [i for i, ln in enumerate(lines) if _TOOLS_LINE.match(ln.rstrip("\n"))]
    if len(hits) != 1:
        raise SystemExit(f"{path}: expected exactly one line 'tools: [...]', found {len(hits)}")
    i = hits[0]
    m = _TOOLS_LINE.match(lines[i].rstrip("\n"))
    items = [x.strip() for x in m.group("items").split(",") if x.strip()]
    if name in items:
        return False
    items.append(name)
    end = "\n" if lines[i].endswith("\n") else ""
    lines[i] = f"{m.group('head')}{', '.join(items)}{m.group('tail')}{end}"
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text("".join(lines))
    os.replace(tmp, path)
    return True


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tooluse-add-tool", description="Add a user tool from a mesh file to a task "
                                 "(writes configs/tools/<name>.yaml, decomposes it once, lists it in the task).")
    ap.add_argument("--task", required=True, help="task name, e.g. TapePulling")
    ap.add_argument("--name", required=True, help="tool name (lower_snake_case)")
    ap.add_argument("--mesh", required=True, help="mesh file (OBJ/STL/GLB/PLY)")
    ap.add_argument("--scale", type=float, default=1.0, help="mesh units to metres (default 1)")
    ap.add_argument("--mass", type=float, default=0.3, help="tool mass in kg (default 0.3)")
    ap.add_argument("--threshold", type=float, default=None, help="CoACD concavity threshold (default 0.05)")
    ap.add_argument("--grasp", default=None, help="grasp frame x,y,z,roll,pitch,yaw (m, rad)")
    ap.add_argument("--work", default=None, help="work frame x,y,z,roll,pitch,yaw (m, rad)")
    ap.add_argument("--force", action="store_true", help="overwrite an existing tool config")
    a = ap.parse_args(argv)

    if not _NAME.match(a.name):
        raise SystemExit(f"--name {a.name!r}: use lower_snake_case (letters, digits, _)")
    mesh = Path(a.mesh).expanduser().resolve()
    if not mesh.is_file():
        raise SystemExit(f"--mesh {mesh}: file not found")
    if mesh.suffix.lower() not in MESH_SUFFIXES:
        raise SystemExit(f"--mesh {mesh.name}: unsupported type; allowed: {', '.join(MESH_SUFFIXES)}")
    if a.scale <= 0 or a.mass <= 0:
        raise SystemExit("--scale and --mass must be positive")
    tfile = task_file(a.task)
    tools_dir = config_dir() / "tools"
    out = tools_dir / f"{a.name}.yaml"
    if out.exists() and not a.force:
        raise SystemExit(f"{out} exists; pass --force to overwrite")

    params = {"path": str(mesh), "scale": a.scale}
    if a.threshold is not None:
        params["threshold"] = a.threshold
    doc = {"builder": "mesh_file", "mass": f"{a.mass} kg", "params": params}
    frames = {k: _pose(v, k) for k, v in (("grasp", a.grasp), ("work", a.work)) if v is not None}
    if frames:
        doc["frames"] = frames
    tools_dir.mkdir(parents=True, exist_ok=True)
    header = f"# User tool from {mesh.name}, added by tooluse-add-tool for {a.task}.\n"
    tmp = out.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(header + yaml.safe_dump(doc, sort_keys=False))
    os.replace(tmp, out)

    from .registry import load_body_file

    try:
        body = load_body_file(out)
    except Exception:
        out.unlink(missing_ok=True)  # leave no half-made tool behind
        raise
    print(f"{a.name}: {len(body.pieces)} convex pieces "
          f"({'cached' if body.info.get('coacd_cached') else 'decomposed'} in {body.info.get('decompose_seconds', 0):.1f} s), "
          f"mass {body.mass} kg -> {out}")
    added = add_to_task_tools(tfile, a.name)
    print(f"{tfile.name}: {'added' if added else 'already lists'} {a.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
