"""The disturbance generator against the paper's protocol."""
import numpy as np
import pytest

from maniskill_tooluse.evaluation.disturbance import DisturbanceProtocol
from maniskill_tooluse.geometry.registry import load_object
from maniskill_tooluse.geometry.transforms import euler_to_quat, make_pose
from maniskill_tooluse.tasks.spec import load_task


def protocol(task):
    spec = load_task(task)
    return DisturbanceProtocol.for_task(spec, load_object(spec.object)), spec


def test_tape_roll_rim_forces():
    p, spec = protocol("TapePulling")
    weight = 0.150 * 9.81                      # the roll's 150 g
    assert p.weight == pytest.approx(weight)
    assert p.rim_radius == pytest.approx(0.055, abs=2e-4)  # outer radius 5.5 cm
    ep = p.episode(seed=7, episode=3, steps=400)
    np.testing.assert_allclose(ep.magnitudes, weight)
    # Only the four rim points (+x, +y, -x, -y), each used, radially outward, horizontal.
    dirs = {tuple(np.round(d, 9)) for d in ep.directions}
    assert dirs == {(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (-1.0, 0.0, 0.0), (0.0, -1.0, 0.0)}
    np.testing.assert_allclose(ep.local_points, p.rim_radius * ep.directions)
    # In the world the force follows the roll's heading and is applied on its rim.
    root = make_pose((0.7, 0.1, 0.0245), euler_to_quat(0, 0, np.pi / 2))
    f, at = ep.world(0, root, com=root[:3, 3])
    assert np.linalg.norm(f) == pytest.approx(weight)
    radial = at - root[:3, 3]
    assert np.linalg.norm(radial) == pytest.approx(p.rim_radius)
    assert np.dot(f, radial) == pytest.approx(weight * p.rim_radius)   # outward, along the radius


def test_fish_planar_force_and_compensation():
    p, spec = protocol("FishScooping")
    weight = load_object("fish").mass * 9.81
    fracs = []
    for e in range(200):
        ep = p.episode(seed=1, episode=e, steps=50)
        np.testing.assert_allclose(np.linalg.norm(ep.directions, axis=1), 1.0)
        np.testing.assert_allclose(ep.directions[:, 2], 0.0)             # planar
        np.testing.assert_allclose(ep.magnitudes, weight)
        assert ep.compensation[:2].tolist() == [0.0, 0.0]
        fracs.append(ep.compensation[2] / weight)
        f, at = ep.world(5, np.eye(4), com=np.array([0.3, 0.0, 0.1]))
        np.testing.assert_allclose(at, [0.3, 0.0, 0.1])                   # at the centre of mass
    fracs = np.array(fracs)
    assert fracs.min() >= 0.5 and fracs.max() <= 0.75
    assert fracs.min() < 0.52 and fracs.max() > 0.73                      # spans the range
    # directions cover the circle
    ang = np.arctan2(*p.episode(1, 0, 2000).directions[:, :2].T[::-1])
    assert np.histogram(ang, bins=8, range=(-np.pi, np.pi))[0].min() > 150


def test_sequences_are_seeded_and_paired():
    p, _ = protocol("FishScooping")
    a, b = p.episode(3, 5, 100), p.episode(3, 5, 100)
    np.testing.assert_array_equal(a.directions, b.directions)
    assert not np.allclose(p.episode(3, 6, 100).directions, a.directions)
    assert not np.allclose(p.episode(4, 5, 100).directions, a.directions)


def test_bad_protocol_is_refused():
    with pytest.raises(ValueError, match="allowed: rim, planar_com"):
        DisturbanceProtocol("wind", 1.0)
