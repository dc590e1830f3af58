"""``tooluse-eval``: the paper's evaluation (§VII) for one task, written to ``reports/<task>/``.

    tooluse-eval --task FishScooping --methods mee,pcc,norob --runs 20 --episodes 100 --seed 0
    tooluse-eval --task TapePulling --plan-seeds 0-7 --sweep --beta-ablation   # 8 plans per method, the grid
    tooluse-eval --task TapePulling --per-tool          # also the per-tool study of Fig. 5 (MEE, reach off)
    tooluse-eval --task ScissorsHanging --threshold     # the force at which hung scissors fall, per hook
    tooluse-eval --task ScissorsHanging --real-world    # Table III in simulation, the camera in the loop (real_world.py)

TapePulling / FishScooping: for each method, ``--runs`` keyframe optimizations (tool-selection
frequencies), then full plans, one per plan seed (``--plan-seeds 0-7`` or ``--plans 8``; without
them one plan with the most frequent tool), and ``--episodes`` open-loop executions of each under the
paper's random forces (the same force sequences for every method and plan), measured as the object's
deviation from the undisturbed execution. The disturbance protocol is docs/protocol.md: one push per
plan step, the task's ``disturbance.duration`` (one control period) at the object's weight; with
``--sweep`` also the task's grid of magnitudes × durations (``disturbance.sweep``,
``--sweep-episodes`` each). Over plans: mean ± 95 % t-interval, and the paired differences MEE − NoRob
and MEE − PCC per plan seed. ``--beta-ablation`` adds MEE plans with β' = 0 (MEE's keyframe) on the
same plan seeds. Writes README.md (the paper's table with ours beside it), results.json (every plan,
reading and episode), trajectories.npz and PNG figures (sweep.png with --sweep); recordings of the
first ``--record`` episodes of each method's first plan go to
``<logs-dir>/eval-<task>-<method>-e<episode>.rrd``. Every finished plan and (plan, reading) is saved
under ``<out>/<task>/.partial/``: run the same command again to resume an interrupted study.

ScissorsHanging (``--threshold``, implied): per hook, its best keyframe (MEE, or NoRob without models)
and the scissors hung there; two protocols: a force ramp 0 → 50 N in fixed directions until they
fall, and (``--impulse``, default on) 100 short random pushes per episode at each level of a force grid,
the threshold being the level at which half the episodes fall. With ``--runs`` also the
tool-selection frequencies of ``--methods``.

``--methods vlm``: a vision-language model chooses the tool (``--runs`` requests, run indices ``--seed`` …;
docs/vlm.md), its confidences are the paper's Table I, and each plan seed plans the chosen tool as NoRob
does. Without an endpoint it says how to configure one and exits 2, before any work.

``--engine ray`` spreads the plans and their episodes over a Ray cluster (``--address``; default a Ray instance
on this machine), ``--chunk`` episodes per task, with the results of the local run; tool selection and the
recorded episodes run in this process (README, "Labelling on a cluster").

One study writes ``<out>/<task>/`` at a time (a second is refused, naming the first's pid). A study in which
a method produced no result, or a summary holds NaN, leaves the previous report alone and writes
``FAILED.md`` beside it (what failed, the command), exit code 1; the next study that succeeds removes it.
"""
from __future__ import annotations

import argparse
import math
import shlex
import sys
import time

from ..cli.args import (SEED_MAX, Parser, add_engine, add_workers, count, existing_file, output_dir, real, seed,
                        seed_list, task_name)
from ..config import USER_ERRORS, user_error
from .parts import Parts as _Partial  # noqa: F401  (the earlier name, kept for callers)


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
    from ..planning.objective import ALL_METHODS

    return _comma_list(text, "--methods", ALL_METHODS, "method")


def _durations(text: str | None, spec, flag: str = "--durations") -> list:
    """``--durations``: comma-separated push durations (named or '10ms'), the first being the primary
    reading (default: the task's configured one)."""
    from .disturbance import ALLOWED_TEXT, configured_pulse, parse_duration

    if text is None:
        return [configured_pulse(spec)]
    out = []
    for item in [t.strip() for t in text.split(",") if t.strip()] or [""]:
        try:
            d = parse_duration(item)
        except ValueError:
            raise ValueError(f"unknown timing {item!r} in {flag}; allowed: {ALLOWED_TEXT}") from None
        if d in out:
            raise ValueError(f"{flag} lists a timing twice: {text}")
        out.append(d)
    return out


