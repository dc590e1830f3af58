"""``tooluse-add-tool``: add a user tool from a mesh file to a task, and optionally label and train it,
in one command.

    tooluse-add-tool --task TapePulling --name my_hook --mesh path/to/hook.obj \\
        [--scale 1.0] [--mass 0.3] [--threshold 0.05] [--tolerance 1] [--grasp x,y,z,r,p,y] [--work x,y,z,r,p,y]
        [--label [--n 1000] [--metrics mee,pcc] [--workers 2]] [--train [--epochs E]]

Checks the mesh first (readable, not empty, finite, solid, watertight unless ``--allow-open``, a tool's
size after ``--scale``: a mesh drawn in millimetres is caught; a part inside another; each refusal names
the file and the check), copies it into the project (``configs/tools/meshes/<name>.<ext>``; a ``.gltf``
becomes a self-contained ``.glb``), decomposes it into convex pieces that keep its shape (CoACD's
threshold chosen until the pieces lie within ``--tolerance`` mm of the mesh, its inner surface included,
and within ``--volume-tolerance`` of its volume; refused with the figures otherwise; cached), and only
then writes ``configs/tools/<name>.yaml`` (builder ``mesh_file``, the mesh's path relative to it) and
appends the tool to the ``tools: [...]`` line of ``configs/tasks/<task>.yaml`` (only that line is
edited). ``--force`` replaces a tool this command added to this task (its mesh, labels and networks
too); never a shipped tool, nor another task's. Poses: metres and radians in the tool frame (the mesh's
frame after scaling).

``--label`` then labels ``--n`` configurations per metric with the task's budgets (``tooluse-label``;
for a task with route libraries the tool's library first), ``--train`` trains the tool's networks
(``tooluse-train``); the tool is then ready for ``tooluse-run --task <task> --tools ...,<name>``.
Exit codes: 0 added, 2 a bad argument or mesh (one line on stderr), 130 interrupted (the tool stays
added; labels saved so far stay, ``tooluse-label ... --resume`` continues them).
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import sys
import time
from pathlib import Path

import yaml

from .args import Parser, add_workers, count, existing_file, output_dir, real, reals, requires, seed, task_name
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
    ap.add_argument("--tolerance", type=real(0.01, 50.0, unit="mm"), default=1.0,
                    help="largest distance (mm) between the convex pieces' surface and the mesh's (default 1)")
    ap.add_argument("--volume-tolerance", type=real(0.001, 10.0), default=0.1,
                    help="largest relative difference of the pieces' volume from the mesh's (default 0.1)")
    ap.add_argument("--allow-open", action="store_true", help="accept a mesh that is not watertight (not measured)")
    ap.add_argument("--force", action="store_true", help="replace a tool this command added to this task")
    ap.add_argument("--label", action="store_true", help="label the tool with the task's budgets (tooluse-label)")
    ap.add_argument("--n", type=count("n"), default=1000, help="with --label: configurations per metric (default 1000)")
    ap.add_argument("--metrics", default="mee,pcc", help="with --label/--train: mee, pcc or both (default mee,pcc)")
    ap.add_argument("--seed", type=seed, default=0, help="with --label: the datasets' seed (default 0)")
    add_workers(ap, 2, "labelling processes")
    ap.add_argument("--data", type=output_dir, help="with --label/--train: dataset root (default data/labels)")
    ap.add_argument("--train", action="store_true", help="train the tool's networks on its labels (tooluse-train)")
    ap.add_argument("--epochs", type=count("epochs"), help="with --train: override the config's epochs")
    ap.add_argument("--no-progress", action="store_true")
    return ap


def _metrics(text: str) -> list[str]:
    out = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in out if m not in ("mee", "pcc")]
    if bad or not out:
        raise ValueError(f"--metrics {text!r}: give mee, pcc or mee,pcc")
    return list(dict.fromkeys(out))


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = parser()
    for flag in ("--n", "--seed", "--workers"):
        requires(ap, argv, flag, "--label")
    requires(ap, argv, "--epochs", "--train")

    @ap.check
    def _labelled(a):
        if (ap.given(argv, "--metrics") or ap.given(argv, "--data")) and not (a.label or a.train):
            return "--metrics and --data apply to --label and --train"
        return None
    try:
        a = ap.parse_args(argv)
    except SystemExit as e:   # a bad argument (printed in one line) or --help
        return int(e.code or 0)
    added = {"tool": False}
    try:
        a.metric_list = _metrics(a.metrics)
        _add(a, added)
        if a.label or a.train:
            _label_and_train(a)
        return 0
    except KeyboardInterrupt:
        print("\ninterrupted: " + ("the tool stays added; labels saved so far stay (tooluse-label ... --resume continues them)"
                                   if added["tool"] else "nothing was added"), file=sys.stderr)
        return 130
    except (*USER_ERRORS, RuntimeError) as e:
        return user_error("tooluse-add-tool", e)


def _add(a, added: dict) -> None:
    from ..geometry.meshfile import MESH_SUFFIXES, load_mesh   # trimesh and scipy: after the arguments are checked

    t0 = time.perf_counter()
    mesh = a.mesh.expanduser().resolve()
    if mesh.suffix.lower() not in MESH_SUFFIXES:
        raise ValueError(f"--mesh {mesh.name}: unsupported type; allowed: {', '.join(MESH_SUFFIXES)}")
    tfile = task_file(a.task)
    out = check_name(a.name, a.task, a.force)
    load_mesh(mesh, a.scale, allow_open=a.allow_open)   # every check before anything is decomposed or written
    if not a.force:
        _no_stale_outputs(a)

    # The mesh moves into the project (configs/tools/meshes/), so the tool's config holds a relative path.
    meshes = out.parent / "meshes"
    meshes.mkdir(parents=True, exist_ok=True)
    suffix = ".glb" if mesh.suffix.lower() == ".gltf" else mesh.suffix.lower()
    dst = meshes / f"{a.name}{suffix}"
    tmp = meshes / f".{a.name}.{os.getpid()}.tmp{suffix}"
    params = {"path": f"meshes/{dst.name}", "scale": a.scale}
    if a.threshold is not None:
        params["threshold"] = a.threshold
    if a.tolerance != 1.0:
        params["tolerance"] = f"{a.tolerance:g} mm"
    if a.volume_tolerance != 0.1:
        params["volume_tolerance"] = a.volume_tolerance
    if a.allow_open:
        params["allow_open"] = True
    doc = {"builder": "mesh_file", "mass": f"{a.mass} kg", "params": params}
    frames = {k: _pose(v) for k, v in (("grasp", a.grasp), ("work", a.work)) if v is not None}
    if frames:
        doc["frames"] = frames
    text = (f"# User tool from {mesh.name}, added by tooluse-add-tool for {a.task} (the mesh copied to "
            f"meshes/{dst.name}).\n" + yaml.safe_dump(doc, sort_keys=False))

    from ..geometry.registry import load_body_file

    try:
        _copy_mesh(mesh, tmp)
        # Decompose from a scratch config beside the copy: configs/ changes only once the tool builds.
        scratch = meshes / f".{a.name}.{os.getpid()}.yaml"
        scratch_doc = dict(doc, params=dict(params, path=tmp.name))
        scratch.write_text(yaml.safe_dump(scratch_doc, sort_keys=False))
        try:
            body = load_body_file(scratch)
        finally:
            scratch.unlink(missing_ok=True)
        with OutputLock(out, "tool config"):
            for old in meshes.glob(f"{a.name}.*"):   # an earlier mesh of this tool (--force), of another type
                if old.suffix.lower() in MESH_SUFFIXES and old != dst:
                    old.unlink()
            os.replace(tmp, dst)
            atomic_write_text(out, text)
    finally:
        tmp.unlink(missing_ok=True)
    summary = body.info.get("decomposition_summary", "")
    print(f"{a.name}: {len(body.pieces)} convex pieces "
          f"({'cached' if body.info.get('coacd_cached') else 'decomposed'} in {body.info.get('decompose_seconds', 0):.1f} s), "
          f"mass {body.mass} kg -> {out} (mesh {dst})")
    if summary:
        print(f"{a.name}: {summary}")
    listed = add_to_task_tools(tfile, a.name)
    added["tool"] = True
    _forget_cached(a.name)
    if a.force and not (a.label and a.train):
        stale = [p for p in _outputs(a) if p.exists()]
        if stale:
            print(f"{a.name}: labels or networks of the tool this replaced remain ({', '.join(map(str, stale))}); "
                  "relabel and retrain with --force --label --train", file=sys.stderr)
    print(f"{tfile.name}: {'added' if listed else 'already lists'} {a.name}  ({time.perf_counter() - t0:.1f} s)")


def _forget_cached(name: str) -> None:
    """This process read the task (its tool list) before the tool was added, and may hold the body or
    networks of a tool it replaced (--force): forget them, so that --label and --train see this tool."""
    from ..metric import query
    from ..tasks.spec import load_task
    from ..geometry import registry

    load_task.cache_clear()
    registry._load.cache_clear()
    query._cached.cache_clear()


def _copy_mesh(src: Path, dst: Path) -> None:
    """The user's mesh into the project: the file itself, or (``.gltf``, whose buffers may be separate
    files) the same geometry as one ``.glb``."""
    if src.suffix.lower() == ".gltf":
        import trimesh

        trimesh.load(str(src)).export(str(dst), file_type="glb")
    else:
        shutil.copyfile(src, dst)


def _outputs(a) -> list[Path]:
    """The labels and networks --label and --train would write for this tool."""
    from ..metric.paths import model_path   # not metric.train: no torch before the mesh is checked
    from ..datasets.labels import dataset_path
    from ..tasks.spec import load_task

    task = load_task(a.task).name
    return [f(task, a.name, m) for m in ("mee", "pcc") for f in
            (lambda t, n, m: dataset_path(t, n, m, a.data), lambda t, n, m: model_path(t, n, m))]


def _no_stale_outputs(a) -> None:
    """A new tool name must not inherit labels or networks left by an earlier tool of that name."""
    stale = [p for p in _outputs(a) if p.exists()]
    if stale:
        raise FileExistsError(f"--name {a.name}: {stale[0]} exists (an earlier tool of this name?); "
                              "pass --force to replace it with this tool's, or choose another name")


def _label_and_train(a) -> None:
    """Label (``--label``) and train (``--train``) the new tool with its task's budgets and settings."""
    from ..tasks.spec import load_task

    task = load_task(a.task).name
    if a.label:
        from ..robustness.labels.dataset import LabelJob, load_label_config

        for metric in a.metric_list:
            t0 = time.perf_counter()
            if metric == "mee" and load_label_config(task).routes is not None:
                from ..robustness.labels.route_builder import build_routes   # the MEE labels search with the pair's routes

                build_routes(task, a.name, seed=a.seed, resume=not a.force, overwrite=a.force, root=a.data,
                             progress=not a.no_progress)
            job = LabelJob(task, a.name, metric, a.n, seed=a.seed, workers=a.workers, overwrite=a.force,
                           out=a.data, routes_root=a.data, progress=not a.no_progress)
            path = job.run()
            print(f"{path}: {len(job.rows)} labels ({time.perf_counter() - t0:.1f} s)")
    if a.train:
        from ..metric.train import load_train_config, read_checkpoint, train_pair

        for metric in a.metric_list:
            t0 = time.perf_counter()
            cfg = load_train_config(task=task)
            if a.epochs:
                cfg.epochs = a.epochs
            path = train_pair(task, a.name, metric, cfg, data_root=a.data, progress=not a.no_progress)
            sc = read_checkpoint(path)["info"]["scores"]["test"]
            print(f"{path}: test status acc {sc['status_accuracy']:.3f}, value MAE {sc['value_mae']:.4g} "
                  f"(label std {sc['value_std']:.4g}, n={sc['value_n']})  ({time.perf_counter() - t0:.1f} s)")
    tools = ",".join(load_task(task).tools)
    print(f"ready: tooluse-run --task {task} --tools {tools}" if a.train else
          f"next: tooluse-add-tool ... --train, or tooluse-train --task {task} --tool {a.name} --metric mee")


if __name__ == "__main__":
    sys.exit(main())
