"""Route libraries (robustness/labels/routes.py): known escape paths in a search's first roadmap.

The search cases are analytic (boxes), with the answers worked out by hand; the library and its
configuration are checked on the scissors with a tiny budget.
"""
import numpy as np
import pytest

from maniskill_tooluse.geometry.pieces import Body, Link, sphere
from maniskill_tooluse.robustness.search.bottleneck import BottleneckSearch, CostField, SearchParams
from maniskill_tooluse.robustness.cspace import Box, ObjectCSpace

G = 9.81
R = 0.02          # ball radius (m)
HOLE = 0.30       # the hole's floor (m): the only way through the wall
GAP = 0.012       # the hole is 2 R + GAP high


def _ball():
    return Body("ball", [Link("ball", [sphere(R)], mass=1.0 / G)])   # weight 1 N: energy (J) = height (m)


# A floor, a wall at x in [0.45, 0.55] with a hole from z = HOLE to HOLE + 2R + GAP, and a back wall.
LO = np.array([(-1, -1, -1), (0.45, -1, 0), (0.45, -1, HOLE + 2 * R + GAP), (-0.3, -1, 0)], float)
HI = np.array([(4, 1, 0), (0.55, 1, HOLE), (0.55, 1, 3.0), (-0.1, 1, 3.0)], float)


def _cost(s):
    p = s[:, None, :3]
    d = np.linalg.norm(np.maximum(np.maximum(LO - p, p - HI), 0.0), axis=2).min(axis=1)
    return np.where(d > R, s[:, 2], np.inf)


def _search(routes=(), **kw):
    params = SearchParams(**{"time_budget": 20.0, "resolution": 0.005, "initial_uniform": 60, "initial_local": 30,
                             "round_samples": 60, "patience": 2, "min_rounds": 1, "max_evals": 20000, **kw})
    box = Box(np.array([-0.1, -0.01, 0.0]), np.array([1.3, 0.01, 1.0]))
    start = np.array([0.2, 0.0, R + 1e-3])
    return BottleneckSearch(ObjectCSpace(_ball(), "r3"), CostField(_cost, lambda s: s[:, 2]), lambda s: s[:, 0] > 1.0,
                            box, start, params, np.random.default_rng(0), routes=routes).run()


def _route(height):
    """A hand-made escape through the hole with the ball's centre at ``height`` (from another start)."""
    return np.array([(0.3, 0.0, 0.05), (0.3, 0.0, height), (0.5, 0.0, height), (0.7, 0.0, height),
                     (0.9, 0.0, 0.05), (1.1, 0.0, R + 1e-3)])


def test_a_route_through_the_only_hole_gives_the_analytic_escape_energy():
    """The ball must rise until its centre clears the hole's floor by R: Q = HOLE + R - (R + 1 mm) =
    HOLE - 1 mm. A budget of 60 samples a round does not find the 12 mm gap; with a route through it
    (5 mm above the lowest crossing) the search returns the analytic value after its descent."""
    plain = _search()
    guided = _search([_route(HOLE + R + 0.005)])
    expected = HOLE - 1e-3
    assert guided.escaped
    assert guided.value == pytest.approx(expected, rel=0.02)
    assert guided.value >= expected - 1e-9            # a checked path: an upper bound
    assert not plain.escaped or plain.value > guided.value


def test_route_states_in_collision_are_dropped_and_only_consecutive_valid_states_are_chained():
    """A route whose middle state lies inside the wall below the hole (x = 0.5, z = 0.15): its other five
    states join the roadmap with their costs (the centre's height), the colliding one does not, and
    the route's edges join only states that were consecutive and both valid (0-1, 3-4, 4-5); the
    search's answer is still a collision-free path, never below the analytic value."""
    broken = _route(0.15)
    assert np.isfinite(_cost(broken)).tolist() == [True, True, False, True, True, True]
    box = Box(np.array([-0.1, -0.01, 0.0]), np.array([1.3, 0.01, 1.0]))
    search = BottleneckSearch(ObjectCSpace(_ball(), "r3"), CostField(_cost, lambda s: s[:, 2]), lambda s: s[:, 0] > 1.0,
                              box, np.array([0.2, 0.0, R + 1e-3]), SearchParams(resolution=0.005), np.random.default_rng(0),
                              routes=[broken])
    n0 = len(search.states)
    search._add_routes()
    added = search.states[n0:]
    np.testing.assert_array_equal(added, broken[[0, 1, 3, 4, 5]])
    np.testing.assert_allclose(search.costs[n0:], broken[[0, 1, 3, 4, 5], 2])
    edges = set(zip(search._eu.tolist(), search._ev.tolist()))
    node = {0: n0, 1: n0 + 1, 3: n0 + 2, 4: n0 + 3, 5: n0 + 4}
    assert {(node[0], node[1]), (node[3], node[4]), (node[4], node[5])} <= edges
    res = _search([broken], max_evals=60000, initial_uniform=400, round_samples=400)
    assert np.isfinite(_cost(res.path)).all()
    if res.escaped:
        assert res.value >= HOLE - 1e-3 - 1e-9