def _check_models(task: str, methods: list[str], tools: list[str]) -> None:
    """Fail before any work if a learned model a method needs is missing."""
    from ..metric.query import RobustnessModel

    for m in methods:
        if m in ("norob", "vlm"):   # no learned metric: NoRob scores every feasible keyframe 0; vlm plans as NoRob
            continue
        for t in tools:
            try:
                RobustnessModel.for_pair(task, t, m)
            except FileNotFoundError as e:
                raise FileNotFoundError(f"{e} (needed by method {m} for tool {t}; evaluate without it with "
                                        f"--methods norob, or train: tooluse-train --task {task} --tool {t} --metric {m})") from None


def _check_vlm(methods: list[str]) -> None:
    """Fail before any work if ``vlm`` is asked for and no model is configured (the cache is keyed by the
    model, so without one there is nothing to replay either)."""
    if "vlm" not in methods:
        return
    from ..planning.vlm import VLMNotConfigured, load_vlm_config
    from ..planning.vlm.client import how_to_configure

    cfg = load_vlm_config()
    if not cfg.endpoint.model:
        raise VLMNotConfigured(how_to_configure(cfg))


def _models_exist(task: str, method: str, tools: list[str]) -> bool:
    from ..metric.train import model_path

    return all(model_path(task, t, method).exists() for t in tools)


