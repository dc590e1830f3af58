"""``tooluse-train --report``: test-set scores of every shipped model, a markdown table and, per task,
violin plots of |Q̂ − Q| (the paper's Fig. 7) under ``models/<task>/report/``."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..datasets.files import OutputLock, atomic_write, atomic_write_text
from ..datasets.labels import HELD_ENERGY, dataset_path, is_held, read_metadata
from ..tasks.spec import load_task, task_names, task_tool_metrics
from .train import load_checkpoint, model_path, models_dir, predict, scores_of

UNITS = {"mee": (1e-3, "mJ"), "pcc": (1e-3, "mm")}


def _shipped_meta(task: str, tool: str, metric: str) -> dict | None:
    """The shipped dataset's metadata, None if there is none."""
    path = dataset_path(task, tool, metric)
    return read_metadata(path) if path.exists() else None


def _trained_on(info: dict, meta: dict | None) -> bool:
    """Whether a network was trained on the dataset with this metadata: the same rows and search
    budget (a dataset's code version is refreshed by every resumed run, so it is not compared)."""
    d = info.get("dataset", {})
    return meta is not None and (meta.get("rows"), meta.get("budget")) == (d.get("rows"), d.get("budget"))


def _provenance(info: dict, meta: dict | None) -> str:
    """The labels a network was trained on (rows, code version), and whether they are the shipped
    dataset's."""
    d = info.get("dataset", {})
    text = f"{d.get('rows', '?')} rows, {d.get('code_version', '?')}"
    if meta is not None and not _trained_on(info, meta):
        text += f" — **not the shipped labels** ({meta.get('rows', '?')} rows, {meta.get('code_version', '?')})"
    return text


def _test_split(task: str, tool: str, metric: str, info: dict, meta: dict | None):
    """(features, caged, value, train rows, test rows) of a network's own split of the shipped
    dataset, or None when the network was not trained on it."""
    from .train import feature_options, load_arrays, split_indices

    if not _trained_on(info, meta):
        return None
    cfg = info.get("train_config", {})
    _, x, caged, value, _ = load_arrays(task, tool, metric, features=feature_options(cfg))
    train, _, test = split_indices(len(x), cfg.get("split", (0.8, 0.1, 0.1)), cfg.get("seed", 0))
    return x, caged, value, train, test


def _held_mae(metric: str, split, s: dict) -> str:
    """MAE (and its count) over the MEE test rows whose label is held (Q_mee > 0.1 mJ), from the test
    scores ``s`` (whose errors cover the rows with a defined value, held ones among them): most starts
    are not held at all, so the all-rows MAE can be small while these, the rows that steer the
    planner, are missed."""
    from .train import value_mask

    if split is None:
        return "—"
    _, caged, value, _, test = split
    defined = value[test][value_mask(metric, caged[test], value[test])]
    held = is_held(metric, defined)
    if not held.any():
        return "— (0 rows)"
    unit, uname = UNITS[metric]
    err = np.asarray(s["abs_errors"])[held]
    return (f"{err.mean() / unit:.2f} {uname} ({int(held.sum())} rows, labels "
            f"{np.median(defined[held]) / unit:.1f} {uname} median)")


def _constant_mae(metric: str, split) -> float:
    """Test MAE of the trivial predictor that answers the training labels' median everywhere. The
    value labels are skewed (mostly 0, a tail of held starts), so this beats predicting the mean,
    and MAE/std can look small for a network that has learned nothing: the network must beat this."""
    from .train import value_mask

    if split is None:
        return float("nan")
    _, caged, value, train, test = split
    tr = value[train][value_mask(metric, caged[train], value[train])]
    te = value[test][value_mask(metric, caged[test], value[test])]
    return float(np.abs(te - np.median(tr)).mean()) if len(tr) and len(te) else float("nan")


def rank_auc(pos: np.ndarray, neg: np.ndarray) -> float:
    """P(a score from ``pos`` > one from ``neg``), ties counting half (the ROC curve's area); NaN when
    either is empty. 0.5 for any constant."""
    pos, neg = np.asarray(pos, float).reshape(-1), np.asarray(neg, float).reshape(-1)
    if not len(pos) or not len(neg):
        return float("nan")
    neg = np.sort(neg)
    below = np.searchsorted(neg, pos, side="left")
    ties = np.searchsorted(neg, pos, side="right") - below
    return float((below + 0.5 * ties).sum() / (len(pos) * len(neg)))


def held_auc(metric: str, caged: np.ndarray, value: np.ndarray, predicted: np.ndarray) -> float:
    """How well the predicted MEE values (clamped, as the planner reads them) rank the held test rows
    (Q_mee > 0.1 mJ) above those that are not, over the rows whose value is defined: :func:`rank_auc`.
    NaN for PCC, or without both kinds of rows."""
    from .train import value_mask

    if metric != "mee":
        return float("nan")
    m = value_mask(metric, caged, value)
    held = is_held(metric, value[m])
    return rank_auc(predicted[m][held], predicted[m][~held])


