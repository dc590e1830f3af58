"""The protocol of docs/protocol.md against hand-computed answers: the momentum one push gives a free
body for each duration (rounded to whole substeps), readings that leave the directions unchanged
(paired), the configured primary reading and the config's errors."""
import numpy as np
import pytest

from maniskill_tooluse.config import ConfigError, ConfigNode
from maniskill_tooluse.evaluation.disturbance import (DURATIONS, DisturbanceProtocol, Reading, configured_protocol,
                                                      parse_duration, push_substeps)
from maniskill_tooluse.evaluation.episodes import DisturbedEpisodes, push_schedule
from maniskill_tooluse.geometry.registry import load_object
from maniskill_tooluse.geometry.transforms import make_pose
from maniskill_tooluse.motion import TimedTrajectory
from maniskill_tooluse.tasks.spec import load_task

G = 9.81
STEP = 0.03          # plan steps of 30 ms: three 10 ms control periods each
STEPS = 6


def still_tool(task: str) -> TimedTrajectory:
    """The tool resting at the task's nominal pose for STEPS plan steps of STEP seconds."""
    spec = load_task(task)
    names = spec.tool_space.names
    nominal = spec.tool_space.nominal
    q0 = np.array([{"x": nominal[0, 3], "y": nominal[1, 3], "z": nominal[2, 3]}.get(n, 0.0) for n in names])
    return TimedTrajectory.from_tool_values(spec, np.arange(STEPS + 1) * STEP, np.repeat(q0[None], STEPS + 1, 0))


def in_free_flight(task: str, tool: str) -> DisturbedEpisodes:
    """Episodes whose object starts at rest 0.8 m above the table, far from the tool: gravity acts along
    z only and nothing touches it during the 0.18 s, so its horizontal momentum is the pushes' impulse."""
    de = DisturbedEpisodes(task, tool, still_tool(task), scene_seed=0, seed=5)
    env = de.env
    de.ex.reset(seed=0)
    env.set_tool_pose(de.timed.poses[0])
    env.set_object_state(make_pose((0.0, 0.3, 0.8)), np.zeros(de.obj_body.dof) if de.obj_body.dof else None)
    de.start_state = env.get_state_dict()
    de._reference = None
    return de


@pytest.fixture(scope="module")
def roll():
    de = in_free_flight("TapePulling", "umbrella")
    yield de
    de.close()


# Hand-computed push lengths at 500 Hz physics, 100 Hz control, 30 ms plan steps.
PUSH_SECONDS = {"physics_step": 0.002, "control_period": 0.010, "plan_step": 0.030, 0.007: 0.008, 0.005: 0.006}


@pytest.mark.parametrize("duration", list(PUSH_SECONDS))
def test_a_push_gives_momentum_force_times_duration(roll, duration):
    """Δp (horizontal) = Σ_k F d_k τ with τ from PUSH_SECONDS; F = magnitude × m g."""
    spec = roll.spec
    assert (spec.sim_freq, spec.control_freq) == (500, 100)
    magnitude = 1.5
    reading = Reading(duration, magnitude)
    # an episode whose pushes do not cancel out (4 rim directions: many sequences sum to 0)
    e = max(range(20), key=lambda i: np.linalg.norm(roll.forces(i).directions.sum(axis=0)))
    assert np.linalg.norm(roll.forces(e).directions.sum(axis=0)) >= 3
    r = roll.run(e, reading=reading)
    p = roll.env.obj.momentum()
    m = roll.obj_body.mass
    ef = roll.forces(e, reading)
    np.testing.assert_allclose(ef.magnitudes, magnitude * m * G)
    # the roll starts unrotated, so its rim directions are world directions; it is pushed through its axis
    expected = (magnitude * m * G * PUSH_SECONDS[duration]) * ef.directions.sum(axis=0)
    assert np.linalg.norm(expected[:2]) > 0.01
    np.testing.assert_allclose(p[:2], expected[:2], atol=2e-5)
    assert r.info["pushes"] == STEPS and r.info["truncated"] == 0
    assert p[2] == pytest.approx(-m * G * (len(r.times) - 1) * 0.01, rel=1e-3)   # gravity alone along z


def test_fish_push_through_the_centre_of_mass_gives_its_impulse():
    de = in_free_flight("FishScooping", "shovel")
    try:
        de.run(1, reading=Reading("control_period", 1.0))
        p = de.env.obj.momentum()
        m = de.obj_body.mass
        ef = de.forces(1)
        expected = m * G * 0.010 * ef.directions.sum(axis=0)
        assert np.linalg.norm(expected[:2]) > 0.02
        np.testing.assert_allclose(p[:2], expected[:2], atol=2e-5)
        # z: gravity minus the compensation (a fraction of the weight, whatever the push's magnitude)
        T = STEPS * STEP
        assert p[2] == pytest.approx(-m * G * T + ef.compensation[2] * T, rel=2e-3)
    finally:
        de.close()


