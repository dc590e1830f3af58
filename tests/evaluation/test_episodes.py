"""Disturbed open-loop episodes: zero deviation without forces, the forces the simulator actually receives
match the paper's protocol step by step, and methods are compared on identical force sequences."""
import numpy as np
import pytest

from maniskill_tooluse.evaluation.disturbance import Reading
from maniskill_tooluse.evaluation.episodes import DisturbedEpisodes, plan_step_schedule

HELD = Reading("plan_step", 1.0)   # the earlier primary reading: each push held for its whole plan step
from maniskill_tooluse.motion import TimedTrajectory
from maniskill_tooluse.tasks.spec import load_task

G = 9.81
ROLL_WEIGHT = 0.150 * G        # the tape roll: 150 g
ROLL_RADIUS = 0.055            # outer radius 5.5 cm


def pull(task: str, steps: int, dt: float, dx: float = -0.05) -> TimedTrajectory:
    """The tool from the task's nominal configuration moved by ``dx`` along x, ``steps`` plan steps of
    ``dt`` seconds (like a plan: steps + 1 samples)."""
    spec = load_task(task)
    names = spec.tool_space.names
    nominal = spec.tool_space.nominal
    q0 = np.array([{"x": nominal[0, 3], "y": nominal[1, 3], "z": nominal[2, 3]}.get(n, 0.0) for n in names])
    s = np.linspace(0.0, 1.0, steps + 1)
    values = np.repeat(q0[None], steps + 1, 0)
    values[:, names.index("x")] += dx * s
    return TimedTrajectory.from_tool_values(spec, np.arange(steps + 1) * dt, values)


class ForceSpy:
    """Records, before every physics substep, the forces the env hands to PhysX: (link index, force (3,)
    N, world point (3,) m, link pose (4, 4)) — read from the env's pending-force list the way
    ``_apply_forces`` applies them."""

    def __init__(self, env):
        self.env, self.substeps = env, []
        self._orig = env._apply_forces
        env._apply_forces = self

    def __call__(self):
        from maniskill_tooluse.tasks.sim_build import pose_matrix

        links = list(self.env.obj.links)
        rows = []
        for comp, force, local, _n in self.env._forces:
            t = pose_matrix(comp.entity_pose)
            rows.append((links.index(comp), np.array(force, float), t[:3, :3] @ local + t[:3, 3], t))
        self.substeps.append(rows)
        self._orig()


@pytest.fixture(scope="module")
def tape():
    de = DisturbedEpisodes("TapePulling", "umbrella", pull("TapePulling", 20, 0.025), scene_seed=0, seed=11)
    yield de
    de.close()


def test_undisturbed_and_zero_force_runs_do_not_deviate(tape):
    ref = tape.reference()
    assert len(ref.times) == 51                      # 20 steps x 25 ms at 10 ms periods, rounded up
    again = tape.run(None)
    np.testing.assert_array_equal(again.deviation, 0.0)
    zero = tape.run(3, reading=HELD, force_scale=0.0)   # the forces applied, scaled to 0 N
    np.testing.assert_array_equal(zero.deviation, 0.0)
    np.testing.assert_array_equal(tape.run(3, force_scale=0.0).deviation, 0.0)
    np.testing.assert_array_equal(tape.run(3, reading=Reading("control_period", 0.0)).deviation, 0.0)
    pushed = tape.run(3, reading=HELD)
    assert pushed.end_deviation > 5e-3               # the roll's weight on its rim moves it (friction 0.6)
    assert pushed.mean_deviation > 0


def test_applied_rim_forces_follow_the_protocol(tape):
    spy = ForceSpy(tape.env)
    try:
        r = tape.run(5, reading=HELD)
    finally:
        tape.env._apply_forces = spy._orig
    per = tape.env._sim_steps_per_control
    assert per == 5                                  # 500 Hz physics, 100 Hz control
    periods = len(r.times) - 1
    assert len(spy.substeps) == periods * per
    # Plan step of control period j (starting at t = j·10 ms) for 25 ms plan steps: floor(j · 0.4).
    expected_step = np.minimum(np.floor(np.arange(periods) * 0.01 / 0.025 + 1e-9).astype(int), 19)
    np.testing.assert_array_equal(r.plan_step, expected_step)
    ef = tape.forces(5)
    for j in range(periods):
        sub = spy.substeps[j * per:(j + 1) * per]
        assert all(len(rows) == 1 for rows in sub), f"period {j}: one force at every substep"
        link, f, at, pose = sub[0][0]
        assert link == 0
        np.testing.assert_allclose(np.linalg.norm(f), ROLL_WEIGHT, rtol=1e-6)
        radial = at - pose[:3, 3]
        np.testing.assert_allclose(np.linalg.norm(radial), ROLL_RADIUS, atol=3e-4)   # on the outer rim
        np.testing.assert_allclose(f / ROLL_WEIGHT, radial / np.linalg.norm(radial), atol=1e-5)  # radially out
        # the rim point of the protocol's step for this period, in the roll's frame
        k = expected_step[j]
        local = pose[:3, :3].T @ radial
        np.testing.assert_allclose(local, ef.local_points[k], atol=3e-4)
        for rows in sub[1:]:                          # the same force for the whole period
            np.testing.assert_allclose(rows[0][1], f, atol=1e-6)


