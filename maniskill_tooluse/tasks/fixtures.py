"""The scene's fixed bodies (table, block, wall), read once from a task's ``scene`` section.

One parser serves every stage that must see the same fixtures: the simulator builds them as static
boxes, the planner checks its keyframes against them, and the escape problem (``robustness/``) counts
the ones the task's ``escape.fixtures`` names as obstacles of the object's escape, so that a cage a
fixture closes (the fish pushed against the block, scissors hung before a wall) shows in the labels.

Kinds (keys of ``scene``; world frame, table top at z = 0, metres):

* ``table``: ``{x: [x0, x1], y: [y0, y1], thickness}``: a slab whose top is the plane z = 0;
* ``block``: ``{center: [x, y, z], half_size: [hx, hy, hz]}``: an axis-aligned box;
* ``wall``: ``{x, thickness, y: [y0, y1], z: [z0, z1]}``: a vertical slab whose face is the plane x = ``x``,
  extending toward +x by ``thickness``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import ConfigNode
from ..geometry.pieces import Body, Link, box
from ..geometry.transforms import make_pose

FIXTURE_KINDS = ("table", "block", "wall")
DEFAULT_TABLE_THICKNESS = 0.05


@dataclass(frozen=True)
class Fixture:
    """A static box: half extents (3,) and world pose (4, 4) of its centre (metres)."""

    name: str
    half_size: np.ndarray
    pose: np.ndarray
    extent: tuple | None = None   # the table's ((x0, x1), (y0, y1)) as written (m)

    def body(self) -> Body:
        """The fixture as a one-link Body of one box piece (for collision checks outside the simulator)."""
        return Body(self.name, [Link(self.name, [box(self.half_size)], mass=1.0)])

    @property
    def top(self) -> float:
        """Height (m) of the box's highest point (the boxes are axis-aligned)."""
        return float(self.pose[2, 3] + self.half_size[2])


def _table(node: ConfigNode) -> Fixture:
    (x0, x1), (y0, y1) = node.range("x", dim="length"), node.range("y", dim="length")
    h = node.opt("thickness", DEFAULT_TABLE_THICKNESS, float, min=1e-3, dim="length")
    node.done()
    return Fixture("table", np.array([(x1 - x0) / 2, (y1 - y0) / 2, h / 2]),
                   make_pose(((x0 + x1) / 2, (y0 + y1) / 2, -h / 2)), ((x0, x1), (y0, y1)))


def _block(node: ConfigNode) -> Fixture:
    centre = np.array(node.req("center", "vec", length=3, dim="length"))
    half = np.array(node.req("half_size", "vec", length=3, dim="length"))
    if (half <= 0).any():
        raise node.error("half_size", "must be three positive lengths")
    node.done()
    return Fixture("block", half, make_pose(centre))


def _wall(node: ConfigNode) -> Fixture:
    x = node.req("x", float, dim="length")
    t = node.req("thickness", float, min=1e-3, dim="length")
    (y0, y1), (z0, z1) = node.range("y", dim="length"), node.range("z", dim="length")
    node.done()
    return Fixture("wall", np.array([t / 2, (y1 - y0) / 2, (z1 - z0) / 2]),
                   make_pose((x + t / 2, (y0 + y1) / 2, (z0 + z1) / 2)))


_READERS = {"table": _table, "block": _block, "wall": _wall}


def read_fixtures(scene: ConfigNode) -> dict[str, Fixture]:
    """The fixtures of a ``scene`` node (its ``table`` is required; ``block`` and ``wall`` optional),
    marking those keys read; the other keys of the section are left to the caller."""
    out = {}
    for kind in FIXTURE_KINDS:
        node = scene.node(kind, optional=kind != "table")
        if node is not None:
            out[kind] = _READERS[kind](node)
    return out


def scene_fixtures(spec) -> dict[str, Fixture]:
    """A task's fixtures (:class:`~.spec.TaskSpec`), parsed with its ``scene`` section."""
    return dict(spec.scene.fixtures)


def escape_fixtures(spec) -> list[Fixture]:
    """The fixtures the task's escape problem counts (``escape.fixtures``), in that order."""
    names = spec.escape.fixtures
    if not names:
        return []
    have = scene_fixtures(spec)
    missing = [n for n in names if n not in have]
    if missing:
        raise ValueError(f"{spec.file}: escape.fixtures names {', '.join(missing)}, which the scene does not "
                         f"have; the scene's fixtures: {', '.join(have)}")
    return [have[n] for n in names]
