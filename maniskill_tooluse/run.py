"""``tooluse-run``: the main job — select the tool, plan, execute, record.

    tooluse-run --task ScissorsHanging --backend sim [--method mee|pcc|norob] [--tools a,b,c] [--seed S]

Loads the shipped networks (``models/``), runs the planner (keyframe CMA-ES over the candidate tools,
then the trajectory through the keyframe), executes the plan with the chosen backend, prints a summary
(chosen tool and its metric value beside the other tools', success, the lowest robustness along the
execution, wall time per stage) and writes ``logs/<run-id>.rrd`` (read it back with ``tooluse-replay``).
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from .config import USER_ERRORS, user_error

BACKENDS = ("sim", "xarm")


def _parse_tools(text, spec):
    if text is None:
        return list(spec.tools)
    tools = [t.strip() for t in text.split(",") if t.strip()]
    if not tools:
        raise ValueError("--tools needs at least one tool name")
    return [spec.check_tool(t) for t in tools]


def _log_plan(rec, plan, spec):
    for i, v in enumerate(plan.keyframe.history):
        if np.isfinite(v):
            rec.scalar("optimizer/keyframe/best", float(v), i, timeline="iteration")
    if plan.trajectory is not None:
        for i, (b, m) in enumerate(zip(plan.trajectory.history, plan.trajectory.mean_history)):
            rec.scalar("optimizer/vpsto/best", float(b), i, timeline="iteration")
            rec.scalar("optimizer/vpsto/mean", float(m), i, timeline="iteration")
    key = plan.keyframe
    rec.event("tool_selected", plan.tool, tool=plan.tool, values={t: b.value for t, b in key.per_tool.items()},
              feasible={t: b.feasible for t, b in key.per_tool.items()},
              **({"unsettled": {t: b.unsettled_value for t, b in key.per_tool.items()},
                  "settled": {t: b.settled for t, b in key.per_tool.items()}}
                 if any(b.settled is not None for b in key.per_tool.values()) else {}))
    rec.event("keyframe", plan.tool, tool=plan.tool, s_tool=list(np.asarray(key.tool_values, float)),
              s_obj=list(np.asarray(key.obj_state, float)), robustness=key.value)
    rec.trajectory("plan/commanded", plan.timed.poses[:, :3, 3])
    rec.event("plan_ready", f"{len(plan.timed.times)} samples, {plan.timed.duration:.2f} s",
              n_waypoints=len(plan.timed.times), duration_s=plan.timed.duration, **{k: v for k, v in plan.info.items()
                                                                                     if isinstance(v, (int, float, str))})


def execute_in_sim(plan, spec, rec, *, control: str = "robot", seed: int = 0, metric_model=None):
    """Run ``plan`` in the simulator with the recorder attached; returns (result, per-step robustness)."""
    from .execution.sim import SimExecutor
    from .geometry.registry import load_object, load_tool
    from .robustness.problem import EscapeProblem
    from .robustness.cspace import states_from_poses

    obj_body, tool_body = load_object(spec.object), load_tool(plan.tool)
    problem = EscapeProblem(spec, obj_body, tool_body)
    space = problem.space
    ex = SimExecutor(spec.name, plan.tool, seed=seed, control=control, retime=True)
    ex.connect()
    env = ex.env
    try:
        traj = ex.prepare(plan.timed)
    except RuntimeError:
        ex.close()
        raise
    rec.body("object", obj_body)
    rec.body("tool", tool_body, env.tool_pose()[None])
    for name, body, pose in env.fixture_bodies():
        v, f = body.mesh(pose[None])
        rec.static_mesh(name, v, f)
    rec.event("execution_started", control=control)
    robustness, escaped_at = [], None
    suction_prev = None
    held = False   # the object has touched the tool inside its region (escapes count only after that)

    def on_step(k, state):
        nonlocal escaped_at, suction_prev, held
        lp = obj_body.fk(state["object_pose"], state["object_joints"][None] if obj_body.dof else None)[0]
        rec.poses("object", obj_body, lp, k, sim_time=k * ex.dt)
        rec.poses("tool", tool_body, state["tool_pose"][None], k)
        tv = env.tool_config() if spec.tool_space.names else np.zeros(0)
        st = states_from_poses(space, state["object_pose"][None], np.asarray(state["object_joints"])[None])
        problem.set_tool(tv)
        esc = bool(problem.escaped(st)[0])
        com = obj_body.com(lp[None])[0]
        rec.scalar("object/tool_distance", float(np.linalg.norm(com - problem.work_pose[:3, 3])), k)
        # Escapes count only while the tool holds the object: from its first contact with the tool inside
        # the tool's region (a fish on the table before the scoop is not held, however close the shovel
        # is), never while it is carried (suction on). The scalar latches at 1 from the escape on.
        carried = bool(state.get("suction"))
        if not held and not esc and not carried:
            held = env.object_touches(env.tool.root)[0]
        held = held and not carried
        # Robustness of the object while the tool holds it (not while carried, not before it got there).
        if metric_model is not None and held and escaped_at is None:
            q = float(metric_model(tv[None] if len(tv) else np.zeros((1, 0)), st).unified[0])
            robustness.append((k, q))
            rec.scalar("robustness/unified", q, k)
        if esc and held and escaped_at is None:
            escaped_at = k
            rec.event("object_escaped", step=k, reason="left the tool's escape region")
        rec.scalar("object/escaped", float(escaped_at is not None), k)
        if state.get("suction") is not None and state["suction"] != suction_prev:
            if suction_prev is not None:
                rec.event("suction_on" if state["suction"] else "suction_off", step=k)
            suction_prev = state["suction"]
        return None

    result = ex.execute(traj, on_step=on_step)
    rec.trajectory("executed/commanded_frame", np.asarray(result.achieved)[:, :3, 3])
    ex.close()
    return result, np.array(robustness).reshape(-1, 2), escaped_at


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="tooluse-run", description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--task", required=True)
    ap.add_argument("--backend", default="sim", choices=BACKENDS)
    ap.add_argument("--method", default="mee", help="mee (ours), pcc or norob")
    ap.add_argument("--tools", help="comma-separated subset of the task's tools (default: all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2, help="rollout processes (default 2)")
    ap.add_argument("--budget-scale", type=float, default=1.0, help="scale the planner's iterations/populations")
    ap.add_argument("--control", default="robot", choices=("robot", "direct"),
                    help="sim backend: drive the robot (default) or the tool directly")
    ap.add_argument("--replans", type=int, default=2,
                    help="plan again (next planner seed) when the robot cannot follow a plan (default 2)")
    ap.add_argument("--run-id")
    ap.add_argument("--logs-dir", default="logs")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    try:
        from .planning.insertion import PlanningError
    except ImportError:  # pragma: no cover
        PlanningError = RuntimeError
    try:
        from .planning.objective import METHODS
        from .tasks.spec import load_task

        spec = load_task(args.task)
        if args.method not in METHODS:
            raise ValueError(f"unknown method {args.method!r}; allowed: {', '.join(METHODS)}")
        tools = _parse_tools(args.tools, spec)
        if args.backend == "xarm":
            raise ValueError("the xArm7 backend is not available in this release (see hardware/README.md); "
                             "use --backend sim")
        if args.budget_scale <= 0:
            raise ValueError(f"--budget-scale must be positive, got {args.budget_scale}")
        if args.replans < 0:
            raise ValueError(f"--replans must be 0 or more, got {args.replans}")
        from .execution.sim import PlanCheck
        from .planning.planner import Planner
        from .recording.recorder import Recorder

        t0 = time.perf_counter()
        planner = Planner(spec.name, args.method, tools=tools, seed=args.seed, workers=args.workers,
                          progress=not args.no_progress, budget_scale=args.budget_scale,
                          check=PlanCheck(spec.name, args.seed, args.control))
        models = planner.models()   # fails early (before planning) if a model file is missing
        with Recorder(run_id=args.run_id, logs_dir=args.logs_dir) as rec:
            rec.event("run_started", task=spec.name, stage="plan", method=args.method, seed=args.seed,
                      tools=tools, backend=args.backend, escape_distance=spec.escape.beyond)
            for attempt in range(args.replans + 1):
                # A plan the robot cannot follow (refused before moving: out of reach, a joint limit on
                # the way) is planned again with the next planner seed; the scene stays the same.
                planner.opt_seed = args.seed * 1000 + attempt if attempt else None
                with rec.stage("plan"):
                    plan = planner.plan()
                planner.check.close()       # its scene is not needed during execution
                _log_plan(rec, plan, spec)
                with rec.stage("execute"):
                    result, q, escaped_at = execute_in_sim(plan, spec, rec, control=args.control, seed=args.seed,
                                                           metric_model=None if models is None else models[plan.tool])
                refused = result.stopped and result.steps <= 1
                if not refused or attempt == args.replans:
                    break
                rec.event("replan", result.reason, attempt=attempt + 1, reason=result.reason)
                print(f"replanning: the robot cannot follow the plan ({result.reason})", file=sys.stderr)
            success = bool(result.success) if result.success is not None else False
            rec.event("success", str(success), value=success, stopped=result.stopped, reason=result.reason)
            path = rec.path
        wall = time.perf_counter() - t0
        print(f"task        {spec.name}  (method {args.method}, seed {args.seed}, backend {args.backend})")
        print("tools       " + ", ".join(f"{t}: {b.value:.4g}{'' if b.feasible else ' (infeasible)'}"
                                          for t, b in plan.keyframe.per_tool.items()))
        print(f"chosen      {plan.tool}  (keyframe robustness {plan.keyframe.value:.4g})")
        print(f"plan        {len(plan.timed.times)} samples, {plan.timed.duration:.2f} s")
        print(f"success     {success}" + (f"  (stopped: {result.reason})" if result.stopped else ""))
        if len(q):
            i = int(np.argmin(q[:, 1]))
            print(f"robustness  min {q[i, 1]:.4g} at step {int(q[i, 0])}, mean {q[:, 1].mean():.4g} "
                  f"(while the tool holds the object)")
        if escaped_at is not None:
            print(f"escaped     at step {escaped_at}")
        print("wall time   " + ", ".join(f"{k} {v:.1f} s" for k, v in plan.timings.items()) + f", total {wall:.1f} s")
        print(f"recording   {path}  (tooluse-replay {path})")
        return 0 if success else 1
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        return 130
    except (*USER_ERRORS, PlanningError) as e:
        return user_error("tooluse-run", e)


if __name__ == "__main__":
    sys.exit(main())
