"""How repeatable the shipped labels are, and how close the networks come to that floor (prints a
table, gates nothing).

Each label is the best escape one randomized search found: an upper bound of the true minimum escape
energy, with an error that depends on the search's luck. Relabelling the same configurations with an
independent generator measures that error directly. For each pair, the rows of the network's held-out
test split (the split ``tooluse-train`` used) are relabelled with the shipped budget and a second
search generator (``default_rng([seed, index, 1])``; the start is redrawn exactly as the dataset drew
it and checked against the stored row). Reported, over the rows both labels call escaping, in mJ and
divided by the standard deviation of the shipped labels:

- ``repeat MAE``: |Q1 - Q2|, the labels' own repeatability;
- ``net MAE``: the shipped network against the shipped label Q1 (the training report's figure);
- ``net vs min``: the network against min(Q1, Q2), the better of the two upper bounds;
- ``Q1 > Q2`` / ``Q2 > Q1``: the share of rows where each search found the cheaper escape;
- ``held``: the rows the shipped labels call held (MEE: an escape above the start's energy; PCC:
  partially caged), ``kept`` the share of them that the second search calls held too, and ``corr``
  the correlation of Q1 and Q2 over the rows both call held: whether the labels that carry the
  information the planner needs repeat.

With ``--generators K`` each row is relabelled by K independent generators (``[seed, index, g]``, g =
1..K; the table above uses g = 1) and a line per pair follows it, over the rows the shipped labels call
held (``--held-only`` relabels only those): the median ratio of the shipped label to the lowest of all
K + 1 labels (every label is an upper bound, so the lowest is the best estimate; over the rows every
relabel calls held), and the share of them for which some generator found an escape that is not held
at all (false holds).

With ``--metric pcc`` the same is done for the partial caging clearances: the value is -ε_min, defined
only where a label is partially caged, so the MAE columns cover the rows both searches call partially
caged.

A network cannot beat the repeatability of its labels by much: its MAE against Q1 includes the label
noise of Q1. Results are cached per pair under ``logs/bench/label_repeatability/`` (interrupt and rerun
to continue; ``--fresh`` to start over).

    python bench/label_repeatability.py                      # the six pairs with escape energies
    python bench/label_repeatability.py --pairs FishScooping/shovel --rows 40 --workers 2
    python bench/label_repeatability.py --pairs FishScooping/shovel --held-only --rows 6 --generators 3
    python bench/label_repeatability.py --metric pcc --pairs ScissorsHanging/coat_hook ScissorsHanging/slatwall_hook
"""
from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

PAIRS = ("TapePulling/umbrella", "FishScooping/shovel", "FishScooping/wide_shovel", "ScissorsHanging/coat_hook",
         "ScissorsHanging/treble_hook", "ScissorsHanging/slatwall_hook")
CACHE = ROOT / "logs" / "bench" / "label_repeatability"
_W: dict = {}


def _init(task: str, tool: str, metric: str) -> None:
    from maniskill_tooluse.geometry.registry import load_object, load_tool
    from maniskill_tooluse.robustness.labels.dataset import load_label_config, routes_for
    from maniskill_tooluse.robustness.problem import EscapeProblem
    from maniskill_tooluse.robustness.labels.physics_escape import physics_for
    from maniskill_tooluse.robustness.labels.settling import settler_for
    from maniskill_tooluse.tasks.spec import load_task

    spec = load_task(task)
    problem, cfg = EscapeProblem(spec, load_object(spec.object), load_tool(tool)), load_label_config(spec.name)
    _W.update(problem=problem, cfg=cfg, metric=metric, settler=settler_for(problem, cfg.settle),
              physics=physics_for(problem, cfg.physics), routes=routes_for(spec.name, tool, cfg, metric))


