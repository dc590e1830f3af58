"""Repository conventions that a green suite should keep."""
import ast
import re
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
    # (recording is used by all and uses none of them; datasets/, locks and atomic writes, and engines/, where jobs
    # run, are used by all).
    order = ["config", "datasets", "engines", "geometry", "robots", "tasks", "robustness", "metric", "planning", "execution",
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


def _table_cells(markdown: str):
    for line in markdown.splitlines():
        if line.startswith("|") and not set(line) <= set("|-: "):
            # a cell boundary is a pipe not escaped with a backslash
            yield from (c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1])


def test_readme_reads_in_five_minutes():
    # Issue 22: the README is an overview (about 250 lines at most), its tables one short fact per cell;
    # the detail and the history live in docs/ and bench/.
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    long_cells = [c[:60] for c in _table_cells(text) if len(c) > 300]
    assert not long_cells, long_cells
    for section in ("## The two commands", "## Glossary", "## Layout", "## Known limitations", "## Results"):
        assert section in text


def test_readme_layout_names_every_package_folder():
    text = (ROOT / "README.md").read_text()
    folders = sorted(p.name for p in (ROOT / "maniskill_tooluse").iterdir()
                     if p.is_dir() and (p / "__init__.py").exists())
    assert [f for f in folders if f"`maniskill_tooluse/{f}/`" not in text] == []
