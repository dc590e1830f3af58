"""``tooluse-eval``: the paper's evaluation (§VII) for one task, written to ``reports/<task>/``.

    tooluse-eval --task FishScooping --methods mee,pcc,norob --runs 20 --episodes 100 --seed 0
    tooluse-eval --task TapePulling --per-tool          # also the per-tool study of Fig. 4 (MEE, reach off)
    tooluse-eval --task ScissorsHanging --threshold     # the force at which hung scissors fall, per hook

TapePulling / FishScooping: for each method, ``--runs`` keyframe optimizations (tool-selection
frequencies), one full plan with the most frequent tool, and ``--episodes`` open-loop executions of it
under the paper's random forces (the same force sequences for every method), measured as the object's
deviation from the undisturbed execution. Writes README.md (the paper's table with ours beside it),
results.json, trajectories.npz and PNG figures; recordings of the first ``--record`` episodes per method
go to ``<logs-dir>/eval-<task>-<method>-e<episode>.rrd``.

ScissorsHanging (``--threshold``, implied): per hook, its best keyframe (MEE, or NoRob without models),
the scissors hung there and pushed by a force ramp 0 → 50 N in fixed directions until they fall.
With ``--runs`` also the tool-selection frequencies of ``--methods``.
"""
from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from ..config import USER_ERRORS, user_error


def _comma_list(text: str, flag: str, allowed, what: str) -> list[str]:
    """A comma-separated option: at least one entry, each in ``allowed``, none twice (errors name ``flag``
    and the allowed values; ``what`` is one entry's name in the messages)."""
    out = [m.strip().lower() for m in text.split(",") if m.strip()]
    if not out:
        raise ValueError(f"{flag} needs at least one of {', '.join(allowed)}")
    for m in out:
        if m not in allowed:
            raise ValueError(f"unknown {what} {m!r}; allowed: {', '.join(allowed)}")
    if len(set(out)) != len(out):
        raise ValueError(f"{flag} lists a {what} twice: {text}")
    return out


def _methods(text: str) -> list[str]:
    from ..planning.objective import METHODS

    return _comma_list(text, "--methods", METHODS, "method")


def _pulses(text: str | None, spec) -> list[str]:
    """``--pulses``: comma-separated force timings, the first being the primary reading (default: the
    task's configured one)."""
    from .disturbance import PULSES, configured_pulse

    return [configured_pulse(spec)] if text is None else _comma_list(text, "--pulses", PULSES, "timing")


def _check_models(task: str, methods: list[str], tools: list[str]) -> None:
    """Fail before any work if a learned model a method needs is missing."""
    from ..metric.query import RobustnessModel

    for m in methods:
        if m == "norob":
            continue
        for t in tools:
            try:
                RobustnessModel.for_pair(task, t, m)
            except FileNotFoundError as e:
                raise FileNotFoundError(f"{e} (needed by method {m} for tool {t}; evaluate without it with "
                                        f"--methods norob, or train: tooluse-train --task {task} --tool {t} --metric {m})") from None


def _models_exist(task: str, method: str, tools: list[str]) -> bool:
    from ..metric.train import model_path

    return all(model_path(task, t, method).exists() for t in tools)


