"""Tools and objects by name: ``configs/tools/<name>.yaml`` / ``configs/objects/<name>.yaml`` → :class:`Body`.

A config names a registered builder, the body's mass and the builder's parameters::

    builder: umbrella          # a name registered with @register_builder
    mass: 450 g                # tools: the whole tool; objects: the total, split over links by the builder
    params: {...}              # builder-specific, with units ("5.5 cm")
    frames:                    # tools only, optional: overrides of the builder's grasp/work frames
      grasp: {p: [x, y, z], rpy: [roll, pitch, yaw]}
      work: {p: [...], rpy: [...]}

Every tool Body has ``info["frames"] = {"grasp": 4x4, "work": 4x4}`` in the tool frame (see the frames
contract in the builders' docstrings) and every body ``info["config"]`` = the config file's path.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Callable

import numpy as np

from ..config import ConfigError, ConfigNode, available, config_dir, load_named
from .pieces import Body, Link
from .shapes import MAX_HULL_VERTICES
from .transforms import euler_to_quat, make_pose

FRAME_NAMES = ("grasp", "work")


@dataclass
class BuildContext:
    """What a builder gets: its ``params`` node (read with the accessors, then ``params.done()``), the
    body's total mass (kg), its name, whether it is a tool or an object, and the config file."""

    name: str
    kind: str  # "tools" or "objects"
    mass: float
    params: ConfigNode
    file: Path

    @property
    def folder(self) -> Path:
        return self.file.parent


@dataclass
class Build:
    """A builder's result: links (for a one-link tool, use :func:`single_link`), frames it computed
    from its parameters (tool frame, 4x4), and extra info (key dimensions, for reports and tests)."""

    links: list[Link]
    frames: dict[str, np.ndarray] = field(default_factory=dict)
    info: dict = field(default_factory=dict)


Builder = Callable[[BuildContext], Build]
_BUILDERS: dict[str, Builder] = {}


def register_builder(name: str) -> Callable[[Builder], Builder]:
    """Decorator registering ``fn(ctx: BuildContext) -> Build`` under ``name`` (the YAML ``builder:``)."""

    def deco(fn: Builder) -> Builder:
        if name in _BUILDERS and _BUILDERS[name] is not fn:
            raise ValueError(f"builder {name!r} is already registered")
        _BUILDERS[name] = fn
        return fn

    return deco


def builder_names() -> list[str]:
    return sorted(_BUILDERS)


def pose_from_node(node: ConfigNode) -> np.ndarray:
    """4x4 pose from ``{p: [x, y, z], rpy: [roll, pitch, yaw]}`` (metres, radians — units allowed; both
    optional; rotation Rz(yaw)·Ry(pitch)·Rx(roll))."""
    p = node.opt("p", [0.0, 0.0, 0.0], "vec", length=3, dim="length")
    rpy = node.opt("rpy", [0.0, 0.0, 0.0], "vec", length=3, dim="angle")
    node.done()
    return make_pose(p, euler_to_quat(*rpy))


def single_link(name: str, pieces, mass: float) -> list[Link]:
    """The links of a rigid one-link body."""
    return [Link(name, tuple(pieces), mass)]


def tool_names() -> list[str]:
    return available("tools")


def object_names() -> list[str]:
    return available("objects")


def load_tool(name: str) -> Body:
    """The tool ``name`` from ``configs/tools/<name>.yaml`` (cached). KeyError lists the known tools."""
    return _load("tools", name, str(config_dir()))


def load_object(name: str) -> Body:
    """The object ``name`` from ``configs/objects/<name>.yaml`` (cached). KeyError lists the known objects."""
    return _load("objects", name, str(config_dir()))


def load_body_file(path: str | Path, kind: str = "tools") -> Body:
    """Build a body from an explicit config file (not cached; used by the CLI and tests)."""
    from ..config import load_yaml

    path = Path(path).resolve()
    return _build(kind, path.stem, load_yaml(path))


@lru_cache(maxsize=None)
def _load(kind: str, name: str, _config_dir: str) -> Body:
    # The config folder is part of the cache key so that tests pointing TOOLUSE_CONFIG_DIR elsewhere
    # never see bodies of another folder.
    return _build(kind, name, load_named(kind, name))


def _build(kind: str, name: str, c: ConfigNode) -> Body:
    bname = c.req("builder", str, choices=sorted(_BUILDERS))
    mass = c.req("mass", float, min=0, dim="mass")
    if mass <= 0:
        raise c.error("mass", "must be positive")
    params = c.node("params", optional=True) or ConfigNode({}, c.file, "params")
    ctx = BuildContext(name, kind, mass, params, Path(c.file).resolve())
    result = _BUILDERS[bname](ctx)
    # Builders call params.done() themselves; calling it again here catches one that forgot.
    params.done()
    for link in result.links:
        for pc in link.pieces:
            if pc.kind == "hull" and len(pc.vertices) > MAX_HULL_VERTICES:
                raise c.error("params", f"piece {pc.name!r} of link {link.name!r} has {len(pc.vertices)} hull "
                                        f"vertices; at most {MAX_HULL_VERTICES} keep collision checks fast")
    total = sum(link.mass for link in result.links)
    if abs(total - mass) > 1e-9 * mass:
        raise ConfigError(c.file, "mass", f"builder {bname!r} split {mass} kg into links summing to {total} kg")

    frames = dict(result.frames)
    fnode = c.node("frames", optional=True)
    if kind == "tools":
        if fnode is not None:
            for k in fnode.keys():
                if k not in FRAME_NAMES:
                    raise fnode.error(k, f"is not a frame; allowed: {', '.join(FRAME_NAMES)}")
                frames[k] = pose_from_node(fnode.node(k))
            fnode.done()
        missing = [k for k in FRAME_NAMES if k not in frames]
        if missing:
            raise c.error("frames", f"builder {bname!r} gives no {missing[0]!r} frame; set it under frames")
    elif fnode is not None:
        raise c.error("frames", "only tools have frames")
    c.done()
    info = {"config": str(Path(c.file).resolve()), "builder": bname, **result.info}
    if kind == "tools":
        info["frames"] = {k: np.asarray(frames[k], dtype=float) for k in FRAME_NAMES}
    return Body(name, tuple(result.links), info)
