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

from ...cli.args import Parser, count, real, seed, task_name
from ...config import USER_ERRORS, user_error

PROG = "tooluse-vlm"


def main(argv=None) -> int:
    import shlex

    argv = list(sys.argv[1:] if argv is None else argv)
    ap = Parser(prog=PROG, description=__doc__.split("\n")[0],
                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--task", required=True, type=task_name)
    ap.add_argument("--runs", type=count("runs"), help="independent requests (default: configs/vlm.yaml runs, the paper's 5)")
    ap.add_argument("--seed", type=seed, default=0, help="first run index (default 0)")
    ap.add_argument("--base-url", help="the endpoint (overrides configs/vlm.yaml and $TOOLUSE_VLM_BASE_URL)")
    ap.add_argument("--model", help="the model (overrides configs/vlm.yaml and $TOOLUSE_VLM_MODEL)")
    ap.add_argument("--timeout", type=real(0, 3600, low_open=True, unit="s"),
                    help="seconds per request (overrides endpoint.timeout)")
    ap.add_argument("--retries", type=count("retries", minimum=0),
                    help="retries of a failed request (overrides endpoint.retries)")
    ap.add_argument("--offline", action="store_true", help="answer from the cache only; a missing run is an error")
    ap.add_argument("--image", help="send this PNG instead of the drawn scene (e.g. a photo of the rig)")
    ap.add_argument("--draw-only", action="store_true", help="write the image and the prompt, ask nothing")
    ap.add_argument("--config", help="a VLM config file instead of configs/vlm.yaml")
    ap.add_argument("--out", default="reports", help="reports directory (default reports/; writes <out>/<task>/)")
    ap.add_argument("--logs-dir", help="where requests are recorded (default: storage.logs_dir of the config)")
    ap.add_argument("--cache-dir", help="the answer cache (default: storage.cache_dir of the config)")
    try:
        args = ap.parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)
    command = "tooluse-vlm " + " ".join(shlex.quote(a) for a in argv)
    try:
        from ...tasks.spec import load_task
        from .client import VLMNotConfigured, how_to_configure
        from .config import load_vlm_config
        from .report import format_table, write_report
        from .select import build_request, vlm_selection

        spec = load_task(args.task)
        cfg = load_vlm_config(args.config)
        changes = {k: v for k, v in (("base_url", args.base_url), ("model", args.model), ("timeout", args.timeout),
                                     ("retries", args.retries)) if v is not None}
        cfg = cfg.with_endpoint(**changes).with_storage(args.logs_dir, args.cache_dir)
        runs = cfg.runs if args.runs is None else args.runs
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
