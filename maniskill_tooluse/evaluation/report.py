"""Reports of the evaluation stage: ``reports/<task>/README.md`` (markdown), PNG figures (matplotlib,
Agg backend) and ``results.json`` (the raw numbers), beside the paper's figures.

Figures of the planning study: ``trajectories.png`` (per method, its first plan: the object's disturbed
paths in red over a top view of the tool at the plan's start and end, the undisturbed path in black; the
paper's Fig. 6), ``deviations.png`` (one plan per method: distributions of the end-point and
mean-over-steps deviation; several plans: each plan's mean and the mean ± 95 % CI over plans; the
paper's Table II beside them), ``sweep.png`` (with the sweep: deviation and share lost against the push
magnitude, one panel per duration) and, with the per-tool study, ``tools.png`` (the paper's Fig. 5).
Report prose takes its numbers from the configs and quotes or paraphrases the paper only where it says
so (``reports/notes/*.md`` are appended as they are). Figure numbers are those of the paper's source in
order (Fig. 1 the teaser): Fig. 5 "Robustness of different tools under disturbances", Fig. 6 the planned
manipulation trajectories of MEE and PCC.
"""
from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np

from ..datasets.files import atomic_write, atomic_write_text, json_default
from ..geometry.registry import load_object, load_tool
from ..machine import machine_info
from ..tasks.spec import load_task
from .disturbance import Reading, duration_label, duration_short, duration_text
from .study import LABEL, over_plans, paired, t_interval

PAPER_DEVIATION_M = {
    "TapePulling": {"mee": (0.054, 0.021), "pcc": (0.237, 0.136), "norob": (0.261, 0.136)},
    "FishScooping": {"mee": (0.190, 0.267), "pcc": (0.761, 0.649), "norob": (1.463, 0.322)},
}
"""Paper Table II: average positional deviation (m) of the object under random forces, as printed: a mean ± a
spread the paper does not define (nor the number of plans or episodes behind it)."""
PAPER_TOOLS = {
    "TapePulling": {"mee": "umbrella", "pcc": "umbrella", "norob": "umbrella", "vlm": "umbrella"},
    "FishScooping": {"mee": "shovel", "vlm": "shovel"},   # PCC and NoRob "vary in their selections"
}
"""Paper §VII-B: the tool each method selects (where the paper says)."""
PAPER_SELECTION_TEXT = {
    "TapePulling": "\"all methods select Umbrella as it is the only tool satisfying the reachability constraint\"; "
                   "\"Compared to PCC and NoRob, MEE produces more robust Umbrella–Tape Roll keyframe configurations.\"",
    "FishScooping": "\"MEE and VLM consistently select Shovel [...]. In contrast, PCC and NoRob vary in their "
                    "selections and often choose less robust tools and suboptimal keyframe configurations.\"",
}
PAPER_PER_TOOL_ORDER = {"TapePulling": ["cloth_hanger", "umbrella", "mug_tree"],
                        "FishScooping": ["fish_slice", "wide_shovel", "shovel"]}
"""Paper Fig. 5 / §VII-B: tools by increasing robustness (with MEE, best configuration, reach ignored).
For FishScooping the text says only that the shovel is the most robust (:data:`PAPER_PER_TOOL_MOST`)."""
PAPER_PER_TOOL_MOST = {"FishScooping": "shovel"}
PAPER_PER_TOOL_TEXT = {
    "TapePulling": "\"Mugtree fully secures Tape Roll by enclosing it in its core, Umbrella provides partial "
                   "enclosure, and Cloth Hanger offers minimal constraint\" (order by increasing robustness: "
                   "cloth_hanger, umbrella, mug_tree).",
    "FishScooping": "\"Shovel holds Fish more securely than Fish Slice or Wide Shovel\" (the text does not order "
                    "the fish slice and the wide shovel).",
}


# ---------------------------------------------------------------------------------------------- #
# Machine
# ---------------------------------------------------------------------------------------------- #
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
    block = load_task(task).scene.fixtures.get("block")
    if block is not None:
        c, h = block.pose[:3, 3], block.half_size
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
    (tx0, tx1), (ty0, ty1) = load_task(task).scene.fixtures["table"].extent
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
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=130))
    plt.close(fig)
    return path


def plot_deviations(runs: dict, task: str, path: Path) -> Path | None:
    """With one plan per method: violin + box plots of the end-point and mean-over-steps deviations per
    method, the paper's mean ± spread (Table II, as printed) as a black error bar beside each. With several plans: per
    method each plan's mean end deviation and share of episodes lost (dots) and their mean ± 95 %
    t-interval over plans."""
    ok = {k: r for k, r in runs.items() if r.evaluated}
    if not ok:
        return None
    if max(len(r.evaluated) for r in ok.values()) >= 2:
        return _plot_over_plans(ok, task, path)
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
                            label="paper (Table II, mean ± as printed)" if i == 0 else None)
        ax.set_xticks(pos, [f"{LABEL.get(k, k)}\n{r.plan['tool']}" for k, r in ok.items()])
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    if paper:
        axes[0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{task}: deviation from the undisturbed execution ({_reading_label(runs)})", fontsize=10)
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=130))
    plt.close(fig)
    return path


def _plot_over_plans(runs: dict, task: str, path: Path) -> Path:
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(9.5, 4))
    paper = PAPER_DEVIATION_M.get(task, {})
    pos = np.arange(1, len(runs) + 1)
    for ax, key, label in ((axes[0], "end_m", "mean end-point deviation of a plan (m)"),
                           (axes[1], "lost", "share of a plan's episodes lost")):
        for i, (k, r) in enumerate(runs.items()):
            o = over_plans(r)
            vals = np.asarray(o[key], float)
            jitter = np.linspace(-0.12, 0.12, len(vals)) if len(vals) > 1 else np.zeros(1)
            ax.plot(pos[i] + jitter, vals, "o", color=_COLOURS.get(k, "C0"), ms=4, alpha=0.7)
            st = o["end" if key == "end_m" else "lost_share"]
            if np.isfinite(st["ci"]):
                lo, hi = st["mean"] - st["ci"], st["mean"] + st["ci"]
                if key == "lost":     # a share's interval drawn inside [0, 1]
                    lo, hi = max(0.0, lo), min(1.0, hi)
                ax.errorbar(pos[i] + 0.25, st["mean"], yerr=[[st["mean"] - lo], [hi - st["mean"]]], fmt="D",
                            color="black", ms=4, capsize=3,
                            label="mean ± 95 % CI over plans" if i == 0 else None)
            if key == "end_m" and k in paper:
                m, sd = paper[k]
                ax.errorbar(pos[i] + 0.4, m, yerr=sd, fmt="s", color="0.5", ms=4, capsize=3,
                            label="paper (Table II, mean ± as printed)" if i == 0 else None)
        ax.set_xticks(pos, [LABEL.get(k, k) for k in runs])
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{task}: one dot per plan ({_reading_label(runs)})", fontsize=10)
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=130))
    plt.close(fig)
    return path


_COLOURS = {"mee": "tab:blue", "pcc": "tab:orange", "norob": "tab:green", "mee_beta0": "tab:purple"}


