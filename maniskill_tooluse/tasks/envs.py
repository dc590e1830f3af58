"""Importing this module registers the environments ``TapePulling-v1``, ``FishScooping-v1``,
``ScissorsHanging-v1`` and the ``xarm7_suction`` agent with ManiSkill (this imports ManiSkill, ≈4 s)."""
from .ids import drop_lazy_registrations

drop_lazy_registrations()

from . import agents  # noqa: E402,F401  (registers xarm7_suction before the tasks use it)
from .fish_scooping import FishScoopingEnv  # noqa: E402
from .scissors_hanging import ScissorsHangingEnv  # noqa: E402
from .tape_pulling import TapePullingEnv  # noqa: E402

__all__ = ["FishScoopingEnv", "ScissorsHangingEnv", "TapePullingEnv"]
