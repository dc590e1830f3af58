"""Speed and accuracy of the robustness labels (not a test: prints a table, gates nothing).

For each task and tool, ``--n`` configurations are drawn exactly as the dataset does
(``draw_start(problem, cfg, default_rng([seed, i]))``: settled on the tool first where the task's
``settle`` says so; the search then continues with that generator)
and labelled with the configured budget (``configs/labels.yaml``) and with ``--mult`` times that
budget (evaluations and nodes; an independent generator), for MEE and PCC. Reported per row:

- seconds per label at the configured budget: median / p75 / p90;
- relative error of the value against the long run, |Q - Q10| / max(|Q10|, floor), median and p75,
  over the configurations that both runs label as escaping (MEE: floor 1 mJ on Q_mee; PCC: floor
  0.5 mm on ε_min, the clearance of the best escape);
- the same median over the configurations either run finds held (MEE: Q or Q10 above 1 mJ; PCC: either
  partially caged), where the searches have real work to do: most random starts are not held, both
  runs answer 0 there, and the plain median is 0 whatever happens on the held ones;
- over the same held configurations, how far the configured label lies above the best bound either
  run found (MEE: (Q - min(Q, Q10)) / max(min(Q, Q10), floor); PCC: the same on ε_min, whose best is
  the highest). Every value is a checked path's, an upper bound on the true Q_mee (ε_min: a lower
  bound), so the tightest one known is the best estimate of the truth and a long run that stalls
  above the configured one shows no error in it; the plain relative error counts that case too;
- agreement of the caged flag (q_c for MEE, q_pc for PCC) between the two runs;
- how often the long run found a lower value (every value is an upper bound, so lower is better).

With ``--refs K`` the long run is repeated with K independent generators and the best of them (the
lowest Q_mee, the highest ε_min: each is a checked path, so the best is the tightest bound known) is
the reference: one long run can stall on a worse route than the configured run finds.

``--bitstar K`` also labels the first K configurations' MEE with OMPL BIT* (``--bitstar-seconds``, the
paper's 3 s) and compares it with the long run.

    python bench/labels.py                          # every task, its first tool, 50 configs
    python bench/labels.py --tasks ScissorsHanging --tools coat_hook treble_hook --n 20
    python bench/labels.py --all-tools --n 50 --bitstar 10
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from maniskill_tooluse.machine import machine_line  # noqa: E402
from maniskill_tooluse.geometry.registry import load_object, load_tool  # noqa: E402
from maniskill_tooluse.robustness.labels.dataset import draw_start, label_start, load_label_config, routes_for  # noqa: E402
from maniskill_tooluse.robustness.labels.label import label_mee  # noqa: E402
from maniskill_tooluse.robustness.labels.physics_escape import physics_for  # noqa: E402
from maniskill_tooluse.robustness.problem import EscapeProblem  # noqa: E402
from maniskill_tooluse.robustness.labels.settling import settler_for  # noqa: E402
from maniskill_tooluse.tasks.spec import load_task  # noqa: E402

TASKS = ("TapePulling", "FishScooping", "ScissorsHanging")
FLOOR = {"mee": 1e-3, "pcc": 5e-4}   # J, m


def scalar(metric: str, lab) -> float:
    """The compared value: Q_mee (J, inf if caged) or ε_min (m) of the best escape."""
    return lab.value if metric == "mee" else lab.bottleneck


def run_one(problem, cfg, metric, seed, i, params, search_seed=None, settler=None, physics=None, routes=None):
    rng = np.random.default_rng([seed, i])
    _, start, _, _ = draw_start(problem, cfg, rng, settler)
    if search_seed is not None:
        rng = np.random.default_rng([seed, i, search_seed])
    if routes is None:
        cfg = dataclasses.replace(cfg, routes=None)   # a search of its own, without the pair's route library
    return label_start(problem, cfg, metric, start, rng, physics, params, routes=routes)


def pct(x, q):
    return float(np.percentile(x, q)) if len(x) else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="*", default=list(TASKS))
    ap.add_argument("--tools", nargs="*", default=None, help="default: each task's first tool")
    ap.add_argument("--all-tools", action="store_true")
    ap.add_argument("--metrics", nargs="*", default=["mee", "pcc"])
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--mult", type=float, default=10.0)
    ap.add_argument("--refs", type=int, default=1, help="long runs per configuration (independent generators); the best is the reference")
    ap.add_argument("--refs-without-routes", action="store_true",
                    help="long runs search without the pair's route library (robustness/labels/routes.py): a reference the library cannot bias")
    ap.add_argument("--bitstar", type=int, default=0, help="configurations also labelled with BIT*")
    ap.add_argument("--bitstar-seconds", type=float, default=3.0)
    ap.add_argument("--verbose", action="store_true", help="one line per configuration")
    a = ap.parse_args()
    print(f"# machine: {machine_line()}")
    print(f"# n={a.n} seed={a.seed} long run = {a.mult:g}x max_evals and max_nodes, best of {a.refs}"
          + (", without the route libraries" if a.refs_without_routes else ""))
    header = (f"{'task':16s} {'tool':14s} {'metric':4s} {'med s':>6s} {'p75 s':>6s} {'p90 s':>6s} "
              f"{'med 10x s':>9s} {'relerr med':>10s} {'p75':>6s} {'held':>5s} {'held med':>8s} {'caged agree':>11s} {'caged':>6s} "
              f"{'10x lower':>9s} {'held over best':>14s} {'evals med':>9s}")
    rows = []
    for task in a.tasks:
        spec = load_task(task)
        tools = spec.tools if a.all_tools else (a.tools or [spec.tools[0]])
        cfg = load_label_config(spec.name)
        for tool in tools:
            if tool not in spec.tools:
                continue
            problem = EscapeProblem(spec, load_object(spec.object), load_tool(tool))
            settler = settler_for(problem, cfg.settle)
            physics = physics_for(problem, cfg.physics)   # used by MEE labels only
            for metric in a.metrics:
                routes = routes_for(spec.name, tool, cfg, metric)
                ref_routes = None if a.refs_without_routes else routes
                base = cfg.search
                long = dataclasses.replace(base, max_evals=int(base.max_evals * a.mult),
                                           max_nodes=int(base.max_nodes * a.mult), time_budget=base.time_budget * a.mult)
                secs, secs10, err, agree, caged, lower, evals, held_err, held_over = [], [], [], [], [], [], [], [], []
                for i in range(a.n):
                    lab = run_one(problem, cfg, metric, a.seed, i, base, settler=settler, physics=physics, routes=routes)
                    refs = [run_one(problem, cfg, metric, a.seed, i, long, search_seed=1 + k, settler=settler, physics=physics,
                                    routes=ref_routes) for k in range(max(a.refs, 1))]
                    ref = min(refs, key=lambda r: scalar(metric, r) if metric == "mee" else -scalar(metric, r))
                    q, q10 = scalar(metric, lab), scalar(metric, ref)
                    secs.append(lab.seconds)
                    secs10.append(float(np.mean([r.seconds for r in refs])))
                    evals.append(lab.evals)
                    agree.append(lab.caged == ref.caged)
                    caged.append(lab.caged)
                    if np.isfinite(q) and np.isfinite(q10):
                        err.append(abs(q - q10) / max(abs(q10), FLOOR[metric]))
                        held = max(q, q10) > FLOOR[metric] if metric == "mee" else (lab.caged or ref.caged)
                        if held:
                            held_err.append(err[-1])
                            best = min(q, q10) if metric == "mee" else max(q, q10)
                            held_over.append(abs(q - best) / max(abs(best), FLOOR[metric]))
                        lower.append(q10 < q - 1e-12 if metric == "mee" else q10 > q + 1e-12)
                    if a.verbose:
                        print(f"  {task} {tool} {metric} #{i}: Q={q:.6g} ({lab.seconds:.2f} s, {lab.evals} evals, "
                              f"caged={lab.caged})  Q10={q10:.6g} ({ref.seconds:.2f} s, caged={ref.caged})", flush=True)
                row = (f"{task:16s} {tool:14s} {metric:4s} {np.median(secs):6.2f} {pct(secs, 75):6.2f} {pct(secs, 90):6.2f} "
                       f"{np.median(secs10):9.2f} {pct(err, 50):10.4f} {pct(err, 75):6.4f} {len(held_err) / a.n:5.2f} "
                       f"{pct(held_err, 50):8.4f} {np.mean(agree):11.2f} "
                       f"{np.mean(caged):6.2f} {np.mean(lower) if lower else float('nan'):9.2f} {pct(held_over, 50):14.4f} "
                       f"{np.median(evals):9.0f}")
                rows.append(row)
                print(header + "\n" + row, flush=True)
                if metric == "mee" and a.bitstar:
                    for i in range(min(a.bitstar, a.n)):
                        rng = np.random.default_rng([a.seed, i])
                        _, start, _, _ = draw_start(problem, cfg, rng, settler)
                        p = dataclasses.replace(base, time_budget=a.bitstar_seconds)
                        t0 = time.perf_counter()
                        bl = label_mee(problem, start, p, rng, method="bitstar")
                        ref = run_one(problem, cfg, "mee", a.seed, i, long, search_seed=1, settler=settler, physics=physics,
                                      routes=ref_routes)
                        print(f"  bitstar {task} {tool} #{i}: Q_bit={bl.value:.6g} caged={bl.caged} "
                              f"({time.perf_counter() - t0:.1f} s)  Q10={ref.value:.6g} caged={ref.caged}", flush=True)
    print("\n# summary")
    print(header)
    print("\n".join(rows))


if __name__ == "__main__":
    main()