def plot_sweep(runs: dict, grid, path: Path, task: str, primary=None) -> Path | None:
    """Rows: mean end deviation and share of episodes lost; columns: durations; x: magnitude (× weight);
    one curve per method (mean over plans) with its 95 % t-band over plans; the primary reading's point
    circled."""
    ok = {k: r for k, r in runs.items() if any(p.sweep for p in r.plans)}
    if not ok:
        return None
    plt = _plt()
    mags = np.asarray(grid.magnitudes, float)
    fig, axes = plt.subplots(2, len(grid.durations), figsize=(4.2 * len(grid.durations), 6.4), squeeze=False,
                             sharex=True)
    for c, dur in enumerate(grid.durations):
        for k, r in ok.items():
            for row, field in ((0, "end"), (1, "lost_share")):
                m, lo, hi = [], [], []
                for mag in mags:
                    st = over_plans(r, Reading(dur, float(mag)).key, sweep=True)[field]
                    m.append(st["mean"])
                    ci = st["ci"] if np.isfinite(st["ci"]) else 0.0
                    # the band drawn within the quantity's range (a deviation ≥ 0, a share in [0, 1])
                    lo.append(max(0.0, st["mean"] - ci))
                    hi.append(st["mean"] + ci if field == "end" else min(1.0, st["mean"] + ci))
                ax = axes[row][c]
                n = len(r.evaluated)
                ax.plot(mags, m, "o-", color=_COLOURS.get(k, None), ms=3, label=f"{LABEL.get(k, k)} ({n} plans)")
                ax.fill_between(mags, lo, hi, color=_COLOURS.get(k, None), alpha=0.15, lw=0)
                if primary is not None and dur == primary.duration and primary.magnitude in list(mags):
                    i = list(mags).index(primary.magnitude)
                    ax.plot([mags[i]], [m[i]], "o", mfc="none", mec="black", ms=9, mew=1.2)
        axes[0][c].set_title(duration_label(dur) + (" (primary)" if primary is not None and dur == primary.duration else ""),
                             fontsize=9)
        axes[1][c].set_xlabel("push magnitude (× the object's weight)")
        for row in (0, 1):
            axes[row][c].grid(alpha=0.3)
    axes[0][0].set_ylabel("end-point deviation (m)")
    axes[1][0].set_ylabel("share of episodes lost")
    axes[0][0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{task}: means over plans of the same plans and force sequences on the disturbance grid "
                 "(bands: 95 % CI over plans, clipped to the quantity's range; circle: the primary reading)", fontsize=9)
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=130))
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------------------------- #
# Markdown helpers
# ---------------------------------------------------------------------------------------------- #
def _pm(m, s, digits=3):
    if m is None or not np.isfinite(m):
        return "—"
    return f"{m:.{digits}f} ± {s:.{digits}f}"


def _ci(st: dict, digits: int = 3, pct: bool = False) -> str:
    """"0.022 ± 0.009" (mean ± 95 % half-width) or the mean alone for one plan."""
    m, ci = st["mean"], st["ci"]
    if m is None or not np.isfinite(m):
        return "—"
    if pct:
        return share_interval(st)
    return f"{m:.{digits}f}" + (f" ± {ci:.{digits}f}" if np.isfinite(ci) else "")


def share_interval(st: dict) -> str:
    """A share's mean and its 95 % interval clipped to [0, 1]: "17 % [0 %, 56 %]" (a t-interval over a few
    plans reaches past both ends; a share cannot)."""
    m, ci = st["mean"], st["ci"]
    if m is None or not np.isfinite(m):
        return "—"
    if not np.isfinite(ci):
        return f"{m:.0%}"
    return f"{m:.0%} [{max(0.0, m - ci):.0%}, {min(1.0, m + ci):.0%}]"


def _ci_g(st: dict) -> str:
    """:func:`_ci` with 3 significant digits (terms that span orders of magnitude)."""
    m, ci = st["mean"], st["ci"]
    if m is None or not np.isfinite(m):
        return "—"
    return f"{m:.3g}" + (f" ± {ci:.2g}" if np.isfinite(ci) else "")


def _share(x: float) -> str:
    """A share as a percentage, small ones with two significant digits (0.0042 %)."""
    return "0 %" if x == 0 else (f"{x:.2%}" if x >= 1e-3 else f"{x * 100:.2g} %")


def _table(header: list, rows: list) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(out)


def _fmt_value(v):
    return "—" if v is None else f"{v:.4g}"


def _lost(summary: dict) -> str:
    return f"{round(summary['escaped_fraction'] * summary['episodes'])}/{summary['episodes']}"


def _order(values: dict) -> str:
    """"MEE < PCC = NoRob": methods by increasing value, equal values (to 1e-9) joined by "="."""
    ks = sorted(values, key=lambda k: values[k])
    out = LABEL.get(ks[0], ks[0])
    for a, b in zip(ks, ks[1:]):
        out += (" = " if abs(values[b] - values[a]) <= 1e-9 else " < ") + LABEL.get(b, b)
    return out


def _primary(runs: dict) -> Reading | None:
    for r in runs.values():
        for p in r.plans:
            if p.plan and p.plan.get("reading"):
                d = p.plan["reading"]
                return Reading(d["duration"], float(d["magnitude"]))
    return None


def _reading_label(runs: dict) -> str:
    p = _primary(runs)
    return "" if p is None else f"push {p.label}"


def _alt_readings(runs: dict) -> list:
    """Other readings (magnitude 1) of the plans, by key, in first-seen order: [(key, Reading)]."""
    out = {}
    for r in runs.values():
        for p in r.plans:
            for k, v in p.readings.items():
                if k != p.primary and k not in out:
                    out[k] = Reading(v["reading"]["duration"], float(v["reading"]["magnitude"]))
    return list(out.items())


def _n_plans(runs: dict) -> int:
    return max((len(r.evaluated) for r in runs.values()), default=0)


def _timing(task: str) -> dict:
    """Rates and counts of the task's config that the prose quotes."""
    spec = load_task(task)
    return {"sim_freq": float(spec.sim_freq), "control_freq": float(spec.control_freq),
            "substep_ms": 1e3 / float(spec.sim_freq), "period_ms": 1e3 / float(spec.control_freq)}


def _trajectory_config(task: str):
    from ..planning.planner import load_planner_config

    return load_planner_config(load_task(task))[1]


def _configured_beta(task: str):
    return getattr(_trajectory_config(task), "beta", None)


def _protocol_text(task: str) -> str:
    """The task's disturbance in words, from its config."""
    from .disturbance import configured_protocol

    spec = load_task(task)
    p = configured_protocol(spec)
    mass = p.weight / spec.energy.gravity
    w = f"the {spec.object.replace('_', ' ')}'s weight ({mass:g} kg · g = {p.weight:.2f} N)"
    if p.kind == "rim":
        return (f"a push of {w} at one of {p.rim_points} equally spaced points of its outer rim (radius "
                f"{p.rim_radius * 100:.1f} cm; ±x, ±y of the roll's frame for 4, at mid-height), pointing radially outward.")
    lo, hi = p.compensation
    links = len(load_object(spec.object).links)
    return (f"a planar (x–y) push of {w} in a uniformly random direction through its centre of mass (split over the "
            f"{links} links ∝ their masses), plus an upward gravity compensation of a uniform {lo:.0%}–{hi:.0%} of its "
            "weight drawn once per episode and acting throughout (not scaled with the push in the sweep).")


