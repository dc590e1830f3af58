"""A cup of boxes and the objects that escape from it over its rim: analytic minimum escape energies.

The cup is a floor and four walls (boxes), open at the top; the object rests on the floor, 1 mm above
it. Nothing else holds it, so its cheapest escape is to be lifted over the rim and dropped outside:
for a ball of radius r the centre rises from floor + r + 1 mm to rim + r; for a cube of half-size a,
the centre must be at least rim + a when it crosses a wall (the wall's top edge lies under the cube
then, and no orientation brings the centre nearer to an edge below it than a flat face does), from
floor + a + 1 mm. Both: Q_mee = m g (rim − floor − 1 mm), 44 mJ for a 1 N object here.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from maniskill_tooluse.geometry.pieces import Body, Link, box, sphere
from maniskill_tooluse.robustness.problem import EscapeProblem
from maniskill_tooluse.tasks.spec import EscapeSpec, ToolSpace, load_task

G = 9.81
INNER = 0.06       # inside width of the cup (x and y), m
WALL = 0.005       # wall thickness
FLOOR = 0.005      # floor thickness (its top at z = FLOOR)
HEIGHT = 0.05      # rim height above z = 0 (the floor's underside)
GAP = 1e-3         # the object starts this far above the floor
BALL_R = 0.015
CUBE_A = 0.012     # the cube's half-size
#: The analytic Q_mee (J) of a 1 N object resting on the floor (either object).
EXPECTED = HEIGHT - FLOOR - GAP


def _slab(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return box((hi - lo) / 2, p=(lo + hi) / 2)


def cup_pieces() -> list:
    a, w = INNER / 2, WALL
    return [_slab((-a - w, -a - w, 0), (a + w, a + w, FLOOR)),
            _slab((-a - w, -a - w, FLOOR), (-a, a + w, HEIGHT)), _slab((a, -a - w, FLOOR), (a + w, a + w, HEIGHT)),
            _slab((-a, -a - w, FLOOR), (a, -a, HEIGHT)), _slab((-a, a, FLOOR), (a, a + w, HEIGHT))]


def cup() -> Body:
    return Body("cup", [Link("cup", cup_pieces(), mass=0.2)])


def closed_cup() -> Body:
    """The cup with a lid: nothing inside can get out (q_c = 1)."""
    a, w = INNER / 2, WALL
    lid = _slab((-a - w, -a - w, HEIGHT), (a + w, a + w, HEIGHT + w))
    return Body("closed_cup", [Link("cup", cup_pieces() + [lid], mass=0.2)])


def ball() -> Body:
    return Body("ball", [Link("ball", [sphere(BALL_R)], mass=1.0 / G)])   # weight 1 N: energy (J) = height (m)


def cube() -> Body:
    return Body("cube", [Link("cube", [box((CUBE_A,) * 3)], mass=1.0 / G)])


OBJECTS = {"ball": (ball, BALL_R), "cube": (cube, CUBE_A)}


def cup_spec():
    """An SE(3) object under gravity (ScissorsHanging's C-space and field), the tool fixed at the world
    origin, escaped 5 cm under the cup, no fixtures."""
    base = load_task("ScissorsHanging")
    return dataclasses.replace(base, tool_space=ToolSpace(np.eye(4), ()),
                               escape=EscapeSpec(below=0.05, beyond=None, fixtures=()))


def problem(obj: str, tool: Body | None = None) -> EscapeProblem:
    return EscapeProblem(cup_spec(), OBJECTS[obj][0](), tool if tool is not None else cup(), fixtures=[])


def start(obj: str) -> np.ndarray:
    """The object resting on the floor's centre, GAP above it, upright (x, y, z, qw, qx, qy, qz)."""
    return np.array([0.0, 0.0, FLOOR + OBJECTS[obj][1] + GAP, 1.0, 0.0, 0.0, 0.0])


def problem_r3(tool: Body | None = None) -> EscapeProblem:
    """The ball in the cup with its C-space its centre's position alone (R^3): a ball's turns change
    nothing."""
    spec = cup_spec()
    spec = dataclasses.replace(spec, object_space=dataclasses.replace(spec.object_space, base="r3"))
    return EscapeProblem(spec, ball(), tool if tool is not None else cup(), fixtures=[])


def cup_mesh() -> tuple[np.ndarray, np.ndarray]:
    """The same cup as one watertight, outward-wound triangle mesh (vertices, triangles): the union of
    the 3 x 3 x 2 grid cells between the walls' planes, less the inner upper cell (the hollow)."""
    a, w = INNER / 2, WALL
    xs = np.array([-a - w, -a, a, a + w])
    zs = np.array([0.0, FLOOR, HEIGHT])
    filled = np.ones((3, 3, 2), bool)
    filled[1, 1, 1] = False
    pad = np.pad(filled, 1)
    verts, index, faces = [], {}, []

    def vid(ijk):
        if ijk not in index:
            index[ijk] = len(verts)
            verts.append((xs[ijk[0]], xs[ijk[1]], zs[ijk[2]]))
        return index[ijk]
    for i, j, k in zip(*np.nonzero(filled)):
        for axis in range(3):
            for s in (-1, 1):
                n = [i + 1, j + 1, k + 1]
                n[axis] += s
                if pad[tuple(n)]:
                    continue                      # a filled neighbour: no face between them
                c = [int(i), int(j), int(k)]
                c[axis] += s > 0
                a1, a2 = [(1, 2), (0, 2), (0, 1)][axis]
                quad = []
                for d1, d2 in ((0, 0), (1, 0), (1, 1), (0, 1)):
                    p = list(c)
                    p[a1] += d1
                    p[a2] += d2
                    quad.append(vid(tuple(p)))
                if (axis == 1) == (s > 0):        # wind every face outward
                    quad = quad[::-1]
                faces += [(quad[0], quad[1], quad[2]), (quad[0], quad[2], quad[3])]
    return np.array(verts), np.array(faces)


def write_cup_obj(path) -> None:
    v, f = cup_mesh()
    with open(path, "w") as fh:
        fh.write("".join(f"v {float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in v))
        fh.write("".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in f))
