"""From a mesh to the planner's choice (issue 24): a hook added with ``tooluse-add-tool --label --train``
is chosen by MEE over the umbrella, which holds the roll worse, and the summary says why.

The hook is a square frame lying on the table around the roll, closed on three sides and on the fourth
by its own shaft except for a 7.5 cm gap: the roll (11 cm across) cannot pass, so wherever it lies
inside the frame it is caged in the table plane (Q_mee infinite, the unified metric at Q_max). The
umbrella's crook is open (a 180 deg J): from anywhere in it the roll has an escape, whose energy is
finite. Both facts are geometric; the escape search is asked to confirm them (not the networks).
"""
import shutil

import numpy as np
import pytest
import trimesh

from maniskill_tooluse.config import REPO_ROOT

S, T, H = 0.075, 0.02, 0.02     # the frame's inner half-size, bar width and height (m)
GAP = S                         # from the tip's end (y = 0) to the shaft's inner face (y = -S)
ROLL_DIAMETER = 0.11


def write_frame_hook(path):
    """Four boxes (closed parts that overlap; shifted by millimetres so that no two share a vertex):
    the shaft along -x closing the -y side, the +x and +y bars, and a tip on the -x side down to y = 0."""
    def box(lo, hi):
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        b = trimesh.creation.box(extents=hi - lo)
        b.apply_translation((lo + hi) / 2)
        return b
    parts = [box((-0.85, -S - T, 0), (S + T, -S, H)),
             box((S, -S - T + 0.003, 0.001), (S + T, S + T - 0.003, H - 0.001)),
             box((-S - T, S, 0), (S + T + 0.002, S + T, H)),
             box((-S - T + 0.002, 0.0, 0.001), (-S - 0.002, S + T - 0.003, H - 0.001))]
    trimesh.util.concatenate(parts).export(str(path))


def _forget():
    from maniskill_tooluse.geometry import registry
    from maniskill_tooluse.metric import query
    from maniskill_tooluse.tasks.spec import load_task

    load_task.cache_clear()
    registry._load.cache_clear()
    query._cached.cache_clear()


@pytest.fixture
def project(tmp_path, monkeypatch):
    """A private copy of configs/ (TapePulling's label budget cut to 20 k evaluations: the reduced
    budget) and a models folder holding only the shipped umbrella network."""
    cfg = tmp_path / "configs"
    shutil.copytree(REPO_ROOT / "configs", cfg)
    labels = (cfg / "labels.yaml").read_text()
    assert "  TapePulling: {}\n" in labels
    (cfg / "labels.yaml").write_text(labels.replace("  TapePulling: {}\n",
                                                    "  TapePulling: {max_evals: 20000, max_nodes: 4000}\n"))
    models = tmp_path / "models"
    shutil.copytree(REPO_ROOT / "models" / "TapePulling" / "umbrella", models / "TapePulling" / "umbrella")
    monkeypatch.setenv("TOOLUSE_CONFIG_DIR", str(cfg))
    monkeypatch.setenv("TOOLUSE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("TOOLUSE_MODELS_DIR", str(models))
    _forget()
    yield tmp_path
    _forget()          # later tests must not see this project's task list or tools


@pytest.mark.slow
def test_a_hook_added_from_a_mesh_is_labelled_trained_and_chosen_by_mee_over_the_umbrella(project, capsys):
    from maniskill_tooluse.cli.add_tool import main as add_tool
    from maniskill_tooluse.datasets.labels import read_dataset
    from maniskill_tooluse.geometry.registry import load_object, load_tool
    from maniskill_tooluse.recording.replay import read_recording
    from maniskill_tooluse.robustness.labels.dataset import load_label_config
    from maniskill_tooluse.robustness.labels.label import label_mee
    from maniskill_tooluse.robustness.problem import EscapeProblem
    from maniskill_tooluse.run import main as run_main
    from maniskill_tooluse.tasks.spec import load_task

    assert GAP < ROLL_DIAMETER
    write_frame_hook(project / "frame.obj")
    data = project / "data"
    code = add_tool(["--task", "TapePulling", "--name", "frame_hook", "--mesh", str(project / "frame.obj"),
                     "--grasp=-0.75,-0.085,0.01,0,3.141592653589793,0", "--work", "0,0,0.024,0,0,0", "--mass", "0.45",
                     "--label", "--n", "24", "--metrics", "mee", "--data", str(data), "--train", "--epochs", "30",
                     "--no-progress"])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert "frame_hook: 4 convex pieces" in out.out and "24 labels" in out.out
    assert "ready: tooluse-run --task TapePulling --tools cloth_hanger,umbrella,mug_tree,frame_hook" in out.out
    table, _ = read_dataset(data / "TapePulling" / "frame_hook" / "mee.parquet")
    assert table.num_rows == 24 and all(table.column("caged").to_pylist())   # every start inside the frame

    code = run_main(["--task", "TapePulling", "--method", "mee", "--tools", "umbrella,frame_hook", "--budget-scale", "0.05",
                     "--no-progress", "--workers", "1", "--logs-dir", str(project / "logs"), "--run-id", "frame"])
    out = capsys.readouterr().out
    lines = {ln.split()[0]: ln for ln in out.splitlines() if ln.strip()}
    assert lines["chosen"].startswith("chosen      frame_hook  (keyframe robustness 0.2: "), out
    assert "the highest Q̊_mee of the feasible tools; next umbrella " in lines["chosen"]
    umbrella_value = float(lines["chosen"].rsplit("next umbrella ", 1)[1].rstrip(")"))
    assert 0 < umbrella_value < 0.2 and "umbrella: " in lines["tools"] and "frame_hook: 0.2" in lines["tools"]

    # The escape search (not the networks) on the chosen keyframe: the roll is caged there; the umbrella,
    # holding the roll in the middle of its crook, lets it escape at a finite energy.
    rec = read_recording(project / "logs" / "frame.rrd")
    key = next(e.data for e in rec.events if e.kind == "keyframe")
    assert key["tool"] == "frame_hook"
    spec = load_task("TapePulling")
    cfg = load_label_config("TapePulling")
    roll = load_object(spec.object)
    pr = EscapeProblem(spec, roll, load_tool("frame_hook"))
    pr.set_tool(np.asarray(key["s_tool"]))
    lab = label_mee(pr, np.asarray(key["s_obj"]), cfg.search, np.random.default_rng(0))
    assert lab.caged and not lab.budget_out
    um = EscapeProblem(spec, roll, load_tool("umbrella"))
    um.set_tool(np.array([0.55, 0.0, 0.0]))
    work = um.work_pose[:3, 3]
    lab = label_mee(um, np.array([work[0], work[1], 0.0]), cfg.search, np.random.default_rng(0))
    assert not lab.caged and 0 < lab.value < 0.2
