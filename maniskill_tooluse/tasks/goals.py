"""Each task's ``goal`` section, parsed once into a frozen dataclass (:attr:`TaskSpec.goal`): the
environment's success test, the planner's goal position s_obj^G, the VLM's picture and the reports read
it from here. Without the simulator (no ManiSkill import)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import ConfigNode


def _frozen(v) -> np.ndarray:
    a = np.array(v, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class TapeGoal:
    """Success: the roll's centre pulled to x <= ``x_max`` and |y| <= ``y_max``, still lying flat (its
    centre within ``flat_tolerance`` of the resting height). ``target``: s_obj^G, the roll centre's (x, y)
    (the environment's distance to the goal and the planner's target). Metres."""

    x_max: float
    y_max: float
    target: np.ndarray
    flat_tolerance: float


@dataclass(frozen=True, eq=False)
class FishGoal:
    """Success: the fish's centre of mass at least ``lift_height`` above the table, on the tool and off
    the table. ``target_com``: s_obj^G, the centre of mass's goal position. Metres."""

    lift_height: float
    target_com: np.ndarray


@dataclass(frozen=True)
class HangingGoal:
    """Success: released, touching the hook, ring A slower than ``max_ring_speed`` and the centre of mass
    at least ``min_height`` above the table; ``capture_radius`` (reported): ring A that near the hook's work
    point; ``rest_speed`` / ``rest_angular_speed`` (reported "at_rest"): every link slower. SI units."""

    capture_radius: float
    min_height: float
    max_ring_speed: float
    rest_speed: float
    rest_angular_speed: float


def _tape(node: ConfigNode) -> TapeGoal:
    return TapeGoal(x_max=node.req("x_max", float, dim="length"), y_max=node.req("y_max", float, min=0, dim="length"),
                    target=_frozen(node.req("target", "vec", length=2, dim="length")),
                    flat_tolerance=node.req("flat_tolerance", float, min=0, dim="length"))


def _fish(node: ConfigNode) -> FishGoal:
    return FishGoal(lift_height=node.req("lift_height", float, min=0, dim="length"),
                    target_com=_frozen(node.req("target_com", "vec", length=3, dim="length")))


def _hanging(node: ConfigNode) -> HangingGoal:
    capture = node.req("capture_radius", float, min=0, dim="length")
    min_height = node.req("min_height", float, dim="length")
    ring_speed = node.req("max_ring_speed", float, min=0, dim="speed")
    rest = node.node("rest")
    goal = HangingGoal(capture, min_height, ring_speed, rest.req("speed", float, min=0, dim="speed"),
                       rest.req("angular_speed", float, min=0, dim="angular_speed"))
    rest.done()
    return goal


#: task name -> the reader of its goal section
GOAL_READERS = {"TapePulling": _tape, "FishScooping": _fish, "ScissorsHanging": _hanging}


def read_goal(task: str, node: ConfigNode):
    """The task's parsed ``goal`` node (every key read, unknown keys refused); None for a task without
    a goal reader (a task added by a config alone has no environment of its own)."""
    reader = GOAL_READERS.get(task)
    if reader is None:
        return None
    goal = reader(node)
    node.done()
    return goal