def _checkpoint_info(data: bytes) -> dict:
    """The ``info`` of a checkpoint given as its file's bytes."""
    import io

    import torch

    return torch.load(io.BytesIO(data), map_location="cpu", weights_only=False)["info"]


def _stored_figures(info: dict, metric: str) -> list[str]:
    """A network's test figures as stored at training (test rows, value MAE, label std, MAE/std), its
    extra inputs and the labels it learned from."""
    unit, uname = UNITS[metric]
    s = info["scores"]["test"]
    mae, std = s["value_mae"], s["value_std"]
    fmt = lambda v: f"{v / unit:.2f} {uname}" if np.isfinite(v) else "—"   # noqa: E731
    ratio = f"{mae / std:.2f}" if np.isfinite(mae) and np.isfinite(std) and std > 1e-9 else "—"
    cfg = info.get("train_config", {})
    inputs = ", ".join(k for k in ("link_positions", "world_positions") if cfg.get(k)) or "none"
    d = info.get("dataset", {})
    return [str(s["n"]), fmt(mae), fmt(std), ratio, inputs, f"{d.get('rows', '?')} rows, {d.get('code_version', '?')}"]


def compare_lines(rev: str, root=None) -> list[str]:
    """A before/after table of every network whose checkpoint differs from the one committed at git
    revision ``rev``, from the figures each stored at training (its own test split)."""
    from ..datasets.revisions import check_revision, file_at

    check_revision(rev)
    root = Path(root) if root is not None else models_dir()
    out = ["", f"## Before and after: the networks against their versions at `{rev}`", "",
           "Figures stored at training, on each network's own test split of the labels it learned from (the",
           "table above scores the current networks again on the shipped labels). `inputs`: features besides the",
           "tool's configuration and the object's state (`configs/metric.yaml`, docs/configs.md).", "",
           "| task | tool | metric | test rows before | after | value MAE before | after | label std before | after | "
           "MAE/std before | after | inputs before | after | trained on before | after |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    rows = []
    for task, tool, metric in task_tool_metrics():
        p = model_path(task, tool, metric, root)
        data = file_at(rev, p) if p.exists() else None
        if not p.exists() or data == p.read_bytes():
            continue
        before = _stored_figures(_checkpoint_info(data), metric) if data is not None else ["—"] * 6
        after = _stored_figures(load_checkpoint(p)[2], metric)
        rows.append("| " + " | ".join([task, tool, metric.upper()] + [c for ba in zip(before, after) for c in ba]) + " |")
    out += rows
    if not rows:
        out.append(f"| (no network differs from `{rev}`) |" + "  |" * 14)
    return out


def write_report(root=None, compare: str | None = None) -> Path:
    """``models/README.md`` (under ``root``) and the violin plots; with ``compare`` (a git revision), a
    before/after table of the networks that changed since it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    root = Path(root) if root is not None else models_dir()
    extra = compare_lines(compare, root) if compare else []   # a bad revision fails before anything is written
    with OutputLock(root / "README.md", "model report"):
        return _write_report(root, plt, extra)


def _write_report(root: Path, plt, extra: list[str]) -> Path:
    lines = [
        "# Learned robustness metric: held-out test scores",
        "",
        "One network per object–tool pair and metric (paper §VI-B), trained with `tooluse-train --all`",
        "on the shipped label datasets (80/10/10 seeded split). Status accuracy is of q̂ ≥ 0.5 against the",
        "label; the value MAE is over the test rows whose value is defined (MEE: not completely caged; PCC:",
        "partially caged), next to the standard deviation of those labels (MAE/std: 1 = no better than",
        "predicting the mean). `trained on` gives the labels a network learned from (rows, and the code",
        "version that produced them); a network trained on other labels than the shipped dataset says so.",
        "`held MAE` (MEE) is the MAE over the test rows whose label says held "
        f"(Q_mee > {HELD_ENERGY * 1e3:g} mJ): in most",
        "pairs few starts are held, and these are the rows that steer the planner. `constant MAE` is the",
        "test MAE of answering the training labels' median everywhere; the labels are skewed (mostly 0),",
        "so that constant reaches a small MAE/std too. The answer with the least expected absolute error",
        "at a configuration is the median of its possible labels, and that is 0 wherever a start there is",
        "more likely not held than held: where held starts are a minority everywhere (the wide shovel:",
        "2.6 % of its rows), the constant is close to the best MAE any predictor can reach, and",
        "`MAE/const.` ≈ 1 does not say the network has learned nothing. `held AUC` says whether it has:",
        "the probability that the network (clamped, as the planner reads it) answers a held test row",
        "above one that is not, ties counting half. Any constant scores 0.5; the planner keeps the",
        "configuration it answers highest.",
        "",
        "| task | tool | metric | test rows | status acc. | caged frac. | value rows | value MAE | label std | MAE/std | constant MAE | MAE/const. | held MAE | held AUC | trained on |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    figures = []
    all_errs = {}   # every checkpoint is read before anything is written: a damaged one changes nothing
    for task in task_names():
        errs = all_errs[task] = {}
        for tool in load_task(task).tools:
            for metric in ("mee", "pcc"):
                p = model_path(task, tool, metric, root)
                if not p.exists():
                    continue
                net, norm, info = load_checkpoint(p)
                meta = _shipped_meta(task, tool, metric)
                split = _test_split(task, tool, metric, info, meta)
                # Scored again as the planner reads the network (values clamped to the label's range),
                # on its own test split of the shipped labels; the scores stored at training otherwise.
                no_held, auc = False, float("nan")
                if split is None:
                    s = info["scores"]["test"]
                else:
                    x, caged, value, _, test = split
                    status, predicted = predict(net, norm, x[test], metric)
                    s = scores_of(status, predicted, caged[test], value[test], metric)
                    no_held = metric == "mee" and not is_held(metric, value[test]).any()
                    auc = held_auc(metric, caged[test], value[test], predicted)
                unit, uname = UNITS[metric]
                std, mae = s["value_std"], s["value_mae"]
                if not (np.isfinite(std) and std > 1e-9):
                    ratio = "— (constant labels)"
                elif no_held:   # every test label below the held threshold: its spread is noise
                    ratio = "— (no held test rows)"
                else:
                    ratio = f"{mae / std:.2f}"
                const = _constant_mae(metric, split)
                const_s = f"{const / unit:.2f} {uname}" if np.isfinite(const) else "—"
                vs_const = (f"{mae / const:.2f}" if np.isfinite(const) and np.isfinite(mae) and const > 1e-9
                            and not no_held else "—")
                mae_s = f"{mae / unit:.2f} {uname}" if np.isfinite(mae) else "— (no values)"
                std_s = f"{std / unit:.2f} {uname}" if np.isfinite(std) else "—"
                lines.append(
                    f"| {task} | {tool} | {metric.upper()} | {s['n']} | {s['status_accuracy']:.3f} | {s['caged_fraction']:.2f} | "
                    f"{s['value_n']} | {mae_s} | {std_s} | {ratio} | {const_s} | {vs_const} | "
                    f"{_held_mae(metric, split, s) if metric == 'mee' else '—'} | "
                    f"{f'{auc:.3f}' if np.isfinite(auc) else '—'} | {_provenance(info, meta)} |")
                errs[(tool, metric)] = np.asarray(s["abs_errors"]) / unit
    for task, errs in all_errs.items():
        for metric in ("mee", "pcc"):
            data = [(tool, e) for (tool, m), e in errs.items() if m == metric and len(e) > 1]
            if not data:
                continue
            fig, ax = plt.subplots(figsize=(1.8 + 1.6 * len(data), 3.2))
            parts = ax.violinplot([e for _, e in data], showextrema=False, showmedians=False)
            for body in parts["bodies"]:
                body.set_alpha(0.6)
            for i, (_, e) in enumerate(data, start=1):
                q1, med, q3 = np.percentile(e, [25, 50, 75])
                iqr = q3 - q1
                lo, hi = max(e.min(), q1 - 1.5 * iqr), min(e.max(), q3 + 1.5 * iqr)
                ax.vlines(i, lo, hi, color="k", lw=1)
                ax.vlines(i, q1, q3, color="k", lw=5)
                ax.hlines(med, i - 0.08, i + 0.08, color="w", lw=2)
            ax.set_xticks(range(1, len(data) + 1), [t for t, _ in data])
            ax.set_ylabel(f"|Q̂ − Q| ({UNITS[metric][1]})")
            ax.set_title(f"{task}: {metric.upper()} prediction error (test split)")
            fig.tight_layout()
            out = root / task / "report" / f"{metric}_abs_error_violin.png"
            atomic_write(out, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
            plt.close(fig)
            figures.append(f"![{task} {metric}]({task}/report/{metric}_abs_error_violin.png)")
    lines += ["", "Prediction errors on the test split (the paper's Fig. 7): white dash median, black bar the",
              "interquartile range, whiskers the extrema within 1.5 IQR.", ""] + [f + "\n" for f in figures] + extra
    return atomic_write_text(root / "README.md", "\n".join(lines) + "\n")
