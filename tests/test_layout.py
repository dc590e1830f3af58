"""Repository conventions that a green suite should keep."""
import ast
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_test_file_basenames_are_unique():
    # tests/ has no __init__.py files, so pytest imports test modules by basename: two files with the
    # same name in different stage folders would shadow each other.
    names = Counter(p.name for p in (ROOT / "tests").rglob("*.py"))
    assert not [n for n, c in names.items() if c > 1]


def test_stages_import_only_earlier_stages():
    # Data flows one way: geometry -> robots -> tasks -> robustness -> metric -> planning -> execution ->
    # perception (it drives the rig to look) -> evaluation
    # (recording is used by all and uses none of them; datasets/, locks and atomic writes, is used by all).
    order = ["config", "datasets", "geometry", "robots", "tasks", "robustness", "metric", "planning", "execution",
             "perception", "evaluation"]
    bad = []
    for i, stage in enumerate(order[:-1]):
        later = order[i + 1:]
        folder = ROOT / "maniskill_tooluse" / stage
        files = list(folder.rglob("*.py")) if folder.is_dir() else [ROOT / "maniskill_tooluse" / f"{stage}.py"]
        for f in files:
            text = f.read_text()
            for other in later:
                if f"from ..{other}" in text or f"from ...{other}" in text or f"maniskill_tooluse.{other}" in text:
                    bad.append(f"{f.relative_to(ROOT)} imports {other}")
    assert not bad, bad


def test_the_argument_layer_imports_no_stage_before_it_has_parsed():
    # A command refuses a bad argument before it pays for torch, ManiSkill or the labeller: cli/args.py
    # imports only the standard library at module level (the task-name type imports the task spec
    # when it is called).
    tree = ast.parse((ROOT / "maniskill_tooluse" / "cli" / "args.py").read_text())
    top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    assert top and not [n.module for n in top if isinstance(n, ast.ImportFrom) and (n.level or n.module == "maniskill_tooluse")]