def parser(argv=None) -> Parser:
    """The command line of ``tooluse-eval`` (``argv``: what the cross-flag checks look at; None: sys.argv)."""
    ap = Parser(prog="tooluse-eval", description=__doc__.split("\n")[0],
                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--task", required=True, type=task_name)
    ap.add_argument("--methods", default="mee,pcc,norob",
                    help="comma-separated: mee, pcc, norob, vlm (default mee,pcc,norob)")
    ap.add_argument("--runs", type=count("runs", minimum=0),
                    help="keyframe optimizations (vlm: requests) per method for tool selection (default 20; with "
                         "--threshold default 0)")
    ap.add_argument("--episodes", type=count("episodes"), default=100,
                    help="disturbed episodes per plan and reading (default 100)")
    ap.add_argument("--seed", type=seed, default=0, help="disturbance seed and first keyframe seed (default 0)")
    ap.add_argument("--plan-seed", type=seed,
                    help="one plan with this seed instead of the most frequent tool's first run")
    ap.add_argument("--plan-seeds", type=seed_list("plans"),
                    help="plan each method once per seed, e.g. 0-7 or 0,3,5 (the scene's and the optimizers' seed); "
                         "every plan is evaluated on the same force sequences")
    ap.add_argument("--plans", type=count("plans"),
                    help="N plans per method: plan seeds --seed … --seed+N-1 (as --plan-seeds)")
    ap.add_argument("--budget-scale", type=real(0, low_open=True, name="budget_scale"), default=1.0,
                    help="scale the planner's iterations/populations")
    ap.add_argument("--durations", help="push durations to read: comma-separated physics_step, control_period, "
                                        "plan_step or a time (10ms); the first is the primary reading, the others are "
                                        "run on the same plans and forces at the weight's magnitude and reported "
                                        "beside it (default: the task's disturbance.duration)")
    ap.add_argument("--pulses", help="the earlier name of --durations")
    ap.add_argument("--sweep", action="store_true", help="also the task's grid (disturbance.sweep: magnitudes x "
                                                         "durations) on the same plans and forces; writes sweep.png")
    ap.add_argument("--sweep-episodes", type=count("episodes"), default=30,
                    help="episodes per grid point of --sweep (default 30)")
    ap.add_argument("--beta-ablation", action="store_true",
                    help="also MEE plans with beta' = 0 on the trajectory (keyframe still MEE-guided), same plan seeds, "
                         "evaluated under the primary reading")
    add_workers(ap, 2, "rollout processes of the trajectory optimizer")
    ap.add_argument("--per-tool", action="store_true", help="also the per-tool MEE study (paper Fig. 5, reach off)")
    ap.add_argument("--threshold", action="store_true", help="ScissorsHanging: the hook force-threshold tests")
    ap.add_argument("--threshold-method", default="auto", choices=("auto", "mee", "pcc", "norob"),
                    help="keyframes of the threshold test (auto: mee if its models exist, else norob)")
    ap.add_argument("--no-ramp", action="store_true", help="ScissorsHanging: skip the quasi-static ramp protocol")
    ap.add_argument("--no-impulse", action="store_true", help="ScissorsHanging: skip the impulse protocol")
    ap.add_argument("--impulse-episodes", type=count("episodes"),
                    help="ScissorsHanging: episodes per force level of the impulse protocol (default: the task's "
                         "disturbance.impulse.episodes)")
    ap.add_argument("--out", type=output_dir, default="reports",
                    help="reports directory (default reports/; writes <out>/<task>/)")
    ap.add_argument("--logs-dir", type=output_dir, default="logs")
    ap.add_argument("--record", type=count("record", minimum=0), default=2,
                    help="record this many episodes per method (default 2); with --threshold: > 0 records every ramp push")
    ap.add_argument("--notes", type=existing_file, help="a markdown file appended to 'Where we differ from the paper'")
    ap.add_argument("--no-progress", action="store_true")
    add_engine(ap, argv, "episodes")

    @ap.check
    def _derived_seeds(a):
        # keyframe runs use seeds --seed … --seed+runs-1, --plans the plan seeds --seed … --seed+plans-1
        for flag, n in (("--runs", a.runs), ("--plans", a.plans)):
            if n and a.seed + n - 1 > SEED_MAX:
                return (f"--seed {a.seed} with {flag} {n} uses seeds up to {a.seed + n - 1}, beyond numpy's range "
                        f"[0, {SEED_MAX}]")
        return None

    return ap


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # --- issue 26: the real-world experiment in simulation, perception in the loop (evaluation/real_world.py) ---
    if "--real-world" in argv:
        from .real_world import main as real_world_main

        return real_world_main([a for a in argv if a != "--real-world"])
    # --- end issue 26 ---
    try:
        args = parser(argv).parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)
    command = "tooluse-eval " + " ".join(shlex.quote(a) for a in argv)
    try:
        from ..tasks.spec import load_task

        spec = load_task(args.task)
        methods = _methods(args.methods)
        threshold = args.threshold or spec.name == "ScissorsHanging"
        if args.threshold and spec.name != "ScissorsHanging":
            raise ValueError(f"--threshold is the ScissorsHanging test; {spec.name} is evaluated by disturbed episodes")
        runs = args.runs if args.runs is not None else (0 if threshold else 20)
        if args.pulses and args.durations:
            raise ValueError("--pulses is the earlier name of --durations: give one of them")
        flag = "--pulses" if args.pulses else "--durations"
        args.durations = args.durations or args.pulses
        if sum(x is not None for x in (args.plan_seed, args.plan_seeds, args.plans)) > 1:
            raise ValueError("give one of --plan-seed, --plan-seeds, --plans")
        plan_seeds = None
        if args.plan_seeds is not None:
            plan_seeds = list(args.plan_seeds)
        elif args.plans is not None:
            plan_seeds = list(range(args.seed, args.seed + args.plans))
        notes = args.notes.read_text() if args.notes else None
        progress = not args.no_progress
        if not threshold:
            args.durations = _durations(args.durations, spec, flag)
            if args.beta_ablation and "mee" not in methods:
                raise ValueError("--beta-ablation compares MEE plans with beta' = 0 against MEE's: include mee in --methods")
        else:
            for name, given in (("--pulses", args.pulses), ("--durations", args.durations), ("--sweep", args.sweep),
                                ("--beta-ablation", args.beta_ablation), ("--plan-seeds", plan_seeds)):
                if given:
                    raise ValueError(f"{name} belongs to the disturbed episodes; the ScissorsHanging threshold test "
                                     "hangs the scissors and pushes them")
            if args.no_ramp and args.no_impulse:
                raise ValueError("--no-ramp and --no-impulse leave no threshold protocol to run")
        out_dir = args.out / spec.name
        from ..machine import machine_info

        machine = machine_info()
        t0 = time.perf_counter()
        opts = {"command": command, "task": spec.name, "methods": methods, "runs": runs, "episodes": args.episodes,
                "seed": args.seed, "plan_seed": args.plan_seed, "plan_seeds": plan_seeds, "budget_scale": args.budget_scale,
                "workers": args.workers, "per_tool": args.per_tool, "durations": None if threshold else args.durations,
                "sweep": args.sweep, "sweep_episodes": args.sweep_episodes if args.sweep else None,
                "beta_ablation": args.beta_ablation}
        if threshold:
            if args.engine != "local":
                raise ValueError("--engine ray spreads the disturbed-episode studies (TapePulling, FishScooping); the "
                                 "ScissorsHanging threshold test runs on the local engine")
            _check_vlm(methods if runs else [])
            return _threshold(spec, methods if runs else [], runs, args, opts, machine, t0, out_dir, notes, progress)
        _check_models(spec.name, methods + (["mee"] if args.per_tool else []), list(spec.tools))
        _check_vlm(methods)
        from ..cli.args import cores
        from ..engines import make_engine

        # a Ray instance started for the study has this machine's cores; a plan keeps --workers of them
        with make_engine(args.engine, workers=cores(), address=args.address, chunk=args.chunk) as engine:
            return _study(spec, methods, runs, plan_seeds, args, opts, machine, t0, out_dir, notes, progress, engine)
    except KeyboardInterrupt:
        print("\ninterrupted (finished parts are kept: run the same command again to resume)", file=sys.stderr)
        return 130
    except USER_ERRORS as e:
        return user_error("tooluse-eval", e)


