"""Robots used by the tasks beyond ManiSkill's bundled ones (importing registers them)."""
from .xarm7_suction import SuctionCup, XArm7Suction

__all__ = ["SuctionCup", "XArm7Suction"]
