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


# ---------------------------------------------------------------------------------------------- #
# The fall criterion and the impulse protocol
# ---------------------------------------------------------------------------------------------- #
def test_half_fall_level_interpolates_the_first_crossing():
    from maniskill_tooluse.evaluation.threshold import half_fall_level

    levels = [1.0, 2.0, 4.0, 8.0]
    assert half_fall_level(levels, [0.0, 0.25, 0.75, 1.0]) == (pytest.approx(3.0), "interpolated")
    assert half_fall_level(levels, [0.0, 0.0, 0.5, 1.0]) == (pytest.approx(4.0), "interpolated")   # exactly 1/2
    assert half_fall_level(levels, [0.1, 0.6, 0.3, 0.9]) == (pytest.approx(1.8), "interpolated")   # first crossing
    assert half_fall_level(levels, [0.55, 0.8, 1.0, 1.0]) == (1.0, "at_or_below_first")
    assert half_fall_level(levels, [0.0, 0.1, 0.2, 0.45]) == (None, "held")


def test_half_fall_intervals_and_paired_differences_on_constructed_curves():
    """Episodes that all fall from the same level leave nothing to resample: the interval is the point
    (interpolated halfway between the last level where none fall and the first where all do).
    A hook whose every episode falls one level later is higher in every resample; two copies of one
    hook differ by exactly 0. A mixed curve's interval contains its point estimate and widens with
    fewer episodes."""
    from maniskill_tooluse.evaluation.threshold import half_fall_interval, half_fall_level, paired_half_fall_difference

    levels = [1.0, 2.0, 4.0, 8.0]
    a = np.array([[0] * 20, [0] * 20, [1] * 20, [1] * 20], float)        # every episode falls from 4 N
    b = np.array([[0] * 20, [0] * 20, [0] * 20, [1] * 20], float)        # ... from 8 N
    assert half_fall_interval(levels, a) == pytest.approx((3.0, 3.0))       # halfway from 2 N to 4 N
    d = paired_half_fall_difference(levels, b, a)                             # 6 N (4 -> 8) minus 3 N
    assert (d["difference"], d["low"], d["high"], d["share_above"]) == pytest.approx((3.0, 3.0, 3.0, 1.0))
    same = paired_half_fall_difference(levels, a, a)
    assert (same["difference"], same["low"], same["high"], same["share_above"]) == pytest.approx((0, 0, 0, 0))
    rng = np.random.default_rng(3)
    p = np.array([0.0, 0.2, 0.6, 1.0])
    wide = (rng.random((4, 20)) < p[:, None]).astype(float)
    point = half_fall_level(levels, wide.mean(axis=1))[0]
    lo, hi = half_fall_interval(levels, wide)
    assert lo <= point <= hi and hi - lo > 0
    many = (rng.random((4, 500)) < p[:, None]).astype(float)
    lo2, hi2 = half_fall_interval(levels, many)
    assert hi2 - lo2 < hi - lo


def test_impulse_directions_are_uniform_seeded_and_shared():
    from maniskill_tooluse.evaluation.threshold import sphere_directions

    a = sphere_directions(0, 3, 100)
    np.testing.assert_array_equal(a, sphere_directions(0, 3, 100))      # every hook and level: the same
    assert not np.allclose(a, sphere_directions(0, 4, 100))
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1.0)
    many = sphere_directions(1, 0, 20000)
    np.testing.assert_allclose(many.mean(axis=0), 0.0, atol=0.02)        # no preferred direction
    np.testing.assert_allclose((many ** 2).mean(axis=0), 1 / 3, atol=0.01)


def test_threshold_config_from_the_task():
    from maniskill_tooluse.evaluation.threshold import load_threshold_config

    cfg, imp = load_threshold_config()
    assert (cfg.settle, cfg.max_force, cfg.ramp, cfg.hold, cfg.tries) == (2.0, 50.0, 5.0, 1.0, 10)
    assert imp.levels == (0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 12.0, 18.0, 25.0, 35.0, 50.0)
    assert (imp.episodes, imp.pulses, imp.duration, imp.interval, imp.after) == (20, 100, "control_period", 3, 1.0)


def test_a_ring_outside_the_capture_radius_is_no_fall_while_the_scissors_hang(hung):
    """With the capture radius shrunk to 0 the ring is always 'outside' it: the scissors still hang,
    no impulse episode without force falls, and the ramp's fall force does not move."""
    from maniskill_tooluse.evaluation.threshold import ImpulseConfig

    test, state, cfg = hung
    env = test.env
    d = hook_directions(env.tool_pose())["away_up"]
    normal = test.push(state, d)
    radius = env.capture_radius
    test.impulse_cfg = ImpulseConfig(levels=(0.0,), episodes=1, pulses=10, interval=3, after=0.3)
    try:
        env.capture_radius = 0.0
        shrunk = test.push(state, d)
        assert test.hang(state)["hung"]
        assert test.still_hangs()
        quiet = test.impulse_episode(0.0, np.tile([0.0, 0.0, 1.0], (10, 1)))
    finally:
        env.capture_radius = radius
    assert quiet == {**quiet, "fell": False, "escaped": False, "still_hangs": True, "pushes": 10}
    assert shrunk["left_capture"] and shrunk["fell"] == normal["fell"]
    if normal["fell"]:
        assert shrunk["force_N"] == pytest.approx(normal["force_N"])
        assert shrunk["capture_force_N"] == pytest.approx(0.0)     # the earlier definition would have read 0 N


def test_hard_pushes_knock_the_scissors_off(hung):
    from maniskill_tooluse.evaluation.threshold import ImpulseConfig, sphere_directions

    test, state, cfg = hung
    test.impulse_cfg = ImpulseConfig(levels=(50.0,), episodes=1, pulses=10, interval=3, after=0.5)
    assert test.hang(state)["hung"]
    r = test.impulse_episode(50.0, sphere_directions(0, 0, 10))   # 50 N for 10 ms: 0.5 N·s on 90 g
    assert r["fell"] and not r["still_hangs"]
    # on the table, far below the hook: not hanging
    test.restore()
    from maniskill_tooluse.geometry.transforms import make_pose

    test.env.set_object_state(make_pose((0.0, -0.2, 0.01)), np.zeros(test.space.dof) if test.space.dof else None)
    test.env.step_physics()
    assert not test.still_hangs()
