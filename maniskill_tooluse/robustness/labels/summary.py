"""``tooluse-label --summary``: a README table of every shipped label dataset."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...config import REPO_ROOT
from ...datasets.files import OutputLock, atomic_write_text
from ...datasets.labels import HELD_ENERGY, budget_out_of, dataset_path, is_held, read_dataset
from ...datasets.revisions import check_revision, file_at
from ...tasks.spec import load_task, task_names, task_tool_metrics


def _q(v: np.ndarray, unit: float, fmt: str) -> str:
    if len(v) == 0:
        return "—"
    q = np.percentile(v, [25, 50, 75]) / unit
    return " / ".join(format(x, fmt) for x in q)


def summary_rows(root=None) -> list[dict]:
    out = []
    for task in task_names():
        for tool in load_task(task).tools:
            row = {"task": task, "tool": tool}
            for metric in ("mee", "pcc"):
                path = dataset_path(task, tool, metric, root)
                if not path.exists():
                    continue
                t, meta = read_dataset(path)
                caged = np.asarray(t.column("caged").to_pylist(), bool)
                value = np.asarray(t.column("value").to_pylist(), float)
                secs = np.asarray(t.column("seconds").to_pylist(), float)
                row[metric] = dict(n=len(caged), caged=caged.mean(), values=value[np.isfinite(value)],
                                   seconds=float(np.median(secs)), version=meta.get("code_version", "?"),
                                   budget_out=int(budget_out_of(t).sum()))
                for flag in ("focused", "settled"):
                    if flag in t.column_names:
                        row[metric][flag] = np.asarray(t.column(flag).to_pylist(), bool)
                        row[metric]["all_values"] = value
                if "focus_box" in t.column_names:
                    row[metric]["focus_box"] = np.asarray(t.column("focus_box").to_pylist(), int)
                row[metric]["focus"] = (meta.get("budget") or {}).get("focus")
            out.append(row)
    return out


def _held_of(metric: str, table) -> tuple[int, float, float]:
    """(rows, share held, median held value) of a dataset table: MEE held above 0.1 mJ (J), PCC
    partially caged (m)."""
    caged = np.asarray(table.column("caged").to_pylist(), bool)
    value = np.asarray(table.column("value").to_pylist(), float)
    held = is_held(metric, value) if metric == "mee" else caged
    return len(value), float(held.mean()) if len(value) else float("nan"), \
        float(np.median(value[held])) if held.any() else float("nan")


def _git_dataset(rev: str, path: Path):
    """The dataset table committed at ``rev`` (None where it did not exist)."""
    import io

    import pyarrow.parquet as pq

    data = file_at(rev, path)
    return None if data is None else pq.read_table(io.BytesIO(data))


def _same_rows(a, b) -> bool:
    """Two dataset tables with the same columns and values (NaN equal to NaN)."""
    if a.schema.names != b.schema.names or a.num_rows != b.num_rows:
        return False
    for name in a.schema.names:
        x, y = np.asarray(a.column(name).to_pylist()), np.asarray(b.column(name).to_pylist())
        same = np.array_equal(x, y, equal_nan=True) if x.dtype.kind == "f" else np.array_equal(x, y)
        if not same:
            return False
    return True


def compare_lines(rev: str, root=None) -> list[str]:
    """A before/after table of every dataset that differs from its version at git revision ``rev``."""
    check_revision(rev)
    out = ["", f"## Before and after: the datasets against their versions at `{rev}`", "",
           f"Held: MEE Q_mee > {HELD_ENERGY * 1e3:g} mJ, PCC partially caged; values are the held rows' median "
           "(mJ for MEE, mm for PCC). `fixtures`: the escape problem's obstacles besides the tool (budget `fixtures`).", "",
           "| task | tool | metric | rows before | rows after | held before | held after | median held before | "
           "median held after | fixtures before | fixtures after |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    n = 0
    for task in task_names():
        for tool in load_task(task).tools:
            for metric, unit in (("mee", 1e-3), ("pcc", 1e-3)):
                path = dataset_path(task, tool, metric, root)
                if not path.exists():
                    continue
                old = _git_dataset(rev, path)
                new, meta = read_dataset(path)
                if old is not None and _same_rows(old, new):
                    continue
                a = _held_of(metric, old) if old is not None else (0, float("nan"), float("nan"))
                b = _held_of(metric, new)
                old_meta = {}
                if old is not None and old.schema.metadata:
                    import json

                    old_meta = json.loads(old.schema.metadata.get(b"tooluse", b"{}"))
                fx = lambda m: ", ".join((m.get("budget") or {}).get("fixtures") or []) or "none"   # noqa: E731
                med = lambda v: "—" if not np.isfinite(v) else f"{abs(v) / unit:.2f}"   # noqa: E731
                out.append(f"| {task} | {tool} | {metric.upper()} | {a[0]} | {b[0]} | {a[1]:.1%} | {b[1]:.1%} | "
                           f"{med(a[2])} | {med(b[2])} | {fx(old_meta)} | {fx(meta)} |")
                n += 1
    if not n:
        out.append(f"| (no dataset differs from `{rev}`) |  |  |  |  |  |  |  |  |  |  |")
    return out


def write_summary(root=None, compare: str | None = None) -> Path:
    """``data/labels/README.md`` (under ``root``); with ``compare`` (a git revision), a before/after
    table of the datasets that changed since it."""
    rows = summary_rows(root)
    lines = [
        "# Robustness label datasets",
        "",
        "One Parquet file per object–tool pair and metric: `<task>/<tool>/<metric>.parquet`, one row per",
        "sample (`index`, the tool's configuration `tool_*`, the object's state `obj_*`, `caged`, `value`,",
        "`seconds`, search statistics), provenance (configs, seed, budget, code version) in the file's",
        "metadata. Regenerate with `tooluse-label --all --n 1000 --resume`; the FishScooping MEE sets have",
        "the row counts in the table, made with",
        "`tooluse-label --task FishScooping --tool T --metric mee --n N --overwrite` (then `tooluse-label --summary`).",
        "Half of the fish starts are drawn where the shovel holds the fish, and half are dropped onto the",
        "tool in the simulator and labelled where they come to rest (see below the table).",
        "",
        "An MEE label first tries walks that never rise above the start's energy (`configs/labels.yaml`,",
        "`walk`): one that reaches the escaped region proves Q_mee = 0 with a checked path. Otherwise the",
        "minimax roadmap search answers, and a descent lowers its best path's highest point (for the",
        "scissors with moves that only translate or only turn, `descent`); the value is the cheapest escape",
        "found, an upper bound. The scissors' MEE searches start with their pair's route library",
        "(`<task>/<tool>/routes.npz`, `tooluse-label --task T --tool N --routes`, which `--all` builds first):",
        "escape paths over the hook searched for once, on held starts of their own, joined to every",
        "search's roadmap and checked like its other edges (`maniskill_tooluse/robustness/labels/routes.py`).",
        "",
        "MEE: `caged` is q_c (no escape found within the budget), `value` is Q_mee in J (inf when caged).",
        "PCC: `caged` is q_pc (partially caged), `value` is Q_pcc = -ε_min in m (NaN when not partially caged).",
        "`out of budget`: rows whose search stopped before its roadmap had its guaranteed share of the budget",
        "(the time cap), column `budget_out`: no verdict, neither caged nor free, and left out of training.",
        "Most random starts are not held at all (Q_mee = 0), so besides the quartiles of all finite values the",
        f"table gives the share of starts with Q_mee > {HELD_ENERGY * 1e3:g} mJ, the quartiles among those and the "
        "largest value.",
        "",
        "| task | tool | MEE rows | q_c = 1 | out of budget | Q_mee quartiles (mJ) | Q_mee > 0 | quartiles of Q_mee > 0 (mJ) | max (mJ) | s/label | PCC rows | q_pc = 1 | out of budget | Q_pcc quartiles (mm) | s/label |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        cells = [r["task"], r["tool"]]
        for metric, unit, fmt in (("mee", 1e-3, ".1f"), ("pcc", 1e-3, ".2f")):
            m = r.get(metric)
            if m is None:
                cells += ["0", "—", "—", "—"] + (["—", "—", "—"] if metric == "mee" else []) + ["—"]
                continue
            cells += [str(m["n"]), f"{m['caged']:.0%}", str(m["budget_out"]), _q(m["values"], unit, fmt)]
            if metric == "mee":
                pos = m["values"][is_held("mee", m["values"])]
                share = len(pos) / max(len(m["values"]), 1)
                cells += [f"{share:.1%}", _q(pos, unit, fmt), f"{pos.max() / unit:.1f}" if len(pos) else "—"]
            cells.append(f"{m['seconds']:.2f}")
        lines.append("| " + " | ".join(cells) + " |")
    lines += _draw_lines(rows)
    lines += _drift_lines(root)
    if compare:
        lines += compare_lines(compare, root)
    root = Path(root) if root is not None else REPO_ROOT / "data" / "labels"
    path = root / "README.md"
    with OutputLock(path, "label summary"):
        atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def budget_drift(task: str, recorded: dict) -> list[str]:
    """The keys (``descent.drop``, ``max_evals``, ...) on which a dataset's recorded budget differs from
    what ``configs/labels.yaml`` gives its task today: such a dataset was labelled by another search, and
    ``--resume`` refuses it (``--overwrite`` relabels). The route library (``routes``, recorded with its
    file's digest by the MEE sets that search with one) is left out: it is checked against its own file."""
    from .dataset import load_label_config

    now = {k: v for k, v in load_label_config(task).raw.items() if k != "routes"}
    recorded = {k: v for k, v in (recorded or {}).items() if k != "routes"}

    def diff(a, b, prefix=""):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            x, y = a.get(k), b.get(k)
            if isinstance(x, dict) and isinstance(y, dict):
                out += diff(x, y, f"{prefix}{k}.")
            elif x != y:
                out.append(f"{prefix}{k}")
        return out
    return diff(recorded, now)


def _drift_lines(root=None) -> list[str]:
    """A section listing the datasets labelled with another budget than today's config (empty if none)."""
    rows = []
    for task, tool, metric in task_tool_metrics():
        path = dataset_path(task, tool, metric, root)
        keys = budget_drift(task, read_dataset(path)[1].get("budget") or {}) if path.exists() else []
        if keys:
            rows.append(f"| {task} | {tool} | {metric.upper()} | {', '.join(f'`{k}`' for k in keys)} |")
    if not rows:
        return []
    return ["", "## Labelled with another budget than `configs/labels.yaml` today", "",
            "These datasets' recorded budgets differ from their task's budget in `configs/labels.yaml` on the keys",
            "given (a search changed since they were labelled; the networks were trained on them as they are).",
            "`tooluse-label --resume` refuses them; `tooluse-label --task T --tool N --metric M --n ROWS --overwrite`",
            "relabels one with today's search.", "",
            "| task | tool | metric | keys that differ |", "|---|---|---|---|", *rows]


def _draw_lines(rows) -> list[str]:
    """For datasets that drew a share of their starts in a sub-box (``focus``) or dropped them onto the
    tool (``settle``), the held share in each kind of draw: the table above mixes them."""
    out = []
    for r in rows:
        for metric in ("mee", "pcc"):
            m = r.get(metric)
            if not m or "all_values" not in m:
                continue
            v = m["all_values"]
            n = len(v)
            f = m.get("focused", np.zeros(n, bool))
            st = m.get("settled")
            held = is_held(metric, v) if metric == "mee" else np.isfinite(v)
            focus = m.get("focus") or {}
            boxes = focus if isinstance(focus, list) else [focus]

            def where_of(box):
                return ", ".join(f"{part} {k} in [{lo:.3g}, {hi:.3g}]" for part in ("tool", "object")
                                 for k, (lo, hi) in (box.get(part) or {}).items())
            what = f"Q_mee > {HELD_ENERGY * 1e3:g} mJ" if metric == "mee" else "q_pc = 1"
            if "focus_box" in m:   # several boxes: each one's draws apart
                fb = m["focus_box"]
                kinds = [("uniform", fb < 0)] + [(f"box {k + 1}", fb == k) for k in range(len(boxes))]
                where = "; ".join(f"box {k + 1}: {b.get('fraction', 0):.0%}, {where_of(b)}" for k, b in enumerate(boxes))
            else:
                kinds = [("uniform", ~f), ("focused", f)] if "focused" in m else [("drawn", np.ones(n, bool))]
                where = where_of(boxes[0])
            if st is not None:
                kinds = [(f"{k}, {'settled' if s_ else 'as drawn'}", sel & (st if s_ else ~st)) for k, sel in kinds for s_ in (False, True)]
            shares = "; ".join(f"{held[sel].mean():.2%} of the {sel.sum()} {k}" for k, sel in kinds if sel.any())
            head = f"{f.mean():.0%} of the rows drawn in the focus box{'es' if len(boxes) > 1 else ''} " \
                   f"({where + ', in m and rad' if where else 'see metadata'})" \
                if "focused" in m else "the rows drawn in the task's bounds"
            if st is not None:
                head += f", {st.mean():.0%} settled on the tool"
            out.append(f"- {r['task']} / {r['tool']} / {metric.upper()}: {head}; {what} in {shares}.")
    if out:
        out = ["", "Some datasets draw a share of their starts in a sub-box of the task's bounds (`configs/labels.yaml`,",
               "`focus`, column `focused`), or drop them onto the tool in the simulator and label them where they",
               "come to rest (`settle`, column `settled`: the states the planner's rollouts produce), where the",
               "labels are not constant, so that the network sees enough of them. The table above mixes the",
               "draws; the uniform draws taken as drawn give the task's own shares:", ""] + out
    return out
