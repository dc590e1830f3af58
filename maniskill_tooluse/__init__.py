"""Robustness-aware tool selection and manipulation planning as a ManiSkill3 task plugin.

``import maniskill_tooluse`` registers the gymnasium ids ``TapePulling-v1``, ``FishScooping-v1`` and
``ScissorsHanging-v1`` without importing ManiSkill (≈4 s, too slow for every worker that only needs
geometry): the first ``gym.make`` of one of them imports :mod:`maniskill_tooluse.tasks`, which registers
the environments and the ``xarm7_suction`` agent with ManiSkill and builds the env. Import
:mod:`maniskill_tooluse.tasks` directly to have them (and the agent) registered with ManiSkill at once.
"""
from __future__ import annotations

__version__ = "0.1.0"

# gym id -> task config stem (configs/tasks/<stem>.yaml)
ENV_IDS = {
    "TapePulling-v1": "tape_pulling",
    "FishScooping-v1": "fish_scooping",
    "ScissorsHanging-v1": "scissors_hanging",
}


def _make(env_id: str, **kwargs):
    """Entry point of the lazily registered ids: import the tasks (replacing these registrations by
    ManiSkill's own) and build the env through ManiSkill."""
    from . import tasks  # noqa: F401  (drops the lazy registrations, registers the real ones)
    from mani_skill.utils.registration import make

    return make(env_id, **kwargs)


def _drop_lazy_registrations() -> None:
    """Remove this module's placeholder gym registrations (before ManiSkill registers the real ones)."""
    import gymnasium as gym

    for env_id in ENV_IDS:
        entry = gym.envs.registration.registry.get(env_id)
        if entry is not None and getattr(entry.entry_point, "__name__", "") == "_lazy_entry":
            gym.envs.registration.registry.pop(env_id)


def _max_episode_steps(stem: str) -> int | None:
    # Read without validation; the tasks validate the full config when they are imported.
    try:
        import yaml

        from .config import config_dir

        data = yaml.safe_load((config_dir() / "tasks" / f"{stem}.yaml").read_text())
        return int(data["sim"]["max_episode_steps"])
    except Exception:
        return None


def _register_lazily() -> None:
    import functools

    import gymnasium as gym
    from gymnasium.envs.registration import WrapperSpec

    for env_id, stem in ENV_IDS.items():
        if env_id in gym.envs.registration.registry:
            continue
        steps = _max_episode_steps(stem)
        entry = functools.partial(_make, env_id)
        entry.__name__ = "_lazy_entry"
        gym.register(
            env_id,
            entry_point=entry,
            max_episode_steps=steps,
            disable_env_checker=True,
            additional_wrappers=(
                WrapperSpec("MSTimeLimit", "mani_skill.utils.registration:TimeLimitWrapper",
                            {"max_episode_steps": steps}),
            ),
        )


_register_lazily()