def test_routes_config_is_checked_and_only_mee_budgets_carry_it(tmp_path):
    from maniskill_tooluse.config import ConfigError, config_dir
    from maniskill_tooluse.robustness.labels.dataset import LabelJob, load_label_config

    cfg = load_label_config("ScissorsHanging")
    assert cfg.routes is not None and cfg.raw["routes"]["starts"] == cfg.routes.starts
    src = (config_dir() / "labels.yaml").read_text()
    p = tmp_path / "labels.yaml"
    # The tape's tool moves: a route of world-frame states fits one placement only.
    p.write_text(src.replace("  TapePulling: {}", "  TapePulling: {routes: {starts: 2, searches: 1, max_evals: 10, max_nodes: 10}}"))
    with pytest.raises(ConfigError, match="routes need a fixed tool"):
        load_label_config("TapePulling", p)
    p.write_text(src.replace("routes: {starts: 12,", "routes: {startz: 12,"))
    with pytest.raises(ConfigError, match="startz"):
        load_label_config("ScissorsHanging", p)
    # No library where the labels look for it: the error names the command that builds it.
    with pytest.raises(FileNotFoundError, match="tooluse-label --task ScissorsHanging --tool coat_hook --routes"):
        LabelJob("ScissorsHanging", "coat_hook", "mee", 1, out=tmp_path, routes_root=tmp_path / "none")
    # PCC labels do not search with routes: their budget has none (and needs no library).
    job = LabelJob("ScissorsHanging", "coat_hook", "pcc", 1, out=tmp_path, routes_root=tmp_path / "none")
    assert "routes" not in job.budget()


def test_a_library_builds_resumes_and_its_digest_enters_the_mee_budget(tmp_path):
    """A tiny library on the coat hook: every route starts at its own start and ends escaped, its
    recorded pass is its highest energy, a resumed build changes nothing, a library for other configs
    is refused, and an MEE dataset's budget names the library's digest."""
    from maniskill_tooluse.geometry.registry import load_object, load_tool
    from maniskill_tooluse.robustness.labels.dataset import LabelJob, load_label_config
    from maniskill_tooluse.robustness.problem import EscapeProblem
    from maniskill_tooluse.robustness.labels.route_builder import build_routes
    from maniskill_tooluse.robustness.labels.routes import load_routes
    from maniskill_tooluse.config import config_dir
    from maniskill_tooluse.tasks.spec import load_task

    src = (config_dir() / "labels.yaml").read_text()
    small = "routes: {starts: 2, searches: 1, max_evals: 120000, max_nodes: 20000}"
    p = tmp_path / "labels.yaml"
    p.write_text(src.replace("routes: {starts: 12, searches: 6, max_evals: 750000, max_nodes: 75000}", small))
    path = build_routes("ScissorsHanging", "coat_hook", root=tmp_path, label_config=p, progress=False)
    lib = load_routes(path)
    assert len(lib.routes) == 2 and lib.tried >= 2
    spec = load_task("ScissorsHanging")
    pr = EscapeProblem(spec, load_object(spec.object), load_tool("coat_hook"))
    for route, top in zip(lib.routes, lib.bottlenecks):
        e = pr.mee_cost(route)
        assert np.isfinite(e).all() and pr.escaped(route[-1:])[0]
        assert e.max() <= top + 1e-12 and e[0] < top
    digest = lib.digest
    assert build_routes("ScissorsHanging", "coat_hook", root=tmp_path, label_config=p, resume=True, progress=False) == path
    assert load_routes(path).digest == digest
    with pytest.raises(FileExistsError, match="--resume"):
        build_routes("ScissorsHanging", "coat_hook", root=tmp_path, label_config=p, progress=False)
    job = LabelJob("ScissorsHanging", "coat_hook", "mee", 1, out=tmp_path, label_config=p, routes_root=tmp_path)
    assert job.budget()["routes"]["digest"] == digest
    other = tmp_path / "other.yaml"
    other.write_text(p.read_text().replace("searches: 1,", "searches: 2,"))
    with pytest.raises(ValueError, match="--overwrite"):
        LabelJob("ScissorsHanging", "coat_hook", "mee", 1, out=tmp_path, label_config=other, routes_root=tmp_path)
    assert load_label_config("ScissorsHanging", p).routes.searches == 1