def test_paired_seeding_gives_identical_force_sequences(tape):
    # Another "method": another tool, another timing (20 ms steps) — the same seed and episode.
    other = DisturbedEpisodes("TapePulling", "cloth_hanger", pull("TapePulling", 20, 0.02, dx=-0.08), scene_seed=1, seed=11)
    try:
        a, b = tape.run(2, reading=HELD), other.run(2, reading=HELD)
        c = other.run(3, reading=HELD)
    finally:
        other.close()

    def per_step_local(r):
        """The rim point's direction in the roll's frame for each plan step (first period of the step)."""
        out = {}
        for j, k in enumerate(r.plan_step):
            if k not in out:
                rot = r.object_poses[j][:3, :3]
                out[int(k)] = np.round(rot.T @ r.forces[j] / np.linalg.norm(r.forces[j]), 4)
        return np.array([out[k] for k in sorted(out)])

    sa, sb = per_step_local(a), per_step_local(b)
    assert len(sa) == len(sb) == 20
    np.testing.assert_allclose(sa, sb, atol=1e-3)
    assert not np.allclose(per_step_local(c), sb, atol=1e-3)   # another episode, another sequence


def test_fish_force_acts_through_the_centre_of_mass_with_compensation():
    de = DisturbedEpisodes("FishScooping", "shovel", pull("FishScooping", 8, 0.02, dx=0.0), scene_seed=0, seed=4)
    try:
        spy = ForceSpy(de.env)
        r = de.run(1, reading=HELD)
        body = de.obj_body
        weight = body.mass * G
        ef = de.forces(1)
        frac = r.compensation[2] / weight
        assert 0.5 <= frac <= 0.75 and r.compensation[:2].tolist() == [0.0, 0.0]
        per = de.env._sim_steps_per_control
        for j in range(len(r.times) - 1):
            rows = spy.substeps[j * per]
            assert sorted(x[0] for x in rows) == list(range(len(body.links)))   # every link pushed
            total = sum(x[1] for x in rows)
            k = r.plan_step[j]
            np.testing.assert_allclose(total[:2], weight * ef.directions[k][:2], atol=1e-5)   # planar, m g
            np.testing.assert_allclose(total[2], frac * weight, atol=1e-5)                     # compensation
            # through the centre of mass: no moment about it
            poses = np.stack([x[3] for x in sorted(rows, key=lambda x: x[0])])
            com = body.com(poses[None])[0]
            moment = sum(np.cross(x[2] - com, x[1]) for x in rows)
            assert np.linalg.norm(moment) < 1e-6
        np.testing.assert_array_equal(de.run(None).deviation, 0.0)
    finally:
        de.close()


def test_plan_step_schedule_edges():
    plan = np.arange(4) * 0.03          # 3 steps of 30 ms
    ctrl = np.arange(10) * 0.01         # 0 … 90 ms
    np.testing.assert_array_equal(plan_step_schedule(plan, ctrl), [0, 0, 0, 1, 1, 1, 2, 2, 2])


def test_physics_step_pulse_pushes_once_per_plan_step_for_one_substep():
    """``pulse: physics_step``: each plan step's force acts in exactly one physics substep (the first of
    the step), so the episode's planar impulse is m g · (1 / sim_freq) per plan step, hand-computed;
    the gravity compensation still acts in every substep."""
    de = DisturbedEpisodes("FishScooping", "shovel", pull("FishScooping", 8, 0.02, dx=0.0), scene_seed=0, seed=4)
    try:
        de.protocol.pulse = "physics_step"
        spy = ForceSpy(de.env)
        r = de.run(1)
        weight = de.obj_body.mass * G
        totals = np.array([sum((x[1] for x in rows), np.zeros(3)) for rows in spy.substeps])
        planar = np.linalg.norm(totals[:, :2], axis=1)
        pushed = np.flatnonzero(planar > 1e-9)
        steps = len(set(int(k) for k in r.plan_step[:-1]))
        assert len(pushed) == steps
        np.testing.assert_allclose(planar[pushed], weight, rtol=1e-6)
        frac = r.compensation[2] / weight
        np.testing.assert_allclose(totals[:len(r.times) - 1, 2], frac * weight, atol=1e-5)
    finally:
        de.close()
