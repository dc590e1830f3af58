"""``tooluse-vlm``: the VLM baseline's tool selection for one task, as the paper's Table I.

    tooluse-vlm --task TapePulling --runs 5                # Table I row: confidence per tool, mean ± std
    tooluse-vlm --task FishScooping --offline              # replay the cached answers, send nothing
    tooluse-vlm --task ScissorsHanging --draw-only         # only the image and the prompt
    tooluse-vlm --task ScissorsHanging --image rig.png     # send a photo instead of the drawn scene

Draws the task's scene, fills the prompt, asks the model ``--runs`` times (run indices ``--seed`` …;
answers already in the cache are replayed), prints the confidence per tool (mean ± std over the runs)
beside the paper's Table I and the tool chosen in each run, and writes ``<out>/<task>/vlm_scene.png``
(the image sent), ``vlm_prompt.md`` (the text sent) and ``vlm.md`` (the report). The endpoint comes from
``configs/vlm.yaml`` or ``$TOOLUSE_VLM_BASE_URL`` / ``$TOOLUSE_VLM_MODEL`` (or ``--base-url`` / ``--model``),
the key from ``$OPENAI_API_KEY``. Without an endpoint it says how to configure one and exits 2; so does
any failed request or invalid answer, in one line.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ...config import USER_ERRORS, user_error

PROG = "tooluse-vlm"


def _pm(mean: float, std: float) -> str:
    return f"{mean:.2f} ± {std:.2f}"


def format_table(task: str, selection: dict, cfg) -> str:
    """Table I for one task (text), the paper's values beside ours, then the choice of every run."""
    from .select import table_rows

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


def write_report(task: str, selection: dict, cfg, out_dir: Path, command: str) -> Path:
    """``<out_dir>/vlm.md``: what was sent, Table I beside the paper's, and every run's answer."""
    from .select import table_rows

    rows = table_rows(task, selection, cfg)
    n = len(selection["runs"])
    md = [f"# {task}: the VLM baseline (paper Table I)", "",
          f"`{command}` — model `{selection['model']}`, {n} run{'s' if n > 1 else ''}. The model sees "
          "[vlm_scene.png](vlm_scene.png) and [vlm_prompt.md](vlm_prompt.md) (the text as sent); how they are made and "
          "what of them is the paper's: [docs/vlm.md](../../docs/vlm.md). The paper's prompt is not public; ours is "
          "`configs/vlm_prompt.md`.", "",
          f"| tool | ours: confidence (mean ± std over {n} runs) | paper ({cfg.paper_model}, 5 runs) |", "|---|---|---|"]
    for r in rows:
        ours = _pm(r["mean"], r["std"])
        ours = f"**{ours}**" if r["tool"] == selection["highest_mean"] else ours
        md.append(f"| {r['tool']} | {ours} | {'—' if r['paper'] is None else _pm(*r['paper'])} |")
    c = selection["chosen"]
    md += ["", f"Std over runs with ddof 0. Chosen most often: **{c}** ({selection['frequency'][c]} of {n}). "
           f"The VLM only chooses the tool: `--method vlm` then plans as NoRob does, restricted to {c} (β = 0); "
           "the paper says no more about how its VLM's choice is executed.", "",
           "| run | chosen | " + " | ".join(r["tool"] for r in rows) + " | chosen = most confident | source |",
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


def main(argv=None) -> int:
    import shlex

    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--task", required=True)
    ap.add_argument("--runs", type=int, help="independent requests (default: configs/vlm.yaml runs, the paper's 5)")
    ap.add_argument("--seed", type=int, default=0, help="first run index (default 0)")
    ap.add_argument("--base-url", help="the endpoint (overrides configs/vlm.yaml and $TOOLUSE_VLM_BASE_URL)")
    ap.add_argument("--model", help="the model (overrides configs/vlm.yaml and $TOOLUSE_VLM_MODEL)")
    ap.add_argument("--timeout", type=float, help="seconds per request (overrides endpoint.timeout)")
    ap.add_argument("--retries", type=int, help="retries of a failed request (overrides endpoint.retries)")
    ap.add_argument("--offline", action="store_true", help="answer from the cache only; a missing run is an error")
    ap.add_argument("--image", help="send this PNG instead of the drawn scene (e.g. a photo of the rig)")
    ap.add_argument("--draw-only", action="store_true", help="write the image and the prompt, ask nothing")
    ap.add_argument("--config", help="a VLM config file instead of configs/vlm.yaml")
    ap.add_argument("--out", default="reports", help="reports directory (default reports/; writes <out>/<task>/)")
    ap.add_argument("--logs-dir", help="where requests are recorded (default: storage.logs of the config)")
    ap.add_argument("--cache-dir", help="the answer cache (default: storage.cache of the config)")
    args = ap.parse_args(argv)
    command = "tooluse-vlm " + " ".join(shlex.quote(a) for a in argv)
    try:
        from ...tasks.spec import load_task
        from .client import how_to_configure, VLMNotConfigured
        from .config import load_vlm_config
        from .select import build_request, vlm_selection

        spec = load_task(args.task)
        cfg = load_vlm_config(args.config)
        changes = {k: v for k, v in (("base_url", args.base_url), ("model", args.model), ("timeout", args.timeout),
                                     ("retries", args.retries)) if v is not None}
        if args.timeout is not None and args.timeout <= 0:
            raise ValueError(f"--timeout must be positive, got {args.timeout}")
        if args.retries is not None and args.retries < 0:
            raise ValueError(f"--retries must be 0 or more, got {args.retries}")
        cfg = cfg.with_endpoint(**changes).with_storage(args.logs_dir, args.cache_dir)
        runs = cfg.runs if args.runs is None else args.runs
        if runs < 1:
            raise ValueError(f"--runs must be at least 1, got {runs}")
        if not args.draw_only and not cfg.endpoint.model:
            # nothing to look up either: the cache is keyed by the model
            raise VLMNotConfigured(how_to_configure(cfg))
        request = build_request(spec.name, cfg, args.image)
        out_dir = Path(args.out) / spec.name
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "vlm_scene.png").write_bytes(request.image)
        (out_dir / "vlm_prompt.md").write_text(request.prompt)
        if args.draw_only:
            print(f"image       {out_dir / 'vlm_scene.png'}\nprompt      {out_dir / 'vlm_prompt.md'}")
            return 0

        def progress(reply):
            src = "cache" if reply.cached else f"{reply.seconds:.1f} s, {reply.record}"
            print(f"run {reply.run_index}       {reply.answer.tool}  ({src})", flush=True)

        selection = vlm_selection(spec.name, runs, args.seed, cfg, offline=args.offline, request=request,
                                  on_reply=progress)
        print(format_table(spec.name, selection, cfg))
        report = write_report(spec.name, selection, cfg, out_dir, command)
        print(f"report      {report}")
        return 0
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        return 130
    except USER_ERRORS as e:
        return user_error(PROG, e)


if __name__ == "__main__":
    sys.exit(main())
