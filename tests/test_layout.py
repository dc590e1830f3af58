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


def _package_modules() -> dict:
    """Every module of the package: dotted name -> (file, is a package's __init__)."""
    out = {}
    for f in (ROOT / "maniskill_tooluse").rglob("*.py"):
        parts = list(f.relative_to(ROOT).with_suffix("").parts)
        init = parts[-1] == "__init__"
        out[".".join(parts[:-1] if init else parts)] = (f, init)
    return out


def import_graph() -> dict:
    """The package's imports, module by module: every ``import`` and ``from … import`` statement of a
    module (at module level or inside a function), relative ones resolved; ``from pkg import name`` is an
    edge to ``pkg.name`` when that is a module, else to ``pkg``."""
    modules = _package_modules()

    def owner(name: str):
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph = {}
    for mod, (f, init) in modules.items():
        here = mod.split(".") if init else mod.split(".")[:-1]
        edges = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                edges |= {owner(a.name) for a in node.names if a.name.split(".")[0] == "maniskill_tooluse"}
            elif isinstance(node, ast.ImportFrom):
                base = ".".join(here[:len(here) - node.level + 1] + [node.module or ""]).strip(".") \
                    if node.level else (node.module or "")
                if base.split(".")[0] != "maniskill_tooluse":
                    continue
                edges |= {f"{base}.{a.name}" if f"{base}.{a.name}" in modules else owner(base) for a in node.names}
        graph[mod] = edges - {None, mod}
    return graph


def import_cycles(graph: dict) -> list:
    """The strongly connected components of more than one module (Tarjan), each a sorted list."""
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while not component or component[-1] != v:
                component.append(stack.pop())
                on_stack.discard(component[-1])
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


def test_stages_import_only_earlier_stages():
    # Data flows one way: geometry -> motion (the trajectories planning hands to execution) -> robots -> tasks ->
    # robustness -> metric -> planning -> execution -> perception (it drives the rig to look) -> evaluation
    # (recording is used by all and uses none of them; datasets/, locks, atomic writes and the label files, and
    # engines/, where jobs run, are used by all). Read from the import graph: every import, also inside functions.
    order = ["config", "datasets", "engines", "geometry", "motion", "robots", "tasks", "robustness", "metric", "planning",
             "execution", "perception", "evaluation"]

    def stage(module):
        parts = module.split(".")
        return order.index(parts[1]) if len(parts) > 1 and parts[1] in order else None

    bad = [f"{m} imports {o}" for m, imports in import_graph().items() if stage(m) is not None
           for o in sorted(imports) if stage(o) is not None and stage(o) > stage(m)]
    assert not bad, bad


def test_robustness_parts_import_only_earlier_parts():
    # Inside robustness/, the escape problem is composed one way: collision checkers -> C-space (and the
    # planner's offsets) -> searches -> the escape problem -> labels and their datasets -> the command.
    order = ["collision", "cspace", "offsets", "search", "problem", "labels", "cli"]

    def part(module):
        parts = module.split(".")
        return order.index(parts[2]) if len(parts) > 2 and parts[1] == "robustness" and parts[2] in order else None

    graph = import_graph()
    assert {m.split(".")[2] for m in graph if m.startswith("maniskill_tooluse.robustness.")} == set(order)
    bad = [f"{m} imports {o}" for m, imports in graph.items() if part(m) is not None
           for o in sorted(imports) if part(o) is not None and part(o) > part(m)]
    assert not bad, bad


def test_import_cycles_are_found():
    assert import_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert import_cycles({"a": {"b"}, "b": set()}) == []


def test_the_package_has_no_import_circle():
    # Issue 22: modules import one way, also inside functions (a lazy import is still a circle).
    graph = import_graph()
    assert "maniskill_tooluse.evaluation.study_parts" in graph["maniskill_tooluse.evaluation.spread"]
    cycles = import_cycles(graph)
    assert not cycles, "import circles: " + "; ".join(
        " <-> ".join(c) + " (" + ", ".join(f"{v} -> {sorted(graph[v] & set(c))}" for v in c) + ")" for c in cycles)


def test_the_metric_reads_labels_without_the_labeller():
    # Issue 22: metric/ reads the datasets through datasets/labels.py, not through the labelling engine.
    graph = import_graph()
    todo = [m for m in graph if m.startswith("maniskill_tooluse.metric")]
    seen = set()
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo += graph[m]
    labeller = {f"maniskill_tooluse.robustness.{m}" for m in ("labels.dataset", "search.bottleneck", "labels.label", "problem")}
    assert "maniskill_tooluse.datasets.labels" in seen and not seen & labeller, sorted(seen & labeller)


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