def _nan_fields(summary: dict) -> list[str]:
    return [k for k, v in summary.items() if isinstance(v, float) and math.isnan(v)]


def study_failures(results: dict, per_tool: dict | None = None) -> list[str]:
    """Why a study's report must not replace the previous one: a method (or a tool of the per-tool study)
    without any result, and every summary of an evaluated plan that holds NaN (all its episodes
    diverged). Plan seeds that failed while others of the method were evaluated are results: the report
    counts them."""
    from .study import LABEL

    out = []
    groups = [(LABEL.get(m, m), r) for m, r in results.items()]
    groups += [(f"per tool, {t}", r) for t, r in (per_tool or {}).items()]
    for label, r in groups:
        if r.first_error:
            out.append(f"{label}: {r.first_error}")
        for p in r.evaluated:
            for kind, d in (("reading", p.readings), ("sweep point", p.sweep)):
                for key, v in d.items():
                    bad = _nan_fields(v["summary"])
                    if bad:
                        more = f" and {len(bad) - 1} more" if len(bad) > 1 else ""
                        out.append(f"{label}, plan seed {p.seed}, {kind} {key}: summary holds NaN ({bad[0]}{more}; "
                                   f"{v['summary'].get('diverged', '?')} episodes diverged)")
    return out


def threshold_failures(result: dict) -> list[str]:
    """The threshold test's counterpart of :func:`study_failures`: a hook whose impulse test failed, and NaN
    among the thresholds and fall fractions."""
    out = []
    for h, e in result["hooks"].items():
        imp = e.get("impulse") or {}
        if imp.get("error"):
            out.append(f"{h}: impulse protocol: {imp['error']}")
        values = {"ramp threshold": e.get("threshold_N"), "impulse threshold": imp.get("threshold_N")}
        values.update({f"fall fraction {i}": f for i, f in enumerate(imp.get("fall_fraction") or [])})
        bad = [k for k, v in values.items() if isinstance(v, float) and math.isnan(v)]
        if bad:
            out.append(f"{h}: {', '.join(bad)} NaN")
    return out


def _fail(out_dir, task: str, problems: list[str], command: str) -> int:
    from ..datasets.files import write_failure_note

    note = write_failure_note(out_dir, f"tooluse-eval {task} failed", [*problems, f"command: `{command}`"])
    for p in problems:
        print(f"tooluse-eval: failed: {p}", file=sys.stderr)
    print(f"failed      {note} (the report beside it is the last that succeeded, if any; not replaced)",
          file=sys.stderr)
    return 1


