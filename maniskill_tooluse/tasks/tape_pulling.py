"""TapePulling-v1: a Franka Panda pulls a tape roll into reach with a hand-held tool (paper §VII)."""
from __future__ import annotations

import numpy as np

from mani_skill.utils.registration import register_env

from .base import ToolUseEnv
from .spec import load_task

_SPEC = load_task("TapePulling")


@register_env(_SPEC.env_id, max_episode_steps=_SPEC.max_episode_steps)
class TapePullingEnv(ToolUseEnv):
    """
    **Task Description:**
    A tape roll lies flat on the table out of the Panda's reach (x ≈ 0.72 m). The Panda holds one of three
    tools (cloth hanger, umbrella, mug tree; ``tool=``) lying on the table plane, and pulls the roll
    toward itself (-x) into the region in front of it.

    **Randomizations:**
    - the roll's centre is drawn uniformly within ``scene.object_start.jitter_xy`` of (x, y) and its yaw
      uniformly in ±``jitter_yaw``; it lies flat at the spec's ``object_space.z``
    - the tool starts at the spec's nominal tool pose (robot mode: the arm is placed there by IK)

    **Success Conditions:**
    - the roll's centre is at x ≤ ``goal.x_max`` and |y| ≤ ``goal.y_max`` and the roll still lies flat
      (centre height within ``goal.flat_tolerance`` of its resting height, axis within 10° of vertical)
    """

    task_name = "TapePulling"
    SUPPORTED_ROBOTS = ["panda", "none"]
    max_tilt = np.radians(10.0)


    def _read_goal(self, goal):
        self.goal_x_max, self.goal_y_max, self.flat_tolerance = goal.x_max, goal.y_max, goal.flat_tolerance
        self.goal_target = np.array(goal.target)

    def _sample_object_start(self, rng):
        return self._table_start(self.object_start, self.task_spec.object_space.z, rng), None

    def _evaluate(self):
        root, _ = self.object_state()
        c = root[:3, 3]
        flat = abs(c[2] - self.task_spec.object_space.z) <= self.flat_tolerance and root[2, 2] >= np.cos(self.max_tilt)
        inside = c[0] <= self.goal_x_max and abs(c[1]) <= self.goal_y_max
        return dict(
            success=bool(inside and flat),
            lying_flat=bool(flat),
            distance_to_target=float(np.linalg.norm(c[:2] - self.goal_target)),
        )

    def _task_obs(self):
        return dict(goal_pos=self.goal_target)

    def _dense_reward(self, info):
        # Closer to the target is better; a roll knocked over earns nothing.
        d = float(info["distance_to_target"][0])
        return (1.0 - np.tanh(3.0 * d)) * float(info["lying_flat"][0])
