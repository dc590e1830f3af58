"""The report of the real-world study in simulation (:mod:`.real_world`): ``real_world.md``,
``real_world.json`` and ``real_world.png`` in ``reports/ScissorsHanging/``. Presentation only: editing
this file keeps the study's finished runs."""
from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

import numpy as np

from ..tasks.spec import load_task

PAPER = {"mee": 0.83, "pcc": 0.50}
LABEL = {"mee": "MEE", "pcc": "PCC", "norob": "NoRob"}
COLOURS = {"mee": "tab:blue", "pcc": "tab:orange", "norob": "tab:gray"}
BINS_MM = [0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 64.0]


def _rate(rows, ci: bool = False) -> str:
    n = len(rows)
    k = sum(bool(r["success"]) for r in rows)
    if not n:
        return "–"
    if not ci:
        return f"{k / n:.2f} ({k}/{n})"
    lo, hi = _wilson(k, n)
    return f"{k / n:.2f} ({k}/{n}; 95 % CI {lo:.2f}–{hi:.2f})"


def _fisher(k1: int, n1: int, k2: int, n2: int) -> float:
    """Two-sided Fisher exact p-value of a 2x2 table (successes k of n in two groups): the sum of the
    hypergeometric probabilities of all tables with the same margins no more likely than the observed one."""
    K, N = k1 + k2, n1 + n2

    def prob(a):
        return math.comb(n1, a) * math.comb(n2, K - a) / math.comb(N, K)

    p0 = prob(k1)
    lo, hi = max(0, K - n2), min(n1, K)
    return min(1.0, sum(prob(a) for a in range(lo, hi + 1) if prob(a) <= p0 * (1 + 1e-9)))


def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def _failure(r: dict) -> str:
    """A failure's class; a stop with what stopped it (``stopped (tracking)``: the arm was blocked)."""
    f = r.get("failure", "")
    if f == "stopped" and r.get("reason"):
        return f"stopped ({r['reason'].split(':')[0].strip()})"
    return f


