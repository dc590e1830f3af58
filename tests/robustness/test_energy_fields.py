"""The three energy fields of the paper on configurations computed by hand (joules)."""
import numpy as np
import pytest

from maniskill_tooluse.geometry.pieces import Body, Joint, Link, box
from maniskill_tooluse.geometry.transforms import euler_to_quat, make_pose
from maniskill_tooluse.tasks.energy import EnergyField
from maniskill_tooluse.tasks.spec import EnergySpec

G = 9.81


def two_link(k=0.0):
    """Link 0: 1 kg cube at its origin; link 1: 2 kg cube 0.2 m along x, hinged at x = 0.1 about y."""
    hinge = make_pose((0.1, 0, 0), euler_to_quat(0, 0, np.pi / 2))  # joint x axis -> parent's y axis
    return Body("pair", [
        Link("a", [box([0.05] * 3)], 1.0),
        Link("b", [box([0.05] * 3, p=(0, -0.1, 0))], 2.0, parent=0, joint=Joint(hinge, -1, 1, stiffness=k)),
    ])


def test_gravity_energy():
    body = two_link()
    field = EnergyField(EnergySpec(gravity=G), body)
    # Root 0.3 m up, joint 0: centres at z = 0.3 and 0.3 -> E = (1 + 2) g 0.3.
    lp = body.fk(make_pose((0, 0, 0.3)), [[0.0]])
    assert field(lp, [[0.0]])[0] == pytest.approx(3 * G * 0.3)
    # Bend the hinge by +90 deg about the parent's y axis: the child's centre (0.1 m from the hinge
    # along x) swings to z = 0.3 - 0.1.
    lp = body.fk(make_pose((0, 0, 0.3)), [[np.pi / 2]])
    assert body.world_coms(lp)[0, 1, 2] == pytest.approx(0.2)
    assert field(lp, [[np.pi / 2]])[0] == pytest.approx(G * (1 * 0.3 + 2 * 0.2))


def test_pulling_field_energy():
    body = two_link()
    field = EnergyField(EnergySpec(gravity=G, pull_force=0.74, pull_direction=(-1.0, 0.0)), body)
    lp = body.fk(make_pose((0.3, 0.5, 0.0)), [[0.0]])
    # Centre of mass x = (1 * 0.3 + 2 * 0.5) / 3; E = F_p v·(x, y) with v = (-1, 0); z = 0.
    x_com = (0.3 + 2 * 0.5) / 3
    assert field(lp, [[0.0]])[0] == pytest.approx(-0.74 * x_com)


def test_elastic_energy():
    body = two_link(k=0.5)
    field = EnergyField(EnergySpec(gravity=G, elastic=True), body)
    q = 0.2
    lp = body.fk(make_pose((0, 0, 0.0)), [[q]])
    # By hand: the root's centre stays at z = 0; the child's centre, 0.1 m from the hinge along x, turns
    # with the hinge about y and sinks to z = -0.1 sin q (as +90 deg sinks it by 0.1 m above); the
    # spring stores 1/2 k q^2 = 1/2 * 0.5 N m/rad * (0.2 rad)^2 = 10 mJ.
    gravity = G * 2 * (-0.1 * np.sin(q))
    assert field(lp, [[q]])[0] == pytest.approx(gravity + 0.010)
    # Without `elastic` the same joint stores nothing: only gravity is left.
    plain = EnergyField(EnergySpec(gravity=G), body)
    assert plain(lp, [[q]])[0] == pytest.approx(gravity)
