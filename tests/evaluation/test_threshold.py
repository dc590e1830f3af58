"""ScissorsHanging force threshold: directions, the ramp the simulator receives, and the fall test."""
import numpy as np
import pytest

from maniskill_tooluse.evaluation.threshold import (DIRECTION_NAMES, HangingTest, ThresholdConfig,
                                                    find_hanging_keyframe, hook_directions)
from maniskill_tooluse.geometry.transforms import euler_to_quat, make_pose


def test_directions_of_a_hook_facing_the_robot():
    # The task's hooks: tool frame yaw 180 deg, so the hook protrudes toward -x (the robot), wall at +x.
    d = hook_directions(make_pose((0.30, 0.0, 0.40), euler_to_quat(0, 0, np.pi)))
    assert set(d) == set(DIRECTION_NAMES)
    np.testing.assert_allclose(d["away"], [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(d["toward"], [1, 0, 0], atol=1e-12)
    # facing the wall (looking along +x) the right hand is world -y
    np.testing.assert_allclose(d["right"], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(d["left"], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(d["away_up"], [-np.sqrt(0.5), 0, np.sqrt(0.5)], atol=1e-12)
    for v in d.values():
        assert np.linalg.norm(v) == pytest.approx(1.0)


@pytest.fixture(scope="module")
def hung():
    cfg = ThresholdConfig(settle=1.5, max_force=20.0, ramp=2.0, hold=0.5, tries=10)
    test = HangingTest("coat_hook", seed=0, config=cfg)
    key = find_hanging_keyframe("coat_hook", "norob", 0, budget_scale=0.3, config=cfg, test=test)
    if key["obj_state"] is None:
        test.close()
        pytest.skip(f"no hanging NoRob keyframe on the coat hook in {cfg.tries} tries: {key['attempts']}")
    yield test, np.array(key["obj_state"]), cfg
    test.close()


def test_without_force_the_hung_scissors_stay(hung):
    test, state, cfg = hung
    test.cfg = ThresholdConfig(settle=cfg.settle, max_force=0.0, ramp=1.0, hold=0.5)
    try:
        r = test.push(state, np.array([0.0, 0.0, -1.0]))
    finally:
        test.cfg = cfg
    assert r["hung"] and r["fell"] is False and r["force_N"] is None


def test_the_ramp_pushes_through_the_centre_of_mass(hung):
    test, state, cfg = hung
    env = test.env
    applied = []
    orig = env.apply_object_force

    def spy(force, point, duration, link=0):
        applied.append((len(applied), np.array(force, float), np.array(point, float), link, duration))
        orig(force, point, duration, link)

    env.apply_object_force = spy
    try:
        d = hook_directions(env.tool_pose())["away_up"]
        r = test.push(state, d)
    finally:
        del env.apply_object_force
    per_period = len(test.obj.links)
    n = len(applied) // per_period
    assert n >= 2
    rate = cfg.max_force / cfg.ramp
    masses = test.obj.link_masses
    for j in range(n):
        rows = applied[j * per_period:(j + 1) * per_period]
        total = sum(x[1] for x in rows)
        expect = min(rate * j * test.dt, cfg.max_force)
        np.testing.assert_allclose(total, expect * d, atol=1e-9)              # linear ramp along d
        for (_, f, _, link, dur), m in zip(rows, masses):
            np.testing.assert_allclose(f, expect * d * m / masses.sum(), atol=1e-9)   # shares ∝ mass
            assert dur == pytest.approx(test.dt)
    if r["fell"]:
        assert 0 < r["force_N"] <= cfg.max_force
        assert r["escape_force_N"] >= r["force_N"]
        com = env.object_com()
        far = np.linalg.norm(com[:2] - env.hook_work_point()[:2]) > 0.30
        low = com[2] < test.problem.tool_low[2] - 0.12
        assert far or low                                   # the task's escape region: it really fell