def _relabel(args) -> dict:
    from maniskill_tooluse.robustness.labels.dataset import draw_start, label_start

    seed, index, stored, gen = args
    pr, cfg = _W["problem"], _W["cfg"]
    tool, start, _, _ = draw_start(pr, cfg, np.random.default_rng([seed, index]), _W["settler"])
    if not np.allclose(np.concatenate([tool, start]), stored, atol=1e-12):
        raise RuntimeError(f"row {index}: the redrawn start differs from the stored one (a changed config?)")
    lab = label_start(pr, cfg, _W["metric"], start, np.random.default_rng([seed, index, gen]), _W["physics"],
                      routes=_W["routes"])
    return {"index": index, "generator": gen, "value": lab.value, "caged": lab.caged, "seconds": lab.seconds}


def _mean(a) -> float:
    """Mean, NaN for no rows (a pair may have no rows both searches call escaping)."""
    return float(np.mean(a)) if len(a) else float("nan")


def run_pair(pair: str, metric: str, rows: int | None, workers: int, fresh: bool, generators: int = 1,
             held_only: bool = False) -> dict:
    from tqdm import tqdm

    from maniskill_tooluse.datasets.labels import dataset_path, is_held, read_dataset
    from maniskill_tooluse.metric.query import RobustnessModel
    from maniskill_tooluse.metric.train import load_arrays, load_train_config, split_indices

    task, tool = pair.split("/")
    table, meta = read_dataset(dataset_path(task, tool, metric))
    fm, x, caged, value, _ = load_arrays(task, tool, metric)
    cols = table.to_pydict()
    idx = np.asarray(cols["index"])
    _, _, test = split_indices(len(x), load_train_config().split, load_train_config().seed)
    if held_only:
        test = test[is_held(metric, value[test])]
    test = test[:rows] if rows else test
    stored = np.stack([cols[c] for c in fm.tool_cols + fm.obj_cols], 1)
    cache = CACHE / (f"{task}_{tool}.jsonl" if metric == "mee" else f"{task}_{tool}_{metric}.jsonl")
    cache.parent.mkdir(parents=True, exist_ok=True)
    if fresh and cache.exists():
        cache.unlink()
    done = {}   # (index, generator) -> relabel; records cached before generators existed are generator 1
    if cache.exists():
        for line in cache.read_text().splitlines():
            r = json.loads(line)
            done[r["index"], r.get("generator", 1)] = r
    todo = [(int(meta["seed"]), int(idx[i]), stored[i], g) for g in range(1, generators + 1) for i in test
            if (int(idx[i]), g) not in done]
    with open(cache, "a") as f, ProcessPoolExecutor(workers, initializer=_init, initargs=(task, tool, metric)) as ex:
        for r in tqdm(ex.map(_relabel, todo), total=len(todo), desc=pair, unit="label"):
            f.write(json.dumps(r) + "\n")
            f.flush()
            done[r["index"], r["generator"]] = r
    q1 = value[test]
    qg = np.array([[done[int(idx[i]), g]["value"] for i in test] for g in range(1, generators + 1)])
    q2 = qg[0]
    model = RobustnessModel.for_pair(task, tool, metric)
    tv, ov = stored[test, : len(fm.tool_cols)], stored[test, len(fm.tool_cols):]
    pred = model(tv, ov).value
    both = np.isfinite(q1) & np.isfinite(q2)
    std = float(value[np.isfinite(value)].std())
    q1b, q2b, pb = q1[both], q2[both], pred[both]
    h1, h2 = is_held(metric, q1), is_held(metric, q2)
    hb = h1 & h2
    return {
        "pair": pair, "rows": int(len(test)), "both": int(both.sum()), "std": std,
        "repeat": _mean(np.abs(q1b - q2b)), "net": _mean(np.abs(pb - q1b)),
        "net_min": _mean(np.abs(pb - np.minimum(q1b, q2b))),
        "q1_higher": _mean(q1b > q2b + 1e-6), "q2_higher": _mean(q2b > q1b + 1e-6),
        "caged_agree": float((np.isinf(q1) == np.isinf(q2)).mean()) if metric == "mee" else float((h1 == h2).mean()),
        "held": int(h1.sum()), "held_kept": float(hb.sum() / h1.sum()) if h1.any() else float("nan"),
        "held_corr": float(np.corrcoef(q1[hb], q2[hb])[0, 1]) if hb.sum() > 2 else float("nan"),
        "seconds": float(np.median([done[int(idx[i]), 1]["seconds"] for i in test])),
        **_best_of(metric, q1, qg, h1),
    }


