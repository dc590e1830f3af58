"""``tooluse-eval --task ScissorsHanging --real-world``: the paper's real-world experiment (§VII, Table III)
in simulation, with the real perception code in the loop.

Each run, as on the paper's rig: the scissors lie where the task's reset seed puts them (the task's
random placement); the xArm backend (against the sim-backed fake, ``hardware/sim_rig.yaml``) moves the
in-hand camera to the rig's look pose; the synthetic camera — the true mount of
``configs/perception/synthetic_camera.yaml`` — takes one frame; the pose is estimated from it
(:mod:`maniskill_tooluse.perception.object_pose`) with the rig's calibration files
(``calibration/<rig>/camera.yaml``) and a hand-eye that is the truth with an error drawn from what the
calibration measured (``hand_eye.yaml``'s uncertainty, one standard deviation per axis); the method
plans from the estimate (its keyframe, hook and insertion path, the pick at the estimated pose); the
backend executes the plan (the suction picks whatever its cup finds, the carry, the release); success is
the simulator's verdict. ``--runs`` runs per method (the paper: 20 in total).

The sweep (``--sweep``) repeats the first ``--sweep-runs`` scenes of each method with larger hand-eye
errors (each level a rotation about a random axis and a shift along a random direction), so that the
success rate can be read against the pose error it causes (the plot). A run's keyframe does not depend
on where the scissors lie, so each (method, seed) keyframe is optimized once and reused by its sweep runs.

Writes ``<out>/ScissorsHanging/real_world.md``, ``real_world.json`` (every run) and
``real_world.png``; finished runs are kept under ``.partial/`` and a repeated command resumes.
"""
from __future__ import annotations

import argparse
import math
import re
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from ..cli.args import Parser, count, output_dir, real, seed, task_name
from ..config import USER_ERRORS, user_error

PROG = "tooluse-eval"
PAPER = {"mee": 0.83, "pcc": 0.50}
"""Table III: real-world success rates (20 runs in total)."""
DEFAULT_SWEEP = "0.1deg:0.5mm,0.25deg:1mm,0.5deg:2mm,1deg:4mm,1.5deg:6mm,2deg:8mm"


def _sweep_levels(text: str) -> list[tuple[float, float]]:
    """``0.5deg:2mm,1deg:4mm`` -> [(rotation rad, shift m), …]."""
    from ..config import parse_quantity

    out = []
    for item in [t.strip() for t in str(text).split(",") if t.strip()]:
        m = re.fullmatch(r"([0-9.eE+-]+\s*deg)\s*:\s*([0-9.eE+-]+\s*mm)", item)
        if m is None:
            raise argparse.ArgumentTypeError(f"must be levels such as 0.5deg:2mm (rotation:shift), got {item!r}")
        r, p = parse_quantity(m.group(1).replace(" ", ""), "angle"), parse_quantity(m.group(2).replace(" ", ""), "length")
        if not (0 <= r <= math.radians(20) and 0 <= p <= 0.05):
            raise argparse.ArgumentTypeError(f"{item}: levels must be within 20 deg and 50 mm")
        out.append((r, p))
    if not out:
        raise argparse.ArgumentTypeError("must name at least one level, e.g. 1deg:4mm")
    return out


_sweep_levels.__name__ = "levels"


def _level_label(i: int, level: tuple[float, float]) -> str:
    """A sweep level's name in the study's parts. The default levels keep their index (``L0`` …, the names
    of the committed parts); any other level is named by its size, so that a sweep with other levels never
    reuses the parts of a level it does not have."""
    default = _sweep_levels(DEFAULT_SWEEP)
    if i < len(default) and np.allclose(level, default[i]):
        return f"L{i}"
    rot, shift = level
    return f"L{math.degrees(rot):g}deg-{shift * 1e3:g}mm"


