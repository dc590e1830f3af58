"""The VLM's text: ``configs/vlm_prompt.md`` filled for one task.

Two kinds of placeholders (``string.Template`` syntax, ``${name}``): the template's own (``task_name``,
``tools``, ``answer_schema`` …, listed in its header comment), computed here from the task spec, the
shared geometry (:class:`.scene.Scene`) and the answer schema; and, inside a task's description in
``configs/vlm.yaml``, dotted ``${section.key}`` references into ``configs/tasks/<task>.yaml``, filled with
the value as written there (``${goal.x_max}`` → ``0.45 m``), so that the numbers have one home.
"""
from __future__ import annotations

import json
import re
import string
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ...config import ConfigError
from .answer import load_schema, strip_meta
from .config import VLMConfig
from .scene import Scene, image_legend

_COMMENT = re.compile(r"<!--.*?-->", re.S)


class _Template(string.Template):
    idpattern = r"[a-z_][a-z0-9_]*(?:\.[a-z_][a-z0-9_]*)*"
    flags = re.IGNORECASE


@dataclass(frozen=True)
class Prompt:
    """The text sent with the image, and the answer schema it states (expanded for the candidates,
    without ``$``-keys: also what a ``json_schema`` response format sends)."""

    text: str
    schema: dict
    tools: tuple[str, ...]


def fill(template: str, values: dict, file: str | Path, what: str) -> str:
    """``template`` with its ``${name}`` placeholders replaced; an unknown one is a ConfigError naming
    ``file`` and ``what`` (the key or file holding the template)."""
    try:
        return _Template(template).substitute(values)
    except KeyError as e:
        raise ConfigError(file, what, f"unknown placeholder ${{{e.args[0]}}}; known: "
                                      f"{', '.join(sorted(values)) or '(none)'}") from None
    except ValueError as e:
        raise ConfigError(file, what, f"bad placeholder: {e}") from None


def _raw_value(v) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(_raw_value(x) for x in v) + "]"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def task_references(spec_file: str | Path, text: str) -> dict[str, str]:
    """Values of the dotted ``${section.key}`` references in ``text``, read from the task's YAML."""
    data = yaml.safe_load(Path(spec_file).read_text()) or {}
    out = {}
    for m in _Template.pattern.finditer(text):
        name = m.group("braced") or m.group("named")
        if not name or "." not in name:
            continue
        node = data
        for part in name.split("."):
            if not isinstance(node, dict) or part not in node:
                raise ConfigError(spec_file, name, "is referenced by the VLM task description "
                                                   "(configs/vlm.yaml) but is not in the task config")
            node = node[part]
        out[name] = _raw_value(node)
    return out


def _vec(p, digits: int = 3) -> str:
    return "(" + ", ".join(f"{float(x) + 0.0:.{digits}f}" for x in np.round(p, digits)) + ")"   # no "-0.00"


def _size(s: np.ndarray) -> str:
    return " x ".join(f"{100 * float(x):.1f}" for x in s) + " cm"


def energy_text(spec) -> str:
    """The task's energy field (its ``energy`` section) in words."""
    e = spec.energy
    parts = [f"gravity (g = {e.gravity:g} m/s^2)"]
    if e.pull_force > 0:
        d = np.asarray(e.pull_direction, float)
        parts.append(f"a planar pulling field E = F_p v.(x, y) with F_p = {e.pull_force:g} N and v = {_vec(d, 2)}, "
                     f"i.e. a constant force of {e.pull_force:g} N on the object along {_vec(-d, 2)} (world x, y)")
    if e.elastic:
        parts.append("the elastic energy 1/2 k a^2 of each of the object's compliant joints (a: the joint's angle)")
    return " plus ".join(parts)


def tool_lines(scene: Scene, cfg: VLMConfig) -> str:
    lines = []
    for t in scene.tools:
        f = scene.tool_facts(t)
        held = (f"the robot holds it at {_vec(f.grasp, 2)} m in the drawn pose" if f.grasp is not None else
                f"fixed in the scene (not held by the robot), its holding point at {_vec(scene.work_point(t), 2)} m")
        lines.append(f'- {t} (the paper\'s "{cfg.display("tools", t)}"): {_size(f.size)} (its bounding box along '
                     f"its own x, y, z), {1000 * f.mass:.0f} g; {held}")
    return "\n".join(lines)


def object_text(scene: Scene, cfg: VLMConfig) -> str:
    spec, body = scene.spec, scene.object_body
    joints = f", {len(body.links)} links joined by {body.dof} revolute joint{'s' if body.dof > 1 else ''}" if body.dof else ""
    return (f'{spec.object} (the paper\'s "{cfg.display("objects", spec.object)}"): {_size(scene.object_size())}'
            f"{joints}, {1000 * body.mass:.0f} g; at the start its root frame is at {_vec(scene.object_pose[:3, 3])} m")


def build_prompt(scene: Scene, cfg: VLMConfig) -> Prompt:
    """The filled prompt of ``scene``'s task (see the module docstring)."""
    spec = scene.spec
    tools = list(spec.tools)
    schema = strip_meta(load_schema(cfg.schema_file, tools))
    desc = cfg.task(spec.name).description
    description = fill(desc, task_references(spec.file, desc), cfg.file, f"tasks.{spec.name}.description")
    values = {
        "task_name": spec.name,
        "task_description": description,
        "robot": cfg.display("robots", spec.robot),
        "robot_base": _vec(scene.robot_base),
        "object": spec.object,
        "object_facts": object_text(scene, cfg),
        "tools": tool_lines(scene, cfg),
        "tool_ids": ", ".join(tools),
        "energy": energy_text(spec),
        "image_legend": image_legend(scene, cfg),
        "answer_schema": json.dumps(schema, indent=2),
        "sum_tolerance": f"{cfg.sum_tolerance:g}",
    }
    template = _COMMENT.sub("", cfg.prompt_file.read_text()).strip() + "\n"
    text = fill(template, values, cfg.prompt_file, "")
    return Prompt(re.sub(r"\n{3,}", "\n\n", text), schema, tuple(tools))
