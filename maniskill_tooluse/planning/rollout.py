"""Batched open-loop rollouts: the contact dynamics f of Eq. (4), simulated.

A population of driven-body trajectories (the tool's configuration per step, in direct control) is
played from one start state in direct-mode environments; the object's state is recorded after every
step. Scenes are built once per process and reset by restoring the state dict, and the population is
split over worker processes (each with its own environment, built from the same task, tool and seed).
"""
from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from mani_skill.envs.sapien_env import BaseEnv

from ..tasks.direct import make_direct_env


@dataclass
class RolloutResult:
    obj_roots: np.ndarray      # (P, S+1, 4, 4) object root poses, world frame
    obj_joints: np.ndarray     # (P, S+1, dof) joint angles (radians)
    driven: np.ndarray         # (P, S+1, k) driven-body configurations actually commanded


def play(env, start: dict, values: np.ndarray, dt: np.ndarray, extra: np.ndarray | None = None) -> RolloutResult:
    """Play trajectories (P, S, k) with step durations dt (P,) seconds from the state dict ``start``."""
    p, s, _ = values.shape
    dof = env.object_body.dof
    roots = np.empty((p, s + 1, 4, 4))
    joints = np.empty((p, s + 1, dof))
    driven = np.empty((p, s + 1, values.shape[2]))
    sim_freq = env.sim_freq
    direct = extra is None and _bare_substeps(env)
    for i in range(p):
        env.set_state_dict(start)
        roots[i, 0], j0 = env.object_state()
        joints[i, 0] = j0 if dof else 0.0
        driven[i, 0] = env._direct_values(env._driven_target if env._driven_target is not None else env._driven.root_pose())
        ends = np.round(np.arange(1, s + 1) * float(dt[i]) * sim_freq).astype(np.int64)
        n = np.maximum(np.diff(np.concatenate([[0], ends])), 1)
        env.set_driven_path(values[i], n)
        if direct:
            _play_direct(env, n, roots[i], joints[i], dof)
        else:
            for t in range(s):
                if extra is not None:
                    env._apply_direct_extra(extra[i, t])
                env.step_physics(int(n[t]))
                roots[i, t + 1], jt = env.object_state()
                joints[i, t + 1] = jt if dof else 0.0
        driven[i, 1:] = values[i]
    return RolloutResult(roots, joints, driven)


def _bare_substeps(env) -> bool:
    """Whether a substep of ``env.step_physics`` does nothing but move the driven body along its queued
    path (no robot controller, no forces, no task hook, ManiSkill's after-step hook unchanged): then
    :func:`_play_direct` makes the same PhysX calls in the same order with less Python around them."""
    from ..tasks.base import ToolUseEnv

    cls = type(env)
    return (env.tool_control == "direct" and not env._forces and env._driven is not None
            and cls._before_simulation_step is ToolUseEnv._before_simulation_step
            and cls._task_before_substep is ToolUseEnv._task_before_substep
            and cls._after_simulation_step is BaseEnv._after_simulation_step
            and cls.step_physics is ToolUseEnv.step_physics)


def _play_direct(env, n: np.ndarray, roots: np.ndarray, joints: np.ndarray, dof: int) -> None:
    """The queued path (``env.set_driven_path``) played substep by substep: the kinematic target of each
    substep, then one PhysX step, exactly as :meth:`ToolUseEnv.step_physics` does for a bare substep;
    the object's state is read after every plan step into ``roots[1:]`` / ``joints[1:]``."""
    plan = env._plan
    target = env._driven.root.set_kinematic_target
    step = env.scene.px.step
    pop = plan.popleft
    obj = env.obj
    for t, k in enumerate(n.tolist()):
        for _ in range(k):
            target(pop())
            step()
        roots[t + 1] = obj.root_pose()
        joints[t + 1] = obj.joint_positions() if dof else 0.0


_ENV = None


def _init(task, tool, seed, sim_freq):
    global _ENV
    import numba

    from ..workers import exit_with_parent

    exit_with_parent()
    numba.set_num_threads(1)
    _ENV = make_direct_env(task, tool, seed, sim_freq, robot=False)


def _play(start, values, dt, extra):
    return play(_ENV, start, values, dt, extra)


class Rollouts:
    """Rollouts for one task and tool; ``workers`` > 1 spreads a population over processes."""

    def __init__(self, task: str, tool: str, seed: int = 0, workers: int = 1, env=None, sim_freq: float | None = None):
        self.task, self.tool, self.seed, self.workers = task, tool, seed, max(1, int(workers))
        self.env = env if env is not None else make_direct_env(task, tool, seed, sim_freq, robot=False)
        # One single-process pool per worker, chunk i always to worker i: a worker's scene keeps PhysX
        # contact caches from its previous rollouts, so a free-for-all pool (chunks to whichever process
        # is idle) would make plans depend on scheduling; pinned, a plan is the same in every run.
        self.pools = []
        if self.workers > 1:
            ctx = mp.get_context("spawn")
            self.pools = [ProcessPoolExecutor(1, mp_context=ctx, initializer=_init, initargs=(task, tool, seed, sim_freq))
                          for _ in range(self.workers)]

    def run(self, start: dict, values: np.ndarray, dt: np.ndarray, extra: np.ndarray | None = None) -> RolloutResult:
        values = np.asarray(values, float)
        dt = np.broadcast_to(np.asarray(dt, float), (len(values),))
        if not self.pools or len(values) < 2 * self.workers:
            return play(self.env, start, values, dt, extra)
        chunks = np.array_split(np.arange(len(values)), self.workers)
        futs = [pool.submit(_play, start, values[c], dt[c], None if extra is None else extra[c])
                for pool, c in zip(self.pools, chunks)]
        parts = [f.result() for f in futs]
        return RolloutResult(*(np.concatenate([getattr(r, f) for r in parts]) for f in ("obj_roots", "obj_joints", "driven")))

    def close(self):
        for pool in self.pools:
            pool.shutdown(cancel_futures=True)
        self.pools = []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