def plot(runs: list[dict], path: Path) -> Path | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in runs if r.get("pose_error_mm") is not None]
    if not rows:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    rng = np.random.default_rng(0)
    methods = list(dict.fromkeys(r["method"] for r in rows))
    for ax, key, unit, bins in ((axes[0], "pose_error_mm", "mm", BINS_MM),
                                (axes[1], "yaw_error_deg", "deg", [0, 0.1, 0.25, 0.5, 1, 2, 4, 90])):
        for j, m in enumerate(methods):
            rr = [r for r in rows if r["method"] == m]
            x = np.array([max(r[key], 1e-3) for r in rr])
            y = np.array([float(r["success"]) for r in rr])
            ax.scatter(x, y + rng.uniform(-0.04, 0.04, len(y)) + (j - 0.5) * 0.03, s=12, alpha=0.5,
                       color=COLOURS.get(m), label=f"{LABEL.get(m, m)} runs")
            cx, cy, lo, hi = [], [], [], []
            for a, b in zip(bins[:-1], bins[1:]):
                sel = (x >= max(a, 1e-3)) & (x < b)
                if sel.sum() == 0:
                    continue
                k, n = int(y[sel].sum()), int(sel.sum())
                cx.append(float(np.exp(np.mean(np.log(x[sel])))))
                cy.append(k / n)
                w = _wilson(k, n)
                lo.append(max(0.0, k / n - w[0]))   # rounding can put the bound a hair past the rate
                hi.append(max(0.0, w[1] - k / n))
            ax.errorbar(cx, cy, yerr=[lo, hi], color=COLOURS.get(m), marker="o", lw=1.5, capsize=3,
                        label=f"{LABEL.get(m, m)} success rate (95 % Wilson)")
        ax.set_xscale("log")
        ax.set_ylim(-0.1, 1.1)
        ax.set_xlabel(f"error of the pose estimate ({'position' if unit == 'mm' else 'yaw'}, {unit})")
        ax.set_ylabel("success")
        ax.grid(alpha=0.3)
    for m in methods:
        if m in PAPER:
            for ax in axes:
                ax.axhline(PAPER[m], color=COLOURS.get(m), ls=":", lw=1)
    axes[0].legend(fontsize=7, loc="lower left")
    fig.suptitle("ScissorsHanging, perception in the loop: success against the pose estimate's error "
                 "(dotted: the paper's real-world rates)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def write_report(out_dir: Path, runs: list[dict], opts: dict, machine: dict, wall: float, intr, he, truth) -> Path:
    from ..datasets.files import atomic_write_text, json_default

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    methods = opts["methods"]
    spec = load_task("ScissorsHanging")
    png = plot(runs, out_dir / "real_world.png")
    # the calibration used, against the synthetic camera's truth
    K = intr.K
    he_dp = float(np.linalg.norm(he.X[:3, 3] - truth.mount[:3, 3]))
    R = he.X[:3, :3].T @ truth.mount[:3, :3]
    he_dr = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(R) - 1) / 2))))
    cal = {"fx_error_percent": float((K[0, 0] / truth.K[0, 0] - 1) * 100), "fy_error_percent": float((K[1, 1] / truth.K[1, 1] - 1) * 100),
           "hand_eye_method": he.method, "hand_eye_error_mm": he_dp * 1e3, "hand_eye_error_deg": he_dr}
    data = {"options": opts, "machine": machine, "wall_seconds": wall, "calibration_vs_truth": cal, "runs": runs}
    atomic_write_text(out_dir / "real_world.json", json.dumps(data, indent=1, default=json_default))
    L = []
    L.append("# ScissorsHanging: the real-world experiment in simulation, perception in the loop\n")
    L.append(f"Generated by `{opts['command']}` on {machine['date']} (paper §VII, Table III; every run in "
             "[`real_world.json`](real_world.json)).\n")
    L.append("## Result\n")
    L.append("| Method | Paper (real rig, Table III) | Ours (simulation, camera in the loop) | pose error: median / max | "
             "hooks chosen | failures |")
    L.append("|---|---|---|---|---|---|")
    for m in methods:
        base = [r for r in runs if r["method"] == m and r["level"] == "base"]
        pe = [r["pose_error_mm"] for r in base if r.get("pose_error_mm") is not None]
        ye = [r["yaw_error_deg"] for r in base if r.get("yaw_error_deg") is not None]
        tools = Counter(r.get("tool", "none") for r in base)
        fails = Counter(_failure(r) for r in base if not r["success"])
        L.append(f"| {LABEL.get(m, m)} | {PAPER.get(m, float('nan')):.2f} | **{_rate(base, ci=True)}** | "
                 + (f"{np.median(pe):.2f} / {max(pe):.2f} mm, {np.median(ye):.2f} / {max(ye):.2f}°" if pe else "–")
                 + " | " + ", ".join(f"{t} {c}" for t, c in tools.most_common()) + " | "
                 + (", ".join(f"{f} {c}" for f, c in fails.most_common()) or "none") + " |")
    L.append("")
    L.append(f"Each of ours is {opts['runs']} runs (scene seeds {opts['seed']}–{opts['seed'] + opts['runs'] - 1}); "
             "the paper's table is 20 runs in total for both methods (its rates fit 10/12 and 4/8). The intervals are "
             "95 % Wilson score intervals of a binomial rate.\n")
    if "mee" in methods and "pcc" in methods:
        kk = {m: (sum(bool(r["success"]) for r in runs if r["method"] == m and r["level"] == "base"),
                  sum(1 for r in runs if r["method"] == m and r["level"] == "base")) for m in ("mee", "pcc")}
        if kk["mee"][1] and kk["pcc"][1]:
            p = _fisher(*kk["mee"], *kk["pcc"])
            diff = kk["mee"][0] / kk["mee"][1] - kk["pcc"][0] / kk["pcc"][1]
            L.append(f"MEE − PCC: {diff:+.2f} (paper +0.33); two-sided Fisher exact p = {p:.3g} for the difference "
                     f"in our runs" + (" (the paper's 10/12 against 4/8 gives p = "
                                       f"{_fisher(10, 12, 4, 8):.2g}).\n"))
    fail_rows = [r for r in runs if r["level"] == "base" and not r["success"]]
    ctrl_rows = [r for r in fail_rows if r.get("with_true_pose") is not None]
    if ctrl_rows:
        same = sum(not r["with_true_pose"]["success"] for r in ctrl_rows)
        L.append(f"Of the {len(fail_rows)} failed runs, {len(ctrl_rows)} were repeated with the simulator's true pose "
                 f"instead of the estimate: {same} fail{'s' if same == 1 else ''} again (the plan, not the perception), "
                 f"{len(ctrl_rows) - same} succeed{'s' if len(ctrl_rows) - same == 1 else ''} (the estimate made "
                 f"{'it' if len(ctrl_rows) - same == 1 else 'them'} fail).\n")
    if fail_rows:
        L.append("Failed runs:\n")
        for r in fail_rows:
            pe = r.get("pose_error_mm")
            ctrl = r.get("with_true_pose")
            L.append(f"- {LABEL.get(r['method'], r['method'])} seed {r['seed']}: {r['failure']}"
                     + (f" (pose off by {pe:.2f} mm, {r['yaw_error_deg']:.2f}°)" if pe is not None else "")
                     + (f": {r['reason']}" if r.get("reason") else "")
                     + ("" if ctrl is None else "; with the simulator's true pose instead of the estimate it "
                        + ("succeeds: the estimate made it fail" if ctrl["success"] else
                           f"fails too ({ctrl['failure']}): the plan, not the perception")))
        L.append("")
    if opts["sweep_runs"]:
        L.append("## Success against the pose error\n")
        first = "The first scene" if opts["sweep_runs"] == 1 else f"The first {opts['sweep_runs']} scenes"
        L.append(f"{first} of each method again, with the hand-eye off by a fixed rotation "
                 "about a random axis and a shift along a random direction (each level), beside the runs above"
                 + (" (one scene per level: where a run still succeeds, not a rate)" if opts["sweep_runs"] < 5 else "")
                 + ":\n")
        head = ("| hand-eye error | pose error: mean position / yaw | " + " | ".join(f"{LABEL.get(m, m)} success" for m in methods)
                + " | failures (all methods) |")
        L.append(head)
        L.append("|" + "---|" * (3 + len(methods)))
        levels = ["base"] + sorted({r["level"] for r in runs if r["level"] != "base"}, key=lambda s: int(s[1:]))
        for lv in levels:
            rr = [r for r in runs if r["level"] == lv]
            if not rr:
                continue
            if lv == "base":
                sp, sr = opts["hand_eye_sigma"]["position_mm"], opts["hand_eye_sigma"]["rotation_deg"]
                what = f"as calibrated (σ {np.mean(sp):.3f} mm, {np.mean(sr):.4f}° per axis)"
            else:
                what = f"{rr[0]['level_rotation_deg']:g}° and {rr[0]['level_shift_mm']:g} mm"
            pe = [r["pose_error_mm"] for r in rr if r.get("pose_error_mm") is not None]
            ye = [r["yaw_error_deg"] for r in rr if r.get("yaw_error_deg") is not None]
            fails = Counter(_failure(r) for r in rr if not r["success"])
            L.append(f"| {what} | " + (f"{np.mean(pe):.2f} mm / {np.mean(ye):.2f}°" if pe else "–") + " | "
                     + " | ".join(_rate([r for r in rr if r["method"] == m]) for m in methods) + " | "
                     + (", ".join(f"{f} {c}" for f, c in fails.most_common()) or "none") + " |")
        L.append("")
    if png is not None:
        L.append(f"![success against the pose error]({png.name})\n")
    L.append("## Protocol\n")
    st, goal = spec.scene.object_start, spec.goal
    L.append("- **Scene:** the task's reset with the run's seed: the scissors lie closed, blade A up, ring A within "
             f"±{st.jitter_xy * 100:g} cm of ({st.x:g}, {st.y:g}) m and turned within ±{math.degrees(st.jitter_yaw):g}° "
             f"(configs/tasks/{Path(spec.file).name}); the physics settles them.")
    L.append(f"- **Rig:** `{opts['rig']}`: the xArm backend against the sim-backed fake (bring-up, envelope, streaming, "
             "suction), as `tooluse-run --backend xarm --pose-source camera`.")
    L.append("- **Look:** a joint move to the rig file's `camera.look` pose; one frame of the synthetic camera mounted where "
             "configs/perception/synthetic_camera.yaml puts it (the truth), rendering the simulator's scissors on the "
             "textured table with lens distortion, blur and noise.")
    L.append(f"- **Estimate:** maniskill_tooluse/perception/object_pose.py with `{opts['camera']}` (calibrated intrinsics) "
             "and the hand-eye = the truth composed with an error drawn per run from `hand_eye.yaml`'s uncertainty "
             f"(one standard deviation per axis: {np.round(opts['hand_eye_sigma']['position_mm'], 4).tolist()} mm, "
             f"{np.round(opts['hand_eye_sigma']['rotation_deg'], 5).tolist()}°).")
    L.append("- **Plan:** the method's planner (keyframe over the three hooks, insertion path, VP-STO transfer) with the "
             "scissors where the estimate says; the pick at the estimated pose. A plan the arm cannot follow is planned "
             "again (up to twice, as tooluse-run). The keyframe does not depend on where the scissors lie: a sweep run "
             "reuses its scene's.")
    L.append("- **Execute:** the whole plan on the fake: approach, suction on (the simulated cup grabs what its lip "
             "touches), carry, release, settle. **Success** is the simulator's verdict (released, on the hook, ring A "
             f"slow, centre of mass ≥ {goal.min_height * 100:g} cm above the table). A stop by the backend (`stopped (tracking)`: the arm "
             "held back, e.g. the scissors carried off-centre running into the hook or the wall) is a failure.")
    L.append("")
    L.append("## The calibration used\n")
    L.append(f"- `{opts['camera']}`: fx {K[0, 0]:.2f}, fy {K[1, 1]:.2f} px ({cal['fx_error_percent']:+.3f} %, "
             f"{cal['fy_error_percent']:+.3f} % from the synthetic camera's truth).")
    L.append(f"- `{opts['hand_eye']}`: method {he.method}, {cal['hand_eye_error_mm']:.3f} mm and "
             f"{cal['hand_eye_error_deg']:.4f}° from the true mount.")
    L.append("- Made with `tooluse-calibrate capture --rig sim_rig`, `camera --rig sim_rig`, `hand-eye --rig sim_rig` "
             "(calibration/README.md).\n")
    L.append("## Where we differ from the paper\n")
    L.append("- Simulation, not the rig: the camera is synthetic (flat-shaded convex pieces on a textured table: no "
             "shadows, reflections or clutter), the robot's kinematics are exact (the flange pose the calibration "
             "and the estimate use is the simulator's), and the scissors are the task's model. The paper's failures "
             "came from \"errors in pose estimation and slight physical misalignments\"; here the pose error is the "
             "perception pipeline's own, and the sweep shows how much of it the plans tolerate.")
    L.append(f"- {opts['runs']} runs per method (the issue's protocol: 20), the sweep {opts['sweep_runs']} scenes per "
             "method and level; the paper's 20 were split between the two methods.")
    L.append("- Our hooks, scissors and metrics are this project's models (reports/ScissorsHanging/README.md: PCC "
             "selects as NoRob does, its networks having learned that almost no scissors start is partially caged).")
    L.append("")
    L.append("## Machine and wall time\n")
    L.append(f"- {machine['cpu']}, {machine['cores']} logical cores, {machine['platform']}, Python {machine['python']}; "
             f"load average at start {machine.get('load_average_at_start')}")
    secs = [r["seconds"] for r in runs if "seconds" in r]
    L.append(f"- {len(runs)} runs, {np.mean(secs):.0f} s each on average (finished runs resumed from `.partial/` count "
             f"their first computation); this invocation {wall:.0f} s")
    L.append(f"- Command: `{opts['command']}`")
    path = out_dir / "real_world.md"
    path.write_text("\n".join(L) + "\n")
    return path
