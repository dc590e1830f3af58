"""The VLM baseline's Table I: as text for the terminal, as Markdown for reports, and the
``vlm.md`` report of ``tooluse-vlm``."""
from __future__ import annotations

from pathlib import Path


def _pm(mean: float, std: float) -> str:
    return f"{mean:.2f} ± {std:.2f}"


def format_table(task: str, selection: dict, cfg=None) -> str:
    """Table I for one task (text), the paper's values beside ours, then the choice of every run."""
    from .config import load_vlm_config
    from .select import table_rows

    cfg = cfg or load_vlm_config()
    rows = table_rows(task, selection, cfg)
    n = len(selection["runs"])
    best = selection["highest_mean"]
    paper_best = max((r for r in rows if r["paper"]), key=lambda r: r["paper"][0], default=None)
    lines = [f"{task}: VLM confidence per tool, mean ± std over {n} run{'s' if n > 1 else ''} (model {selection['model']})",
             f"  {'tool':15s} {'ours':14s} paper ({cfg.paper_model})"]
    for r in rows:
        ours = _pm(r["mean"], r["std"]) + (" *" if r["tool"] == best else "")
        paper = "—" if r["paper"] is None else _pm(*r["paper"]) + (" *" if r is paper_best else "")
        lines.append(f"  {r['tool']:15s} {ours:14s} {paper}")
    lines.append("  (* the highest mean confidence)")
    runs = ", ".join(f"{r['seed']}: {r['tool']}{' (cached)' if r['cached'] else ''}" for r in selection["runs"])
    lines.append(f"chosen per run  {runs}")
    c = selection["chosen"]
    lines.append(f"chosen most     {c} ({selection['frequency'][c]} of {n}); planned as NoRob with {c} only (β = 0)")
    return "\n".join(lines)


def table_markdown(task: str, selection: dict, cfg=None) -> list[str]:
    """Table I for one task (Markdown lines): ours beside the paper's, then the most frequent choice and
    how it is planned; for the study reports too."""
    from .config import load_vlm_config
    from .select import table_rows

    cfg = cfg or load_vlm_config()
    rows = table_rows(task, selection, cfg)
    n = len(selection["runs"])
    md = [f"| tool | ours: confidence (mean ± std over {n} run{'s' if n > 1 else ''}, model {selection['model']}) "
          f"| paper ({cfg.paper_model}, 5 runs) |", "|---|---|---|"]
    for r in rows:
        ours = _pm(r["mean"], r["std"])
        ours = f"**{ours}**" if r["tool"] == selection["highest_mean"] else ours
        md.append(f"| {r['tool']} | {ours} | {'—' if r['paper'] is None else _pm(*r['paper'])} |")
    c = selection["chosen"]
    md += ["", f"Std over runs with ddof 0; bold: the highest mean. Chosen most often: **{c}** "
           f"({selection['frequency'][c]} of {n}). The VLM only chooses the tool: `--method vlm` then plans as NoRob "
           f"does, restricted to {c} (β = 0); the paper says no more about how its VLM's choice is executed."]
    return md


def write_report(task: str, selection: dict, cfg, out_dir: Path, command: str) -> Path:
    """``<out_dir>/vlm.md``: what was sent, Table I beside the paper's, and every run's answer."""
    from .select import table_rows

    rows = table_rows(task, selection, cfg)
    n = len(selection["runs"])
    md = [f"# {task}: the VLM baseline (paper Table I)", "",
          f"`{command}`. The model sees [vlm_scene.png](vlm_scene.png) and [vlm_prompt.md](vlm_prompt.md) (the text "
          "as sent); how they are made and what of them is the paper's: [docs/vlm.md](../../docs/vlm.md). The "
          "paper's prompt is not public; ours is `configs/vlm_prompt.md`.", ""]
    md += table_markdown(task, selection, cfg)
    md += ["", "| run | chosen | " + " | ".join(r["tool"] for r in rows) + " | chosen = most confident | source |",
           "|---|---|" + "---|" * len(rows) + "---|---|"]
    for rec in selection["runs"]:
        md.append(f"| {rec['seed']} | {rec['tool']} | " + " | ".join(f"{rec['per_tool'][r['tool']]:.2f}" for r in rows)
                  + f" | {'yes' if rec['chosen_is_most_confident'] else 'no'} | "
                  + ("cache" if rec["cached"] else f"`{rec['record']}`") + " |")
    md += ["", "## The answers", ""]
    for rec in selection["runs"]:
        md += [f"<details><summary>run {rec['seed']}: {rec['tool']}</summary>", "", "**Reasoning.** "
               + rec["reasoning"].replace("\n", " "), "", "**Plan sketch.**", ""]
        md += [f"{i}. {step}" for i, step in enumerate(rec["plan_sketch"], 1)]
        md += ["", "</details>", ""]
    path = out_dir / "vlm.md"
    path.write_text("\n".join(md))
    return path