def test_cli_names_the_missing_library_and_all_builds_it_first(tmp_path, capsys):
    """``tooluse-label`` with --out: a scissors MEE dataset without its library is refused with the
    command that builds it; --all (here one pair, a tiny budget) builds the library, then the rows."""
    from maniskill_tooluse.config import config_dir
    from maniskill_tooluse.robustness.cli import main as label_main
    from maniskill_tooluse.datasets.labels import read_dataset
    from maniskill_tooluse.robustness.labels.routes import load_routes, routes_path

    args = ["--task", "ScissorsHanging", "--tool", "slatwall_hook", "--metric", "mee", "--n", "2", "--workers", "1",
            "--out", str(tmp_path), "--no-progress"]
    assert label_main(args) == 2
    assert "--routes" in capsys.readouterr().err
    src = (config_dir() / "labels.yaml").read_text()
    p = tmp_path / "labels.yaml"
    p.write_text(src.replace("routes: {starts: 12, searches: 6, max_evals: 750000, max_nodes: 75000}",
                             "routes: {starts: 1, searches: 1, max_evals: 100000, max_nodes: 20000}"))
    # --all (the scissors' three MEE sets, one row each) builds every pair's library before its rows.
    assert label_main(["--all", "--task", "ScissorsHanging", "--metric", "mee", "--n", "1", "--workers", "1",
                       "--out", str(tmp_path), "--label-config", str(p), "--no-progress"]) == 0
    for tool in ("coat_hook", "treble_hook", "slatwall_hook"):
        lib = load_routes(routes_path("ScissorsHanging", tool, tmp_path))
        table, meta = read_dataset(tmp_path / "ScissorsHanging" / tool / "mee.parquet")
        assert len(lib.routes) == 1 and table.num_rows == 1
        assert meta["budget"]["routes"]["digest"] == lib.digest


def test_overwrite_keeps_the_old_library_until_a_new_route_replaces_it(tmp_path, monkeypatch):
    """The route builder follows the datasets' rules (issue 23): --overwrite leaves the old library whole
    until the first new route is saved over it; --resume with --overwrite is refused; a damaged library
    is an error naming the file; the lock is gone afterwards."""
    import shutil

    from maniskill_tooluse.config import REPO_ROOT
    from maniskill_tooluse.robustness.labels import route_builder as routes_mod
    from maniskill_tooluse.robustness.labels.route_builder import build_routes
    from maniskill_tooluse.robustness.labels.routes import load_routes

    path = tmp_path / "ScissorsHanging" / "coat_hook" / "routes.npz"
    path.parent.mkdir(parents=True)
    shutil.copy(REPO_ROOT / "data" / "labels" / "ScissorsHanging" / "coat_hook" / "routes.npz", path)
    old = path.read_bytes()

    class Interrupted:   # the user's Ctrl-C during the first new start's search
        def __init__(self, *a, **k):
            pass

        def run(self):
            raise KeyboardInterrupt

    monkeypatch.setattr(routes_mod, "BottleneckSearch", Interrupted)
    with pytest.raises(KeyboardInterrupt):
        build_routes("ScissorsHanging", "coat_hook", root=tmp_path, overwrite=True, progress=False)
    assert path.read_bytes() == old and not list(path.parent.glob("*.lock"))
    with pytest.raises(ValueError, match="--resume and --overwrite"):
        build_routes("ScissorsHanging", "coat_hook", root=tmp_path, resume=True, overwrite=True, progress=False)
    path.write_bytes(old[: len(old) // 2])
    with pytest.raises(ValueError, match=f"{path}: not a readable route library"):
        load_routes(path)