class _Partial:
    """Finished parts of a study (one method's selection, plan and episodes; the per-tool study), kept
    under ``<out>/<task>/.partial/`` so that an interrupted ``tooluse-eval`` run with the same options
    resumes after its last finished part instead of re-planning. The shipped networks' modification
    times and the contents of the package's code and configs are part of the key: retrained models, a
    changed planner config or changed code invalidate the parts."""

    def __init__(self, out_dir: Path, options: dict):
        import hashlib
        import json

        from ..metric.train import models_dir

        stamp = sorted((str(p.relative_to(models_dir())), p.stat().st_mtime_ns)
                       for p in (models_dir() / options["task"]).rglob("*.pt"))
        package = Path(__file__).resolve().parents[1]
        sources = hashlib.sha1()
        for f in sorted([*package.rglob("*.py"), *(package.parent / "configs").rglob("*.yaml")]):
            sources.update(str(f.relative_to(package.parent)).encode() + f.read_bytes())
        key = json.dumps([options, stamp, sources.hexdigest()], sort_keys=True, default=str)
        self.dir = out_dir / ".partial" / hashlib.sha1(key.encode()).hexdigest()[:12]

    def get(self, name: str, compute):
        import pickle

        path = self.dir / f"{name}.pkl"
        if path.exists():
            try:
                with open(path, "rb") as f:
                    value = pickle.load(f)
                print(f"resumed     {name} from {path}", flush=True)
                return value
            except Exception:   # noqa: BLE001 — a truncated part is recomputed
                pass
        value = compute()
        self.dir.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        with open(tmp, "wb") as f:
            pickle.dump(value, f)
        tmp.replace(path)
        return value


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(prog="tooluse-eval", description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--task", required=True)
    ap.add_argument("--methods", default="mee,pcc,norob", help="comma-separated: mee, pcc, norob (default all)")
    ap.add_argument("--runs", type=int, help="keyframe optimizations per method for tool selection (default 20; "
                                             "with --threshold default 0)")
    ap.add_argument("--episodes", type=int, default=100, help="disturbed episodes per plan (default 100)")
    ap.add_argument("--seed", type=int, default=0, help="disturbance seed and first keyframe seed (default 0)")
    ap.add_argument("--plan-seed", type=int, help="plan with this seed instead of the most frequent tool's first run")
    ap.add_argument("--budget-scale", type=float, default=1.0, help="scale the planner's iterations/populations")
    ap.add_argument("--pulses", help="how long each plan step's force acts: comma-separated plan_step, physics_step; "
                                     "the first is the primary reading, the others are run on the same plans and "
                                     "forces and reported beside it (default: the task's disturbance.pulse)")
    ap.add_argument("--workers", type=int, default=2, help="rollout processes of the trajectory optimizer (default 2)")
    ap.add_argument("--per-tool", action="store_true", help="also the per-tool MEE study (paper Fig. 4, reach off)")
    ap.add_argument("--threshold", action="store_true", help="ScissorsHanging: the hook force-threshold test")
    ap.add_argument("--threshold-method", default="auto", choices=("auto", "mee", "pcc", "norob"),
                    help="keyframes of the threshold test (auto: mee if its models exist, else norob)")
    ap.add_argument("--out", default="reports", help="reports directory (default reports/; writes <out>/<task>/)")
    ap.add_argument("--logs-dir", default="logs")
    ap.add_argument("--record", type=int, default=2, help="record this many episodes per method (default 2); "
                                                              "with --threshold: > 0 records every push")
    ap.add_argument("--notes", help="a markdown file appended to 'Where we differ from the paper'")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    command = "tooluse-eval " + " ".join(shlex.quote(a) for a in argv)
    try:
        from ..tasks.spec import load_task

        spec = load_task(args.task)
        methods = _methods(args.methods)
        threshold = args.threshold or spec.name == "ScissorsHanging"
        if args.threshold and spec.name != "ScissorsHanging":
            raise ValueError(f"--threshold is the ScissorsHanging test; {spec.name} is evaluated by disturbed episodes")
        runs = args.runs if args.runs is not None else (0 if threshold else 20)
        if runs < 0:
            raise ValueError(f"--runs must be 0 or more, got {runs}")
        if not threshold and args.episodes < 1:
            raise ValueError(f"--episodes must be at least 1, got {args.episodes}")
        if args.budget_scale <= 0:
            raise ValueError(f"--budget-scale must be positive, got {args.budget_scale}")
        if args.workers < 1:
            raise ValueError(f"--workers must be at least 1, got {args.workers}")
        if args.record < 0:
            raise ValueError(f"--record must be 0 or more, got {args.record}")
        notes = None
        if args.notes:
            p = Path(args.notes)
            if not p.is_file():
                raise FileNotFoundError(f"--notes: no file at {p}")
            notes = p.read_text()
        progress = not args.no_progress
        if not threshold:
            args.pulses = _pulses(args.pulses, spec)
        elif args.pulses:
            raise ValueError("--pulses belongs to the disturbed episodes; the ScissorsHanging threshold test ramps a force")
        out_dir = Path(args.out) / spec.name
        from .report import machine_info

        machine = machine_info()
        t0 = time.perf_counter()
        opts = {"command": command, "task": spec.name, "methods": methods, "runs": runs, "episodes": args.episodes,
                "seed": args.seed, "plan_seed": args.plan_seed, "budget_scale": args.budget_scale,
                "workers": args.workers, "per_tool": args.per_tool, "pulses": args.pulses}
        if threshold:
            return _threshold(spec, methods if runs else [], runs, args, opts, machine, t0, out_dir, notes, progress)
        _check_models(spec.name, methods + (["mee"] if args.per_tool else []), list(spec.tools))
        return _study(spec, methods, runs, args, opts, machine, t0, out_dir, notes, progress)
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        return 130
    except USER_ERRORS as e:
        return user_error("tooluse-eval", e)


def _study(spec, methods, runs, args, opts, machine, t0, out_dir, notes, progress) -> int:
    from ..recording.recorder import Recorder
    from .report import LABEL, write_study_report
    from .study import run_method, run_per_tool

    def recorder_for(method, e):
        if e >= args.record:
            return None
        return Recorder(run_id=f"eval-{spec.name}-{method}-e{e:03d}", logs_dir=args.logs_dir)

    partial = _Partial(out_dir, {k: opts[k] for k in ("task", "runs", "episodes", "seed", "plan_seed", "budget_scale",
                                                      "pulses")})
    results = {}
    for m in methods:
        results[m] = partial.get(f"method-{m}", lambda: run_method(
            spec.name, m, runs=runs, episodes=args.episodes, seed=args.seed, budget_scale=args.budget_scale,
            workers=args.workers, plan_seed=args.plan_seed, pulses=args.pulses, progress=progress,
            recorder_for=recorder_for))
        r = results[m]
        if r.error:
            print(f"{LABEL[m]:6s} failed: {r.error}", file=sys.stderr)
        else:
            s = r.summary
            print(f"{LABEL[m]:6s} {r.plan['tool']:13s} end deviation {s['end_deviation_mean_m']:.3f} ± "
                  f"{s['end_deviation_std_m']:.3f} m, mean-over-steps {s['mean_deviation_mean_m']:.3f} ± "
                  f"{s['mean_deviation_std_m']:.3f} m ({s['episodes']} episodes)", flush=True)
            for pulse, alt in r.readings.items():
                a = alt["summary"]
                print(f"{'':6s} {pulse:13s} end deviation {a['end_deviation_mean_m']:.3f} ± "
                      f"{a['end_deviation_std_m']:.3f} m, lost {a['escaped_fraction']:.0%}", flush=True)
    per_tool = None
    if args.per_tool:
        per_tool = partial.get("per-tool", lambda: run_per_tool(
            spec.name, episodes=args.episodes, seed=args.seed, budget_scale=args.budget_scale, workers=args.workers,
            pulses=args.pulses, progress=progress))
    wall = {"total": time.perf_counter() - t0}
    readme = write_study_report(spec.name, results, out_dir, args=opts, per_tool=per_tool, machine=machine, wall=wall,
                                notes=notes)
    print(f"report      {readme}  (wall time {wall['total']:.0f} s)")
    return 0 if any(r.summary for r in results.values()) else 1


def _threshold(spec, methods, runs, args, opts, machine, t0, out_dir, notes, progress) -> int:
    from ..recording.recorder import Recorder
    from .report import write_threshold_report
    from .study import tool_selection
    from .threshold import run_threshold

    tools = list(spec.tools)
    method = args.threshold_method
    if method == "auto":
        method = "mee" if _models_exist(spec.name, "mee", tools) else "norob"
        if method == "norob":
            print("tooluse-eval: note: no MEE models for the hooks; keyframes from NoRob (any feasible hang)",
                  file=sys.stderr)
    _check_models(spec.name, list(methods) + [method], tools)
    selection = None
    if runs:
        selection = {m: tool_selection(spec.name, m, runs, args.seed, budget_scale=args.budget_scale, progress=progress)
                     for m in methods}

    def recorder_for(hook, direction):
        if args.record <= 0:
            return None
        return Recorder(run_id=f"threshold-{hook}-{direction}", logs_dir=args.logs_dir)

    result = run_threshold(method=method, seed=args.seed, budget_scale=args.budget_scale, progress=progress,
                           recorder_for=recorder_for)
    wall = {"total": time.perf_counter() - t0}
    opts = dict(opts, threshold_method=method, runs=runs)
    readme = write_threshold_report(result, out_dir, args=opts, machine=machine, selection=selection, wall=wall,
                                    notes=notes)
    for h, e in result["hooks"].items():
        if not e["directions"]:
            print(f"{h:14s} no hanging keyframe")
        elif e["held_all"]:
            print(f"{h:14s} held to {result['config']['max_force']:g} N in every direction")
        else:
            print(f"{h:14s} falls at {e['threshold_N']:.1f} N ({e['weakest']})")
    print(f"report      {readme}  (wall time {wall['total']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