# ---------------------------------------------------------------------------------------------- #
# Planning study report
# ---------------------------------------------------------------------------------------------- #
def differences(task: str, runs: dict, args: dict, per_tool: dict | None) -> list[str]:
    """Measured differences from the paper, each with the reason where this run shows it."""
    out = []
    paper = PAPER_DEVIATION_M.get(task, {})
    done = {k: r for k, r in runs.items() if r.evaluated}
    tm = _timing(task)
    out.append("**Execution.** The plans are executed with direct control of the tool (the kinematic tool "
               "follows the plan's tool poses; the robot is parked and does not take part), open loop. The "
               "paper executes its plans with the robot; tracking errors of the arm are absent here.")
    primary = _primary(runs)
    if primary is not None:
        from .disturbance import push_substeps

        n = push_substeps(primary.duration, tm["sim_freq"], tm["control_freq"])
        length = (f" ({n} physics substep{'s' if n != 1 else ''} of {tm['substep_ms']:g} ms)" if n else "")
        alts = _alt_readings(runs)
        out.append(f"**Force timing.** One push per plan step; primary reading: {duration_text(primary.duration)}"
                   f"{length}, {primary.magnitude:g} × the object's weight (executor {tm['control_freq']:g} Hz, physics "
                   f"{tm['sim_freq']:g} Hz; `docs/protocol.md` gives the reasons). The paper gives one force per "
                   "execution step and no duration."
                   + (" Other readings on the same plans and forces: " + "; ".join(duration_text(r.duration) for _, r in alts) + "."
                      if alts else ""))
    for k, r in runs.items():
        if r.first_error and not r.evaluated:
            out.append(f"**{LABEL.get(k, k)} has no result:** {r.first_error}")
        failed = [p for p in r.plans if p.error]
        if failed and r.evaluated:
            out.append(f"**{LABEL.get(k, k)}:** {len(failed)} of {len(r.plans)} plan seeds gave no result ("
                       + "; ".join(f"seed {p.seed}: {p.error}" for p in failed[:3]) + ").")
    base = {k: r for k, r in done.items() if k in paper}
    if len(base) >= 2:
        readings = [("", None)] + [(f", {duration_short(rd.duration)}", key) for key, rd in _alt_readings(base)]
        for tag, key in readings:
            means = {k: over_plans(r, key)["end"]["mean"] for k, r in base.items()}
            means = {k: v for k, v in means.items() if np.isfinite(v)}
            if len(means) < 2:
                continue
            ours = _order(means)
            theirs = _order({k: paper[k][0] for k in means})
            n = _n_plans(base)
            what = f"end-point deviation{', mean over plans' if n >= 2 else ''}"
            caveat = " Means only: whether a difference exceeds the spread between plans is the paired differences' question." \
                if n >= 2 else " One plan per method: the spread between plans of one method is not measured."
            if ours == theirs:
                out.append(f"**Ordering of the means{tag}.** Same as the paper: {ours} ({what}).{caveat}")
            else:
                out.append(f"**Ordering of the means differs{tag}.** Ours ({what}): {ours}; paper: {theirs}.{caveat}")
            ratios = [f"{LABEL[k]} {v / paper[k][0]:.2g}×" for k, v in means.items()]
            out.append(f"**Magnitudes{tag}** (our end-point mean / the paper's mean): " + ", ".join(ratios) + ".")
        if "mee" in base and _n_plans(base) >= 2:
            for other in ("norob", "pcc"):
                if other not in base:
                    continue
                d = paired(base["mee"], base[other])["end"]
                if d["n"] >= 2:
                    zero = abs(d["mean"]) <= d["ci"]
                    out.append(f"**Paired difference MEE − {LABEL[other]}** over {d['n']} plan seeds: "
                               f"{d['mean']:+.4f} ± {d['ci']:.4f} m (95 % CI)" +
                               (": the interval contains 0, the two are not told apart at this number of plans."
                                if zero else (": MEE deviates less." if d["mean"] < 0 else ": MEE deviates more.")))
    for k, r in done.items():
        want = PAPER_TOOLS.get(task, {}).get(k)
        tools = Counter(p.plan["tool"] for p in r.evaluated)
        if want and any(t != want for t in tools):
            out.append(f"**Tool.** {LABEL[k]}'s plans use " + ", ".join(f"{t} ({c} of {len(r.evaluated)})" for t, c in tools.items())
                       + f"; the paper's {LABEL[k]} selects {want}.")
        if r.selection and want and r.selection["frequency"].get(want, 0) < len(r.selection["runs"]):
            f = r.selection["frequency"]
            out.append(f"**Tool selection.** {LABEL[k]} chose {want} in {f.get(want, 0)} of "
                       f"{len(r.selection['runs'])} {'requests' if k == 'vlm' else 'keyframe runs'} "
                       f"(paper: {'all methods select it' if task == 'TapePulling' else 'consistently'}).")
        bad = [p for p in r.evaluated if not p.plan.get("reference_success", True)]
        if bad:
            out.append(f"**{len(bad)} of {len(r.evaluated)} of {LABEL.get(k, k)}'s plans do not succeed undisturbed** "
                       f"(plan seeds {', '.join(str(p.seed) for p in bad)}; the task's success test at the end of the plan "
                       "is false): their deviations measure how disturbances change a failing motion.")
        lost = [(p, p.summary) for p in r.evaluated if p.summary["escaped_fraction"] > 0]
        if lost:
            n_lost = sum(round(s["escaped_fraction"] * s["episodes"]) for _, s in lost)
            n_all = sum(p.summary["episodes"] for p in r.evaluated)
            end = np.array([e["end_m"] for p in r.evaluated for e in p.episodes], float)
            esc = np.array([bool(e["escaped"]) for p in r.evaluated for e in p.episodes])
            share = float(end[esc].sum() / end.sum()) if end.sum() > 0 else 0.0
            out.append(f"**{LABEL.get(k, k)}:** the object ends outside the tool's escape region in {n_lost} of {n_all} "
                       f"episodes (it was lost); those episodes make up {share:.0%} of the summed end-point deviation.")
        nondet = [p for p in r.evaluated if p.plan.get("undisturbed_repeat_max_deviation_m", 0) != 0]
        for p in nondet:
            out.append(f"**Determinism:** an undisturbed repeat of {LABEL.get(k, k)}'s plan (seed {p.seed}) deviated by "
                       f"{p.plan['undisturbed_repeat_max_deviation_m']:.2e} m (expected 0).")
    if args.get("budget_scale", 1.0) != 1.0:
        out.append(f"**Trajectory budget scaled by {args['budget_scale']}** (VP-STO iterations and population; the "
                   "paper's are 50 × 100; the keyframe search keeps its configured budget).")
    if args.get("episodes", 100) != 100 or args.get("runs", 20) not in (20, None):
        out.append(f"**Counts:** {args.get('episodes')} episodes per plan and {args.get('runs')} keyframe runs per method "
                   "(paper: 20 keyframe optimization runs for tool selection, 100 episodes per tool in Fig. 5; it gives "
                   "no count for Table II).")
    if per_tool:
        done_t = {t: r for t, r in per_tool.items() if r.summary}
        order = sorted(done_t, key=lambda t: -done_t[t].summary["end_deviation_mean_m"])
        want = [t for t in PAPER_PER_TOOL_ORDER.get(task, []) if t in done_t]
        if order and want:
            if task in PAPER_PER_TOOL_MOST:
                best = PAPER_PER_TOOL_MOST[task]
                same = order[-1] == best
                out.append(f"**Per-tool robustness (MEE, reach off)** by increasing robustness: {', '.join(order)}; "
                           f"the paper says {best} holds the object most securely and does not order the other two"
                           + (" — same most robust tool." if same else " — differs."))
            else:
                same = order == want
                out.append(f"**Per-tool robustness (MEE, reach off)** by increasing robustness: {', '.join(order)}; "
                           f"paper (Fig. 5, §VII-B): {', '.join(want)}" + (" — same." if same else " — differs."))
    out.append("**Metric definition.** The paper says \"average positional deviation\" without saying at which "
               "time; we report the end-point deviation as the primary number and the time average as the "
               "secondary one.")
    return out


