"""matrix_to_rpy inverts the roll-pitch-yaw composition of euler_to_quat (away from pitch ±90°), and
a rotation about one axis reads as that angle alone."""
import numpy as np
import pytest

from maniskill_tooluse.geometry.transforms import euler_to_quat, make_pose, matrix_to_rpy, quat_to_matrix


def test_round_trip_through_the_composition():
    rng = np.random.default_rng(0)
    for roll, pitch, yaw in rng.uniform([-3.1, -1.5, -3.1], [3.1, 1.5, 3.1], (50, 3)):
        r = quat_to_matrix(euler_to_quat(roll, pitch, yaw))
        assert matrix_to_rpy(r) == pytest.approx([roll, pitch, yaw], abs=1e-9)


def test_single_axis_rotations_and_poses():
    c, s = np.cos(0.3), np.sin(0.3)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    assert matrix_to_rpy(rz) == pytest.approx([0, 0, 0.3])
    ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    assert matrix_to_rpy(make_pose((1, 2, 3), euler_to_quat(0, 0.3, 0))) == pytest.approx([0, 0.3, 0])
    assert matrix_to_rpy(ry) == pytest.approx([0, 0.3, 0])
