"""Label starts that have settled on the tool in the simulator (``tasks.<Task>.settle`` in
``configs/labels.yaml``).

A start drawn uniformly in a 15-dimensional C-space (the fish: pose and nine joints) almost never lies
where the object would come to rest: of 24 000 shovel starts drawn so (half of them in a focus box),
132 were held. The planner, though, asks about the states its rollouts produce, which have settled on
the tool. So a share of the starts is dropped: the drawn state is raised by ``drop``, released above
the tool in the task's direct-control scene (the tool fixed at the row's configuration, no robot) and
simulated for ``duration``; the state it comes to rest in, raised in steps of 0.5 mm until the
labeller's checker finds it clear of the tool (PhysX leaves contacts slightly penetrating), is the
start. A drop whose object falls off into the escaped region, or that stays in collision, keeps the
drawn start.

PhysX keeps contact caches from one simulation to the next, so the scene is rebuilt (a reset with
``reconfigure``, ~0.03 s) before every drop: a row stays a pure function of (configs, seed, index)
whichever worker labels it and whatever it labelled before.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..cspace import states_from_poses
from ..problem import EscapeProblem

LIFT_STEP = 5e-4      # m: a settled state in contact is raised in these steps ...
MAX_LIFTS = 20        # ... at most this many times (1 cm) before the drop is given up


@dataclass(frozen=True)
class Settle:
    """``fraction`` of the starts dropped from ``drop`` (m) above where they were drawn and simulated
    for ``duration`` (s) before labelling (column ``settled``)."""
    fraction: float
    drop: float
    duration: float


def settler_for(problem: EscapeProblem, settle: Settle | None) -> "Settler | None":
    """A settler for ``problem`` if its task settles its starts (``settle`` set), else None. Make one per
    process and reuse it: building its scene costs seconds, a drop ~0.3 s."""
    return Settler(problem, settle) if settle is not None else None


class Settler:
    """Drops starts onto one task's tool in its simulator; the scene is built on first use."""

    def __init__(self, problem: EscapeProblem, settle: Settle):
        self.problem, self.settle = problem, settle
        self._env = None

    def _scene(self):
        if self._env is None:
            from ...tasks.direct import make_direct_env

            self._env = make_direct_env(self.problem.spec.name, self.problem.tool.name, 0, robot=False)
        else:
            self._env.reset(seed=0, options={"reconfigure": True})
        return self._env

    def drop(self, tool_values: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, bool]:
        """(start, settled): the state the drawn ``state`` comes to rest in on the tool at
        ``tool_values``, or the drawn state itself (settled False) if the drop failed."""
        pr, space = self.problem, self.problem.space
        pr.set_tool(tool_values)   # the checker below must see the tool where the scene has it
        env = self._scene()
        env.set_tool_config(tool_values)
        raised = np.array(state, float)
        raised[2] += self.settle.drop
        env.set_object_state(space.root_poses(raised[None])[0], space.joints(raised[None])[0] if space.dof else None)
        env.step_physics(max(1, int(round(self.settle.duration * env.sim_freq))))
        root, joints = env.object_state()
        rest = states_from_poses(space, root[None], np.asarray(joints)[None])[0]
        for _ in range(MAX_LIFTS + 1):
            if not pr.collides(rest[None])[0]:
                if pr.escaped(rest[None])[0]:
                    break
                return rest, True
            rest[2] += LIFT_STEP
        return np.array(state, float), False