def _print_method(name: str, r) -> None:
    from .report import share_interval
    from .study import over_plans

    if r.first_error and not r.evaluated:
        print(f"{name:12s} failed: {r.first_error}", file=sys.stderr)
        return
    if len(r.evaluated) >= 2:
        o = over_plans(r)
        print(f"{name:12s} {o['end']['n']} plans: end deviation {o['end']['mean']:.4f} ± {o['end']['ci']:.4f} m "
              f"(95 % CI over plans), lost {share_interval(o['lost_share'])}", flush=True)
    else:
        s = r.summary
        print(f"{name:12s} {r.plan['tool']:13s} end deviation {s['end_deviation_mean_m']:.3f} ± "
              f"{s['end_deviation_std_m']:.3f} m, mean-over-steps {s['mean_deviation_mean_m']:.3f} ± "
              f"{s['mean_deviation_std_m']:.3f} m ({s['episodes']} episodes)", flush=True)
    for label, alt in r.readings.items():
        a = alt["summary"]
        print(f"{'':12s} {label:13s} end deviation {a['end_deviation_mean_m']:.3f} ± "
              f"{a['end_deviation_std_m']:.3f} m, lost {a['escaped_fraction']:.0%} (shown plan)", flush=True)
    for p in r.plans:
        if p.error:
            print(f"{'':12s} plan seed {p.seed} failed: {p.error}", file=sys.stderr)


def _study(spec, methods, runs, plan_seeds, args, opts, machine, t0, out_dir, notes, progress, engine=None) -> int:
    from ..datasets.files import OutputLock

    with OutputLock(out_dir / "README.md", "report"):   # one study writes a report folder at a time
        return _study_locked(spec, methods, runs, plan_seeds, args, opts, machine, t0, out_dir, notes, progress, engine)


def _study_locked(spec, methods, runs, plan_seeds, args, opts, machine, t0, out_dir, notes, progress, engine=None) -> int:
    from ..datasets.files import clear_failure_note
    from ..recording.recorder import Recorder
    from .disturbance import configured_protocol
    from .parts import Parts
    from .report import write_study_report
    from .study import LABEL, run_method, run_per_tool

    def recorder_for(method, e):
        if e >= args.record:
            return None
        return Recorder(run_id=f"eval-{spec.name}-{method}-e{e:03d}", logs_dir=args.logs_dir)

    protocol = configured_protocol(spec)
    sweep = []
    if args.sweep:
        if protocol.sweep is None:
            raise ValueError(f"{spec.file}: key 'disturbance.sweep' is missing; --sweep needs its magnitudes and durations")
        sweep = protocol.sweep.readings()
    parts = Parts(out_dir, {"task": spec.name, "budget_scale": args.budget_scale})
    selections = {}
    if "vlm" in methods:
        # first: a failing endpoint or an invalid answer stops the study (one line, exit 2) before hours of
        # planning; answers come from the VLM's own cache when it holds them (keyed by the model, unlike parts)
        from ..planning.vlm import format_table, vlm_selection

        selections["vlm"] = vlm_selection(spec.name, max(runs, 1), args.seed)
        print(format_table(spec.name, selections["vlm"]), flush=True)
    results = {}
    variants = list(methods) + (["mee_beta0"] if args.beta_ablation else [])
    for m in variants:
        ablation = m == "mee_beta0"
        results[m] = run_method(
            spec.name, m, runs=0 if ablation else runs, episodes=args.episodes, seed=args.seed,
            budget_scale=args.budget_scale, workers=args.workers,
            plan_seed=args.plan_seed if args.plan_seed is not None else
            (results["mee"].shown.seed if ablation and not plan_seeds and results["mee"].shown else None),
            plan_seeds=plan_seeds, durations=args.durations[:1] if ablation else args.durations,
            sweep=[] if ablation else sweep, sweep_episodes=args.sweep_episodes, parts=parts, progress=progress,
            recorder_for=None if ablation else recorder_for, selection=selections.get(m), engine=engine,
            recorded=args.record)
        _print_method(LABEL.get(m, m), results[m])
    per_tool = None
    if args.per_tool:
        per_tool = run_per_tool(spec.name, episodes=args.episodes, seed=args.seed, budget_scale=args.budget_scale,
                                workers=args.workers, durations=args.durations, parts=parts, progress=progress,
                                engine=engine)
    wall = {"total": time.perf_counter() - t0}
    problems = study_failures(results, per_tool)
    if problems:
        return _fail(out_dir, spec.name, problems, opts["command"])
    readme = write_study_report(spec.name, results, out_dir, args=opts, per_tool=per_tool, machine=machine, wall=wall,
                                notes=notes, sweep=protocol.sweep if args.sweep else None)
    clear_failure_note(out_dir)
    print(f"report      {readme}  (wall time {wall['total']:.0f} s)")
    return 0


