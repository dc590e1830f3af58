"""Network inputs from configurations: ``(tool variables, object state) -> features``.

The paper's input is the object's and the tool's configurations. We feed the tool's variables as they
are and the object's root pose *relative to the tool's work frame* (every energy field and the
collision geometry are invariant to a common translation, so this is the part the label depends on),
with rotations in a continuous form: (cos, sin) of the yaw for SE(2), the first two columns of the
rotation matrix (the 6-D representation) for SE(3); joint angles as they are (radians). With
``link_positions`` (an articulated object's option, ``configs/metric.yaml``) the positions of the
other links in the same frame follow: a function of the configuration that spares a small network
from learning the chain's forward kinematics (the fish: where each of its ten links lies on the blade).
With ``world_positions`` (for tasks whose escape problem has fixtures, ``escape.fixtures``) the
positions of every link in the world frame, which is the fixtures' frame, follow: the tool's variables
are world values already, so the configuration fixes where the table and the block lie relative to
tool and object, but a small network learns "the fish's head against the block" more easily from the
head's world position than by composing the tool's pose with the fish's (the fish: 30 more inputs).
"""
from __future__ import annotations

import numpy as np

from ..datasets.labels import column_names
from ..geometry.pieces import Body
from ..geometry.transforms import invert
from ..robustness.cspace import ObjectCSpace
from ..tasks.spec import TaskSpec


class FeatureMap:
    """Feature map of one task–tool pair; ``fm(tool_values (B, k), obj_states (B, d)) -> (B, F)``."""

    def __init__(self, spec: TaskSpec, tool: Body, space: ObjectCSpace, link_positions: bool = False,
                 world_positions: bool = False):
        self.spec, self.space, self.link_positions = spec, space, bool(link_positions)
        self.world_positions = bool(world_positions)
        self.work_local = tool.info.get("frames", {}).get("work", np.eye(4))
        self.tool_cols, self.obj_cols = column_names(spec, space)
        names = list(self.tool_cols)
        if space.base == "se2":
            names += ["rel_x", "rel_y", "rel_cos_yaw", "rel_sin_yaw"]
        else:
            names += ["rel_x", "rel_y", "rel_z"] + [f"rel_r{i}{j}" for j in range(2) for i in range(3)]
        names += [f"j{i}" for i in range(space.dof)]
        if self.link_positions:
            if not space.dof:
                raise ValueError(f"{spec.name}: link_positions needs an articulated object; "
                                 f"{spec.object} has one link")
            names += [f"link{k}_{a}" for k in range(1, len(space.body.links)) for a in "xyz"]
        if self.world_positions:
            if not spec.escape.fixtures:
                raise ValueError(f"{spec.name}: world_positions places the object relative to the fixtures, "
                                 "and the task's escape problem has none (escape.fixtures)")
            names += [f"world{k}_{a}" for k in range(len(space.body.links)) for a in "xyz"]
        self.names = names

    @property
    def width(self) -> int:
        return len(self.names)

    def check(self, tool_values: np.ndarray, obj_states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(tool_values, dtype=float)
        o = np.asarray(obj_states, dtype=float)
        if t.ndim == 1:
            t = t.reshape(1, -1) if len(self.tool_cols) else t.reshape(-1, 0)
        if o.ndim == 1:
            o = o[None]
        if t.shape[1] != len(self.tool_cols):
            raise ValueError(f"tool configuration has {t.shape[1]} columns; expected {len(self.tool_cols)}: "
                             f"{', '.join(self.tool_cols) or '(none)'}")
        if o.shape[1] != len(self.obj_cols):
            raise ValueError(f"object state has {o.shape[1]} columns; expected {len(self.obj_cols)}: {', '.join(self.obj_cols)}")
        if len(t) not in (len(o), 1) and t.shape[1]:
            raise ValueError(f"{len(t)} tool configurations for {len(o)} object states")
        if not (np.isfinite(t).all() and np.isfinite(o).all()):
            raise ValueError("configurations contain NaN or infinite values")
        return t, o

    def __call__(self, tool_values: np.ndarray, obj_states: np.ndarray) -> np.ndarray:
        t, o = self.check(tool_values, obj_states)
        n = len(o)
        to_tool = invert(self.spec.tool_space.pose(t if t.shape[1] else np.zeros((1, 0))) @ self.work_local)
        if len(to_tool) == 1:   # one tool pose for every state: inverted once, then shared
            to_tool = np.broadcast_to(to_tool, (n, 4, 4))
        rel = to_tool @ self.space.root_poses(o)
        # Written in place into the float32 output (a concatenation of float64 parts, then a cast, cost
        # a third of the feature time on the planner's batches of 10^4).
        out = np.empty((n, self.width), np.float32)
        k = t.shape[1]
        out[:, :k] = t
        if self.space.base == "se2":
            out[:, k:k + 2] = rel[:, :2, 3]
            out[:, k + 2] = rel[:, 0, 0]
            out[:, k + 3] = rel[:, 1, 0]
            k += 4
        else:
            out[:, k:k + 3] = rel[:, :3, 3]
            out[:, k + 3:k + 6] = rel[:, :3, 0]
            out[:, k + 6:k + 9] = rel[:, :3, 1]
            k += 9
        if self.space.dof:
            out[:, k:k + self.space.dof] = o[:, self.space.n_root:]
            k += self.space.dof
        if self.link_positions or self.world_positions:
            world = self.space.link_poses(o)[:, :, :3, 3]
        if self.link_positions:
            # p' = R p + t per link (an einsum over the full 4x4 poses cost ~20 ms per 10^4
            # configurations, half the planner's query time for the fish; this, ~2 ms)
            p = world[:, 1:]
            links = np.einsum("nij,nlj->nli", to_tool[:, :3, :3], p, optimize=True) + to_tool[:, None, :3, 3]
            out[:, k:k + links.shape[1] * 3] = links.reshape(n, -1)
            k += links.shape[1] * 3
        if self.world_positions:
            out[:, k:] = world.reshape(n, -1)
        return out
