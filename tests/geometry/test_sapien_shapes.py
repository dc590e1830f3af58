"""Every body builds in SAPIEN (PhysX CPU, no renderer) with one collision shape per piece and the
configured masses: mesh-cooking errors are swallowed by the builders, so count what came out."""
from __future__ import annotations

import numpy as np
import pytest
import sapien

from maniskill_tooluse.geometry.registry import load_object, load_tool
from maniskill_tooluse.geometry.sapien_shapes import add_link_pieces, to_sapien_pose

NAMES = [("tool", n) for n in ("cloth_hanger", "umbrella", "mug_tree", "fish_slice", "wide_shovel", "shovel",
                                "coat_hook", "treble_hook", "slatwall_hook")] + \
        [("object", n) for n in ("tape_roll", "fish", "scissors")]


@pytest.fixture(scope="module")
def scene():
    return sapien.Scene([sapien.physx.PhysxCpuSystem()])


@pytest.mark.parametrize("kind,name", NAMES)
def test_body_builds_with_all_shapes(scene, kind, name):
    body = (load_tool if kind == "tool" else load_object)(name)
    if body.dof == 0:
        b = scene.create_actor_builder()
        add_link_pieces(b, body.links[0])
        actor = b.build(name=name)
        comps = [actor.find_component_by_type(sapien.physx.PhysxRigidDynamicComponent)]
    else:
        ab = scene.create_articulation_builder()
        lbs = []
        for link in body.links:
            lb = ab.create_link_builder(lbs[link.parent] if link.parent is not None else None)
            lb.set_name(link.name)
            add_link_pieces(lb, link)
            if link.joint is not None:
                lb.set_joint_properties("revolute", [[link.joint.lower, link.joint.upper]],
                                        to_sapien_pose(link.joint.origin), sapien.Pose())
            lbs.append(lb)
        comps = ab.build().get_links()
    assert [len(c.get_collision_shapes()) for c in comps] == [len(link.pieces) for link in body.links]
    # PhysX's cooked hulls hold the same volume as ours: the masses come out as configured
    np.testing.assert_allclose([c.get_mass() for c in comps], body.link_masses, rtol=1e-4)
