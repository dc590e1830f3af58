"""The scene's fixtures in the escape problem (configs/tasks/*.yaml ``escape.fixtures``).

The analytic case: a ball in a tray that is open on one side escapes through that side without
rising, so its minimum escape energy is 0; a wall of the scene (a fixture, not part of the tool)
standing against the open side closes the tray, and the ball must then climb over the tray's lowest
wall: Q_mee = m g (wall top + r − start centre height), exactly.
"""
import dataclasses

import numpy as np
import pytest

from maniskill_tooluse.geometry.pieces import Body, Link, box, sphere
from maniskill_tooluse.geometry.registry import load_object, load_tool
from maniskill_tooluse.geometry.transforms import make_pose
from maniskill_tooluse.robustness.labels.dataset import load_label_config
from maniskill_tooluse.datasets.labels import HELD_ENERGY
from maniskill_tooluse.robustness.labels.label import label_mee
from maniskill_tooluse.robustness.problem import EscapeProblem
from maniskill_tooluse.tasks.fixtures import escape_fixtures, scene_fixtures
from maniskill_tooluse.tasks.spec import EscapeSpec, ToolSpace, load_task

G = 9.81
R = 0.015          # ball radius (m)
HALF = 0.05        # the tray's floor: x, y in [-HALF, HALF], top at z = 0
WALL = 0.04        # height of the tray's three walls above the floor
T = 0.005          # plate thickness
GAP = 1e-3         # the ball starts this far above the floor


def _slab(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return box((hi - lo) / 2, p=(lo + hi) / 2)


def tray() -> Body:
    """A floor with walls at -x, +y and -y; the +x side is open."""
    pieces = [_slab((-HALF, -HALF, -T), (HALF, HALF, 0)),
              _slab((-HALF - T, -HALF - T, -T), (-HALF, HALF + T, WALL)),
              _slab((-HALF, HALF, -T), (HALF, HALF + T, WALL)),
              _slab((-HALF, -HALF - T, -T), (HALF, -HALF, WALL))]
    return Body("tray", [Link("tray", pieces, mass=0.5)])


def ball() -> Body:
    return Body("ball", [Link("ball", [sphere(R)], mass=1.0 / G)])   # weight 1 N: energy (J) = height (m)


def scene_wall() -> tuple[Body, np.ndarray]:
    """A tall wall of the scene standing against the tray's open side."""
    half = np.array([0.01, 0.2, 0.25])
    return Body("wall", [Link("wall", [box(half)], mass=1.0)]), make_pose((HALF + half[0], 0.0, 0.05))


def problem(fixtures) -> EscapeProblem:
    base = load_task("ScissorsHanging")   # an SE(3) object under gravity; tool, escape and fixtures replaced
    spec = dataclasses.replace(base, tool_space=ToolSpace(np.eye(4), ()),
                               escape=EscapeSpec(below=0.05, beyond=None, fixtures=()))
    return EscapeProblem(spec, ball(), tray(), fixtures=fixtures)


def _label(pr, seed):
    params = dataclasses.replace(load_label_config("TapePulling").search, resolution=2e-3)
    start = np.array([0.0, 0.0, R + GAP, 1.0, 0.0, 0.0, 0.0])
    return label_mee(pr, start, params, np.random.default_rng(seed))


@pytest.mark.parametrize("seed", [0, 1])
def test_fixture_alone_closes_the_cage(seed):
    open_tray = _label(problem([]), seed)
    assert open_tray.value <= HELD_ENERGY          # rolls out of the open side without rising: Q = 0
    closed = _label(problem([scene_wall()]), seed)
    expected = WALL - GAP                          # centre from R + GAP up to WALL + R, for a 1 N ball
    assert not closed.caged
    assert closed.value == pytest.approx(expected, rel=0.02)
    assert closed.value >= expected - 1e-9         # a checked path: an upper bound


def test_fixture_is_an_obstacle_of_every_query():
    """Collision, clearance and the escape's sampling box all see the fixture."""
    pr_open, pr_closed = problem([]), problem([scene_wall()])
    inside_wall = np.array([[HALF + 0.01, 0.0, 0.05, 1.0, 0, 0, 0]])
    assert not pr_open.collides(inside_wall)[0] and pr_closed.collides(inside_wall)[0]
    start = np.array([[0.0, 0.0, 0.03, 1.0, 0, 0, 0]])
    # the ball's centre 3 cm above the floor: 15 mm from the floor, 35 mm from the fixture's face
    assert pr_closed.clearance(start)[0] == pytest.approx(0.015, abs=1e-6)
    near_face = np.array([[HALF - R - 0.002, 0.0, 0.03, 1.0, 0, 0, 0]])
    assert pr_open.clearance(near_face)[0] == pytest.approx(0.015, abs=1e-6)
    assert pr_closed.clearance(near_face)[0] == pytest.approx(0.002, abs=1e-6)


def test_task_fixtures_are_in_the_label_problems():
    """FishScooping's labels see the table and the block, ScissorsHanging's the wall (configs), with the
    same boxes the simulator builds."""
    fish = load_task("FishScooping")
    assert fish.escape.fixtures == ("table", "block")
    assert load_task("ScissorsHanging").escape.fixtures == ("wall",)
    assert load_task("TapePulling").escape.fixtures == ()
    boxes = scene_fixtures(fish)
    assert boxes["table"].top == pytest.approx(0.0)
    np.testing.assert_allclose(boxes["block"].pose[:3, 3], [0.535, 0.0, 0.025])
    assert [f.name for f in escape_fixtures(fish)] == ["table", "block"]
    pr = EscapeProblem(fish, load_object(fish.object), load_tool("shovel"))
    pr.set_tool(np.array([0.10, 0.20, 0.0]))
    # the fish lying flat with its head link 1 cm into the table top, far under the raised shovel
    state = np.zeros(pr.space.dim)
    state[:7] = [0.2, 0.0, -0.01, 1.0, 0.0, 0.0, 0.0]
    assert pr.collides(state[None])[0]
    bare = EscapeProblem(fish, pr.obj, pr.tool, fixtures=[])
    bare.set_tool(pr.tool_values)
    assert not bare.collides(state[None])[0]
    # and each label dataset's budget names its fixtures, so a set labelled without them cannot resume
    assert load_label_config("FishScooping").raw["fixtures"] == ["table", "block"]
    assert "fixtures" not in load_label_config("TapePulling").raw
