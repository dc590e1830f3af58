"""FishScooping-v1: a Franka Panda scoops a compliant fish off the table and lifts it (paper §VII)."""
from __future__ import annotations

import numpy as np

from mani_skill.utils.registration import register_env

from ..config import ConfigError
from . import sim_build
from .base import ToolUseEnv
from .spec import load_task

_SPEC = load_task("FishScooping")


@register_env(_SPEC.env_id, max_episode_steps=_SPEC.max_episode_steps)
class FishScoopingEnv(ToolUseEnv):
    """
    **Task Description:**
    A fish (10 links joined by 9 compliant revolute joints) lies flat on the table, its nose just short
    of a fixed block. The Panda holds one of three flat tools (fish slice, wide shovel, shovel; ``tool=``),
    slides it under the fish from the tail, pushing the fish against the block, and lifts it.

    **Randomizations:**
    - the fish's head position is drawn uniformly within ``scene.object_start.jitter_xy`` of (x, y) and
      its yaw uniformly in ±``jitter_yaw``; it lies flat and straight (all joints at 0)
    - the tool starts at the spec's nominal tool pose (robot mode: the arm is placed there by IK)

    **Success Conditions:**
    - the fish's centre of mass is at least ``goal.lift_height`` above the table, the fish touches the
      tool and no part of it touches the table
    """

    task_name = "FishScooping"
    SUPPORTED_ROBOTS = ["panda", "none"]

    def _read_scene(self, scene):
        if "block" not in scene.fixtures:
            raise ConfigError(self.task_spec.file, "scene.block", "is missing (the fixed block the fish is pushed against)")

    def _read_goal(self, goal):
        self.lift_height = goal.lift_height
        self.target_com = np.array(goal.target_com)

    def _load_task_scene(self, options):
        self.block = self.fixtures["block"]

    def _sample_object_start(self, rng):
        return self._table_start(self.object_start, self._rest_height(), rng), np.zeros(self.object_body.dof)

    def _evaluate(self):
        com = self.object_com()
        on_tool, on_table = self.object_touches(self.tool.root, self.table._bodies[0])
        lifted = com[2] >= self.lift_height
        return dict(
            success=bool(lifted and on_tool and not on_table),
            com_height=float(com[2]),
            touching_tool=bool(on_tool),
            touching_table=bool(on_table),
            distance_to_target=float(np.linalg.norm(com - self.target_com)),
        )

    def _task_obs(self):
        return dict(goal_pos=self.target_com)

    def _dense_reward(self, info):
        # Being carried by the tool and high up is better; a fish lying on the table earns little.
        lift = min(float(info["com_height"][0]) / self.lift_height, 1.0)
        near = 1.0 - np.tanh(3.0 * float(info["distance_to_target"][0]))
        return 0.5 * lift * float(info["touching_tool"][0]) + 0.5 * near
