"""``tooluse-add-tool``: add a user tool from a mesh file to a task in one command.

    tooluse-add-tool --task TapePulling --name my_hook --mesh path/to/hook.obj \\
        [--scale 1.0] [--mass 0.3] [--threshold 0.05] [--grasp x,y,z,r,p,y] [--work x,y,z,r,p,y]

Checks the mesh first (readable, not empty, finite, solid, watertight unless ``--allow-open``, a tool's
size after ``--scale``; each refusal names the file and the check), runs the CoACD decomposition once
(cached) from a scratch config, and only then writes ``configs/tools/<name>.yaml`` (builder
``mesh_file``, replaced atomically) and appends the tool to the ``tools: [...]`` line of
``configs/tasks/<task>.yaml`` (only that line is edited). ``--force`` replaces a tool this command added
to this task; never a shipped tool, nor another task's. Poses: metres and radians in the tool frame (the
mesh's frame after scaling). Exit codes: 0 added, 2 a bad argument or mesh (one line on stderr).
"""
from __future__ import annotations

import argparse
import re
import sys
import tempfile
from pathlib import Path

import yaml

from ..cli.args import Parser, existing_file, real, reals, task_name
from ..config import USER_ERRORS, config_dir, task_config_path, task_names, user_error
from ..datasets.files import OutputLock, atomic_write_text

_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
_TOOLS_LINE = re.compile(r"^(?P<head>tools:\s*\[)(?P<items>[^\]]*)(?P<tail>\].*)$")


def _pose(vals: list[float] | None) -> dict | None:
    return None if vals is None else {"p": vals[:3], "rpy": vals[3:]}


def task_file(task: str) -> Path:
    """configs/tasks/<snake_case>.yaml of a task given as ``TapePulling``, ``tape_pulling`` or ``TapePulling-v1``."""
    return task_config_path(task)


def _listed_tools(path: Path) -> list[str]:
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError):
        return []
    tools = data.get("tools") if isinstance(data, dict) else None
    return [str(t) for t in tools] if isinstance(tools, list) else []


def check_name(name: str, task: str, force: bool) -> Path:
    """The tool config ``name`` would be written to, if this task may use that name: lower_snake_case,
    not a shipped (procedural) tool, not a tool another task lists, and not an existing tool unless
    ``force``."""
    if not _NAME.match(name):
        raise ValueError(f"--name {name!r}: use lower_snake_case (letters, digits, _)")
    out = config_dir() / "tools" / f"{name}.yaml"
    owners = sorted(canon for canon, f in _task_files().items() if canon != task and name in _listed_tools(f))
    if owners:
        raise ValueError(f"--name {name}: {', '.join(owners)} already has a tool {name!r} ({out}); "
                         "choose another name (--force never replaces another task's tool)")
    if out.exists():
        try:
            builder = (yaml.safe_load(out.read_text()) or {}).get("builder")
        except (OSError, yaml.YAMLError, AttributeError):
            builder = None
        if builder != "mesh_file":
            raise ValueError(f"--name {name}: {out} is a shipped tool (builder {builder!r}); choose another name")
        if not force:
            raise FileExistsError(f"{out} exists; pass --force to replace it")
    return out


def _task_files() -> dict[str, Path]:
    return {t: task_file(t) for t in task_names()}


def add_to_task_tools(path: Path, name: str) -> bool:
    """Append ``name`` to the one-line ``tools: [a, b]`` list of a task YAML; False if already listed."""
    with OutputLock(path, "task config"):   # read-modify-write: one editor at a time
        lines = path.read_text().splitlines(keepends=True)
        hits = [i for i, ln in enumerate(lines) if _TOOLS_LINE.match(ln.rstrip("\n"))]
        if len(hits) != 1:
            raise ValueError(f"{path}: expected exactly one line 'tools: [...]', found {len(hits)}")
        i = hits[0]
        m = _TOOLS_LINE.match(lines[i].rstrip("\n"))
        items = [x.strip() for x in m.group("items").split(",") if x.strip()]
        if name in items:
            return False
        items.append(name)
        end = "\n" if lines[i].endswith("\n") else ""
        lines[i] = f"{m.group('head')}{', '.join(items)}{m.group('tail')}{end}"
        atomic_write_text(path, "".join(lines))
    return True


