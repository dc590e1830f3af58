"""Helpers for the recording tests: small hand-built bodies and random poses (scipy, not the package)."""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from maniskill_tooluse.geometry.pieces import Body, Joint, Link, box, capsule


def chain_body(n_links: int = 10, name: str = "chain") -> Body:
    """A chain of boxes joined by revolute joints (like the fish)."""
    origin = np.eye(4)
    origin[0, 3] = -0.04
    links = [Link("l0", (box((0.02, 0.01, 0.005)),), 0.05)]
    for i in range(1, n_links):
        links.append(Link(f"l{i}", (capsule(0.005, 0.015, p=(-0.02, 0, 0)),), 0.02, parent=i - 1,
                          joint=Joint(origin, -0.5, 0.5)))
    return Body(name, links)


def random_poses(rng: np.random.Generator, shape: tuple) -> np.ndarray:
    """Random rigid poses (*shape, 4, 4), translations within +-1 m."""
    n = int(np.prod(shape))
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=rng.integers(1 << 31)).as_matrix()
    T[:, :3, 3] = rng.uniform(-1, 1, (n, 3))
    return T.reshape(*shape, 4, 4)