def test_durations_round_to_whole_substeps():
    assert push_substeps("physics_step", 500, 100) == 1
    assert push_substeps("control_period", 500, 100) == 5
    assert push_substeps("control_period", 200, 100) == 2
    assert push_substeps("plan_step", 500, 100) is None
    assert push_substeps(0.010, 500, 100) == 5
    assert push_substeps(0.005, 500, 100) == 3      # 2.5 substeps: half up
    assert push_substeps(0.007, 500, 100) == 4      # 3.5
    assert push_substeps(0.0069, 500, 100) == 3
    assert push_substeps(1e-5, 500, 100) == 1       # at least one
    assert parse_duration("10 ms") == pytest.approx(0.01) and parse_duration(0.004) == 0.004
    for bad in ("forever", "10 cm", "0 ms", 2.0, True):
        with pytest.raises(ValueError, match="allowed: physics_step, control_period, plan_step"):
            parse_duration(bad)


def test_push_schedule_of_long_pushes_ends_at_the_next_push():
    sched = np.array([0, 0, 0, 1, 1, 2, 2, 2])        # 25 ms plan steps, 10 ms periods
    step, sub, counts = push_schedule(sched, 12, 5)   # 24 ms pushes
    np.testing.assert_array_equal(step, [0, 0, 0, 1, 1, 2, 2, 2])
    np.testing.assert_array_equal(sub, [5, 5, 2, 5, 5, 5, 5, 2])
    assert counts == {"pushes": 3, "truncated": 1}    # step 1 has two periods only
    step, sub, _ = push_schedule(sched, 5, 5)
    np.testing.assert_array_equal(step, [0, -1, -1, 1, -1, 2, -1, -1])
    np.testing.assert_array_equal(sub, [5, 0, 0, 5, 0, 5, 0, 0])


def test_readings_change_magnitude_and_duration_only():
    """Episode e: the same rim points / directions / compensation for every reading (paired); the
    magnitude scales the push, not the fish's compensation."""
    for task in ("TapePulling", "FishScooping"):
        spec = load_task(task)
        p = DisturbanceProtocol.for_task(spec, load_object(spec.object))
        base = p.episode(3, 7, 100)
        for d in (*DURATIONS, 0.004):
            for mag in (0.25, 1.0, 2.0):
                q = p.at(Reading(d, mag))
                assert q.duration == d and q.magnitude == mag
                ep = q.episode(3, 7, 100)
                np.testing.assert_array_equal(ep.directions, base.directions)
                if base.local_points is not None:
                    np.testing.assert_array_equal(ep.local_points, base.local_points)
                np.testing.assert_array_equal(ep.compensation, base.compensation)
                np.testing.assert_allclose(ep.magnitudes, mag * p.weight)
        assert p.duration == "control_period" and p.magnitude == 1.0     # `at` does not change the protocol


def test_paired_in_execution_across_readings(roll):
    """In the simulator: the pushes' directions per plan step are the same at two readings; their norms
    are the readings' magnitudes."""
    a = roll.run(4, reading=Reading("control_period", 0.5))
    b = roll.run(4, reading=Reading("plan_step", 2.0))
    w = roll.obj_body.mass * G

    def firsts(r):
        out = {}
        for j, k in enumerate(r.plan_step):
            if int(k) not in out and np.any(r.forces[j]):
                out[int(k)] = r.forces[j]
        return np.array([out[k] for k in sorted(out)])
    fa, fb = firsts(a), firsts(b)
    assert len(fa) == len(fb) == STEPS
    np.testing.assert_allclose(np.linalg.norm(fa, axis=1), 0.5 * w, rtol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(fb, axis=1), 2.0 * w, rtol=1e-6)
    np.testing.assert_allclose(fa / 0.5, fb / 2.0, atol=1e-3)


def test_configured_primary_reading_and_grid():
    for task in ("TapePulling", "FishScooping"):
        p = configured_protocol(load_task(task))
        assert p.reading == Reading("control_period", 1.0)
        assert p.sweep.magnitudes == (0.25, 0.5, 1.0, 1.5, 2.0)
        assert p.sweep.durations == ("physics_step", "control_period", "plan_step")
        assert len(p.sweep.readings()) == 15


@pytest.mark.parametrize("section,message", [
    ({"kind": "rim", "magnitude": "weight", "duration": "forever"},
     "key 'disturbance.duration': duration 'forever' unknown; allowed: physics_step, control_period, plan_step"),
    ({"kind": "rim", "magnitude": "weight", "pulse": "plan_step"}, "key 'disturbance.pulse': was renamed to 'duration'"),
    ({"kind": "rim", "magnitude": "weight", "sweep": {"magnitudes": [1.0], "durations": ["plan_step", "soon"]}},
     "key 'disturbance.sweep.durations': duration 'soon' unknown"),
    ({"kind": "rim", "magnitude": "weight", "sweep": {"magnitudes": [0.0, 1.0], "durations": ["plan_step"]}},
     "key 'disturbance.sweep.magnitudes'"),
])
def test_bad_disturbance_config_names_file_and_key(section, message):
    spec = load_task("TapePulling")

    class Spec:
        energy = spec.energy

        def section(self, name):
            return ConfigNode(dict(section), "configs/tasks/tape_pulling.yaml", "disturbance")
    with pytest.raises(ConfigError, match="configs/tasks/tape_pulling.yaml") as e:
        DisturbanceProtocol.for_task(Spec(), load_object(spec.object))
    assert message in str(e.value)