def write_study_report(task: str, runs: dict, out_dir: Path, *, args: dict, per_tool: dict | None = None,
                       machine: dict | None = None, wall: dict | None = None, notes: str | None = None,
                       sweep=None) -> Path:
    """Write README.md, results.json, trajectories.npz and the figures to ``out_dir``. ``sweep``: the
    task's grid (``disturbance.SweepGrid``) when the plans were evaluated on it."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    machine = machine or machine_info()
    primary = _primary(runs)
    n_plans = _n_plans(runs)
    summary = {k: {"over_plans": over_plans(r),
                   "alt_readings": {key: over_plans(r, key) for key, _ in _alt_readings(runs)},
                   "sweep": {rd.key: over_plans(r, rd.key, sweep=True) for rd in (sweep.readings() if sweep else [])}}
               for k, r in runs.items()}
    pairs = {}
    if "mee" in runs:
        for other in ("norob", "pcc", "mee_beta0"):
            if other in runs:
                pairs[f"mee-{other}"] = paired(runs["mee"], runs[other])
    results = {"task": task, "args": args, "machine": machine, "wall_seconds": wall or {},
               "protocol": {"primary": None if primary is None else primary.to_json(),
                            "sweep": None if sweep is None else {"magnitudes": list(sweep.magnitudes),
                                                                 "durations": list(sweep.durations)}},
               "paper": {"deviation_m": PAPER_DEVIATION_M.get(task), "tools": PAPER_TOOLS.get(task)},
               "methods": {k: r.to_json() for k, r in runs.items()}, "over_plans": summary, "paired": pairs,
               "per_tool": None if per_tool is None else {t: r.to_json() for t, r in per_tool.items()}}
    atomic_write_text(out_dir / "results.json", json.dumps(results, indent=1, default=json_default))
    arrays = {}
    for group, d in (("method", runs), ("tool", per_tool or {})):
        for k, r in d.items():
            if r.reference is not None:
                arrays[f"{group}_{k}_reference"] = r.reference.astype(np.float32)
                arrays[f"{group}_{k}_paths"] = _stack_padded(r.paths)
                arrays[f"{group}_{k}_tool_poses"] = r.tool_poses
    atomic_write(out_dir / "trajectories.npz", lambda tmp: np.savez_compressed(tmp, **arrays))
    shown = {k: r for k, r in runs.items() if k != "mee_beta0"}
    plot_paths(shown, task, out_dir / "trajectories.png",
               f"{task}: object paths under random forces (red), undisturbed (black); the first plan of each method\n"
               "tool at the plan's start (light) and end (dark), top view")
    plot_deviations(runs, task, out_dir / "deviations.png")
    if sweep is not None:
        plot_sweep({k: r for k, r in runs.items() if k != "mee_beta0"}, sweep, out_dir / "sweep.png", task, primary)
    if per_tool:
        plot_paths(per_tool, task, out_dir / "tools.png",
                   f"{task}: MEE plan per tool (reach ignored)\nobject paths under random forces (red), undisturbed (black)")

    spec = load_task(task)
    paper = PAPER_DEVIATION_M.get(task, {})
    methods = list(runs)
    many = n_plans >= 2
    lines = [f"# {task}: robustness of the planned manipulation under random force disturbances", ""]
    lines.append(f"Generated by `{args.get('command', 'tooluse-eval')}` on {machine['date']} "
                 f"(paper §VII-C, Table II; raw numbers in [`results.json`](results.json); protocol in "
                 "[`docs/protocol.md`](../../docs/protocol.md)).")
    lines += ["", "## Result", ""]
    header = [""] + [LABEL.get(m, m) for m in methods]
    rows = [["Paper: average positional deviation (m)"] + [_pm(*paper[m]) if m in paper else "—" for m in methods]]
    if many:
        rows.append([f"**Ours: end-point deviation (m), mean over plans ± 95 % CI**"] + [
            _ci(summary[m]["over_plans"]["end"], 4) for m in methods])
        rows.append(["Ours: share of episodes lost, mean over plans ± 95 % CI"] + [
            _ci(summary[m]["over_plans"]["lost_share"], pct=True) for m in methods])
        rows.append(["Ours: mean-over-steps deviation (m), mean over plans ± 95 % CI"] + [
            _ci(summary[m]["over_plans"]["mean"], 4) for m in methods])
        rows.append(["Plans evaluated"] + [f"{len(runs[m].evaluated)} of {len(runs[m].plans)}" for m in methods])
        for key, rd in _alt_readings(runs):
            rows.append([f"Ours, {duration_short(rd.duration)}: end-point deviation (m), mean over plans ± 95 % CI"] + [
                _ci(summary[m]["alt_readings"][key]["end"], 4) for m in methods])
            rows.append([f"Ours, {duration_short(rd.duration)}: share of episodes lost"] + [
                _ci(summary[m]["alt_readings"][key]["lost_share"], pct=True) for m in methods])
        rows.append(["Tools of the plans"] + [", ".join(f"{t} {c}/{len(runs[m].evaluated)}" for t, c in
                                                         Counter(p.plan["tool"] for p in runs[m].evaluated).items()) or "—"
                                              for m in methods])
        rows.append(["Paper's tool"] + [PAPER_TOOLS.get(task, {}).get(m, "—") for m in methods])
        rows.append(["Keyframe robustness value of the plans, mean ± 95 % CI"] + [
            _ci(t_interval([p.plan["keyframe_value"] for p in runs[m].evaluated]), 4) for m in methods])
        rows.append(["Undisturbed executions that succeed"] + [
            f"{sum(bool(p.plan.get('reference_success')) for p in runs[m].evaluated)}/{len(runs[m].evaluated)}"
            for m in methods])
    else:
        rows.append(["**Ours: end-point deviation (m)**"] + [
            _pm(r.summary["end_deviation_mean_m"], r.summary["end_deviation_std_m"]) if r.summary else "—" for r in runs.values()])
        rows.append(["Ours: mean-over-steps deviation (m)"] + [
            _pm(r.summary["mean_deviation_mean_m"], r.summary["mean_deviation_std_m"]) if r.summary else "—" for r in runs.values()])
        for key, rd in _alt_readings(runs):
            alt = {m: next((p.readings.get(key) for p in r.evaluated[:1]), None) for m, r in runs.items()}
            rows.append([f"Ours, {duration_short(rd.duration)}: end-point deviation (m)"] + [
                _pm(a["summary"]["end_deviation_mean_m"], a["summary"]["end_deviation_std_m"]) if a else "—" for a in alt.values()])
            rows.append([f"Ours, {duration_short(rd.duration)}: episodes with the object lost"] + [
                _lost(a["summary"]) if a else "—" for a in alt.values()])
        rows.append(["Tool of the evaluated plan (paper's choice)"] + [
            (r.plan["tool"] if r.plan else "—") + (f" ({PAPER_TOOLS.get(task, {}).get(m)})" if PAPER_TOOLS.get(task, {}).get(m) else "")
            for m, r in runs.items()])
        rows.append(["Plan seed"] + [str(r.shown.seed) if r.shown else "—" for r in runs.values()])
        rows.append(["Keyframe robustness value of the plan"] + [_fmt_value(r.plan["keyframe_value"]) if r.plan else "—" for r in runs.values()])
        rows.append(["Undisturbed execution succeeds"] + [
            ("yes" if r.plan["reference_success"] else "no") if r.plan and "reference_success" in r.plan else "—" for r in runs.values()])
        rows.append(["Episodes with the object lost (ends outside the tool's escape region)"] + [
            _lost(r.summary) if r.summary else "—" for r in runs.values()])
    lines.append(_table(header, rows))
    if primary is not None:
        lines += ["", f"Primary reading (bold): {duration_text(primary.duration)}, {primary.magnitude:g} × the object's weight."]
        for key, rd in _alt_readings(runs):
            lines.append(f"Other reading ({duration_short(rd.duration)}): {duration_text(rd.duration)} — the same plans, "
                         "reference executions and force sequences.")
    if many:
        lines.append("Over plans: each plan's mean over its episodes, then the mean of those over the plans with the "
                     "half-width of its 95 % t-interval (`docs/protocol.md`). The paper prints a mean ± a spread it does "
                     "not define, and does not say how many plans or episodes per method Table II averages.")
    errs = [f"- {LABEL.get(m, m)}: {r.first_error}" for m, r in runs.items() if r.first_error and not r.evaluated]
    if errs:
        lines += ["", "Failures:", ""] + errs
    if pairs and many:
        lines += ["", "### Paired differences (same plan seed: same scene, same force sequences)", ""]
        prow = []
        for name, pr in pairs.items():
            other = name.split("-", 1)[1]
            d, dl = pr["end"], pr["lost"]
            if d["n"] == 0:
                continue
            better = sum(x < 0 for x in d["differences"])
            prow.append([f"MEE − {LABEL.get(other, other)}", f"{d['mean']:+.4f}" + (f" ± {d['ci']:.4f}" if np.isfinite(d["ci"]) else ""),
                         f"{dl['mean']:+.0%}" + (f" ± {dl['ci']:.0%}" if np.isfinite(dl["ci"]) else ""),
                         f"{better} of {d['n']}", str(d["n"])])
        lines.append(_table(["", "end-point deviation difference (m), ± 95 % CI", "lost-share difference, ± 95 % CI",
                             "plans where MEE deviates less", "plan seeds"], prow))
    lines += ["", "![deviations](deviations.png)", "", "![trajectories](trajectories.png)", ""]

    if many or any(len(r.plans) > 1 for r in runs.values()):
        lines += ["## Plans", "", "Every plan (plan seed = the scene's reset seed and the optimizers' seed), its "
                  "mean ± std over episodes at the primary reading.", ""]
        prow = []
        for m, r in runs.items():
            for p in r.plans:
                if p.summary is None:
                    prow.append([LABEL.get(m, m), p.seed, "—", "—", "—", "—", p.error or "—", "—"])
                    continue
                prow.append([LABEL.get(m, m), p.seed, p.plan["tool"], _fmt_value(p.plan["keyframe_value"]),
                             f"{p.plan['duration_s']:.2f}", "yes" if p.plan.get("reference_success") else "no",
                             _pm(p.summary["end_deviation_mean_m"], p.summary["end_deviation_std_m"], 4), _lost(p.summary)])
        lines.append(_table(["Method", "plan seed", "tool", "keyframe value", "duration (s)", "undisturbed success",
                             "end-point deviation (m)", "lost"], prow))
        lines.append("")

    if sweep is not None:
        lines += _sweep_section(runs, sweep, primary, args)
    lines += _terms_section(task, runs)

    lines += ["## Tool selection", ""]
    sel = {m: r.selection for m, r in runs.items() if r.selection}
    vlm_sel = sel.pop("vlm", None)    # a model's confidences, not keyframe optimizations: Table I below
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
        if task in PAPER_SELECTION_TEXT:
            lines += ["", "Paper (§VII-B): " + PAPER_SELECTION_TEXT[task]]
    elif vlm_sel is None:
        lines.append("Not run (`--runs 0`).")
    if vlm_sel is not None:
        lines += ([""] if sel else []) + _vlm_section(task, vlm_sel)
    lines.append("")
    if per_tool:
        lines += ["## Robustness per tool (paper Fig. 5)", "",
                  "An MEE plan for each tool from the same scene (reach constraint off), with the same disturbed episodes.", ""]
        alts = _alt_readings(per_tool)
        rows = []
        for t, r in per_tool.items():
            row = [t, _pm(r.summary["end_deviation_mean_m"], r.summary["end_deviation_std_m"]) if r.summary else (r.first_error or "—"),
                   _pm(r.summary["mean_deviation_mean_m"], r.summary["mean_deviation_std_m"]) if r.summary else "—",
                   _fmt_value(r.plan["keyframe_value"]) if r.plan else "—"]
            for key, _ in alts:
                a = r.shown.readings.get(key) if r.shown else None
                row.append(_pm(a["summary"]["end_deviation_mean_m"], a["summary"]["end_deviation_std_m"])
                           + f" (lost {_lost(a['summary'])})" if a else "—")
            rows.append(row)
        lines.append(_table(["Tool", "end-point deviation (m)", "mean-over-steps deviation (m)", "keyframe value"]
                            + [f"end-point deviation, {duration_short(rd.duration)} (m)" for _, rd in alts], rows))
        lines += ["", "Paper (§VII-B, Fig. 5): " + PAPER_PER_TOOL_TEXT.get(task, ""), "", "![tools](tools.png)", ""]

    tm = _timing(task)
    lines += ["## Metric and protocol", "",
              f"- **Execution:** each plan (its {_trajectory_config(task).steps}-step tool "
              f"trajectory) is executed open loop in the simulator (PhysX CPU, {tm['sim_freq']:g} Hz physics, "
              f"{tm['control_freq']:g} Hz control) with **direct control of the tool**: the kinematic tool follows the plan's "
              f"tool poses (interpolated to the {tm['period_ms']:g} ms control periods); the robot is parked. Every execution "
              "starts in a freshly built scene restored to the plan's start state.",
              f"- **Disturbances** (`configs/tasks/*.yaml` `disturbance`, `docs/protocol.md`): {_protocol_text(task)} One push "
              "per plan step, drawn from `numpy.random.default_rng([seed, episode])`: every method, plan and grid point "
              "sees the same directions and points (only magnitude and duration change).",
              "- **Deviation:** the distance (m) between the object's position in the disturbed episode and in the "
              "undisturbed execution of the same plan at the same time; position = "
              + ("the roll's centre (root link origin)." if load_object(spec.object).dof == 0 else
                 "the object's centre of mass (from its links)."),
              "  *End-point deviation* (primary): at the plan's last sample. *Mean-over-steps deviation*: averaged "
              "over the control samples of the execution. Per plan: mean ± standard deviation over episodes; over "
              "plans: mean ± 95 % t-interval.",
              "- **Lost:** the object ends outside the tool's escape region (`escape` in the task config).",
              "- **Determinism check:** an undisturbed repeat deviates by at most " + ", ".join(
                  f"{LABEL.get(m, m)} {max(p.plan['undisturbed_repeat_max_deviation_m'] for p in r.evaluated):.1g} m"
                  for m, r in runs.items() if r.evaluated) + " (must be 0).",
              ""]
    lines += ["## Machine and wall time", "",
              f"- {machine['cpu']}, {machine['cores']} logical cores, {machine['platform']}, Python {machine['python']}; "
              + ", ".join(f"{k} {v}" for k, v in machine["versions"].items() if v)
              + (f"; load average at start {machine['load_average_at_start']}" if machine.get("load_average_at_start") else ""),
              f"- Command: `{args.get('command', '')}`"]
    rows = []
    total = 0.0
    for m, r in list(runs.items()) + [(f"{t} (per tool)", r) for t, r in (per_tool or {}).items()]:
        plan_s = sum(p.seconds.get("plan", 0.0) for p in r.plans)
        ep_s = sum(p.seconds.get("episodes", 0.0) for p in r.plans)
        sw_s = sum(p.seconds.get("sweep", 0.0) for p in r.plans)
        per_ep = [p.seconds["per_episode"] for p in r.plans if p.seconds.get("per_episode")]
        total += r.seconds.get("selection", 0.0) + plan_s + ep_s + sw_s
        rows.append([LABEL.get(m, m), _sec(r.seconds.get("selection")), _sec(plan_s) if r.plans else "—",
                     f"{plan_s / max(1, len(r.plans)):.0f} s" if r.plans else "—", _sec(ep_s), _sec(sw_s) if sw_s else "—",
                     f"{np.mean(per_ep):.2f} s" if per_ep else "—"])
    lines += ["", _table(["", "tool selection", "plans", "per plan", "episodes", "sweep", "per episode"], rows)]
    if wall:
        inv = wall.get("total")
        lines += ["", f"Total wall time: {_sec(total)} (sum of the stages)" + (
            f"; this invocation {_sec(inv)}, the rest resumed from earlier invocations' saved parts."
            if inv is not None and inv < 0.9 * total else ".")]
    lines += ["", "## Where we differ from the paper", ""]
    lines += [f"- {d}" for d in differences(task, runs, args, per_tool)]
    if notes:
        lines += ["", notes.strip()]
    lines += ["", "## Files", "",
              "- `results.json`: every number above: per method its tool selection and every plan (tool, keyframe, cost "
              "terms, reference execution) with every reading's summary and per-episode rows (end and mean deviation, "
              "lost or not, final centre of mass); over-plan statistics and paired differences.",
              "- `trajectories.npz`: tracked object positions per control sample (reference and every episode of the "
              "first plan of each method) and the tool's start/end poses.",
              "- Recordings of the first episodes: `logs/eval-<task>-<method>-e<episode>.rrd` (`tooluse-replay`).", ""]
    atomic_write_text(out_dir / "README.md", "\n".join(lines))
    return out_dir / "README.md"


def _vlm_section(task: str, selection: dict) -> list:
    """The VLM's tool selection as the paper's Table I (its confidence per tool over the runs)."""
    from ..planning.vlm import table_markdown

    return ["### VLM: the model's confidence per tool (paper Table I)", ""] + table_markdown(task, selection)


def _sweep_section(runs: dict, grid, primary, args) -> list:
    done = {k: r for k, r in runs.items() if any(p.sweep for p in r.plans)}
    if not done:
        return []
    n = args.get("sweep_episodes")
    out = ["## Sweep: deviation and share lost against push magnitude, per duration", "",
           f"The same plans and force sequences (episodes 0 … {n - 1 if n else '?'}) on the task's grid "
           "(`disturbance.sweep`); each cell is the mean over plans of the plans' mean end-point deviation (m), "
           "then the share of episodes lost. Bold: the primary reading.", "", "![sweep](sweep.png)", ""]
    header = ["Method", "duration"] + [f"{m:g} × weight" for m in grid.magnitudes]
    for field, title, fmt in (("end", "End-point deviation (m), mean over plans", lambda v: f"{v:.4f}"),
                              ("lost_share", "Share of episodes lost, mean over plans", lambda v: f"{v:.0%}")):
        rows = []
        for k, r in done.items():
            for d in grid.durations:
                cells = []
                for mag in grid.magnitudes:
                    st = over_plans(r, Reading(d, float(mag)).key, sweep=True)[field]
                    c = fmt(st["mean"]) if np.isfinite(st["mean"]) else "—"
                    if primary is not None and d == primary.duration and mag == primary.magnitude:
                        c = f"**{c}**"
                    cells.append(c)
                rows.append([LABEL.get(k, k), duration_label(d)] + cells)
        out += [f"{title}:", "", _table(header, rows), ""]
    return out


TERM_NAMES = {"goal": "goal", "key_tool": "keyframe tool", "key_obj": "keyframe object",
              "robustness": "robustness −β'ΣQ̊", "bounds": "bounds penalty", "reach": "reach penalty"}


def _terms_section(task: str, runs: dict) -> list:
    done = {k: r for k, r in runs.items() if any(p.plan and p.plan.get("cost_terms") for p in r.evaluated)}
    if not done:
        return []
    beta = _configured_beta(task)
    names = [n for n in TERM_NAMES if any(n in p.plan.get("cost_terms", {}) for r in done.values() for p in r.evaluated)]
    out = ["## Eq. (4): the cost terms of the final trajectories", "",
           f"Per plan, each term's share |term| / Σ |terms| of the trajectory cost (weights applied; configured β' = "
           f"{beta:g}, `planner.trajectory.beta`; NoRob and the ablation plan with β' = 0), then the mean over the "
           "method's plans.", ""]
    rows = []
    for k, r in done.items():
        plans = [p for p in r.evaluated if p.plan.get("term_shares")]
        shares = {n: float(np.mean([p.plan["term_shares"].get(n, 0.0) for p in plans])) for n in names}
        rob = t_interval([p.plan["cost_terms"].get("robustness", 0.0) for p in plans])
        rows.append([LABEL.get(k, k), len(plans)] + [_share(shares[n]) for n in names]
                    + [_ci_g(rob), _ci_g(t_interval([p.plan["cost"] for p in plans]))])
    out.append(_table(["Method", "plans"] + [TERM_NAMES[n] for n in names] + ["robustness term, mean ± CI",
                                                                              "cost, mean ± CI"], rows))
    out.append("")
    return out


def _stack_padded(paths: list) -> np.ndarray:
    """(E, N, 3) float32 from paths of N_e ≤ N samples (an execution stopped early), NaN-padded."""
    if not paths:
        return np.zeros((0, 0, 3), np.float32)
    n = max(len(p) for p in paths)
    out = np.full((len(paths), n, 3), np.nan, np.float32)
    for i, p in enumerate(paths):
        out[i, :len(p)] = p
    return out


def _sec(x):
    if x is None:
        return "—"
    return f"{x:.0f} s" if x >= 10 else f"{x:.1f} s"


# ---------------------------------------------------------------------------------------------- #
# ScissorsHanging threshold report
# ---------------------------------------------------------------------------------------------- #
PAPER_SCISSORS_TOOL_TEXT = (
    "The paper reports no hook-selection counts for Scissors Hanging. It calls the treble hook \"the most robust "
    "choice\" from its disturbance tests (§VII-B), names it as MEE's \"best-found tool\" in the real-world "
    "experiment (§VII-D), and its VLM baseline gives the treble hook the highest confidence (0.64 ± 0.01, Table I); "
    "it does not say which hook PCC or NoRob select.")


def plot_threshold(result: dict, path: Path) -> Path | None:
    """The ramp protocol: fall force per direction and hook (hatched: held to the cap)."""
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
    ax.set_title("ScissorsHanging, ramp: force 0 → %g N over %g s through the scissors' centre of mass" %
                 (cap, result["config"]["ramp"]), fontsize=9)
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=130))
    plt.close(fig)
    return path


def plot_threshold_impulse(result: dict, path: Path) -> Path | None:
    """The impulse protocol: fall fraction against force level per hook, the half-fall level marked."""
    hooks = {h: e["impulse"] for h, e in result["hooks"].items() if e.get("impulse") and "fall_fraction" in e["impulse"]}
    if not hooks:
        return None
    ic = result["impulse_config"]
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4))
    for i, (h, c) in enumerate(hooks.items()):
        ax.plot(c["levels"], c["fall_fraction"], "o-", ms=4, color=f"C{i}", label=h)
        if c["threshold_kind"] == "interpolated":
            ax.axvline(c["threshold_N"], color=f"C{i}", ls=":", lw=1)
    paper = {"coat_hook": (18.0, "x"), "slatwall_hook": (30.0, "x"), "treble_hook": (40.0, ">")}
    for i, h in enumerate(hooks):
        if h in paper:
            f, marker = paper[h]
            ax.plot([f], [0.5], marker, color=f"C{i}", ms=9, mew=2,
                    label=f"paper: {h} " + ("stays up to 40 N" if marker == ">" else f"falls at ≈ {f:g} N"))
    ax.axhline(0.5, color="0.5", lw=0.8, ls="--")
    ax.set_xscale("log")
    ax.set_xlabel("push magnitude (N)")
    ax.set_ylabel(f"share of {ic['episodes']} episodes that fall")
    ax.set_ylim(-0.03, 1.03)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"ScissorsHanging, impulse: {ic['pulses']} pushes of {duration_label(ic['duration'])} per episode,\n"
                 f"one every {ic['interval']} control periods, directions uniform on the sphere", fontsize=9)
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=130))
    plt.close(fig)
    return path


def _impulse_cell(c: dict | None) -> str:
    if not c:
        return "—"
    if "fall_fraction" not in c:
        return c.get("error", "—")
    from .threshold import half_fall_interval

    kind, thr = c["threshold_kind"], c["threshold_N"]
    if kind == "held":
        return f"fewer than half fall up to {c['levels'][-1]:g} N"
    if kind == "at_or_below_first":
        return f"**≤ {thr:g} N** (half fall at the first level)"
    lo, hi = half_fall_interval(c["levels"], c["falls"])
    return f"**{thr:.1f} N** [{lo:.1f}, {hi:.1f}]"


def _impulse_pairs(result: dict) -> list[str]:
    """``a − b = d N [low, high]`` for every pair of hooks with impulse curves, in the task's tool order."""
    from .threshold import paired_half_fall_difference

    curves = {h: e["impulse"] for h, e in result["hooks"].items()
              if e.get("impulse") and "falls" in e["impulse"]}
    hooks = [h for h in load_task("ScissorsHanging").tools if h in curves]
    out = []
    for i, a in enumerate(hooks):
        for b in hooks[i + 1:]:
            if np.shape(curves[a]["falls"]) != np.shape(curves[b]["falls"]):
                continue
            d = paired_half_fall_difference(curves[a]["levels"], curves[a]["falls"], curves[b]["falls"])
            out.append(f"{a} − {b} = {d['difference']:+.1f} N [{d['low']:+.1f}, {d['high']:+.1f}]")
    return out


