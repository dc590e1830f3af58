"""Reports of the evaluation stage: ``reports/<task>/README.md`` (markdown), PNG figures (matplotlib,
Agg backend) and ``results.json`` (the raw numbers), beside the paper's figures.

Figures of the planning study: ``trajectories.png`` (per method: the object's disturbed paths in red over
a top view of the tool at the plan's start and end, the undisturbed path in black; the paper's Fig. 5),
``deviations.png`` (distributions of the end-point and mean-over-steps deviation per method, the paper's
mean ± std beside them) and, with the per-tool study, ``tools.png`` (the paper's Fig. 4).
"""
from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from ..geometry.registry import load_tool
from ..tasks.spec import load_task
from .disturbance import PULSE_TEXT

PAPER_DEVIATION_M = {
    "TapePulling": {"mee": (0.054, 0.021), "pcc": (0.237, 0.136), "norob": (0.261, 0.136)},
    "FishScooping": {"mee": (0.190, 0.267), "pcc": (0.761, 0.649), "norob": (1.463, 0.322)},
}
"""Paper Table II: average positional deviation (m, mean ± std) of the object under random forces."""
PAPER_TOOLS = {
    "TapePulling": {"mee": "umbrella", "pcc": "umbrella", "norob": "umbrella"},
    "FishScooping": {"mee": "shovel"},   # PCC and NoRob "vary in their selections"
}
"""Paper §VII-B: the tool each method selects (where the paper says)."""
PAPER_PER_TOOL_ORDER = {"TapePulling": ["cloth_hanger", "umbrella", "mug_tree"],
                        "FishScooping": ["fish_slice", "wide_shovel", "shovel"]}
"""Paper Fig. 4: tools by increasing robustness (with MEE, best configuration, reach ignored)."""
LABEL = {"mee": "MEE", "pcc": "PCC", "norob": "NoRob"}


# ---------------------------------------------------------------------------------------------- #
# Machine
# ---------------------------------------------------------------------------------------------- #
def machine_line() -> str:
    """One line for a benchmark's output: CPU, cores and the load average (the machine is shared)."""
    m = machine_info()
    try:
        load = "load %.2f %.2f %.2f" % os.getloadavg()
    except OSError:
        load = "load ?"
    return f"{m['cpu'] or platform.machine()}, {m['cores']} cores, {load} (shared machine)"