def _threshold(spec, methods, runs, args, opts, machine, t0, out_dir, notes, progress) -> int:
    from ..datasets.files import OutputLock

    tools = list(spec.tools)
    method = args.threshold_method
    if method == "auto":
        method = "mee" if _models_exist(spec.name, "mee", tools) else "norob"
        if method == "norob":
            print("tooluse-eval: note: no MEE models for the hooks; keyframes from NoRob (any feasible hang)",
                  file=sys.stderr)
    _check_models(spec.name, list(methods) + [method], tools)
    with OutputLock(out_dir / "README.md", "report"):   # one study writes a report folder at a time
        return _threshold_locked(spec, methods, runs, method, args, opts, machine, t0, out_dir, notes, progress)


def _threshold_locked(spec, methods, runs, method, args, opts, machine, t0, out_dir, notes, progress) -> int:
    from ..datasets.files import clear_failure_note
    from ..recording.recorder import Recorder
    from .report import write_threshold_report
    from .study import tool_selection
    from .threshold import run_threshold

    selection = None
    if runs:
        got = {}
        if "vlm" in methods:   # first, as in the study: a failing endpoint stops before any keyframe search
            from ..planning.vlm import format_table, vlm_selection

            got["vlm"] = vlm_selection(spec.name, runs, args.seed)
            print(format_table(spec.name, got["vlm"]), flush=True)
        selection = {m: got[m] if m in got else
                     tool_selection(spec.name, m, runs, args.seed, budget_scale=args.budget_scale, progress=progress)
                     for m in methods}

    def recorder_for(hook, direction):
        if args.record <= 0:
            return None
        return Recorder(run_id=f"threshold-{hook}-{direction}", logs_dir=args.logs_dir)

    from dataclasses import replace

    from .parts import Parts
    from .threshold import load_threshold_config

    config, impulse = load_threshold_config(spec)
    if args.impulse_episodes is not None:
        impulse = replace(impulse, episodes=args.impulse_episodes)
    parts = Parts(out_dir, {"task": spec.name, "budget_scale": args.budget_scale})
    result = run_threshold(method=method, seed=args.seed, budget_scale=args.budget_scale, config=config,
                           impulse=impulse, ramp=not args.no_ramp, impulse_test=not args.no_impulse, parts=parts,
                           progress=progress, recorder_for=recorder_for)
    wall = {"total": time.perf_counter() - t0}
    opts = dict(opts, threshold_method=method, runs=runs, impulse_episodes=impulse.episodes)
    problems = threshold_failures(result)
    if problems:
        return _fail(out_dir, spec.name, problems, opts["command"])
    readme = write_threshold_report(result, out_dir, args=opts, machine=machine, selection=selection, wall=wall,
                                    notes=notes)
    clear_failure_note(out_dir)
    for h, e in result["hooks"].items():
        if e["keyframe"]["obj_state"] is None:
            print(f"{h:14s} no hanging keyframe")
            continue
        if "ramp" in result["protocols"]:
            if e["held_all"]:
                print(f"{h:14s} ramp: held to {result['config']['max_force']:g} N in every direction")
            else:
                print(f"{h:14s} ramp: falls at {e['threshold_N']:.1f} N ({e['weakest']})")
        imp = e.get("impulse")
        if imp and "fall_fraction" in imp:
            thr = imp["threshold_N"]
            what = {"held": "fewer than half fall at any level", "at_or_below_first": f"≤ {thr:g} N (half fall at the "
                    "first level)", "interpolated": f"half fall at {thr:.1f} N"}[imp["threshold_kind"]]
            print(f"{h:14s} impulse: {what}; fall fractions " + " ".join(f"{x:.2f}" for x in imp["fall_fraction"]))
    print(f"report      {readme}  (wall time {wall['total']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
