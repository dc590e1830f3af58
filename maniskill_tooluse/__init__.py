"""Robustness-aware tool selection and manipulation planning as a ManiSkill3 task plugin.

``import maniskill_tooluse`` registers the gymnasium ids ``TapePulling-v1``, ``FishScooping-v1`` and
``ScissorsHanging-v1``. If ManiSkill is already imported (``import mani_skill.envs`` first, as ManiSkill
users do), the environments and the ``xarm7_suction`` agent are registered with ManiSkill's own registry
at once. Otherwise the ids are registered with gymnasium only and ManiSkill is not imported (≈4 s, too
slow for every labelling worker that only needs geometry); the first ``gym.make`` of one of them imports
:mod:`maniskill_tooluse.tasks.envs`, which registers them with ManiSkill and builds the env. Import
:mod:`maniskill_tooluse.tasks.envs` to register them with ManiSkill explicitly.
"""
from __future__ import annotations

from .tasks.ids import ENV_IDS, LAZY_ENTRY

__version__ = "0.1.0"


def _make(env_id: str, **kwargs):
    """Entry point of the lazily registered ids: import the tasks (replacing these registrations by
    ManiSkill's own) and build the env through ManiSkill."""
    from .tasks import envs  # noqa: F401  (drops the lazy registrations, registers the real ones)
    from mani_skill.utils.registration import make

    return make(env_id, **kwargs)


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
        entry.__name__ = LAZY_ENTRY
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

# If ManiSkill is already loaded (the usual `import mani_skill.envs` first), registering for real costs
# nothing more: do it now, so the ids are in ManiSkill's own registry as well.
import sys as _sys  # noqa: E402

if "mani_skill.envs" in _sys.modules:
    from .tasks import envs as _envs  # noqa: F401,E402
