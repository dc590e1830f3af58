"""Arm paths and their retiming, against hand-computed rates and the caps themselves."""
from __future__ import annotations

import numpy as np
import pytest

from maniskill_tooluse.motion import TimedTrajectory
from maniskill_tooluse.planning.arm_path import fit_to_limits, sample_rates


def test_rates_from_rest_by_hand():
    q = np.array([[0.0], [0.01], [0.02]])            # 1 rad/s for two periods of 10 ms, at rest around it
    p = np.array([[0, 0, 0], [0.003, 0.004, 0], [0.006, 0.008, 0]], float)   # 5 mm per period
    r = sample_rates(q, [0.0, 0.01, 0.02], p)
    np.testing.assert_allclose(r["joint_speed"][:, 0], [1.0, 1.0])
    np.testing.assert_allclose(r["joint_acc"][:, 0], [100.0, 0.0, 100.0])   # from rest, cruise, to rest
    np.testing.assert_allclose(r["joint_step"][:, 0], [0.01, 0.01])
    np.testing.assert_allclose(r["tcp_speed"], [0.5, 0.5])
    np.testing.assert_allclose(r["tcp_step"], [0.005, 0.005])
    np.testing.assert_allclose(r["tcp_acc"], [50.0, 0.0, 50.0])


def _line(distance, seconds, dt=0.01):
    n = int(round(seconds / dt)) + 1
    u = np.linspace(0, 1, n)
    s = u * u * (3 - 2 * u)
    q = (distance * s)[:, None] * np.ones((1, 2))
    poses = np.repeat(np.eye(4)[None], n, axis=0)
    poses[:, 0, 3] = distance * s                   # a TCP that moves as joint 1 does (1 m per rad)
    return TimedTrajectory(np.arange(n) * dt, poses, "tcp", q, [(seconds / 2, "suction_on")])


def test_a_fast_path_is_slowed_until_every_cap_holds():
    traj = _line(1.0, 1.0)                          # peak 1.5 rad/s and 6 rad/s²
    caps = dict(joint_speed=0.5, joint_acc=2.0, tcp_speed=0.5, tcp_acc=2.0)
    fitted, q, worst = fit_to_limits(traj, traj.joints, 0.01, positions_of=lambda qq: np.c_[qq[:, 0], 0 * qq],
                                     **caps)
    assert worst <= 1.0
    r = sample_rates(q, fitted.times, np.c_[q[:, 0], 0 * q])
    assert r["joint_speed"].max() <= 0.5 + 1e-9 and r["joint_acc"].max() <= 2.0 + 1e-9
    assert r["tcp_speed"].max() <= 0.5 + 1e-9 and r["tcp_acc"].max() <= 2.0 + 1e-9
    # the same path, end to end, on the same grid; no faster than bang-bang allows (2·sqrt(d/a) = 1.41 s,
    # and d / v = 2 s at the speed cap), and the event moved with the path (half-way along it)
    np.testing.assert_allclose(q[[0, -1]], traj.joints[[0, -1]], atol=1e-12)
    assert fitted.on_grid(0.01) and fitted.duration >= 2.0
    k = int(np.searchsorted(fitted.times, fitted.events[0][0]))
    assert q[k, 0] == pytest.approx(0.5, abs=0.02)


def test_a_path_within_the_caps_is_left_alone():
    traj = _line(0.1, 2.0)
    fitted, q, worst = fit_to_limits(traj, traj.joints, 0.01, joint_speed=1.0, joint_acc=10.0, tcp_speed=1.0,
                                     tcp_acc=10.0, positions_of=lambda qq: np.c_[qq[:, 0], 0 * qq])
    assert worst < 1.0 and np.array_equal(fitted.times, traj.times) and np.array_equal(q, traj.joints)
