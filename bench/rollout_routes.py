"""The routes to faster rollouts that issue 27 names, measured on a real VP-STO population (the first
of a plan: keyframe, trajectory setup, one ask), CPU time of this process (the machine is shared).

1. Many candidates in one PhysX scene: K copies of object and tool built into the rollout scene, at the
   same place, kept apart by collision groups (each copy collides with the fixtures and itself only),
   all stepped by one ``px.step``; CPU per candidate against the lone scene, and how far each copy's
   object ends from the lone scene's rollout of the same candidate.
2. The lone scene's own history: the same candidates played again in the same scene, and in reverse
   order (PhysX keeps contact caches across ``set_state_dict``) — the noise floor any other route is
   judged against.
3. Early termination: the share of substeps, and of CPU, that come after the object has escaped for
   good (the task's escape region around the tool, ``EscapeProblem.escaped``), known in hindsight —
   the most that stopping escaped candidates could save.

    python bench/rollout_routes.py [--task FishScooping] [--candidates 8] [--copies 1,4,8]
"""
from __future__ import annotations

import argparse
import os
import platform
import resource

import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="FishScooping")
    ap.add_argument("--method", default="mee")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--candidates", type=int, default=8)
    ap.add_argument("--copies", default="1,4,8")
    args = ap.parse_args()
    from maniskill_tooluse.planning.planner import Planner
    from maniskill_tooluse.planning.rollout import play
    from maniskill_tooluse.planning.trajectory import TrajectoryOptimizer
    from maniskill_tooluse.tasks.direct import make_direct_env

    p = Planner(args.task, args.method, seed=args.seed)
    env = p.scene(p.tools[0])
    key = p.keyframe(env)
    if key.tool != p.tools[0]:
        env.reset(seed=p.seed, options={"tool": key.tool})
    setup, start = p.trajectory_setup(env, key)
    traj = TrajectoryOptimizer(setup, None, start, p.space).vp.ask()
    idx = np.linspace(0, len(traj.q) - 1, args.candidates).round().astype(int)
    values = np.clip(traj.q[idx, 1:], setup.low, setup.high)
    dt = traj.T[idx] / setup.steps
    freq = p.tc.rollout_sim_freq
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.1f}; {args.task}/{key.tool}, {len(idx)} candidates of the first VP-STO population "
          f"at {freq:.0f} Hz; CPU time of this process")

    lone = make_direct_env(args.task, key.tool, args.seed, freq, robot=False)
    c = _cpu()
    want = play(lone, start, values, dt).obj_roots
    t_lone = _cpu() - c
    again = play(lone, start, values, dt).obj_roots
    rev = play(lone, start, values[::-1], dt[::-1]).obj_roots[::-1]
    moved = np.linalg.norm(want[:, -1, :3, 3] - want[:, 0, :3, 3], axis=1)
    print(f"lone scene: {1e3 * t_lone / len(idx):.0f} ms CPU per candidate; objects moved {np.median(moved):.3f} m (median)")
    print(f"history of the lone scene: the same candidates again, max |Δp| {_dev(again, want)}; in reverse order "
          f"{_dev(rev, want)} (m, per candidate)")

    for k in (int(x) for x in args.copies.split(",")):
        k = min(k, len(idx))
        env_k, copies = build_copies(args.task, key.tool, args.seed, freq, k)
        got, t = [], 0.0
        for b in range(0, len(idx), k):
            sl = slice(b, min(b + k, len(idx)))
            c = _cpu()
            got.append(play_copies(env_k, copies, start, values[sl], dt[sl]))
            t += _cpu() - c
        got = np.concatenate(got)
        print(f"{k} copies in one scene: {1e3 * t / len(idx):.0f} ms CPU per candidate (lone/copies "
              f"{t_lone / t:.2f}×); max |Δp| against the lone scene {_dev(got, want)} (m, per candidate)")
        env_k.close()

    from maniskill_tooluse.geometry.registry import load_object, load_tool
    from maniskill_tooluse.robustness.problem import EscapeProblem
    import time

    prob = EscapeProblem(p.spec, load_object(p.spec.object), load_tool(key.tool))
    tot = [0, 0.0]
    after = [0, 0.0]
    for v, d in zip(values, dt):
        lone.set_state_dict(start)
        n = np.maximum(np.diff(np.concatenate([[0], np.round(np.arange(1, len(v) + 1) * d * freq)])), 1).astype(int)
        lone.set_driven_path(v, n)
        ts, esc = [], []
        for t in range(len(v)):
            c = time.thread_time()
            lone.step_physics(int(n[t]))
            ts.append(time.thread_time() - c)
            root, j = lone.object_state()
            prob.set_tool(v[t])
            esc.append(bool(prob.escaped(prob.space.from_pose(root, j if prob.space.dof else None)[None])[0]))
        held = np.flatnonzero(~np.array(esc))
        first = 0 if len(held) == 0 else held[-1] + 1
        tot[0] += n.sum()
        tot[1] += sum(ts)
        after[0] += n[first:].sum()
        after[1] += sum(ts[first:])
    print(f"early termination (hindsight, the object escaped for good): {after[0] / tot[0]:.0%} of the substeps, "
          f"{after[1] / tot[1]:.0%} of the CPU (a lone object on the table sleeps and costs little)")


