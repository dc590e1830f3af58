"""Every value the config readers return, as JSON with floats in hex (bit-exact), for comparing two
versions of the code: run it on each and diff the output.

    python bench/config_values.py                    # this tree's values, as JSON
    python bench/config_values.py --against f615352  # the same on that commit (code and configs), compared

``--against`` extracts the commit into a temporary folder, runs this script there and prints ``same`` or
the differing lines (the repository's path is written ``<repo>`` so that it does not differ).

Read without the simulator: tasks (TaskSpec), what the environments read of the scene and goal
sections, planner, labels (SearchParams, provenance budget), metric (training, unified), bodies (tools,
objects), robots, fixtures and the VLM scene, disturbance and hanging-threshold protocols, perception
and VLM configs.
"""
from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path, PurePath

import numpy as np

ROOT = "<repo>"


def plain(v):
    """JSON-able, floats as hex strings so that equal output means bit-identical values."""
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
    if isinstance(v, dict):
        return {str(k): plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return plain(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v).hex()
    if isinstance(v, (str, PurePath)):
        return str(v).replace(ROOT, "<repo>")
    if v is None:
        return v
    if hasattr(v, "__dict__"):
        return {k: plain(x) for k, x in vars(v).items() if not k.startswith("_")}
    return repr(v)


#: SearchParams' fields by the names they had before the walks and the descent became sections of their
#: own (``params.walk.steps`` was ``params.walk_steps``), so that the output of either shape compares.
FLAT_SEARCH = {("walk", "steps"): "walk_steps", ("walk", "walks"): "walks", ("walk", "candidates"): "walk_candidates",
               ("walk", "down"): "walk_down", ("walk", "batches"): "walk_batches",
               ("descent", "share"): "refine_fraction", ("descent", "candidates"): "refine_candidates",
               ("descent", "fails"): "descent_fails", ("descent", "sweeps"): "descent_sweeps",
               ("descent", "split"): "descent_split"}


def search_fields(params) -> dict:
    """SearchParams as one flat mapping of its old field names (a section's field unknown to
    :data:`FLAT_SEARCH` is an error, so that a new one is named here)."""
    out = {}
    for f in dataclasses.fields(params):
        v = getattr(params, f.name)
        if dataclasses.is_dataclass(v):
            out.update({FLAT_SEARCH[f.name, g.name]: getattr(v, g.name) for g in dataclasses.fields(v)})
        else:
            out[f.name] = v
    return out


def env_sections(spec) -> dict:
    """What the task's environment reads of its scene and goal sections, without a simulator (an env
    object that is never built)."""
    from maniskill_tooluse import tasks

    cls = getattr(tasks, f"{spec.name}Env")
    env = cls.__new__(cls)
    env.task_spec = spec
    env._read_sections()
    out = {k: v for k, v in vars(env).items() if k != "task_spec"}
    out["_fixtures"] = {k: {"name": f.name, "pose": f.pose, "half": f.half_size} for k, f in out["_fixtures"].items()}
    return plain(out)


def main() -> None:
    global ROOT
    from maniskill_tooluse.config import REPO_ROOT, available

    ROOT = str(REPO_ROOT)
    from maniskill_tooluse.evaluation.disturbance import DisturbanceProtocol
    from maniskill_tooluse.evaluation.threshold import load_threshold_config
    from maniskill_tooluse.geometry.registry import load_object, load_tool
    from maniskill_tooluse.metric.query import load_unified
    from maniskill_tooluse.metric.train import load_train_config
    from maniskill_tooluse.perception.config import load_board, load_synthetic_camera
    from maniskill_tooluse.planning.planner import load_planner_config
    from maniskill_tooluse.planning.vlm.config import load_vlm_config
    from maniskill_tooluse.planning.vlm.scene import load_scene
    from maniskill_tooluse.robots.description import load_robot
    try:
        from maniskill_tooluse.robustness.labels.dataset import load_label_config
    except ModuleNotFoundError:   # a commit before robustness/ was split into collision/, search/ and labels/
        from maniskill_tooluse.robustness.dataset import load_label_config
    from maniskill_tooluse.tasks.fixtures import scene_fixtures
    from maniskill_tooluse.tasks.spec import load_task, task_names

    out = {}
    for t in task_names():
        spec = load_task(t)
        d = {k: plain(getattr(spec, k)) for k in ("name", "env_id", "robot", "object", "tools", "default_tool",
                                                  "sim_freq", "control_freq", "max_episode_steps", "object_space",
                                                  "tool_space", "energy", "escape")}
        d["planner"] = plain(load_planner_config(spec))
        lc = load_label_config(t)
        d["labels"] = plain({"search": search_fields(lc.search), "pcc_tol": lc.pcc_tol, "max_draws": lc.max_draws,
                             "raw": lc.raw, "focus": lc.focus, "settle": lc.settle, "physics": lc.physics,
                             "routes": lc.routes})
        d["train"] = plain(load_train_config(task=t))
        d["unified"] = {m: plain(load_unified(t, m)) for m in ("mee", "pcc")}
        d["fixtures"] = {k: plain({"name": f.name, "pose": f.pose, "half": f.half_size})
                         for k, f in scene_fixtures(spec).items()}
        d["env"] = env_sections(spec)
        sc = load_scene(spec)
        d["vlm_scene"] = plain({"object_pose": sc.object_pose, "tool_pose": sc.tool_pose,
                                "robot_base": sc.robot_base, "goal": sc.goal})
        obj = load_object(spec.object)
        if t == "ScissorsHanging":
            d["threshold"] = plain(load_threshold_config(spec))
        else:
            d["disturbance"] = plain(DisturbanceProtocol.for_task(spec, obj))
        out[t] = d
    out["train_default"] = plain(load_train_config())
    for kind, load in (("tools", load_tool), ("objects", load_object)):
        for n in available(kind):
            b = load(n)
            links = [(link.name, link.mass, [(pc.kind, pc.pose, getattr(pc, "radius", None), getattr(pc, "half_length", None))
                                             for pc in link.pieces]) for link in b.links]
            out[f"{kind}/{n}"] = plain({"mass": b.mass, "links": links, "frames": getattr(b, "frames", None)})
    for n in available("robots"):
        out[f"robots/{n}"] = plain(load_robot(n))
    out["perception/charuco"] = plain(load_board())
    out["perception/synthetic_camera"] = plain(load_synthetic_camera())
    out["vlm"] = plain(load_vlm_config())
    json.dump(out, sys.stdout, indent=1, sort_keys=True)
    print()


def against(rev: str) -> int:
    import difflib
    import os
    import subprocess
    import tempfile

    repo = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(["git", "-C", str(repo), "archive", rev], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        outs = []
        for root in (tmp, str(repo)):
            env = dict(os.environ, PYTHONPATH=root)
            env.pop("TOOLUSE_CONFIG_DIR", None)
            outs.append(subprocess.run([sys.executable, str(Path(__file__).resolve())], env=env, cwd=tmp, check=True,
                                       capture_output=True, text=True).stdout)
    if outs[0] == outs[1]:
        print(f"same: every value the config readers return is bit-identical on {rev} and this tree")
        return 0
    sys.stdout.writelines(difflib.unified_diff(outs[0].splitlines(True), outs[1].splitlines(True), rev, "this tree"))
    return 1


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--against":
        sys.exit(against(sys.argv[2]))
    main()