def write_threshold_report(result: dict, out_dir: Path, *, args: dict, machine: dict | None = None,
                           selection: dict | None = None, wall: dict | None = None, notes: str | None = None) -> Path:
    from .disturbance import push_substeps
    from .threshold import DIRECTION_NAMES, PAPER_THRESHOLDS_N

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    machine = machine or machine_info()
    data = {"task": "ScissorsHanging", "args": args, "machine": machine, "wall_seconds": wall or {},
            "threshold": result, "selection": selection,
            "paper": {"thresholds": PAPER_THRESHOLDS_N, "tool_text": PAPER_SCISSORS_TOOL_TEXT}}
    atomic_write_text(out_dir / "results.json", json.dumps(data, indent=1, default=json_default))
    protocols = result.get("protocols", ["ramp"])
    if "ramp" in protocols:
        plot_threshold(result, out_dir / "threshold.png")
    if "impulse" in protocols:
        plot_threshold_impulse(result, out_dir / "threshold_impulse.png")
    cfg, ic = result["config"], result.get("impulse_config", {})
    spec = load_task("ScissorsHanging")
    goal, esc = spec.goal, spec.escape
    min_h, capture = goal.min_height, goal.capture_radius
    mass = load_object(spec.object).mass
    lines = ["# ScissorsHanging: the force at which hung scissors fall", "",
             f"Generated by `{args.get('command', 'tooluse-eval')}` on {machine['date']} (paper §VII-B; raw numbers in "
             "[`results.json`](results.json); protocols in [`docs/protocol.md`](../../docs/protocol.md)).", "", "## Result", ""]
    rows = []
    for h, e in result["hooks"].items():
        key = e["keyframe"]
        if key["obj_state"] is None:
            ramp = imp = f"no hanging keyframe in {len(key['attempts'])} tries"
        else:
            ramp = ("—" if "ramp" not in protocols else
                    f"held to {cfg['max_force']:g} N in every direction" if e["held_all"]
                    else f"**{e['threshold_N']:.1f} N** ({e['weakest']})")
            imp = "—" if "impulse" not in protocols else _impulse_cell(e.get("impulse"))
        rows.append([h, PAPER_THRESHOLDS_N.get(h, "—"), ramp, imp, key["method"],
                     key["seed"] if key["seed"] is not None else "—", _fmt_value(key["value"])])
    lines.append(_table(["Hook", "Paper", "Ours, ramp: fall force (weakest direction)",
                         "Ours, impulse: force at which half the episodes fall [95 % bootstrap interval]", "keyframe method", "keyframe seed",
                         "keyframe value"], rows))
    if "ramp" in protocols:
        lines += ["", "Ramp: fall force per direction (N; \"held\" = no fall up to the cap):", ""]
        rows = []
        for h, e in result["hooks"].items():
            if e["directions"]:
                rows.append([h] + [f"{d['force_N']:.1f}" if d["fell"] else "held"
                                   for d in (e["directions"][n] for n in DIRECTION_NAMES)])
        if rows:
            lines.append(_table(["Hook"] + list(DIRECTION_NAMES), rows))
        lines += ["", "![threshold](threshold.png)", ""]
    if "impulse" in protocols:
        curves = {h: e["impulse"] for h, e in result["hooks"].items() if e.get("impulse") and "fall_fraction" in e["impulse"]}
        if curves:
            levels = next(iter(curves.values()))["levels"]
            lines += ["", f"Impulse: share of the {ic['episodes']} episodes that fall, per push magnitude:", ""]
            lines.append(_table(["Hook"] + [f"{x:g} N" for x in levels],
                                [[h] + [f"{f:.2f}" for f in c["fall_fraction"]] for h, c in curves.items()]))
            lines += ["", "![threshold_impulse](threshold_impulse.png)", ""]
    if selection:
        lines += ["## Tool selection", ""]
        tools = list(spec.tools)
        lines.append(_table(["Method"] + tools + ["none feasible"],
                            [[LABEL.get(m, m)] + [s["frequency"].get(c, 0) for c in tools + ["none feasible"]]
                             for m, s in selection.items()]))
        lines += ["", PAPER_SCISSORS_TOOL_TEXT, ""]
        if "vlm" in selection:
            lines += _vlm_section("ScissorsHanging", selection["vlm"]) + [""]
    period_ms = 1e3 / float(spec.control_freq)
    lines += ["## Protocols", "",
              "- **Keyframe:** per hook, the planner's keyframe optimization with that hook only (the scissors' release pose "
              "on it), method " + ", ".join(sorted({e['keyframe']['method'] for e in result['hooks'].values()})) +
              f"; if the released pair does not hang, the next seed (at most {cfg['tries']}).",
              f"- **Hang:** a fresh direct-control scene (the suction cup parked away), the scissors placed there at rest and "
              f"released; {cfg['settle']:g} s of physics; hung = the task's success (released, touching the hook, ring A slower "
              f"than `goal.max_ring_speed`, centre of mass ≥ {min_h * 100:g} cm above the table). Every push starts from "
              "this state in a rebuilt scene.",
              f"- **Still hanging / fallen:** the scissors still hang while they touch the hook with their centre of mass "
              f"≥ {min_h * 100:g} cm above the table; they have fallen when the task's escape test holds (centre of mass "
              f"{esc.below * 100:g} cm under the hook's lowest point, or {esc.beyond * 100:g} cm away from its work point). "
              f"Ring A leaving `goal.capture_radius` ({capture * 100:g} cm) is neither a fall nor the fall point (pushed "
              "toward the wall, the ring slides along the wire and stays)."]
    if "ramp" in protocols:
        lines.append(f"- **Ramp:** a force through the scissors' centre of mass (split over both blades ∝ mass), along a "
                     f"fixed world direction, growing linearly 0 → {cfg['max_force']:g} N over {cfg['ramp']:g} s, then held "
                     f"{cfg['hold']:g} s. Directions: away from the wall (along the hook), toward it, left/right along it "
                     "(facing the wall), down, up, and the four horizontal ones tilted 45° up. Fall force: the ramp's value in "
                     "the last control period after which the scissors still hung, before they fell; the hook's threshold is "
                     "the minimum over directions.")
    if "impulse" in protocols and ic:
        n = push_substeps(ic["duration"], spec.sim_freq, spec.control_freq)
        lines.append(f"- **Impulse:** per force level ({', '.join(f'{x:g}' for x in ic['levels'])} N), {ic['episodes']} "
                     f"episodes; each applies {ic['pulses']} pushes through the centre of mass of {duration_label(ic['duration'])} "
                     f"({n} physics substeps), one every {ic['interval']} control periods ({ic['interval'] * period_ms:g} ms), "
                     "each in a direction uniform on the sphere (episode e's from `default_rng([seed, e])`, the same for every "
                     f"hook and level), then {ic['after']:g} s free. The episode falls when the scissors met the escape test "
                     "or no longer hang at its end. Threshold: the level at which half the episodes fall, linearly "
                     "interpolated at the first crossing of 1/2 between grid levels.")
    lines += ["", "## Machine and wall time", "",
              f"- {machine['cpu']}, {machine['cores']} logical cores, {machine['platform']}, Python {machine['python']}",
              f"- Command: `{args.get('command', '')}`", "- " + ", ".join(
                  f"{h} {_sec(e.get('wall_seconds'))}" for h, e in result["hooks"].items())
              + (f"; total {_sec(wall.get('total'))}" if wall else ""), "",
              "## Where we differ from the paper", ""]
    w = mass * spec.energy.gravity
    diffs = ["The paper does not describe its disturbance test (direction, point, time profile, duration); ours are the "
             "two fixed protocols above. Choices made while developing the ramp on NoRob keyframes, for correctness and "
             "not to approach the paper's numbers: leaving the capture radius does not count as a fall (pushed toward the "
             "wall the ring slid along the wire and stayed hooked), and the four 45°-upward directions were added (purely "
             "horizontal pushes at the centre of mass, which lies below the ring, never unhooked a threaded ring).",
             f"The scissors weigh {mass * 1e3:.0f} g ({w:.2f} N). The paper's numbers come from its own hook and scissors "
             "models; ours are our own models of the three hooks (`configs/tools`)."]
    meth = {e["keyframe"]["method"] for e in result["hooks"].values()}
    if "norob" in meth:
        diffs.append("The keyframes come from NoRob (the learned MEE models were not available): they are merely "
                     "feasible release poses, not the most robust ones, so the thresholds are those of arbitrary "
                     "hanging configurations.")
    if args.get("budget_scale", 1.0) != 1.0:
        diffs.append(f"`--budget-scale {args['budget_scale']}` scales the trajectory optimizer, which the threshold tests do "
                     "not use: the keyframes keep their configured budget.")
    paper_order = ["coat_hook", "slatwall_hook", "treble_hook"]

    def order_line(name, strength):
        got = {h: s for h, s in strength.items() if s is not None}
        if len(got) < 2:
            return None
        order = sorted(got, key=lambda h: got[h])
        ours = order[0]
        for a, b in zip(order, order[1:]):
            ours += (" = " if abs(got[b] - got[a]) <= 1e-9 else " < ") + b
        want = " < ".join(h for h in paper_order if h in got)
        return f"Order by increasing fall force, {name}: ours {ours}; paper {want}" + (" — same." if ours == want else " — differs.")
    if "ramp" in protocols:
        line = order_line("ramp", {h: (cfg["max_force"] + 1 if e["held_all"] else e["threshold_N"])
                                   for h, e in result["hooks"].items() if e["directions"]})
        if line:
            diffs.append(line)
    if "impulse" in protocols:
        top = ic["levels"][-1] + 1 if ic else 1e9
        line = order_line("impulse", {h: (top if e["impulse"]["threshold_kind"] == "held" else e["impulse"]["threshold_N"])
                                      for h, e in result["hooks"].items() if e.get("impulse") and "fall_fraction" in e["impulse"]})
        if line:
            diffs.append(line)
        pairs = _impulse_pairs(result)
        if pairs:
            diffs.append("Impulse, paired differences of the half-fall level (both hooks face the same push "
                         "sequences; 95 % paired-bootstrap intervals over episodes): " + "; ".join(pairs) + ".")
    lines += [f"- {d}" for d in diffs]
    if notes:
        lines += ["", notes.strip()]
    lines += ["", "Recordings of the ramp pushes (with `--record`): `logs/threshold-<hook>-<direction>.rrd`.", ""]
    atomic_write_text(out_dir / "README.md", "\n".join(lines))
    return out_dir / "README.md"