def parser() -> Parser:
    ap = Parser(prog="tooluse-add-tool", description="Add a user tool from a mesh file to a task "
                "(writes configs/tools/<name>.yaml, decomposes it once, lists it in the task).",
                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--task", required=True, type=task_name, help="task name, e.g. TapePulling (or tape_pulling, TapePulling-v1)")
    ap.add_argument("--name", required=True, help="tool name (lower_snake_case)")
    ap.add_argument("--mesh", required=True, type=existing_file, help="mesh file (OBJ, STL, GLB/GLTF, PLY, OFF)")
    ap.add_argument("--scale", type=real(0.0, 1e4, low_open=True), default=1.0, help="mesh units to metres (default 1)")
    ap.add_argument("--mass", type=real(0.0, 100.0, low_open=True, unit="kg"), default=0.3,
                    help="tool mass in kg (default 0.3)")
    ap.add_argument("--threshold", type=real(1e-3, 1.0), default=None, help="CoACD concavity threshold (default 0.05)")
    ap.add_argument("--grasp", type=reals(6, "pose values (x,y,z,roll,pitch,yaw)"), default=None,
                    help="grasp frame x,y,z,roll,pitch,yaw (m, rad)")
    ap.add_argument("--work", type=reals(6, "pose values (x,y,z,roll,pitch,yaw)"), default=None,
                    help="work frame x,y,z,roll,pitch,yaw (m, rad)")
    ap.add_argument("--allow-open", action="store_true", help="accept a mesh that is not watertight")
    ap.add_argument("--force", action="store_true", help="replace a tool this command added to this task")
    return ap


def main(argv: list[str] | None = None) -> int:
    try:
        a = parser().parse_args(argv)
    except SystemExit as e:   # a bad argument (printed in one line) or --help
        return int(e.code or 0)
    try:
        return _add(a)
    except KeyboardInterrupt:
        print("\ninterrupted: nothing was added", file=sys.stderr)
        return 130
    except (*USER_ERRORS, RuntimeError) as e:
        return user_error("tooluse-add-tool", e)


def _add(a) -> int:
    from .meshfile import MESH_SUFFIXES, load_mesh   # trimesh and scipy: after the arguments are checked

    mesh = a.mesh.expanduser().resolve()
    if mesh.suffix.lower() not in MESH_SUFFIXES:
        raise ValueError(f"--mesh {mesh.name}: unsupported type; allowed: {', '.join(MESH_SUFFIXES)}")
    tfile = task_file(a.task)
    out = check_name(a.name, a.task, a.force)
    load_mesh(mesh, a.scale, allow_open=a.allow_open)   # every check before anything is decomposed or written

    params = {"path": str(mesh), "scale": a.scale}
    if a.threshold is not None:
        params["threshold"] = a.threshold
    if a.allow_open:
        params["allow_open"] = True
    doc = {"builder": "mesh_file", "mass": f"{a.mass} kg", "params": params}
    frames = {k: _pose(v) for k, v in (("grasp", a.grasp), ("work", a.work)) if v is not None}
    if frames:
        doc["frames"] = frames
    text = f"# User tool from {mesh.name}, added by tooluse-add-tool for {a.task}.\n" + yaml.safe_dump(doc, sort_keys=False)

    from .registry import load_body_file

    # Decompose from a scratch copy of the config: configs/ changes only once the tool builds.
    with tempfile.TemporaryDirectory() as tmp:
        scratch = Path(tmp) / f"{a.name}.yaml"
        scratch.write_text(text)
        body = load_body_file(scratch)
    with OutputLock(out, "tool config"):
        atomic_write_text(out, text)
    print(f"{a.name}: {len(body.pieces)} convex pieces "
          f"({'cached' if body.info.get('coacd_cached') else 'decomposed'} in {body.info.get('decompose_seconds', 0):.1f} s), "
          f"mass {body.mass} kg -> {out}")
    added = add_to_task_tools(tfile, a.name)
    print(f"{tfile.name}: {'added' if added else 'already lists'} {a.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