def machine_info() -> dict:
    """CPU, cores, OS and package versions of this run."""
    from importlib import metadata

    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {}
    for pkg in ("numpy", "torch", "sapien", "mani-skill", "cma", "maniskill-tooluse"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
            "versions": versions, "load_average_at_start": None if load is None else [round(x, 2) for x in load],
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z")}


# ---------------------------------------------------------------------------------------------- #
# Figures
# ---------------------------------------------------------------------------------------------- #
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _draw_body_top(ax, body, pose, color, alpha, zorder=1):
    """A body's triangles projected on the world x-y plane (top view)."""
    from matplotlib.collections import PolyCollection

    v, f = body.mesh(body.fk(pose)[0])
    ax.add_collection(PolyCollection(v[f][:, :, :2], facecolors=color, edgecolors="none", alpha=alpha, zorder=zorder))
    return v[:, :2]


def _draw_fixtures_top(ax, task: str):
    """Fixtures other than the table (FishScooping's block) as hatched outlines."""
    scene = load_task(task).section("scene")
    block = scene.node("block", optional=True)
    if block is not None:
        c = block.req("center", "vec", length=3)
        h = block.req("half_size", "vec", length=3)
        ax.add_patch(_rect(c[0] - h[0], c[1] - h[1], 2 * h[0], 2 * h[1]))


def _table_rect(x, y, w, h):
    from matplotlib.patches import Rectangle

    return Rectangle((x, y), w, h, facecolor="none", edgecolor="0.6", ls="--", lw=0.8, zorder=0)


def _rect(x, y, w, h):
    from matplotlib.patches import Rectangle

    return Rectangle((x, y), w, h, facecolor="none", edgecolor="0.3", hatch="///", lw=0.8, zorder=0)


def plot_paths(runs: dict, task: str, path: Path, title: str) -> Path | None:
    """Top-view panels (one per key of ``runs``: method or tool) of the disturbed object paths."""
    ok = {k: r for k, r in runs.items() if r.reference is not None}
    if not ok:
        return None
    plt = _plt()
    # limits first: the figure's height follows the panels' aspect ratio. The view ends 10 cm beyond
    # the table: an object pushed off the table goes on sliding on the floor, metres away.
    table = load_task(task).section("scene").node("table")
    (tx0, tx1), (ty0, ty1) = table.range("x"), table.range("y")
    table_lo, table_hi = np.array([tx0, ty0]) - 0.1, np.array([tx1, ty1]) + 0.1
    limits = {}
    for key, r in ok.items():
        body = load_tool(r.plan["tool"])
        tool_xy = np.concatenate([body.mesh(body.fk(p)[0])[0][:, :2] for p in r.tool_poses])
        allp = np.concatenate([r.reference] + list(r.paths))[:, :2]
        allp = allp[np.isfinite(allp).all(axis=1)]
        lo = np.maximum(np.minimum(allp.min(0), tool_xy.min(0)), table_lo)
        hi = np.minimum(np.maximum(allp.max(0), tool_xy.max(0)), table_hi)
        limits[key] = (lo - 0.03, hi + 0.03)
    aspect = max((hi[1] - lo[1]) / (hi[0] - lo[0]) for lo, hi in limits.values())
    w = 4.6
    fig, axes = plt.subplots(1, len(ok), figsize=(w * len(ok), float(np.clip(w * aspect, 2.2, 7.0)) + 1.3), squeeze=False)
    for ax, (key, r) in zip(axes[0], ok.items()):
        body = load_tool(r.plan["tool"])
        _draw_body_top(ax, body, r.tool_poses[0], "0.75", 0.35)
        _draw_body_top(ax, body, r.tool_poses[1], "0.35", 0.45, zorder=2)
        _draw_fixtures_top(ax, task)
        for p in r.paths:
            ax.plot(p[:, 0], p[:, 1], color="red", lw=0.6, alpha=0.35, zorder=3)
            ax.plot(p[-1, 0], p[-1, 1], ".", color="darkred", ms=2.5, zorder=4)
        ax.plot(r.reference[:, 0], r.reference[:, 1], color="black", lw=1.6, zorder=5, label="undisturbed")
        ax.plot(*r.reference[0, :2], "o", color="black", ms=4, zorder=6)
        lo, hi = limits[key]
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.add_patch(_table_rect(tx0, ty0, tx1 - tx0, ty1 - ty0))
        s = r.summary
        name = LABEL.get(key, key) + (f": {r.plan['tool']}" if key != r.plan["tool"] else "")
        off = sum(1 for p in r.paths if not ((p[:, :2] >= table_lo) & (p[:, :2] <= table_hi)).all())
        ax.set_title(f"{name}\nend deviation {s['end_deviation_mean_m']:.3f} ± {s['end_deviation_std_m']:.3f} m "
                     f"({s['episodes']} ep." + (f"; {off} leave the view" if off else "") + ")", fontsize=9)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.grid(alpha=0.2)
    axes[0][0].legend(loc="best", fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_deviations(runs: dict, task: str, path: Path) -> Path | None:
    """Violin + box plots of the end-point and mean-over-steps deviations per method, with the paper's
    mean ± std (Table II) as a black error bar beside each method."""
    ok = {k: r for k, r in runs.items() if r.episodes}
    if not ok:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(9, 4))
    paper = PAPER_DEVIATION_M.get(task, {})
    for ax, field, label in ((axes[0], "end_m", "end-point deviation (m)"), (axes[1], "mean_m", "mean-over-steps deviation (m)")):
        data = [np.array([e[field] for e in r.episodes]) for r in ok.values()]
        pos = np.arange(1, len(data) + 1)
        vp = ax.violinplot(data, pos, showextrema=False, widths=0.7)
        for b in vp["bodies"]:
            b.set_facecolor("tab:red")
            b.set_alpha(0.3)
        ax.boxplot(data, positions=pos, widths=0.2, showfliers=True, flierprops={"markersize": 2})
        for i, k in enumerate(ok):
            if k in paper:
                m, sd = paper[k]
                ax.errorbar(pos[i] + 0.38, m, yerr=sd, fmt="s", color="black", ms=4, capsize=3,
                            label="paper (mean ± std)" if i == 0 else None)
        ax.set_xticks(pos, [f"{LABEL.get(k, k)}\n{r.plan['tool']}" for k, r in ok.items()])
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    if paper:
        axes[0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{task}: deviation from the undisturbed execution", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------------------------- #
# Markdown helpers
# ---------------------------------------------------------------------------------------------- #
def _pm(m, s, digits=3):
    if m is None or not np.isfinite(m):
        return "—"
    return f"{m:.{digits}f} ± {s:.{digits}f}"


def _table(header: list, rows: list) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(out)


def _fmt_value(v):
    return "—" if v is None else f"{v:.4g}"


PULSE_SHORT = {"plan_step": "force for a whole plan step", "physics_step": "force for one physics step"}


def _lost(summary: dict) -> str:
    return f"{round(summary['escaped_fraction'] * summary['episodes'])}/{summary['episodes']}"


def _order(values: dict) -> str:
    """"MEE < PCC = NoRob": methods by increasing value, equal values (to 1e-9) joined by "="."""
    ks = sorted(values, key=lambda k: values[k])
    out = LABEL.get(ks[0], ks[0])
    for a, b in zip(ks, ks[1:]):
        out += (" = " if abs(values[b] - values[a]) <= 1e-9 else " < ") + LABEL.get(b, b)
    return out


def _primary_pulse(runs: dict) -> str | None:
    return next((r.plan["pulse"] for r in runs.values() if r.plan and r.plan.get("pulse")), None)


def _alt_pulses(runs: dict) -> list:
    out = []
    for r in runs.values():
        out += [p for p in r.readings if p not in out]
    return out


# ---------------------------------------------------------------------------------------------- #
# Planning study report
# ---------------------------------------------------------------------------------------------- #
def differences(task: str, runs: dict, args: dict, per_tool: dict | None) -> list[str]:
    """Measured differences from the paper, each with the reason where this run shows it."""
    out = []
    paper = PAPER_DEVIATION_M.get(task, {})
    done = {k: r for k, r in runs.items() if r.summary}
    out.append("**Execution.** The plans are executed with direct control of the tool (the kinematic tool "
               "follows the plan's tool poses; the Panda is parked and does not take part), open loop. The "
               "paper executes its plans with the robot; tracking errors of the arm are absent here.")
    primary = _primary_pulse(runs) or "plan_step"
    out.append(f"**Force timing.** One disturbance per plan step (100 steps); primary reading: {PULSE_TEXT[primary]} "
               "(the executor runs at 100 Hz, physics at 500 Hz; a plan step lasts duration/100, 20–30 ms). The paper "
               "gives one force per execution step and no duration."
               + (" Other readings on the same plans and forces: " + "; ".join(PULSE_TEXT[p] for p in _alt_pulses(runs)) + "."
                  if _alt_pulses(runs) else ""))
    for k, r in runs.items():
        if r.error:
            out.append(f"**{LABEL.get(k, k)} has no result:** {r.error}")
    if len(done) >= 2 and all(k in paper for k in done):
        readings = [("", {k: r.summary for k, r in done.items()})]
        readings += [(f", {PULSE_SHORT[p]}", {k: r.readings[p]["summary"] for k, r in done.items() if p in r.readings})
                     for p in _alt_pulses(done)]
        for tag, sums in readings:
            if len(sums) < 2:
                continue
            ours = _order({k: s["end_deviation_mean_m"] for k, s in sums.items()})
            theirs = _order({k: paper[k][0] for k in sums})
            if ours == theirs:
                out.append(f"**Ordering{tag}.** Same as the paper: {ours} (end-point deviation).")
            else:
                out.append(f"**Ordering differs{tag}.** Ours (end-point deviation): {ours}; paper: {theirs}.")
            ratios = [f"{LABEL[k]} {s['end_deviation_mean_m'] / paper[k][0]:.2g}×" for k, s in sums.items()]
            out.append(f"**Magnitudes{tag}** (our end-point mean / the paper's mean): " + ", ".join(ratios) + ".")
    for k, r in done.items():
        want = PAPER_TOOLS.get(task, {}).get(k)
        if want and r.plan["tool"] != want:
            out.append(f"**Tool.** {LABEL[k]}'s plan uses {r.plan['tool']}; the paper's {LABEL[k]} selects {want}.")
        if r.selection and want and r.selection["frequency"].get(want, 0) < len(r.selection["runs"]):
            f = r.selection["frequency"]
            out.append(f"**Tool selection.** {LABEL[k]} chose {want} in {f.get(want, 0)} of "
                       f"{len(r.selection['runs'])} keyframe runs (paper: always).")
        if r.plan and not r.plan.get("reference_success", True):
            out.append(f"**{LABEL[k]}'s undisturbed execution does not succeed** (the task's success test at the "
                       f"end of the plan is false; object ends at {np.round(r.plan['reference_final_com'], 3).tolist()} m): "
                       "deviations then measure how disturbances change a failing motion.")
        s = r.summary
        if s and s["escaped_fraction"] > 0:
            end = np.array([e["end_m"] for e in r.episodes], float)
            lost = np.array([bool(e["escaped"]) for e in r.episodes])
            share = float(end[lost].sum() / end.sum()) if end.sum() > 0 else 0.0
            out.append(f"**{LABEL[k]}:** the object ends outside the tool's escape region in "
                       f"{round(s['escaped_fraction'] * s['episodes'])} of {s['episodes']} episodes (it was lost); "
                       f"those episodes make up {share:.0%} of the summed end-point deviation.")
        if r.plan and r.plan.get("undisturbed_repeat_max_deviation_m", 0) != 0:
            out.append(f"**Determinism:** an undisturbed repeat of {LABEL[k]}'s plan deviated by "
                       f"{r.plan['undisturbed_repeat_max_deviation_m']:.2e} m (expected 0).")
    if args.get("budget_scale", 1.0) != 1.0:
        out.append(f"**Trajectory budget scaled by {args['budget_scale']}** (VP-STO iterations and population: "
                   f"not the paper's 50 × 100; the keyframe search keeps the paper's 20 × 100). Chosen to fit the "
                   "study into one work period on 2 cores: the full VP-STO budget costs ≈ 4× the plan times below.")
    if args.get("episodes", 100) != 100 or args.get("runs", 20) not in (20, None):
        out.append(f"**Counts:** {args.get('episodes')} episodes and {args.get('runs')} keyframe runs per method "
                   "(paper: 100 and 20).")
    if per_tool:
        done_t = {t: r for t, r in per_tool.items() if r.summary}
        order = sorted(done_t, key=lambda t: -done_t[t].summary["end_deviation_mean_m"])
        want = [t for t in PAPER_PER_TOOL_ORDER.get(task, []) if t in done_t]
        if order and want:
            same = order == want
            out.append(f"**Per-tool robustness (MEE, reach off)** by increasing robustness: {', '.join(order)}; "
                       f"paper (Fig. 4): {', '.join(want)}" + (" — same." if same else " — differs."))
    out.append("**Metric definition.** The paper says \"average positional deviation\" without saying at which "
               "time; we report the end-point deviation as the primary number and the time average as the "
               "secondary one.")
    return out


def write_study_report(task: str, runs: dict, out_dir: Path, *, args: dict, per_tool: dict | None = None,
                       machine: dict | None = None, wall: dict | None = None, notes: str | None = None) -> Path:
    """Write README.md, results.json, trajectories.npz and the figures to ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    machine = machine or machine_info()
    results = {"task": task, "args": args, "machine": machine, "wall_seconds": wall or {},
               "paper": {"deviation_m": PAPER_DEVIATION_M.get(task), "tools": PAPER_TOOLS.get(task)},
               "methods": {k: r.to_json() for k, r in runs.items()},
               "per_tool": None if per_tool is None else {t: r.to_json() for t, r in per_tool.items()}}
    (out_dir / "results.json").write_text(json.dumps(results, indent=1, default=_json_default))
    arrays = {}
    for group, d in (("method", runs), ("tool", per_tool or {})):
        for k, r in d.items():
            if r.reference is not None:
                arrays[f"{group}_{k}_reference"] = r.reference.astype(np.float32)
                arrays[f"{group}_{k}_paths"] = _stack_padded(r.paths)
                arrays[f"{group}_{k}_tool_poses"] = r.tool_poses
    np.savez_compressed(out_dir / "trajectories.npz", **arrays)
    plot_paths(runs, task, out_dir / "trajectories.png",
               f"{task}: object paths under random forces (red), undisturbed (black)\ntool at the plan's start (light) and end (dark), top view")
    plot_deviations(runs, task, out_dir / "deviations.png")
    if per_tool:
        plot_paths(per_tool, task, out_dir / "tools.png",
                   f"{task}: MEE plan per tool (reach ignored)\nobject paths under random forces (red), undisturbed (black)")

    spec = load_task(task)
    paper = PAPER_DEVIATION_M.get(task, {})
    methods = list(runs)
    lines = [f"# {task}: robustness of the planned manipulation under random force disturbances", ""]
    lines.append(f"Generated by `{args.get('command', 'tooluse-eval')}` on {machine['date']} "
                 f"(paper §VII-C, Table II; raw numbers in [`results.json`](results.json)).")
    lines += ["", "## Result", ""]
    header = [""] + [LABEL.get(m, m) for m in methods]
    rows = [["Paper: average positional deviation (m)"] + [_pm(*paper[m]) if m in paper else "—" for m in methods]]
    rows.append(["**Ours: end-point deviation (m)**"] + [
        _pm(r.summary["end_deviation_mean_m"], r.summary["end_deviation_std_m"]) if r.summary else "—" for r in runs.values()])
    rows.append(["Ours: mean-over-steps deviation (m)"] + [
        _pm(r.summary["mean_deviation_mean_m"], r.summary["mean_deviation_std_m"]) if r.summary else "—" for r in runs.values()])
    for pulse in _alt_pulses(runs):
        rows.append([f"Ours, {PULSE_SHORT[pulse]}: end-point deviation (m)"] + [
            _pm(r.readings[pulse]["summary"]["end_deviation_mean_m"], r.readings[pulse]["summary"]["end_deviation_std_m"])
            if pulse in r.readings else "—" for r in runs.values()])
        rows.append([f"Ours, {PULSE_SHORT[pulse]}: episodes with the object lost"] + [
            _lost(r.readings[pulse]["summary"]) if pulse in r.readings else "—" for r in runs.values()])
    rows.append(["Tool of the evaluated plan (paper's choice)"] + [
        (r.plan["tool"] if r.plan else "—") + (f" ({PAPER_TOOLS.get(task, {}).get(m)})" if PAPER_TOOLS.get(task, {}).get(m) else "")
        for m, r in runs.items()])
    rows.append(["Keyframe robustness value of the plan"] + [_fmt_value(r.plan["keyframe_value"]) if r.plan else "—" for r in runs.values()])
    rows.append(["Undisturbed execution succeeds"] + [
        ("yes" if r.plan["reference_success"] else "no") if r.plan and "reference_success" in r.plan else "—" for r in runs.values()])
    rows.append(["Episodes with the object lost (ends outside the tool's escape region)"] + [
        _lost(r.summary) if r.summary else "—" for r in runs.values()])
    lines.append(_table(header, rows))
    primary = _primary_pulse(runs)
    if primary:
        lines += ["", f"Primary reading (bold): {PULSE_TEXT[primary]}."]
        for pulse in _alt_pulses(runs):
            lines.append(f"Second reading ({PULSE_SHORT[pulse]}): {PULSE_TEXT[pulse]} — the same plans, reference "
                         "executions and force sequences.")
    errs = [f"- {LABEL.get(m, m)}: {r.error}" for m, r in runs.items() if r.error]
    if errs:
        lines += ["", "Failures:", ""] + errs
    lines += ["", "![deviations](deviations.png)", "", "![trajectories](trajectories.png)", ""]

    lines += ["## Tool selection", ""]
    sel = {m: r.selection for m, r in runs.items() if r.selection}
    if sel:
        n = max(len(s["runs"]) for s in sel.values())
        lines.append(f"{n} keyframe optimizations per method (seeds {args.get('seed', 0)} … {args.get('seed', 0) + n - 1}; "
                     "each seed also draws the object's start). Counts of the chosen tool:")
        lines.append("")
        cols = list(spec.tools) + ["none feasible"]
        lines.append(_table(["Method"] + cols, [[LABEL.get(m, m)] + [s["frequency"].get(c, 0) for c in cols]
                                               for m, s in sel.items()]))
        lines += ["", "Best keyframe value per tool (mean ± std over the runs in which that tool had a feasible "
                  "keyframe; max; feasible runs). MEE/PCC values are the learned unified robustness of the method; "
                  "NoRob scores every feasible keyframe 0.", ""]
        rows = []
        for m, s in sel.items():
            rows.append([LABEL.get(m, m)] + [
                (f"{_pm(v['mean'], v['std'], 3)} (max {v['max']:.3g}; {v['feasible_runs']})" if v["feasible_runs"] else "infeasible")
                for v in (s["values"][t] for t in spec.tools)])
        lines.append(_table(["Method"] + list(spec.tools), rows))
        notes_sel = [f"- {LABEL.get(m, m)}: {s['note']}" for m, s in sel.items() if s.get("note")]
        if notes_sel:
            lines += [""] + notes_sel
    else:
        lines.append("Not run (`--runs 0`).")
    lines.append("")
    if per_tool:
        lines += ["## Robustness per tool (paper Fig. 4)", "",
                  "An MEE plan for each tool from the same scene (reach constraint off), with the same disturbed episodes.", ""]
        rows = [[t, _pm(r.summary["end_deviation_mean_m"], r.summary["end_deviation_std_m"]) if r.summary else (r.error or "—"),
                 _pm(r.summary["mean_deviation_mean_m"], r.summary["mean_deviation_std_m"]) if r.summary else "—",
                 _fmt_value(r.plan["keyframe_value"]) if r.plan else "—"]
                + [_pm(r.readings[p]["summary"]["end_deviation_mean_m"], r.readings[p]["summary"]["end_deviation_std_m"])
                   + f" (lost {_lost(r.readings[p]['summary'])})" if p in r.readings else "—" for p in _alt_pulses(per_tool)]
                for t, r in per_tool.items()]
        lines.append(_table(["Tool", "end-point deviation (m)", "mean-over-steps deviation (m)", "keyframe value"]
                            + [f"end-point deviation, {PULSE_SHORT[p]} (m)" for p in _alt_pulses(per_tool)], rows))
        lines += ["", "Paper's order by increasing robustness: " + ", ".join(PAPER_PER_TOOL_ORDER.get(task, [])) + ".",
                  "", "![tools](tools.png)", ""]

    lines += ["## Metric and protocol", "",
              "- **Execution:** each method's plan (its 100-step tool trajectory) is executed open loop in the simulator "
              "(PhysX CPU, 500 Hz physics, 100 Hz control) with **direct control of the tool**: the kinematic tool follows "
              "the plan's tool poses (interpolated to the 10 ms control periods); the robot is parked. Every execution "
              "starts in a freshly built scene restored to the plan's start state.",
              f"- **Disturbances** (`configs/tasks/*.yaml` `disturbance`): {_protocol_text(task)} One force per plan step, "
              "drawn from `numpy.random.default_rng([seed, episode])`: every method sees the same force sequences.",
              "- **Deviation:** the distance (m) between the object's position in the disturbed episode and in the "
              "undisturbed execution of the same plan at the same time; position = "
              + ("the roll's centre (root link origin)." if load_task(task).object == "tape_roll" else
                 "the fish's centre of mass (from its 10 links)."),
              "  *End-point deviation* (primary): at the plan's last sample. *Mean-over-steps deviation*: averaged "
              "over the control samples of the execution. Both: mean ± standard deviation over episodes.",
              "- **Determinism check:** an undisturbed repeat deviates by " + ", ".join(
                  f"{LABEL.get(m, m)} {r.plan['undisturbed_repeat_max_deviation_m']:.1g} m" for m, r in runs.items()
                  if r.plan and "undisturbed_repeat_max_deviation_m" in r.plan) + " (must be 0).",
              ""]
    lines += ["## Machine and wall time", "",
              f"- {machine['cpu']}, {machine['cores']} logical cores, {machine['platform']}, Python {machine['python']}; "
              + ", ".join(f"{k} {v}" for k, v in machine["versions"].items() if v)
              + (f"; load average at start {machine['load_average_at_start']}" if machine.get("load_average_at_start") else ""),
              f"- Command: `{args.get('command', '')}`"]
    rows = []
    for m, r in list(runs.items()) + [(f"{t} (per tool)", r) for t, r in (per_tool or {}).items()]:
        s = r.seconds
        rows.append([LABEL.get(m, m), _sec(s.get("selection")), _sec(s.get("plan")), _sec(s.get("episodes")),
                     f"{s['per_episode']:.2f} s" if s.get("per_episode") else "—"])
    lines += ["", _table(["", "tool selection", "plan", "episodes", "per episode"], rows)]
    if wall:
        total = sum(v for r in list(runs.values()) + list((per_tool or {}).values())
                    for v in [r.seconds.get(k) for k in ("selection", "plan", "episodes")]
                    + [a.get("seconds") for a in r.readings.values()] if v)
        inv = wall.get("total")
        lines += ["", f"Total wall time: {_sec(total)} (sum of the stages)" + (
            f"; this invocation {_sec(inv)}, the rest resumed from earlier invocations' saved parts."
            if inv is not None and inv < 0.9 * total else ".")]
    lines += ["", "## Where we differ from the paper", ""]
    lines += [f"- {d}" for d in differences(task, runs, args, per_tool)]
    if notes:
        lines += ["", notes.strip()]
    lines += ["", "## Files", "",
              "- `results.json`: every number above, per episode (end and mean deviation, lost or not, final centre of mass).",
              "- `trajectories.npz`: tracked object positions per control sample (reference and every episode) and the tool's start/end poses.",
              "- Recordings of the first episodes: `logs/eval-<task>-<method>-e<episode>.rrd` (`tooluse-replay`).", ""]
    (out_dir / "README.md").write_text("\n".join(lines))
    return out_dir / "README.md"


def _stack_padded(paths: list) -> np.ndarray:
    """(E, N, 3) float32 from paths of N_e ≤ N samples (an execution stopped early), NaN-padded."""
    if not paths:
        return np.zeros((0, 0, 3), np.float32)
    n = max(len(p) for p in paths)
    out = np.full((len(paths), n, 3), np.nan, np.float32)
    for i, p in enumerate(paths):
        out[i, :len(p)] = p
    return out


def _protocol_text(task: str) -> str:
    if task == "TapePulling":
        return ("a force of the roll's weight (0.15 kg · g = 1.47 N) at one of 4 points of its outer rim (±x, ±y of the "
                "roll's frame, mid-height), pointing radially outward.")
    if task == "FishScooping":
        return ("a planar (x–y) force of the fish's weight in a uniformly random direction through its centre of mass "
                "(split over the 10 links ∝ their masses), plus an upward gravity compensation of a uniform 50–75 % of "
                "its weight drawn once per episode and acting throughout.")
    return ""


def _sec(x):
    if x is None:
        return "—"
    return f"{x:.0f} s" if x >= 10 else f"{x:.1f} s"


def _json_default(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


# ---------------------------------------------------------------------------------------------- #
# ScissorsHanging threshold report
# ---------------------------------------------------------------------------------------------- #
def plot_threshold(result: dict, path: Path) -> Path | None:
    from .threshold import DIRECTION_NAMES

    hooks = [h for h, e in result["hooks"].items() if e["directions"]]
    if not hooks:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 3.8))
    w = 0.8 / len(hooks)
    x = np.arange(len(DIRECTION_NAMES))
    cap = result["config"]["max_force"]
    for i, h in enumerate(hooks):
        d = result["hooks"][h]["directions"]
        vals = [d[n]["force_N"] if d[n]["fell"] else cap for n in DIRECTION_NAMES]
        bars = ax.bar(x + (i - (len(hooks) - 1) / 2) * w, vals, w, label=h)
        for b, n in zip(bars, DIRECTION_NAMES):
            if not d[n]["fell"]:
                b.set_hatch("//")
                b.set_alpha(0.5)
    ax.axhline(cap, color="0.5", lw=0.8, ls="--")
    ax.set_xticks(x, DIRECTION_NAMES, rotation=20)
    ax.set_ylabel("force at the fall (N); hatched = held to the cap")
    ax.legend(fontsize=8)
    ax.set_title("ScissorsHanging: force ramp (0 → %g N over %g s) through the scissors' centre of mass" %
                 (cap, result["config"]["ramp"]), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def write_threshold_report(result: dict, out_dir: Path, *, args: dict, machine: dict | None = None,
                           selection: dict | None = None, wall: dict | None = None, notes: str | None = None) -> Path:
    from .threshold import DIRECTION_NAMES, PAPER_THRESHOLDS_N

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    machine = machine or machine_info()
    data = {"task": "ScissorsHanging", "args": args, "machine": machine, "wall_seconds": wall or {},
            "threshold": result, "selection": selection,
            "paper": {"thresholds": PAPER_THRESHOLDS_N, "tool": "treble_hook"}}
    (out_dir / "results.json").write_text(json.dumps(data, indent=1, default=_json_default))
    plot_threshold(result, out_dir / "threshold.png")
    cfg = result["config"]
    lines = ["# ScissorsHanging: the force at which hung scissors fall", "",
             f"Generated by `{args.get('command', 'tooluse-eval')}` on {machine['date']} (paper §VII-B; raw numbers in "
             "[`results.json`](results.json)).", "", "## Result", ""]
    rows = []
    for h, e in result["hooks"].items():
        key = e["keyframe"]
        if e["directions"]:
            ours = (f"held to {cfg['max_force']:g} N in every direction" if e["held_all"]
                    else f"**{e['threshold_N']:.1f} N** ({e['weakest']})")
        else:
            ours = f"no hanging keyframe in {len(key['attempts'])} tries"
        rows.append([h, PAPER_THRESHOLDS_N.get(h, "—"), ours, key["method"], key["seed"] if key["seed"] is not None else "—",
                     _fmt_value(key["value"])])
    lines.append(_table(["Hook", "Paper", "Ours: fall force (weakest direction)", "keyframe method", "keyframe seed",
                         "keyframe value"], rows))
    lines += ["", "Fall force per direction (N; \"held\" = no fall up to the cap):", ""]
    rows = []
    for h, e in result["hooks"].items():
        if e["directions"]:
            rows.append([h] + [f"{d['force_N']:.1f}" if d["fell"] else "held" for d in (e["directions"][n] for n in DIRECTION_NAMES)])
    if rows:
        lines.append(_table(["Hook"] + list(DIRECTION_NAMES), rows))
    lines += ["", "![threshold](threshold.png)", ""]
    if selection:
        lines += ["## Tool selection", ""]
        tools = list(load_task("ScissorsHanging").tools)
        lines.append(_table(["Method"] + tools + ["none feasible"],
                            [[LABEL.get(m, m)] + [s["frequency"].get(c, 0) for c in tools + ["none feasible"]]
                             for m, s in selection.items()]))
        lines += ["", "Paper: every method selects the treble hook (the most robust one).", ""]
    lines += ["## Protocol", "",
              "- **Keyframe:** per hook, the planner's keyframe optimization with that hook only (the scissors' release pose "
              "on it), method " + ", ".join(sorted({e['keyframe']['method'] for e in result['hooks'].values()})) +
              f"; if the released pair does not hang, the next seed (at most {cfg['tries']}).",
              f"- **Hang:** a fresh direct-control scene (the suction cup parked away), the scissors placed there at rest and "
              f"released; {cfg['settle']:g} s of physics; hung = the task's success (ring A within `goal.capture_radius` = "
              "3 cm of the hook's work point, slow, centre of mass ≥ 15 cm above the table).",
              f"- **Ramp:** a force through the scissors' centre of mass (split over both blades ∝ mass), along a fixed world "
              f"direction, growing linearly 0 → {cfg['max_force']:g} N over {cfg['ramp']:g} s, then held "
              f"{cfg['hold']:g} s. Directions: away from the wall (along the hook), toward it, left/right along it (facing "
              "the wall), down, up, and the four horizontal ones tilted 45° up. Every direction starts from the same "
              "rebuilt, settled state.",
              "- **Fall:** the task's escape test (centre of mass 12 cm under the hook's lowest point, or 30 cm away from "
              "its work point); the fall force is the ramp's value when ring A last left the capture radius before that. "
              "Leaving the radius alone is not a fall (pushed toward the wall, the ring slides along the wire and stays).",
              "- **Threshold:** the minimum over directions.", "",
              "## Machine and wall time", "",
              f"- {machine['cpu']}, {machine['cores']} logical cores, {machine['platform']}, Python {machine['python']}",
              f"- Command: `{args.get('command', '')}`", "- " + ", ".join(
                  f"{h} {_sec(e.get('wall_seconds'))}" for h, e in result["hooks"].items())
              + (f"; total {_sec(wall.get('total'))}" if wall else ""), "",
              "## Where we differ from the paper", ""]
    diffs = ["The paper does not state the direction, point or time profile of its disturbance test; ours is the fixed "
             "protocol above. Two of its choices were made while developing it on NoRob keyframes, for correctness and "
             "not to approach the paper's numbers: leaving the capture radius alone does not count as a fall (pushed "
             "toward the wall the ring slid along the wire and stayed hooked), and the four 45°-upward directions were "
             "added (purely horizontal pushes at the centre of mass, which lies below the ring, never unhooked a "
             "threaded ring).",
             "The paper's numbers are from its simulated hooks; our hooks are our own models of the three (configs/tools)."]
    meth = {e["keyframe"]["method"] for e in result["hooks"].values()}
    if "norob" in meth:
        diffs.append("The keyframes come from NoRob (the learned MEE models were not available): they are merely "
                     "feasible release poses, not the most robust ones, so the thresholds are those of arbitrary "
                     "hanging configurations.")
    if args.get("budget_scale", 1.0) != 1.0:
        diffs.append(f"Keyframe budgets scaled by {args['budget_scale']}.")
    got = {h: e for h, e in result["hooks"].items() if e["directions"]}
    if got:
        def strength(e):
            return cfg["max_force"] + 1 if e["held_all"] else e["threshold_N"]
        order = sorted(got, key=lambda h: strength(got[h]))
        paper_order = [h for h in ("coat_hook", "slatwall_hook", "treble_hook") if h in got]
        diffs.append("Order by increasing fall force: ours " + " < ".join(order) + "; paper " + " < ".join(paper_order)
                     + (" — same." if order == paper_order else " — differs."))
    lines += [f"- {d}" for d in diffs]
    if notes:
        lines += ["", notes.strip()]
    lines += ["", "Recordings of the pushes (with `--record`): `logs/threshold-<hook>-<direction>.rrd`.", ""]
    (out_dir / "README.md").write_text("\n".join(lines))
    return out_dir / "README.md"