def _best_of(metric: str, q1: np.ndarray, qg: np.ndarray, held: np.ndarray) -> dict:
    """Over the rows the shipped labels call held, with every generator's relabel: the median ratio of
    the shipped label to the lowest label of all (MEE; over the rows every relabel calls held), and
    the share for which a relabel is not held at all."""
    from maniskill_tooluse.datasets.labels import is_held

    if qg.shape[0] < 2 or not held.any():
        return {}
    allq = np.vstack([q1[None], qg])[:, held]
    best = np.min(np.where(np.isfinite(allq), allq, np.inf), axis=0)
    ratio = q1[held] / np.maximum(best, 1e-12) if metric == "mee" else np.full(int(held.sum()), np.nan)
    unheld = ~is_held(metric, qg[:, held]).all(axis=0)
    return {"best_ratio": float(np.median(ratio[~unheld])) if (~unheld).any() else float("nan"),
            "false_holds": float(unheld.mean()), "generators": int(qg.shape[0])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--metric", choices=("mee", "pcc"), default="mee")
    ap.add_argument("--pairs", nargs="*", default=None, help="task/tool (default: the six pairs with escape energies, or "
                    "with --metric pcc the three scissors pairs, the only ones with partial cages)")
    ap.add_argument("--rows", type=int, default=None, help="first N rows of each test split (default: all)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--fresh", action="store_true", help="ignore cached relabels")
    ap.add_argument("--generators", type=int, default=1, help="independent relabels per row (default 1)")
    ap.add_argument("--held-only", action="store_true", help="only the test rows whose shipped label is held")
    a = ap.parse_args()
    from maniskill_tooluse.machine import machine_line

    print(f"# machine: {machine_line()}")
    pairs = a.pairs or (list(PAIRS) if a.metric == "mee" else [p for p in PAIRS if p.startswith("ScissorsHanging/")])
    if a.generators < 1:
        ap.error(f"--generators must be at least 1, got {a.generators}")
    out = [run_pair(p, a.metric, a.rows, a.workers, a.fresh, a.generators, a.held_only) for p in pairs]
    unit = "mJ" if a.metric == "mee" else "mm"
    print(f"\n{'pair':32s} {'rows':>4s} {'std ' + unit:>7s} {'repeat MAE ' + unit + ' (/std)':>21s} "
          f"{'net MAE ' + unit + ' (/std)':>18s} {'net vs min (/std)':>18s} {'Q1>Q2':>6s} {'Q2>Q1':>6s} "
          f"{'status agree':>12s} {'held':>5s} {'kept':>5s} {'corr':>5s} {'s/label':>7s}")
    for r in out:
        s = r["std"]
        print(f"{r['pair']:32s} {r['both']:4d} {1e3 * s:7.2f} {1e3 * r['repeat']:12.2f} ({r['repeat'] / s:4.2f}) "
              f"{1e3 * r['net']:10.2f} ({r['net'] / s:4.2f}) {1e3 * r['net_min']:10.2f} ({r['net_min'] / s:4.2f}) "
              f"{r['q1_higher']:6.2f} {r['q2_higher']:6.2f} {r['caged_agree']:12.2f} {r['held']:5d} "
              f"{r['held_kept']:5.2f} {r['held_corr']:5.2f} {r['seconds']:7.2f}")
    for r in out:
        if "generators" in r:
            print(f"{r['pair']}: over its {r['held']} held rows and {r['generators']} generators, the shipped label is a "
                  f"median {r['best_ratio']:.2f}x the lowest (rows held in every relabel); {100 * r['false_holds']:.0f} % "
                  "have an escape that is not held (false holds)")


if __name__ == "__main__":
    main()
