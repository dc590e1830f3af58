"""Direct-control environments of the tasks: the tool (or suction cup) is a driven body with no robot
dynamics in the way, for rollouts, label starts that settle, and evaluation."""
from __future__ import annotations


def make_direct_env(task: str, tool: str, seed: int, sim_freq: float | None = None, robot: bool = True):
    """A direct-control environment of the task with ``tool``, reset with ``seed``; ``sim_freq`` (Hz)
    overrides the physics rate (the planner's rollouts may run coarser than execution). ``robot=False``
    builds the scene without the robot: in direct control the parked robot collides with nothing, but
    PhysX still simulates its articulation (about half of a TapePulling rollout's time)."""
    import gymnasium as gym

    from . import envs  # noqa: F401  (registers the environments)
    from .spec import load_task

    spec = load_task(task)
    kw = {}
    if sim_freq is not None:
        f = int(round(sim_freq))
        kw["sim_config"] = {"sim_freq": f, "control_freq": f}
    if not robot:
        kw["robot_uids"] = "none"
    env = gym.make(spec.env_id, tool=tool, tool_control="direct", sim_backend="physx_cpu", render_backend="none",
                   obs_mode="state", disable_env_checker=True, **kw)
    env.reset(seed=seed)
    return env.unwrapped
