"""The gymnasium ids of the tasks, and the lazy registrations the package makes for them before
ManiSkill is imported (:mod:`maniskill_tooluse`: each builds the real environment on first use);
imports neither ManiSkill nor the tasks."""
from __future__ import annotations

ENV_IDS = {
    "TapePulling-v1": "tape_pulling",
    "FishScooping-v1": "fish_scooping",
    "ScissorsHanging-v1": "scissors_hanging",
}
"""gym id -> task config stem (``configs/tasks/<stem>.yaml``)."""

LAZY_ENTRY = "_lazy_entry"
"""The ``__name__`` of a lazy registration's entry point."""


def drop_lazy_registrations() -> None:
    """Remove the package's lazy gym registrations (before ManiSkill registers the real ones)."""
    import gymnasium as gym

    for env_id in ENV_IDS:
        entry = gym.envs.registration.registry.get(env_id)
        if entry is not None and getattr(entry.entry_point, "__name__", "") == LAZY_ENTRY:
            gym.envs.registration.registry.pop(env_id)
