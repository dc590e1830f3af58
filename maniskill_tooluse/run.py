"""``tooluse-run``: the main job — select the tool, plan, execute, record.

    tooluse-run --task ScissorsHanging --backend sim [--method mee|pcc|norob|vlm] [--tools a,b,c] [--seed S]
    tooluse-run --task ScissorsHanging --backend xarm --rig hardware/sim_rig.yaml      # the controller fake
    tooluse-run --task ScissorsHanging --backend xarm --rig xarm7_suction --dry-run --object-pose 0,-0.22,0

Loads the shipped networks (``models/``), runs the planner (keyframe CMA-ES over the candidate tools,
then the trajectory through the keyframe), executes the plan with the chosen backend, prints a summary
(chosen tool and its metric value beside the other tools', success, the lowest robustness along the
execution, wall time per stage) and writes ``logs/<run-id>.rrd`` (read it back with ``tooluse-replay``).

With ``--backend xarm`` the plan goes to the xArm backend (``execution/xarm.py``) of a rig file
(``hardware/``, see ``hardware/README.md``): brought up before planning, the object's pose from a pose
source, the joint trajectory checked sample by sample against the rig's envelope before anything is sent.
``--dry-run`` sends nothing: it prints the envelope report and runs the plan on the sim-backed fake.

With ``--method vlm`` a vision-language model chooses the tool (``planning/vlm``, run index ``--seed``; its
endpoint from ``configs/vlm.yaml`` or ``$TOOLUSE_VLM_BASE_URL`` / ``$TOOLUSE_VLM_MODEL``), and the planner
plans that tool as NoRob does (docs/vlm.md). Without an endpoint it says how to configure one and exits 2.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from .cli.args import SEED_MAX, Parser, add_workers, count, output_dir, real, seed, task_name
from .config import USER_ERRORS, user_error

BACKENDS = ("sim", "xarm")


def replan_seed(run_seed: int, attempt: int) -> int | None:
    """The optimizers' seed of plan ``attempt`` of a run with seed ``run_seed``: None for the first (the
    planner then uses ``run_seed``), else ``run_seed * 1000 + attempt`` while that is a seed, and beyond
    (run seeds above 4 294 967) the pair folded into one seed by numpy's SeedSequence. The earlier formula
    is kept where it stays in range, so every run it could seed re-plans as before."""
    if not attempt:
        return None
    legacy = run_seed * 1000 + attempt
    if legacy <= SEED_MAX:
        return legacy
    return int(np.random.SeedSequence([run_seed, attempt]).generate_state(1)[0])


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
              rejected={t: b.reason() for t, b in key.per_tool.items() if not b.feasible},
              **({"unsettled": {t: b.unsettled_value for t, b in key.per_tool.items()},
                  "settled": {t: b.settled for t, b in key.per_tool.items()}}
                 if any(b.settled is not None for b in key.per_tool.values()) else {}))
    rec.event("keyframe", plan.tool, tool=plan.tool, s_tool=list(np.asarray(key.tool_values, float)),
              s_obj=list(np.asarray(key.obj_state, float)), robustness=key.value)
    rec.trajectory("plan/commanded", plan.timed.poses[:, :3, 3])
    rec.event("plan_ready", f"{len(plan.timed.times)} samples, {plan.timed.duration:.2f} s",
              n_waypoints=len(plan.timed.times), duration_s=plan.timed.duration, **{k: v for k, v in plan.info.items()
                                                                                     if isinstance(v, (int, float, str))})


class _StepLogger:
    """What every execution records, whichever backend ran it: the scene (object, tool, fixtures) and the
    object's poses, escape and robustness per step where the scene is known (the simulator, or the
    sim-backed fake behind the xArm backend), and always the commanded frame's tracking error, the
    suction per step and its switching events, the executed paths and the stop reason."""

    def __init__(self, spec, rec, env, tool: str, dt: float, metric_model=None):
        from .geometry.registry import load_object, load_tool
        from .robustness.problem import EscapeProblem

        self.spec, self.rec, self.env, self.dt, self.metric_model = spec, rec, env, dt, metric_model
        self.robustness, self.escaped_at = [], None
        self.suction_prev = None
        self.held = False   # the object has touched the tool inside its region (escapes count only after that)
        if env is None:
            return
        self.obj_body, self.tool_body = load_object(spec.object), load_tool(tool)
        self.problem = EscapeProblem(spec, self.obj_body, self.tool_body)
        rec.scene(self.obj_body, self.tool_body, env.tool_pose(), env.fixture_bodies())

    def __call__(self, k, state):
        from .robustness.cspace import states_from_poses

        rec, spec, env = self.rec, self.spec, self.env
        if env is not None and state.get("object_pose") is not None:
            obj_body, problem = self.obj_body, self.problem
            lp = obj_body.fk(state["object_pose"], state["object_joints"][None] if obj_body.dof else None)[0]
            rec.poses("object", obj_body, lp, k, sim_time=k * self.dt)
            rec.poses("tool", self.tool_body, state["tool_pose"][None], k)
            tv = env.tool_config() if spec.tool_space.names else np.zeros(0)
            st = states_from_poses(problem.space, state["object_pose"][None], np.asarray(state["object_joints"])[None])
            problem.set_tool(tv)
            esc = bool(problem.escaped(st)[0])
            com = obj_body.com(lp[None])[0]
            rec.scalar("object/tool_distance", float(np.linalg.norm(com - problem.work_pose[:3, 3])), k)
            # Escapes count only while the tool holds the object: from its first contact with the tool inside
            # the tool's region (a fish on the table before the scoop is not held, however close the shovel
            # is), never while it is carried (suction on). The scalar latches at 1 from the escape on.
            carried = bool(state.get("suction"))
            if not self.held and not esc and not carried:
                self.held = env.object_touches(env.tool.root)[0]
            self.held = self.held and not carried
            # Robustness of the object while the tool holds it (not while carried, not before it got there).
            if self.metric_model is not None and self.held and self.escaped_at is None:
                q = float(self.metric_model(tv[None] if len(tv) else np.zeros((1, 0)), st).unified[0])
                self.robustness.append((k, q))
                rec.scalar("robustness/unified", q, k)
            if esc and self.held and self.escaped_at is None:
                self.escaped_at = k
                rec.event("object_escaped", step=k, reason="left the tool's escape region")
            rec.scalar("object/escaped", float(self.escaped_at is not None), k)
        if np.isfinite(state["pose"]).all():
            rec.scalar("execution/tracking_error", float(np.linalg.norm(state["pose"][:3, 3] - state["commanded"][:3, 3])), k)
        if state.get("suction") is not None:
            rec.scalar("execution/suction", float(bool(state["suction"])), k)
            if state["suction"] != self.suction_prev:
                if self.suction_prev is not None:
                    rec.event("suction_on" if state["suction"] else "suction_off", step=k)
                self.suction_prev = state["suction"]
        return None

    def finish(self, result) -> None:
        rec = self.rec
        rec.trajectory("executed/commanded_frame", np.asarray(result.achieved)[:, :3, 3])
        rec.trajectory("executed/commanded", np.asarray(result.commanded)[:, :3, 3])
        if result.stopped:
            info = result.info
            stop = info.get("stop", {})
            rec.event("execution_stopped", result.reason, level="WARN", step=max(result.steps - 1, 0),
                      reason=result.reason, refused=bool(info.get("refused", result.steps <= 1)),
                      suction=stop.get("suction", info.get("suction_after")), set_state_4=stop.get("set_state_4"),
                      codes=[list(c) for c in info.get("codes", [])])

    @property
    def robustness_array(self) -> np.ndarray:
        return np.array(self.robustness).reshape(-1, 2)


def execute_in_sim(plan, spec, rec, *, control: str = "robot", seed: int = 0, metric_model=None):
    """Run ``plan`` in the simulator with the recorder attached; returns (result, per-step robustness,
    escape step)."""
    from .execution.sim import SimExecutor

    ex = SimExecutor(spec.name, plan.tool, seed=seed, control=control, retime=True)
    ex.connect()
    env = ex.env
    try:
        traj = ex.prepare(plan.timed)
    except RuntimeError:
        ex.close()
        raise
    log = _StepLogger(spec, rec, env, plan.tool, ex.dt, metric_model)
    rec.event("execution_started", control=control)
    result = ex.execute(traj, on_step=log)
    log.finish(result)
    ex.close()
    return result, log.robustness_array, log.escaped_at


def execute_on_rig(ex, plan, spec, rec, *, metric_model=None, dry_run: bool = False):
    """Run ``plan`` on the xArm backend ``ex`` (connected): the joint trajectory for the rig
    (:func:`~maniskill_tooluse.planning.arm_path.limited_trajectory`: IK from the measured joints, a slow
    approach, slowed down to the rig's caps), the envelope check of every sample (printed on a dry
    run), then execution. Returns (result, per-step robustness, escape step, envelope report)."""
    from .planning.arm_path import limited_trajectory

    rig = ex.rig
    lim = rig.limits
    if hasattr(ex.api, "set_tool"):   # a simulated rig mounts the hook the plan chose
        ex.api.set_tool(plan.tool)
    q_now = ex.measured_joints()
    traj, why, info = limited_trajectory(ex.arm, plan.timed, q_now, rig.period, joint_speed=lim.joint_speed,
                                         joint_acc=lim.joint_acc, tcp_speed=lim.tcp_speed, tcp_acc=lim.tcp_acc,
                                         start_tolerance=rig.start_tolerance, approach_speed=rig.approach_speed)
    rec.event("rig_trajectory", why or "ok", **{k: v for k, v in info.items() if isinstance(v, (int, float, str))})
    log = _StepLogger(spec, rec, ex.sim_env, plan.tool, ex.dt, metric_model)
    if traj is None:
        from .execution.base import ExecutionResult

        state = ex.read_state()
        result = ExecutionResult(np.zeros(1), plan.timed.poses[:1], state["pose"][None], "tcp", state["joints"][None],
                                 np.array([bool(state["suction"])]), success=None, info={"refused": True},
                                 stopped=True, reason=f"no joint path: {why}")
        log.finish(result)
        return result, log.robustness_array, None, None
    report, _, _ = ex.check(traj, q_now)
    rec.event("envelope", report.reason() or "every sample inside the envelope", level=None if report.ok else "WARN",
              **report.as_dict())
    if dry_run:
        print(report.format())
    rec.event("execution_started", control="xarm", rig=rig.file, dry_run=dry_run)
    result = ex.execute(traj, on_step=log)
    log.finish(result)
    return result, log.robustness_array, log.escaped_at, report


def object_pose(text: str) -> tuple[float, float, float]:
    """``--object-pose X,Y,YAW`` (metres, metres, radians unless a unit is written: ``0.02,-0.2,15 deg``),
    each finite."""
    import math

    from .config import parse_quantity

    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"must be X,Y,YAW (e.g. 0.0,-0.22,15deg), got {text!r}")
    try:
        x, y, yaw = (float(parse_quantity(p, d)) for p, d in zip(parts, ("length", "length", "angle")))
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"must be X,Y,YAW (e.g. 0.0,-0.22,15deg): {e}") from None
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        raise argparse.ArgumentTypeError(f"must be finite numbers, got {text!r}")
    return x, y, yaw


object_pose.__name__ = "pose"


def _placer(spec, args, ex):
    """The pose source (``--pose-source``): a ``place_object(env)`` for the planner's scene (None: the
    reset seed's placement, the simulator backend's), and a description of it."""
    if args.backend != "xarm":
        return None, "sim"
    # --- issue 26: the in-hand camera (perception/pose_source.py): look, estimate, plan from the estimate ---
    if args.pose_source == "camera":
        from .perception.pose_source import camera_placer

        return camera_placer(spec, ex, dry_run=args.dry_run, seed=args.seed)
    # --- end issue 26 ---
    if args.pose_source == "sim":
        fake = ex.api if hasattr(ex.api, "sim_truth") else None
        if fake is None:
            raise ValueError("--pose-source sim needs a simulated scene (a rig with controller.kind: sim_fake, or "
                             "--dry-run); on a real rig give the object's pose: --pose-source pose --object-pose X,Y,YAW")
        root, joints = fake.env.object_state()
        return (lambda env: env.set_object_state(root, joints if len(joints) else None)), "sim truth"
    if args.object_pose is None:
        raise ValueError("--pose-source pose needs --object-pose X,Y,YAW (metres, metres, yaw)")
    x, y, yaw = args.object_pose
    from .geometry.transforms import make_pose

    for name, v, rng in zip("xy", (x, y), spec.scene.fixtures["table"].extent):
        if not float(rng[0]) <= v <= float(rng[1]):
            raise ValueError(f"--object-pose: {name} = {v:g} m is off the table [{float(rng[0]):g}, {float(rng[1]):g}] m")

    def place(env):
        root = make_pose((x, y, env._rest_height()), (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)))
        env.set_object_state(root, None)
        return root

    fake = ex.api if hasattr(ex.api, "place_object") else None
    if fake is not None:   # the simulated scene gets the scissors where the operator put them
        fake.place_object(place(fake.env))
    return place, f"given pose x {x:g} m, y {y:g} m, yaw {np.degrees(yaw):.1f} deg"


def _connect_rig(rig, args):
    """The xArm backend for ``rig``: brought up (a run), or for a dry run a sim-backed fake with the rig's
    envelope, plus, when the rig's controller answers, a read-only look at it (joints, envelope,
    kinematics). Returns (executor, dry-run notes)."""
    from .execution.rig import Rig
    from .execution.xarm import RigError, XArmExecutor

    notes: dict = {}
    if not args.dry_run:
        ex = XArmExecutor(rig, seed=args.seed)
        ex.connect()
        return ex, notes
    real = None
    if rig.controller_kind == "xarm":
        real = XArmExecutor(rig, seed=args.seed)
        try:
            notes["controller"] = real.connect_read_only()
        except RigError as e:
            notes["controller_error"] = str(e)
            real = None
    import dataclasses

    from .execution.xarm_fake import SimXArmAPI

    sim_rig: Rig = dataclasses.replace(rig, controller_kind="sim_fake")
    ex = XArmExecutor(sim_rig, api=SimXArmAPI(sim_rig, seed=args.seed), seed=args.seed)
    ex.connect()
    if real is not None and notes["controller"]["joints"] is not None:
        ex.api.place_arm(notes["controller"]["joints"])   # start where the real arm stands
    notes["real"] = real
    return ex, notes


def _print_dry_run_notes(rig, notes, ex, result):
    print(f"dry run     nothing was sent to a robot; the plan ran on the sim-backed fake with {rig.file}'s envelope")
    if rig.controller_kind != "xarm":
        return
    if "controller_error" in notes:
        print(f"controller  not reached ({notes['controller_error']}): checked against the rig file only")
        return
    c = notes["controller"]
    print(f"controller  {rig.address}: error/warning {c['error_warn']}, joints "
          f"{np.round(np.degrees(c['joints']), 1).tolist() if c['joints'] is not None else '?'} deg")
    print("envelope    " + ("the controller's reduced mode matches the rig file" if not c["mismatches"]
                            else "DIFFERS from the rig file (a run sets it at bring-up and compares again): "
                            + "; ".join(c["mismatches"])))
    real = notes.get("real")
    if real is not None and result.joints is not None and len(result.joints):
        rows = real.compare_kinematics(np.asarray(result.joints))
        for r in rows:
            print(f"kinematics  sample {r['sample']}: controller FK vs ours "
                  f"{r.get('fk_position_mm', float('nan')):.2f} mm (code {r['fk_code']}), controller IK vs our joints "
                  f"{r.get('ik_joint_deg', float('nan')):.3f} deg (code {r['ik_code']})")
        real.close()


def parser(argv=None) -> Parser:
    """The command line of ``tooluse-run`` (``argv``: what the cross-flag checks look at; None: sys.argv)."""
    ap = Parser(prog="tooluse-run", description=__doc__.split("\n")[0],
                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--task", required=True, type=task_name)
    ap.add_argument("--backend", default="sim", choices=BACKENDS)
    ap.add_argument("--method", default="mee", help="mee (ours), pcc, norob or vlm (a vision-language model chooses "
                                                    "the tool, planned as norob; docs/vlm.md)")
    ap.add_argument("--tools", help="comma-separated subset of the task's tools (default: all)")
    ap.add_argument("--seed", type=seed, default=0)
    add_workers(ap, 2, "rollout processes")
    ap.add_argument("--budget-scale", type=real(0, low_open=True, name="budget_scale"), default=1.0,
                    help="scale the planner's iterations/populations")
    ap.add_argument("--control", default="robot", choices=("robot", "direct"),
                    help="sim backend: drive the robot (default) or the tool directly")
    ap.add_argument("--replans", type=count("replans", minimum=0), default=2,
                    help="plan again (next planner seed) when the robot cannot follow a plan (default 2)")
    ap.add_argument("--rig", help="xarm backend: the rig file (hardware/<rig>.yaml, or its name: "
                                  "xarm7_suction, sim_rig)")
    ap.add_argument("--dry-run", action="store_true",
                    help="xarm backend: plan, check every sample against the rig file, run the plan on the "
                         "sim-backed fake with the rig's envelope, print the envelope report; no motion is sent")
    ap.add_argument("--pose-source", choices=("sim", "pose", "camera"),
                    help="xarm backend: where the object's pose comes from: the simulated scene (sim rigs, dry "
                         "runs; the default there), --object-pose (the default on a real rig) or the in-hand "
                         "camera (calibration/<rig>/, perception/pose_source.py)")
    ap.add_argument("--object-pose", type=object_pose,
                    help="X,Y,YAW of the object on the table (m, m, rad or e.g. 15deg)")
    ap.add_argument("--run-id", help="the recording's name (logs/<run-id>.rrd); refused if it already has one")
    ap.add_argument("--logs-dir", type=output_dir, default="logs")
    ap.add_argument("--no-progress", action="store_true")

    @ap.check
    def _xarm_only(a):
        if a.backend != "xarm":
            given = [f for f in ("--rig", "--dry-run", "--pose-source", "--object-pose") if ap.given(argv, f)]
            if given:
                return f"{', '.join(given)} {'is' if len(given) == 1 else 'are'} for --backend xarm"
        return None

    @ap.check
    def _vlm_tools(a):
        if a.method == "vlm" and a.tools is not None:
            return "--tools does not apply to --method vlm: the model chooses among all the task's tools"
        return None

    return ap


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = parser(argv).parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)
    try:
        from .planning.errors import PlanningError
    except ImportError:  # pragma: no cover
        PlanningError = RuntimeError
    from .execution.xarm import RigError

    ex = None
    try:
        from .planning.objective import ALL_METHODS
        from .tasks.spec import load_task

        spec = load_task(args.task)
        if args.method not in ALL_METHODS:
            raise ValueError(f"unknown method {args.method!r}; allowed: {', '.join(ALL_METHODS)}")
        tools = _parse_tools(args.tools, spec)
        rig = None
        if args.backend == "xarm":
            from .execution.rig import load_rig, rig_names

            if not args.rig:
                raise ValueError("--backend xarm needs --rig: a rig file in hardware/ (" + ", ".join(rig_names())
                                 + ") or a path to one; start with --rig sim_rig or --dry-run")
            rig = load_rig(args.rig)
            if rig.task != spec.name:
                raise ValueError(f"{rig.file} is a {rig.task} rig, not a {spec.name} one (its key 'task')")
            if args.control != "robot":
                raise ValueError("--control direct is for --backend sim")
            if args.pose_source is None:
                args.pose_source = "pose" if args.object_pose is not None or not (rig.is_fake or args.dry_run) else "sim"
            if args.pose_source in ("sim", "camera") and args.object_pose is not None:
                raise ValueError("--object-pose is read with --pose-source pose (the default when it is given)")
            # --- issue 26: the camera pose source needs the rig's calibration; refuse before bring-up ---
            if args.pose_source == "camera":
                from .perception.pose_source import check_calibration

                check_calibration(rig)
            # --- end issue 26 ---
        from .execution.sim import PlanCheck
        from .planning.planner import Planner
        from .recording.recorder import Recorder, check_run_id

        t0 = time.perf_counter()
        if args.run_id is not None:
            # a run id names one run: refused now (taken, or being recorded) rather than after planning
            check_run_id(args.run_id, args.logs_dir)
        vlm, method = None, args.method
        if args.method == "vlm":
            # before any planning or bring-up: without an endpoint (or with a failing one) this is one line, exit 2
            from .planning.vlm import PLANNER_METHOD, VLMNotConfigured, load_vlm_config, select_tool
            from .planning.vlm.client import how_to_configure

            cfg = load_vlm_config()
            if not cfg.endpoint.model:   # before drawing the scene (seconds): nothing to ask or to replay
                raise VLMNotConfigured(how_to_configure(cfg))
            tool, _, vlm = select_tool(spec.name, args.seed, cfg)
            tools, method = [tool], PLANNER_METHOD
        notes: dict = {}
        if rig is not None:
            # bring-up (or the dry run's fake) before planning: an unreachable controller or a rig whose
            # controller envelope differs stops here, and the pose source may need the scene
            ex, notes = _connect_rig(rig, args)
        place, pose_source = _placer(spec, args, ex)
        planner = Planner(spec.name, method, tools=tools, seed=args.seed, workers=args.workers,
                          progress=not args.no_progress, budget_scale=args.budget_scale,
                          check=PlanCheck(spec.name, args.seed, args.control), place_object=place)
        models = planner.models()   # fails early (before planning) if a model file is missing
        report = None
        with Recorder(run_id=args.run_id, logs_dir=args.logs_dir, replace=args.run_id is None) as rec:
            rec.event("run_started", task=spec.name, stage="plan", method=args.method, seed=args.seed,
                      tools=tools, backend=args.backend, escape_distance=spec.escape.beyond,
                      **({} if rig is None else {"rig": rig.file, "dry_run": args.dry_run, "pose_source": pose_source}))
            if vlm is not None:
                a = vlm.answer
                rec.event("vlm_answer", a.tool, tool=a.tool, confidences=dict(a.confidences), reasoning=a.reasoning,
                          plan_sketch=list(a.plan_sketch), model=vlm.model, run_index=vlm.run_index,
                          cached=vlm.cached, key=vlm.key, planner_method=method)
            if rig is not None:
                rec.event("rig_connected", rig.file, bringup=[list(b) for b in ex.bringup],
                          envelope_readback=ex.envelope_readback, controller=rig.controller_kind)
            for attempt in range(args.replans + 1):
                # A plan the robot cannot follow (refused before moving: out of reach, a joint limit on
                # the way) is planned again with the next planner seed; the scene stays the same.
                planner.opt_seed = replan_seed(args.seed, attempt)
                with rec.stage("plan"):
                    try:
                        plan = planner.plan()
                    except PlanningError as e:   # what rejected each tool's keyframes, in the recording too
                        rec.event("keyframe_infeasible", str(e), level="ERROR", rejected=getattr(e, "rejected", {}))
                        raise
                planner.check.close()       # its scene is not needed during execution
                _log_plan(rec, plan, spec)
                metric = None if models is None else models[plan.tool]
                with rec.stage("execute"):
                    if rig is None:
                        result, q, escaped_at = execute_in_sim(plan, spec, rec, control=args.control, seed=args.seed,
                                                               metric_model=metric)
                    else:
                        result, q, escaped_at, report = execute_on_rig(ex, plan, spec, rec, metric_model=metric,
                                                                       dry_run=args.dry_run)
                refused = result.stopped and result.steps <= 1
                # on a rig, only a plan without a joint path is planned again; the envelope's verdict stands
                if not refused or attempt == args.replans or (report is not None and not report.ok):
                    break
                rec.event("replan", result.reason, attempt=attempt + 1, reason=result.reason)
                print(f"replanning: the robot cannot follow the plan ({result.reason})", file=sys.stderr)
            success = bool(result.success) if result.success is not None else False
            rec.event("success", str(success), value=success, stopped=result.stopped, reason=result.reason)
            path = rec.path
        wall = time.perf_counter() - t0
        interrupted = bool(result.info.get("interrupted"))
        print(f"task        {spec.name}  (method {args.method}, seed {args.seed}, backend {args.backend}"
              + ("" if rig is None else f", rig {rig.file}{', dry run' if args.dry_run else ''}") + ")")
        if vlm is not None:
            print(f"vlm         {vlm.model} chose {vlm.answer.tool} (" + ", ".join(
                f"{t} {c:.2f}" for t, c in vlm.answer.confidences.items()) + ")"
                + (" from the cache" if vlm.cached else "") + f"; planned as {method}")
        from .planning.keyframe import tool_lines

        for line in tool_lines(plan.keyframe, args.method):
            print(line)
        print(f"plan        {len(plan.timed.times)} samples, {plan.timed.duration:.2f} s")
        if rig is not None:
            print(f"object      {pose_source}")
            if report is not None and not args.dry_run:
                print(f"envelope    {'every sample inside' if report.ok else 'REFUSED: ' + report.reason()} "
                      f"({report.samples} samples, {max(report.samples - 1, 0) * report.period:.2f} s)")
        if result.success is None and not result.stopped:
            print("success     unknown (no simulator behind this rig: judge it on the rig)")
        else:
            print(f"success     {success}" + (f"  (stopped: {result.reason})" if result.stopped else ""))
        if rig is not None and result.stopped:
            stop = result.info.get("stop", {})
            print(f"suction     {stop.get('suction', result.info.get('suction_after', '?'))}")
        if len(q):
            i = int(np.argmin(q[:, 1]))
            print(f"robustness  min {q[i, 1]:.4g} at step {int(q[i, 0])}, mean {q[:, 1].mean():.4g} "
                  f"(while the tool holds the object)")
        if escaped_at is not None:
            print(f"escaped     at step {escaped_at}")
        if rig is not None and args.dry_run:
            _print_dry_run_notes(rig, notes, ex, result)
        print("wall time   " + ", ".join(f"{k} {v:.1f} s" for k, v in plan.timings.items()) + f", total {wall:.1f} s")
        print(f"recording   {path}  (tooluse-replay {path})")
        if interrupted:
            print("\ninterrupted", file=sys.stderr)
            return 130
        if rig is not None and result.success is None:
            return 0 if not result.stopped else 1
        return 0 if success else 1
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        return 130
    except (*USER_ERRORS, PlanningError) as e:
        return user_error("tooluse-run", e)
    except RigError as e:
        print(f"tooluse-run: error: {e}", file=sys.stderr)
        return 2
    finally:
        if ex is not None:
            ex.close()


if __name__ == "__main__":
    sys.exit(main())