def parser() -> Parser:
    ap = Parser(prog=f"{PROG} --real-world", description=__doc__.split("\n")[0],
                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--task", required=True, type=task_name)
    ap.add_argument("--methods", default="mee,pcc", help="comma-separated: mee, pcc, norob (default mee,pcc: the paper's)")
    ap.add_argument("--runs", type=count("runs"), default=20, help="runs per method (default 20)")
    ap.add_argument("--seed", type=seed, default=0, help="first scene seed: runs use seeds seed … seed+runs-1 (default 0)")
    ap.add_argument("--rig", default="sim_rig", help="a rig whose controller is the sim-backed fake (default sim_rig)")
    ap.add_argument("--sweep", type=_sweep_levels, default=_sweep_levels(DEFAULT_SWEEP),
                    help=f"hand-eye error levels of the sweep, rotation:shift (default {DEFAULT_SWEEP})")
    ap.add_argument("--sweep-runs", type=count(minimum=0, maximum=1000), default=10,
                    help="scenes per method and sweep level (the first of the runs; default 10; 0: no sweep)")
    ap.add_argument("--budget-scale", type=real(0.0, None, low_open=True, name="budget_scale"), default=1.0)
    ap.add_argument("--workers", type=count(minimum=1, maximum=64), default=1, help="rollout processes (default 1)")
    ap.add_argument("--out", type=output_dir, default=Path("reports"), help="reports folder (writes <out>/<task>/)")
    ap.add_argument("--no-progress", action="store_true")
    return ap


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser().parse_args(argv)
    command = f"{PROG} --real-world " + " ".join(shlex.quote(a) for a in argv)
    from ..execution.xarm import RigError
    from ..perception.capture import MoveError

    try:
        return run_study(args, command)
    except KeyboardInterrupt:
        print("\ninterrupted (finished runs are kept: run the same command again to resume)", file=sys.stderr)
        return 130
    except (*USER_ERRORS, RigError, MoveError) as e:
        return user_error(PROG, e)


# --- one run ----------------------------------------------------------------------------------------
def hand_eye_error(rng, sigma_p, sigma_r, *, magnitude=None) -> np.ndarray:
    """A rigid error (4x4, in the camera frame): per-axis Gaussian with standard deviations ``sigma_p``
    (3,) m and ``sigma_r`` (3,) rad (a rotation vector), or, with ``magnitude`` = (rotation rad, shift m),
    exactly that rotation about a random axis and that shift along a random direction."""
    import cv2

    if magnitude is None:
        dp = rng.normal(0.0, 1.0, 3) * sigma_p
        dr = rng.normal(0.0, 1.0, 3) * sigma_r
    else:
        a, b = rng.normal(size=3), rng.normal(size=3)
        dr = a / np.linalg.norm(a) * magnitude[0]
        dp = b / np.linalg.norm(b) * magnitude[1]
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(dr)[0]
    T[:3, 3] = dp
    return T


class _KeyframeCache:
    """The planner's keyframe per (method, optimizer seed): it does not depend on where the scissors
    lie, so a sweep run reuses its scene's (kept in the study's parts)."""

    def __init__(self, parts):
        self.parts = parts

    def planner(self, base, *args, **kwargs):
        cache = self.parts

        class Cached(base):
            def keyframe(self, env):
                name = f"rw-keyframe-{self.method}-{self.optimizer_seed}"
                missing = object()
                key = cache.load(name, missing)
                if key is missing:
                    key = base.keyframe(self, env)
                    cache.save(name, key)
                return key

        return Cached(*args, **kwargs)


def one_run(spec, rig, method: str, scene_seed: int, delta: np.ndarray, intr, X_true: np.ndarray, *,
            keyframes: _KeyframeCache, budget_scale: float, workers: int, replans: int = 2,
            true_pose: bool = False) -> dict:
    """One run (see the module docstring); returns its record (poses, errors, plan, outcome).
    ``true_pose``: the control — the camera still looks, but the planner gets the simulator's pose."""
    from ..execution.xarm import XArmExecutor
    from ..geometry.transforms import make_pose
    from ..perception.object_pose import ObjectNotFound
    from ..perception.pose_source import look
    from ..perception.rig_camera import synthetic_camera_for
    from ..planning.arm_path import limited_trajectory
    from ..planning.errors import PlanningError
    from ..planning.planner import Planner

    t0 = time.perf_counter()
    rec = {"method": method, "seed": int(scene_seed), "delta_position_mm": float(np.linalg.norm(delta[:3, 3]) * 1e3),
           "delta_rotation_deg": float(np.degrees(np.arccos(np.clip((np.trace(delta[:3, :3]) - 1) / 2, -1, 1))))}
    ex = XArmExecutor(rig, seed=scene_seed)
    ex.connect()
    try:
        camera = synthetic_camera_for(ex, seed=scene_seed)
        try:
            seen = look(ex, camera, intr, X_true @ delta)
        except ObjectNotFound as e:
            rec.update(success=False, failure="not found", reason=str(e), seconds=time.perf_counter() - t0)
            return rec
        est, truth = seen.estimate, seen.truth
        err_p, err_yaw = seen.error()
        if true_pose:
            from ..perception.object_pose import PoseEstimate

            yaw_t = float(np.arctan2(truth[1, 0], truth[0, 0]))
            est = PoseEstimate(float(truth[0, 3]), float(truth[1, 3]), yaw_t, "a_up", truth, 1.0, False, 0.0)
            err_p, err_yaw = 0.0, 0.0
        rec.update(truth={"x": float(truth[0, 3]), "y": float(truth[1, 3]), "yaw": float(np.arctan2(truth[1, 0], truth[0, 0]))},
                   estimate={"x": est.x, "y": est.y, "yaw": est.yaw, "confidence": est.confidence},
                   pose_error_mm=err_p * 1e3, yaw_error_deg=float(np.degrees(err_yaw)))

        def place(env):
            root = make_pose((est.x, est.y, env._rest_height()), (np.cos(est.yaw / 2), 0.0, 0.0, np.sin(est.yaw / 2)))
            env.set_object_state(root, None)
            return root

        planner = keyframes.planner(Planner, spec.name, method, seed=scene_seed, workers=workers, progress=False,
                                    budget_scale=budget_scale, place_object=place)
        lim = rig.limits
        result, plan, why = None, None, ""
        for attempt in range(replans + 1):
            planner.opt_seed = scene_seed * 1000 + attempt if attempt else None
            try:
                plan = planner.plan()
            except PlanningError as e:
                rec.update(success=False, failure="no plan", reason=str(e), seconds=time.perf_counter() - t0)
                return rec
            if hasattr(ex.api, "set_tool"):
                ex.api.set_tool(plan.tool)
            q_now = ex.measured_joints()
            traj, why, _ = limited_trajectory(ex.arm, plan.timed, q_now, rig.period, joint_speed=lim.joint_speed,
                                              joint_acc=lim.joint_acc, tcp_speed=lim.tcp_speed, tcp_acc=lim.tcp_acc,
                                              start_tolerance=rig.start_tolerance, approach_speed=rig.approach_speed)
            if traj is not None:
                result = ex.execute(traj)
                if not (result.stopped and result.steps <= 1):
                    break
                why = result.reason
        rec.update(tool=plan.tool, keyframe_value=float(plan.keyframe.value), replans=attempt)
        if result is None or (result.stopped and result.steps <= 1):
            rec.update(success=False, failure="no joint path", reason=why, seconds=time.perf_counter() - t0)
            return rec
        ev = result.info.get("evaluation", {})
        ok = bool(result.success)
        lifted = result.object_poses is not None and float(np.max(result.object_poses[:, 2, 3])) > 0.05
        failure = "" if ok else ("stopped" if result.stopped else "not picked up" if not lifted else
                                 "missed or fell off the hook" if not ev.get("on_hook") else "on the hook, not hanging still")
        rec.update(success=ok, failure=failure, reason=result.reason or "", stopped=bool(result.stopped),
                   evaluation={k: (float(v) if isinstance(v, (int, float, np.floating)) else v) for k, v in ev.items()},
                   seconds=time.perf_counter() - t0)
        return rec
    finally:
        ex.close()


# --- the study --------------------------------------------------------------------------------------
def _methods(text: str) -> list[str]:
    from ..planning.objective import METHODS

    out = [m.strip().lower() for m in str(text).split(",") if m.strip()]
    for m in out:
        if m not in METHODS:
            raise ValueError(f"unknown method {m!r}; allowed: {', '.join(METHODS)}")
    if not out or len(set(out)) != len(out):
        raise ValueError(f"--methods must list methods once each, e.g. mee,pcc; got {text!r}")
    return out


def _check_models(task: str, methods: list[str], tools: list[str]) -> None:
    from ..metric.query import RobustnessModel

    for m in methods:
        for t in tools if m != "norob" else ():
            try:
                RobustnessModel.for_pair(task, t, m)
            except FileNotFoundError as e:
                raise FileNotFoundError(f"{e} (needed by method {m} for hook {t})") from None


def _parts(out_dir: Path, options: dict):
    """The study's parts; its report writer is presentation (editing it keeps the finished runs)."""
    from . import parts as parts_module

    report = (Path(__file__).resolve().parent / "real_world_report.py").resolve()
    added = report not in parts_module.PRESENTATION
    parts_module.PRESENTATION.add(report)
    try:
        return parts_module.Parts(out_dir, options)
    finally:
        if added:
            parts_module.PRESENTATION.discard(report)


def run_study(args, command: str) -> int:
    from ..execution.rig import load_rig
    from ..perception.hand_eye import load_hand_eye
    from ..perception.intrinsics import load_intrinsics
    from ..perception.pose_source import check_calibration, calibration_files
    from ..perception.synthetic import load_synthetic_camera
    from ..tasks.spec import load_task
    from ..machine import machine_info

    spec = load_task(args.task)
    if spec.name != "ScissorsHanging":
        raise ValueError(f"--real-world is the paper's ScissorsHanging experiment (Table III), not {spec.name}")
    methods = _methods(args.methods)
    rig = load_rig(args.rig)
    if rig.task != spec.name:
        raise ValueError(f"{rig.file} is a {rig.task} rig, not a {spec.name} one")
    if not rig.is_fake:
        raise ValueError(f"{rig.file}: --real-world runs in simulation; give a rig whose controller is the sim-backed "
                         "fake (controller.kind: sim_fake), e.g. --rig sim_rig")
    check_calibration(rig)
    _check_models(spec.name, methods, list(spec.tools))
    if args.sweep_runs > args.runs:
        raise ValueError(f"--sweep-runs {args.sweep_runs} is more than --runs {args.runs} (sweep runs reuse the runs' scenes)")
    cam_file, he_file = calibration_files(rig)
    intr = load_intrinsics(cam_file)
    he = load_hand_eye(he_file)
    truth = load_synthetic_camera()
    out_dir = Path(args.out) / spec.name
    parts = _parts(out_dir, {"task": spec.name, "budget_scale": args.budget_scale, "study": "real_world",
                            "rig": rig.name, "calibration": [cam_file.read_text(), he_file.read_text()]})
    keyframes = _KeyframeCache(parts)
    machine = machine_info()
    t0 = time.perf_counter()
    runs = []
    progress = not args.no_progress
    plan_rows = [("base", None, k) for k in range(args.runs)]
    plan_rows += [(_level_label(i, lvl), lvl, k) for i, lvl in enumerate(args.sweep) for k in range(args.sweep_runs)]
    for m in methods:
        for label, lvl, k in plan_rows:
            s = args.seed + k
            rng = np.random.default_rng([s, 0 if lvl is None else 1 + args.sweep.index(lvl), 26])
            delta = hand_eye_error(rng, he.sigma_position, he.sigma_rotation, magnitude=lvl)
            name = f"rw-{m}-{label}-seed{s}"

            def compute(m=m, s=s, delta=delta):
                return one_run(spec, rig, m, s, delta, intr, truth.mount, keyframes=keyframes,
                               budget_scale=args.budget_scale, workers=args.workers)

            rec = parts.get(name, compute)
            if lvl is None and not rec["success"] and rec.get("pose_error_mm") is not None:
                # the control: the same scene and plan seeds with the simulator's true pose — does the run
                # fail because of the estimate, or would it fail anyway?
                ctrl = parts.get(f"{name}-true-pose", lambda m=m, s=s, delta=delta: one_run(
                    spec, rig, m, s, delta, intr, truth.mount, keyframes=keyframes, budget_scale=args.budget_scale,
                    workers=args.workers, true_pose=True))
                rec = dict(rec, with_true_pose={"success": ctrl["success"], "failure": ctrl["failure"]})
            rec = dict(rec, level=label, level_rotation_deg=None if lvl is None else math.degrees(lvl[0]),
                       level_shift_mm=None if lvl is None else lvl[1] * 1e3)
            runs.append(rec)
            if progress:
                pe = rec.get("pose_error_mm")
                print(f"{m:5s} {label:5s} seed {s:3d}: " + (f"pose off {pe:.2f} mm, {rec['yaw_error_deg']:.2f}°, "
                      if pe is not None else "") + f"{rec.get('tool', '-')}, "
                      + ("success" if rec["success"] else f"failed ({rec['failure']})") + f"  [{rec['seconds']:.0f} s]",
                      flush=True)
    wall = time.perf_counter() - t0
    opts = {"command": command, "methods": methods, "runs": args.runs, "seed": args.seed, "rig": _rel(rig.file),
            "sweep": [[math.degrees(r), p * 1e3] for r, p in args.sweep], "sweep_runs": args.sweep_runs,
            "budget_scale": args.budget_scale, "camera": _rel(cam_file), "hand_eye": _rel(he_file),
            "hand_eye_sigma": {"position_mm": (he.sigma_position * 1e3).tolist(),
                               "rotation_deg": np.degrees(he.sigma_rotation).tolist()}}
    from .real_world_report import write_report

    readme = write_report(out_dir, runs, opts, machine, wall, intr, he, truth)
    for m in methods:
        base = [r for r in runs if r["method"] == m and r["level"] == "base"]
        ok = sum(r["success"] for r in base)
        print(f"{m:5s} success {ok}/{len(base)} = {ok / max(len(base), 1):.2f}  (paper {PAPER.get(m, float('nan')):.2f})")
    print(f"report      {readme}  (wall time {wall:.0f} s)")
    return 0


def _rel(p) -> str:
    from ..config import REPO_ROOT

    try:
        return str(Path(p).resolve().relative_to(REPO_ROOT))
    except ValueError:
        return str(p)
