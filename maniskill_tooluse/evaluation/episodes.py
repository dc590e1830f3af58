"""Disturbed open-loop episodes of one plan (paper §VII, "Robustness-Aware Tool-Use Manipulation Planning").

What an episode is
------------------
The plan's :class:`~maniskill_tooluse.motion.TimedTrajectory` (tool-frame poses, world
frame) is executed open loop in the simulator with **direct control of the tool** (the kinematic tool
follows the plan's poses; the robot arm is parked and does not take part), by
:class:`~maniskill_tooluse.execution.sim.SimExecutor` ``(control="direct")``. The executor runs at the
task's control rate (100 Hz, physics 500 Hz) and so resamples the plan's S = 100 steps (their durations
are the plan's duration / 100, e.g. 20.7 ms) to 10 ms control periods.

Disturbances follow :class:`~.disturbance.DisturbanceProtocol` (the task's ``disturbance`` section;
``docs/protocol.md``), one push per **plan step**: ``protocol.episode(seed, episode, S)``. Control period
j belongs to the plan step k it starts in, ``t_j ∈ [t_k, t_{k+1})`` (:func:`plan_step_schedule`). How
long the push of step k lasts is the reading's duration (:func:`push_schedule`):

* ``control_period`` (the primary reading) and a time τ: the push starts with the step's first control
  period and lasts n whole physics substeps (``disturbance.push_substeps``: one control period is
  5 substeps at 500 / 100 Hz; a time is rounded half up to whole substeps); a push longer than a
  control period goes on in the next periods and ends at the latest where the next step's push begins;
* ``plan_step``: every control period that starts inside the step (the step's duration rounded to
  whole 10 ms periods; every period carries exactly one push);
* ``physics_step``: one physics substep at the start of the step's first control period.

PhysX clears forces after each substep: the env re-applies a push before every substep it lasts. The
push is re-expressed in the world at the start of each control period from the object's state then
(``EpisodeForces.world``: a rim point and its outward radial direction turn with the roll). Where it
acts:

* a point force (TapePulling's rim points) acts on the object's root link at that point;
* a force "at the centre of mass" (FishScooping's planar force and its gravity compensation, a constant
  upward force of a per-episode fraction of the weight for the whole episode) is split over the links in
  proportion to their masses, each part at its link's centre of mass: the resultant is the protocol's
  force through the whole body's centre of mass, with no moment about it (on a chain of links a force on
  one link at a point off that link would bend the chain instead).

Metric
------
The object's position p(t): the root link's origin for a rigid object (the tape roll's centre), the
centre of mass for an articulated one (the fish). The deviation of an episode is ``‖p(t) − p_ref(t)‖``
(metres) against the *undisturbed* execution of the same plan from the same start state, at every
control sample: ``end_deviation`` at the plan's last sample (primary), ``mean_deviation`` the mean
over all control samples (a time average, secondary).

Determinism: every execution (the reference included) starts in a freshly rebuilt PhysX scene
(``reset(seed=scene_seed)``) restored to the plan's start state with ``set_state_dict``. Restoring the
state in the *same* scene is not enough: PhysX keeps contact caches, and two undisturbed runs then
differ by up to ~9 mm (fish) / 0.07 mm (roll); after a rebuild they agree bit for bit (deviation 0.0).
The object is kept awake in every run (see ``SimExecutor.keep_object_awake``), so that a run with zero forces is
bit-identical to the reference too.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..geometry.registry import load_object, load_tool
from ..tasks.spec import load_task
from .disturbance import DisturbanceProtocol, EpisodeForces, Reading, push_substeps


@dataclass
class EpisodeResult:
    """One execution. Arrays per control sample j (N of them): ``times`` (N,) s, ``positions`` (N, 3) m
    world frame (the tracked point, see the module docstring), ``deviation`` (N,) m against the
    reference. Per control period j < N−1: ``plan_step`` (N−1,) the plan step whose force acted,
    ``forces`` (N−1, 3) N the disturbance force (world; the compensation excluded), ``points`` (N−1, 3)
    m where it acted (world, at the period's start). ``compensation`` (3,) N constant for the episode.
    ``episode`` is None for an undisturbed run."""

    episode: int | None
    times: np.ndarray
    positions: np.ndarray
    deviation: np.ndarray
    plan_step: np.ndarray
    forces: np.ndarray
    points: np.ndarray
    compensation: np.ndarray
    object_poses: np.ndarray | None = None   # (N, 4, 4) root link poses, world frame
    escaped: bool = False             # the object ended in the task's escape region of the tool
    final_com: np.ndarray | None = None
    stopped: bool = False
    reason: str = ""
    wall_seconds: float = 0.0
    info: dict = field(default_factory=dict)

    @property
    def end_deviation(self) -> float:
        """Deviation (m) at the plan's last sample."""
        return float(self.deviation[-1])

    @property
    def mean_deviation(self) -> float:
        """Mean deviation (m) over the control samples."""
        return float(self.deviation.mean())


def plan_step_schedule(plan_times: np.ndarray, control_times: np.ndarray) -> np.ndarray:
    """For each control period starting at ``control_times[j]`` (all but the last sample), the index of
    the plan step [t_k, t_{k+1}) it starts in (0 … S−1)."""
    plan_times = np.asarray(plan_times, float)
    starts = np.asarray(control_times, float)[:-1]
    k = np.searchsorted(plan_times, starts + 1e-9, side="right") - 1
    return np.clip(k, 0, len(plan_times) - 2)


def push_schedule(schedule: np.ndarray, duration, per_period: int) -> tuple[np.ndarray, np.ndarray, dict]:
    """Which push acts in each control period and for how many of its ``per_period`` substeps.

    ``schedule`` (N−1,): the plan step of each control period (:func:`plan_step_schedule`);
    ``duration``: ``plan_step`` or the push's length in substeps (int, :func:`~.disturbance.push_substeps`).
    Returns (step (N−1,) the plan step whose push acts, −1 none; substeps (N−1,) 0 … per_period, from the
    period's start; counts {pushes: plan steps that got a push, truncated: pushes cut short by the next
    step's push or the end of the plan})."""
    schedule = np.asarray(schedule, int)
    n = len(schedule)
    if duration == "plan_step":
        return schedule.copy(), np.full(n, int(per_period)), {"pushes": int(len(np.unique(schedule))), "truncated": 0}
    total = int(duration)
    step = np.full(n, -1)
    sub = np.zeros(n, int)
    first = np.flatnonzero(np.r_[True, schedule[1:] != schedule[:-1]]) if n else np.zeros(0, int)
    starts = set(first.tolist())
    truncated = 0
    for j0 in first:
        left, j = total, int(j0)
        while left > 0 and j < n and (j == j0 or j not in starts):
            step[j], sub[j] = schedule[j0], min(per_period, left)
            left -= sub[j]
            j += 1
        truncated += int(left > 0)
    return step, sub, {"pushes": int(len(first)), "truncated": truncated}


class DisturbedEpisodes:
    """Disturbed executions of one timed trajectory (see the module docstring).

    ``task``: task name; ``tool``: the plan's tool; ``timed``: the plan's TimedTrajectory (``"tool"``
    frame); ``start_state``: the simulator state dict the plan starts from (``Plan.start_state``; when
    None: the scene of ``scene_seed`` with the tool teleported to the trajectory's first pose);
    ``scene_seed``: the reset seed of the plan's scene (``Plan.seed``); ``seed``: the disturbance seed —
    episode e draws its forces from ``default_rng([seed, e])`` whatever the plan, so two methods
    evaluated with the same seed face the same force sequences (paired comparison).
    """

    def __init__(self, task: str, tool: str, timed, *, start_state: dict | None = None, scene_seed: int = 0,
                 seed: int = 0):
        from ..execution.sim import SimExecutor
        from ..robustness.problem import EscapeProblem

        self.spec = load_task(task)
        self.tool = self.spec.check_tool(tool)
        self.timed = timed
        self.steps = len(timed.times) - 1
        if self.steps < 1:
            raise ValueError("a disturbed episode needs a trajectory of at least 2 samples (1 step)")
        self.scene_seed, self.seed = int(scene_seed), int(seed)
        self.obj_body = load_object(self.spec.object)
        self.tool_body = load_tool(self.tool)
        self.protocol = DisturbanceProtocol.for_task(self.spec, self.obj_body)
        self.tracked = "root" if self.obj_body.dof == 0 else "com"
        self._mass_share = self.obj_body.link_masses / self.obj_body.link_masses.sum()
        self.problem = EscapeProblem(self.spec, self.obj_body, self.tool_body)
        self.ex = SimExecutor(self.spec.name, self.tool, seed=self.scene_seed, control="direct")
        self.ex.connect()
        self.env = self.ex.env
        self.dt = self.ex.dt
        if start_state is None:
            start_state = self._start_from_scene()
        self.start_state = start_state
        self._reference: EpisodeResult | None = None

    @classmethod
    def from_plan(cls, plan, seed: int = 0) -> "DisturbedEpisodes":
        """Episodes of a :class:`~maniskill_tooluse.planning.planner.Plan` (its tool, trajectory, start
        state and scene seed)."""
        return cls(plan.task, plan.tool, plan.timed, start_state=plan.start_state, scene_seed=plan.seed, seed=seed)

    def _start_from_scene(self) -> dict:
        env = self.env
        self.ex.reset(seed=self.scene_seed)
        root, joints = env.object_state()
        env.set_tool_pose(self.timed.poses[0])
        env.set_object_state(root, joints if self.obj_body.dof else None)
        return env.get_state_dict()

    def close(self) -> None:
        self.ex.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------------------------------ #
    def protocol_at(self, reading: Reading | None) -> DisturbanceProtocol:
        """The task's protocol at ``reading`` (None: as configured)."""
        return self.protocol if reading is None else self.protocol.at(reading)

    def forces(self, episode: int, reading: Reading | None = None) -> EpisodeForces:
        """The protocol's push sequence (one per plan step) of ``episode`` at ``reading``."""
        return self.protocol_at(reading).episode(self.seed, episode, self.steps)

    def tracked_positions(self, roots: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """(N, 3) tracked point (root origin or centre of mass, world, m) of object states."""
        if self.tracked == "root":
            return np.asarray(roots)[:, :3, 3].copy()
        lp = self.obj_body.fk(roots, joints)
        return self.obj_body.com(lp)

    def reference(self) -> EpisodeResult:
        """The undisturbed execution (computed once)."""
        if self._reference is None:
            ref = self.run(None)
            if ref.stopped:
                raise RuntimeError(f"{self.spec.name}: the undisturbed execution of the plan stopped: {ref.reason}")
            self._reference = ref
        return self._reference

    def run(self, episode: int | None, *, reading: Reading | None = None, force_scale: float = 1.0, recorder=None,
            label: str = "") -> EpisodeResult:
        """Execute once: undisturbed (``episode=None``) or with episode ``episode``'s pushes at ``reading``
        (None: the task's configured one), every force (the compensation included) times ``force_scale``.
        ``recorder``: a :class:`~maniskill_tooluse.recording.recorder.Recorder` to log the episode into
        (object and tool poses, disturbance arrows and norms, deviation, events)."""
        ex, env, body = self.ex, self.env, self.obj_body
        # the reference first (it is itself the first undisturbed run; later ones are compared with it)
        ref = self.reference() if (episode is not None or self._reference is not None) else None
        t0 = time.perf_counter()
        traj = ex.check_trajectory(self.timed)  # the control-rate samples the executor will follow
        n = len(traj.times)
        schedule = plan_step_schedule(self.timed.times, traj.times)
        protocol = self.protocol_at(reading)
        ef = None if episode is None else protocol.episode(self.seed, episode, self.steps)
        scale = float(force_scale)
        forces = np.zeros((n - 1, 3))
        points = np.zeros((n - 1, 3))
        comp = np.zeros(3) if ef is None else scale * ef.compensation
        # which push acts in each control period, for how many substeps (see the module docstring)
        per = int(env._sim_steps_per_control)
        sub_len = protocol.duration if protocol.duration == "plan_step" else \
            push_substeps(protocol.duration, env.sim_freq, env.control_freq)
        push_step, push_sub, counts = push_schedule(schedule, sub_len, per)
        rec = recorder

        def on_step(k, state):
            if rec is not None and k == 0:
                rec.scene(body, self.tool_body, state["tool_pose"], env.fixture_bodies())
                rec.trajectory("plan/tool", self.timed.poses[:, :3, 3])
                rec.event("execution_started", control="direct", episode=episode, label=label)
            root, joints = state["object_pose"], np.asarray(state["object_joints"])
            lp = body.fk(root, joints[None] if body.dof else None)[0]
            com = body.com(lp[None])[0]
            if rec is not None:
                rec.poses("object", body, lp, k, sim_time=float(traj.times[k]))
                rec.poses("tool", self.tool_body, state["tool_pose"][None], k)
                if ref is not None:
                    p = com if self.tracked == "com" else root[:3, 3]
                    rec.scalar("evaluation/deviation", float(np.linalg.norm(p - ref.positions[k])), k)
            if ef is None or k >= n - 1:
                return None
            s, m = int(push_step[k]), int(push_sub[k])
            if m:
                f, at = ef.world(s, root, com)
                f = scale * np.asarray(f, float)
            else:
                f, at = np.zeros(3), (com if ef.local_points is None else root[:3, 3])
            forces[k], points[k] = f, at
            if ef.local_points is not None:
                # a point force on the root link (the roll's rim)
                if m and np.any(f):
                    env.apply_object_force(f, at, m / env.sim_freq, link=0)
                if np.any(comp):
                    self._apply_at_com(lp, comp)
            elif m == per:
                # a push for the whole period: one force with the compensation (as the earlier readings did)
                self._apply_at_com(lp, f + comp)
            else:
                if m and np.any(f):
                    self._apply_at_com(lp, f, m / env.sim_freq)
                if np.any(comp):
                    self._apply_at_com(lp, comp)
            if rec is not None:
                rec.force("disturbance", at, f, k)
                rec.scalar("disturbance/force_norm", float(np.linalg.norm(f)), k)
                rec.scalar("disturbance/plan_step", float(s), k)
                rec.scalar("disturbance/substeps", float(m), k)
                if np.any(comp):
                    rec.force("compensation", com, comp, k)
            return None

        # a fresh PhysX scene restored to the plan's start, the object kept awake (see the module docstring)
        result = ex.run_plan(self.timed, start_state=self.start_state, keep_awake=True, on_step=on_step)
        env.clear_object_forces()
        positions = self.tracked_positions(result.object_poses, result.object_joints)
        if ref is None:
            deviation = np.zeros(len(positions))
        else:
            m = min(len(positions), len(ref.positions))
            deviation = np.linalg.norm(positions[:m] - ref.positions[:m], axis=1)
        from ..robustness.cspace import states_from_poses

        self.problem.set_tool(env.tool_config())
        st = states_from_poses(self.problem.space, result.object_poses[-1:], np.asarray(result.object_joints)[-1:])
        escaped = bool(self.problem.escaped(st)[0])
        lp = body.fk(result.object_poses[-1], np.asarray(result.object_joints)[-1][None] if body.dof else None)
        out = EpisodeResult(episode, np.asarray(result.times), positions, deviation, schedule, forces, points, comp,
                            object_poses=np.asarray(result.object_poses), escaped=escaped, final_com=body.com(lp)[0],
                            stopped=result.stopped, reason=result.reason, wall_seconds=time.perf_counter() - t0,
                            info={"evaluation": result.info.get("evaluation", {}), "samples": n,
                                  "reading": protocol.reading.to_json(), **({} if ef is None else counts)})
        if rec is not None:
            if escaped:
                rec.event("object_escaped", "ended outside the tool's escape region", step=n - 1)
            succ = bool(out.info["evaluation"].get("success", False))
            rec.event("success", str(succ), value=succ)
            rec.event("episode_finished", f"end deviation {out.end_deviation:.4f} m", episode=episode,
                      end_deviation_m=out.end_deviation, mean_deviation_m=out.mean_deviation, escaped=escaped,
                      stopped=result.stopped, reason=result.reason)
        return out

    def _apply_at_com(self, link_poses: np.ndarray, force: np.ndarray, duration: float | None = None) -> None:
        """A force through the body's centre of mass with no moment about it: shares ∝ link masses, each
        at its link's centre of mass (world frame), for ``duration`` (default one control period)."""
        coms = self.obj_body.world_coms(link_poses[None])[0]
        d = self.ex.dt if duration is None else duration
        for i, w in enumerate(self._mass_share):
            self.env.apply_object_force(w * force, coms[i], d, link=i)

    def run_many(self, episodes, *, reading: Reading | None = None, progress: bool = False, desc: str = "episodes",
                 recorder_for=None) -> list:
        """Episodes 0 … ``episodes``−1 (or the indices in ``episodes``) at ``reading``; ``recorder_for(e)``
        may return a Recorder (or None) per episode."""
        from tqdm import tqdm

        self.reference()
        idx = range(int(episodes)) if np.isscalar(episodes) else [int(e) for e in episodes]
        out = []
        for e in tqdm(idx, desc=desc, disable=not progress, leave=False):
            rec = recorder_for(e) if recorder_for is not None else None
            if rec is None:
                out.append(self.run(e, reading=reading))
            else:
                with rec:
                    rec.event("run_started", task=self.spec.name, stage="evaluation", tool=self.tool,
                              seed=self.seed, episode=e, escape_distance=self.spec.escape.beyond)
                    out.append(self.run(e, reading=reading, recorder=rec, label=f"episode {e}"))
        return out


def summarize(results: list) -> dict:
    """Mean ± std (population std, m) of end and mean deviations over the episodes whose simulation did
    not diverge (``diverged`` counts the others), with the fraction that lost the object."""
    return summarize_rows([{"end_m": r.end_deviation, "mean_m": r.mean_deviation, "escaped": r.escaped,
                            "stopped": r.stopped} for r in results])


def summarize_rows(rows: list) -> dict:
    """:func:`summarize` of episode rows ({end_m, mean_m, escaped, stopped}, as in results.json)."""
    end = np.array([r["end_m"] for r in rows], float)
    mean = np.array([r["mean_m"] for r in rows], float)
    ok = np.isfinite(end) & np.isfinite(mean)
    end, mean = end[ok], mean[ok]
    esc = np.array([bool(r["escaped"]) for r, good in zip(rows, ok) if good], bool)

    def stat(x, f):
        return float(f(x)) if len(x) else float("nan")
    return {
        "episodes": int(ok.sum()),
        "end_deviation_mean_m": stat(end, np.mean), "end_deviation_std_m": stat(end, np.std),
        "mean_deviation_mean_m": stat(mean, np.mean), "mean_deviation_std_m": stat(mean, np.std),
        "end_deviation_median_m": stat(end, np.median),
        "escaped_fraction": stat(esc, np.mean),
        "stopped": int(sum(bool(r["stopped"]) for r in rows)),
        "diverged": int((~ok).sum()),
    }
