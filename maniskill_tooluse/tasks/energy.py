"""The object's energy in its task's force field (paper, Preliminary; SPEC §2), in joules:

    E = m g z_com                       gravity (every task)
      + F_p v·(x_com, y_com)            pulling field (TapePulling)
      + Σ_j ½ k_j α_j²                  elastic joints (FishScooping)

``z_com``/``(x_com, y_com)`` are the whole object's centre of mass in the world frame (metres); ``α_j`` the
joint angles (radians, rest at 0) and ``k_j`` the joints' stiffness (N·m/rad) from the object's config.
"""
from __future__ import annotations

import numpy as np

from ..geometry.pieces import Body
from .spec import EnergySpec


class EnergyField:
    """Batched energy of one object: ``field(link_poses (B, L, 4, 4), joints (B, dof)) -> (B,)``."""

    def __init__(self, spec: EnergySpec, body: Body):
        self.spec, self.body = spec, body
        self.mass = body.mass
        self.pull = spec.pull_force * np.asarray(spec.pull_direction, dtype=float)
        self.stiffness = body.joint_stiffness if spec.elastic else np.zeros(body.dof)

    def __call__(self, link_poses: np.ndarray, joints: np.ndarray | None = None) -> np.ndarray:
        com = self.body.com(np.asarray(link_poses, dtype=float))
        e = self.mass * self.spec.gravity * com[:, 2]
        if self.spec.pull_force:
            e = e + com[:, :2] @ self.pull
        if joints is not None and self.stiffness.any():
            j = np.asarray(joints, dtype=float).reshape(len(e), -1)
            e = e + 0.5 * (j * j) @ self.stiffness
        return e
