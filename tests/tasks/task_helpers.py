"""Shared helpers for the task tests (a plain module, not conftest.py: another test folder has one and
``from conftest import`` would pick whichever was imported first)."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import yaml

import maniskill_tooluse  # noqa: F401  (registers the gym ids)
from maniskill_tooluse.config import REPO_ROOT

CONFIGS = REPO_ROOT / "configs"
TASKS = {"TapePulling-v1": "tape_pulling", "FishScooping-v1": "fish_scooping", "ScissorsHanging-v1": "scissors_hanging"}


def raw_task(stem: str) -> dict:
    """A task YAML as plain data, read without the package's loader."""
    return yaml.safe_load((CONFIGS / "tasks" / f"{stem}.yaml").read_text())


def task_tools() -> list[tuple[str, str]]:
    return [(env_id, tool) for env_id, stem in TASKS.items() for tool in raw_task(stem)["tools"]]


def make(env_id: str, tool: str | None = None, mode: str = "direct", **kw):
    kwargs = dict(sim_backend="physx_cpu", render_backend="none", tool_control=mode, **kw)
    if tool is not None:
        kwargs["tool"] = tool
    return gym.make(env_id, **kwargs)


def rot_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) between two rotation matrices."""
    return float(np.arccos(np.clip((np.trace(a.T @ b) - 1) / 2, -1, 1)))