FIX_BIT = 1 << 31


def build_copies(task, tool, seed, freq, k):
    """A robot-less rollout scene with k copies of object and tool at the same place; collision groups:
    copy c has type bit c and affinity bits c and FIX_BIT, the fixtures type FIX_BIT and every copy bit."""
    from maniskill_tooluse.geometry.transforms import make_pose
    from maniskill_tooluse.tasks import sim_build
    from maniskill_tooluse.tasks.direct import make_direct_env

    env = make_direct_env(task, tool, seed, freq, robot=False)
    copies = [(env.obj, env.tool)]
    for c in range(1, k):
        tb = sim_build.build_actor(env.scene, env.tool_body, f"tool_c{c}", "kinematic", env.task_spec.tool_space.nominal,
                                   sim_build.material(*sim_build.TOOL_FRICTION))
        ob = sim_build.build_body(env.scene, env.object_body, f"object_c{c}", "dynamic", make_pose((0, 3.0 * c, 2.0)),
                                  sim_build.material(*sim_build.OBJECT_FRICTION))
        for link in ob.links:
            link.set_angular_damping(env.object_angular_damping)
        copies.append((ob, tb))
    for f in list(env.fixtures.values()) + [env.floor]:
        for s in f._bodies[0].get_collision_shapes():
            g = s.get_collision_groups()
            s.set_collision_groups([FIX_BIT, FIX_BIT - 1, g[2], g[3]])
    for c, (ob, tb) in enumerate(copies):
        for comp in ob.links + tb.links:
            sim_build.set_collision_types(comp, 1 << c, (1 << c) | FIX_BIT)
    return env, copies


def play_copies(env, copies, start, values, dt):
    """Candidates values (K, S, k) played at once, copy c playing candidate c; object root poses (K, S+1, 4, 4)."""
    k, s, _ = values.shape
    state = {"actors": dict(start.get("actors", {})), "articulations": dict(start.get("articulations", {}))}
    for c in range(1, k):
        state["actors"][f"tool_c{c}"] = start["actors"]["tool"]
        if "object" in state["articulations"]:
            state["articulations"][f"object_c{c}"] = start["articulations"]["object"]
        else:
            state["actors"][f"object_c{c}"] = start["actors"]["object"]
    env.set_state_dict(state)
    plans = []
    for c, (ob, tb) in enumerate(copies[:k]):
        n = np.maximum(np.diff(np.concatenate([[0], np.round(np.arange(1, s + 1) * dt[c] * env.sim_freq)])), 1).astype(int)
        env._driven, env._driven_target = tb, tb.root_pose()
        env.set_driven_path(values[c], n)
        plans.append((list(env._plan), np.cumsum(n)))
        env._plan.clear()
    env._driven, env._driven_target = copies[0][1], None
    roots = np.empty((k, s + 1, 4, 4))
    for c, (ob, _) in enumerate(copies[:k]):
        roots[c, 0] = ob.root_pose()
    nxt = [0] * k
    for i in range(max(len(pl) for pl, _ in plans)):
        for c, (_, tb) in enumerate(copies[:k]):
            if i < len(plans[c][0]):
                tb.root.set_kinematic_target(plans[c][0][i])
        env.scene.px.step()
        for c, (ob, _) in enumerate(copies[:k]):
            while nxt[c] < s and plans[c][1][nxt[c]] == i + 1:
                roots[c, nxt[c] + 1] = ob.root_pose()
                nxt[c] += 1
    return roots


def _dev(a, b) -> str:
    return np.array2string(np.abs(a[:, :, :3, 3] - b[:, :, :3, 3]).max(axis=(1, 2)), precision=4)


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


if __name__ == "__main__":
    main()
