"""Every command against bad input, as a new user types it (issue 23): each case runs the command in a
fresh process and expects exit code 2, exactly one line on stderr that names the problem, no traceback,
and no file changed under the repository's data/, models/, reports/ and configs/ (nor in the scratch
copies the TOOLUSE_* variables point at).

The expectations are the problem in words (the flag and its bound, the file and the check), written
from the issue, not copied from the code's messages. Before tooluse-run and tooluse-eval took the
argument layer, several of their cases started unbounded work (a process per row, 5 GB of candidates);
now each fails in its parser, in about a second.
"""
from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field

import numpy as np
import pytest

from bad_input_helpers import PROTECTED, ROOT, LockHolder, changed, command_env, fingerprint, run_command

CORES = len(os.sched_getaffinity(0))


@dataclass
class Case:
    id: str
    prog: str
    argv: list[str]
    says: tuple[str, ...]            # every fragment must be on the one stderr line (case-insensitive)
    env: dict = field(default_factory=dict)
    hold: str | None = None          # an output another process holds the lock of during the call
    marks: tuple = ()

    def param(self):
        return pytest.param(self, id=f"{self.prog}:{self.id}", marks=self.marks)


TAPE = ["--task", "TapePulling", "--tool", "umbrella", "--metric", "mee", "--no-progress"]
LABEL = [*TAPE, "--out", "{out}"]
ADD = ["--task", "TapePulling", "--name", "new_hook"]
L = "{files}/l.obj"

CASES = [
    # --- tooluse-label -------------------------------------------------------------------------
    Case("n-huge", "tooluse-label", [*LABEL, "--n", "1000000000000"], ("--n", "ceiling")),
    Case("n-zero", "tooluse-label", [*LABEL, "--n", "0"], ("--n", "at least 1")),
    Case("n-fraction", "tooluse-label", [*LABEL, "--n", "2.5"], ("--n", "whole number")),
    Case("workers-thousand", "tooluse-label", [*LABEL, "--workers", "1000", "--force-workers"], ("--workers", "ceiling")),
    Case("workers-over-cores", "tooluse-label", [*LABEL, "--workers", str(CORES + 1)], ("--workers", "cores", "--force-workers")),
    Case("workers-zero", "tooluse-label", [*LABEL, "--workers", "0"], ("--workers", "at least 1")),
    Case("seed-negative", "tooluse-label", [*LABEL, "--seed", "-1"], ("--seed", "4294967295")),
    Case("seed-too-big", "tooluse-label", [*LABEL, "--seed", str(2**32)], ("--seed", "4294967295")),
    Case("save-every-nan", "tooluse-label", [*LABEL, "--save-every", "nan"], ("--save-every", "finite")),
    Case("save-every-zero", "tooluse-label", [*LABEL, "--save-every", "0"], ("--save-every", "0.1")),
    Case("resume-and-overwrite", "tooluse-label", [*LABEL, "--resume", "--overwrite"], ("--resume", "--overwrite")),
    Case("at-far-outside", "tooluse-label", [*TAPE, "--at", "1e9,1e9,0", "--tool-at", "0.55,0,0"], ("--at", "x", "box")),
    Case("at-nan", "tooluse-label", [*TAPE, "--at", "nan,0,0", "--tool-at", "0.55,0,0"], ("--at", "finite")),
    Case("at-too-few", "tooluse-label", [*TAPE, "--at", "0.55,0", "--tool-at", "0.55,0,0"], ("--at", "3 values")),
    Case("tool-at-outside", "tooluse-label", [*TAPE, "--at", "0.55,0,0.3", "--tool-at", "5,0,0"], ("--tool-at", "x", "bound")),
    Case("tool-at-alone", "tooluse-label", [*LABEL, "--tool-at", "0.55,0,0"], ("--tool-at", "--at")),
    Case("task-unknown", "tooluse-label", ["--task", "Juggling", "--tool", "x", "--metric", "mee"], ("unknown task", "Juggling", "TapePulling")),
    Case("task-other-version", "tooluse-label", ["--task", "TapePulling-v2", "--tool", "umbrella", "--metric", "mee"], ("unknown task", "TapePulling-v2")),
    Case("tool-unknown", "tooluse-label", ["--task", "tape_pulling", "--tool", "spoon", "--metric", "mee", "--out", "{out}"], ("unknown tool", "spoon", "umbrella")),
    Case("metric-unknown", "tooluse-label", ["--task", "TapePulling", "--tool", "umbrella", "--metric", "vibes"], ("--metric", "vibes")),
    Case("label-config-missing", "tooluse-label", [*LABEL, "--label-config", "{files}/nope.yaml"], ("--label-config", "nope.yaml")),
    Case("label-config-broken", "tooluse-label", [*LABEL, "--label-config", "{files}/broken.yaml"], ("broken.yaml", "yaml")),
    Case("resume-corrupt-dataset", "tooluse-label", [*TAPE, "--out", "{corrupt}", "--resume"], ("mee.parquet", "not a readable")),
    Case("existing-dataset", "tooluse-label", [*TAPE, "--out", "{existing}"], ("mee.parquet", "exists", "--resume", "--overwrite")),
    Case("resume-other-seed", "tooluse-label", [*TAPE, "--out", "{existing}", "--resume", "--seed", "5"], ("mee.parquet", "seed")),
    Case("locked-dataset", "tooluse-label", [*LABEL, "--n", "5"], ("being written by pid {holder}",),
         hold="{out}/TapePulling/umbrella/mee.parquet"),
    Case("summary-with-n", "tooluse-label", ["--summary", "--n", "5"], ("--n", "--summary")),
    Case("routes-with-n", "tooluse-label", ["--routes", "--task", "TapePulling", "--tool", "umbrella", "--n", "5"], ("--n", "--routes")),
    Case("routes-for-a-task-without", "tooluse-label", ["--routes", "--task", "TapePulling", "--tool", "umbrella", "--out", "{out}"], ("routes", "not set")),
    Case("all-with-tool", "tooluse-label", ["--all", "--tool", "umbrella"], ("--all", "--tool")),
    Case("abbreviated-flag", "tooluse-label", [*LABEL, "--over"], ("--over",)),
    Case("out-is-a-file", "tooluse-label", [*TAPE, "--out", "{files}/l.obj"], ("--out", "not a folder")),
    # --- tooluse-train -------------------------------------------------------------------------
    Case("epochs-zero", "tooluse-train", [*TAPE, "--epochs", "0"], ("--epochs", "at least 1")),
    Case("epochs-huge", "tooluse-train", [*TAPE, "--epochs", "100000"], ("--epochs", "ceiling")),
    Case("epochs-nan", "tooluse-train", [*TAPE, "--epochs", "nan"], ("--epochs", "whole number")),
    Case("task-unknown", "tooluse-train", ["--task", "Juggling", "--tool", "x", "--metric", "mee"], ("unknown task", "Juggling")),
    Case("tool-unknown", "tooluse-train", ["--task", "TapePulling", "--tool", "spoon", "--metric", "mee"], ("unknown tool", "spoon")),
    Case("nothing-to-do", "tooluse-train", [], ("--task", "--all", "--report")),
    Case("all-with-tool", "tooluse-train", ["--all", "--tool", "umbrella"], ("--all", "--tool")),
    Case("report-with-epochs", "tooluse-train", ["--report", "--epochs", "3"], ("--epochs",)),
    Case("compare-without-report", "tooluse-train", ["--compare", "HEAD"], ("--compare", "--report")),
    Case("compare-bad-revision", "tooluse-train", ["--report", "--compare", "no-such-rev"], ("--compare", "no-such-rev", "git revision")),
    Case("corrupt-checkpoint", "tooluse-train", ["--report"], ("fish_slice", "mee.pt", "not a readable model checkpoint"),
         env={"TOOLUSE_MODELS_DIR": "{models_corrupt}"}),
    # --- tooluse-add-tool (meshes are checked before anything is decomposed or written) --------
    Case("mesh-empty", "tooluse-add-tool", [*ADD, "--mesh", "{files}/empty.obj"], ("empty.obj", "empty")),
    Case("mesh-text", "tooluse-add-tool", [*ADD, "--mesh", "{files}/text.obj"], ("text.obj", "no triangles")),
    Case("mesh-random-bytes", "tooluse-add-tool", [*ADD, "--mesh", "{files}/random.stl"], ("random.stl", "readable")),
    Case("mesh-one-triangle", "tooluse-add-tool", [*ADD, "--mesh", "{files}/triangle.obj"], ("triangle.obj", "flat")),
    Case("mesh-nan-vertex", "tooluse-add-tool", [*ADD, "--mesh", "{files}/nan.obj"], ("nan.obj", "finite", "nan")),
    Case("mesh-open", "tooluse-add-tool", [*ADD, "--mesh", "{files}/open.obj"], ("open.obj", "watertight", "--allow-open")),
    Case("mesh-in-millimetres", "tooluse-add-tool", [*ADD, "--mesh", "{files}/l_mm.obj"], ("l_mm.obj", "scale", "0.001")),
    Case("mesh-a-million-metres", "tooluse-add-tool", [*ADD, "--mesh", "{files}/l_huge.obj"], ("l_huge.obj", "scale", "m across")),
    Case("mesh-missing", "tooluse-add-tool", [*ADD, "--mesh", "{files}/nope.obj"], ("--mesh", "nope.obj")),
    Case("mesh-folder", "tooluse-add-tool", [*ADD, "--mesh", "{files}"], ("--mesh", "not a file")),
    Case("mesh-type", "tooluse-add-tool", [*ADD, "--mesh", "{files}/broken.yaml"], ("broken.yaml", "unsupported")),
    Case("mass-nan", "tooluse-add-tool", [*ADD, "--mesh", L, "--mass", "nan"], ("--mass", "finite")),
    Case("mass-inf", "tooluse-add-tool", [*ADD, "--mesh", L, "--mass", "inf"], ("--mass", "finite")),
    Case("mass-zero", "tooluse-add-tool", [*ADD, "--mesh", L, "--mass", "0"], ("--mass", "above 0")),
    Case("scale-nan", "tooluse-add-tool", [*ADD, "--mesh", L, "--scale", "nan"], ("--scale", "finite")),
    Case("scale-negative", "tooluse-add-tool", [*ADD, "--mesh", L, "--scale", "-1"], ("--scale", "above 0")),
    Case("threshold-over-one", "tooluse-add-tool", [*ADD, "--mesh", L, "--threshold", "5"], ("--threshold", "at most 1")),
    Case("grasp-three-numbers", "tooluse-add-tool", [*ADD, "--mesh", L, "--grasp", "1,2,3"], ("--grasp", "6")),
    Case("work-words", "tooluse-add-tool", [*ADD, "--mesh", L, "--work", "a,b,c,d,e,f"], ("--work", "finite")),
    Case("name-of-another-tasks-tool", "tooluse-add-tool", ["--task", "TapePulling", "--name", "shovel", "--mesh", L, "--force"],
         ("shovel", "FishScooping")),
    Case("name-of-a-shipped-tool", "tooluse-add-tool", ["--task", "TapePulling", "--name", "umbrella", "--mesh", L, "--force"],
         ("umbrella", "shipped")),
    Case("name-not-snake-case", "tooluse-add-tool", ["--task", "TapePulling", "--name", "My-Hook", "--mesh", L], ("--name", "lower_snake_case")),
    Case("name-taken-without-force", "tooluse-add-tool", ["--task", "TapePulling", "--name", "my_hook", "--mesh", L], ("my_hook.yaml", "--force")),
    Case("task-unknown", "tooluse-add-tool", ["--task", "Juggling", "--name", "x", "--mesh", L], ("unknown task", "Juggling")),
    # --- tooluse-replay ------------------------------------------------------------------------
    Case("missing-file", "tooluse-replay", ["{files}/nope.rrd"], ("nope.rrd", "no such file")),
    Case("garbage-file", "tooluse-replay", ["{files}/garbage.rrd"], ("garbage.rrd", "not a readable")),
    Case("empty-file", "tooluse-replay", ["{files}/empty.rrd"], ("empty.rrd", "not a readable")),
    Case("folder", "tooluse-replay", ["{files}"], ("folder",)),
    Case("escape-distance-nan", "tooluse-replay", ["{files}/garbage.rrd", "--escape-distance", "nan"], ("--escape-distance", "finite")),
    Case("escape-distance-negative", "tooluse-replay", ["{files}/garbage.rrd", "--escape-distance", "-1"], ("--escape-distance", "above 0")),
    Case("path-and-latest", "tooluse-replay", ["{files}/garbage.rrd", "--latest"], ("--latest",)),
    Case("logs-dir-without-latest", "tooluse-replay", ["{files}/garbage.rrd", "--logs-dir", "{files}"], ("--logs-dir", "--latest")),
    # --- tooluse-demo --------------------------------------------------------------------------
    Case("seed-negative", "tooluse-demo", ["--seed", "-1"], ("--seed", "4294967295")),
    Case("seed-word", "tooluse-demo", ["--seed", "abc"], ("--seed", "whole number")),
    Case("task-unknown", "tooluse-demo", ["--task", "Juggling"], ("unknown task", "Juggling")),
    Case("task-other-version", "tooluse-demo", ["--task", "ScissorsHanging-v2"], ("unknown task",)),
    # --- tooluse-run ---------------------------------------------------------------------------
    Case("task-unknown", "tooluse-run", ["--task", "Juggling"], ("unknown task", "Juggling")),
    Case("seed-negative", "tooluse-run", ["--task", "ScissorsHanging", "--seed", "-1"], ("--seed", "4294967295")),
    Case("budget-scale-inf", "tooluse-run", ["--task", "ScissorsHanging", "--budget-scale", "inf"], ("--budget-scale", "finite")),
    Case("budget-scale-nan", "tooluse-run", ["--task", "ScissorsHanging", "--budget-scale", "nan"], ("--budget-scale", "finite")),
    Case("budget-scale-huge", "tooluse-run", ["--task", "ScissorsHanging", "--budget-scale", "1e9"], ("--budget-scale", "at most")),
    Case("workers-thousand", "tooluse-run", ["--task", "ScissorsHanging", "--workers", "1000"], ("--workers", "ceiling")),
    Case("replans-thousand", "tooluse-run", ["--task", "ScissorsHanging", "--replans", "1000"], ("--replans", "ceiling")),
    Case("run-id-taken", "tooluse-run", ["--task", "ScissorsHanging", "--run-id", "taken", "--logs-dir", "{logs}"], ("taken", "already has a recording")),
    # --- tooluse-eval --------------------------------------------------------------------------
    Case("task-unknown", "tooluse-eval", ["--task", "Juggling"], ("unknown task", "Juggling")),
    Case("methods-unknown", "tooluse-eval", ["--task", "TapePulling", "--methods", "mee,vibes"], ("method", "vibes")),
    Case("runs-negative", "tooluse-eval", ["--task", "TapePulling", "--runs", "-1"], ("--runs",)),
    Case("record-negative", "tooluse-eval", ["--task", "TapePulling", "--record", "-1"], ("--record",)),
    Case("episodes-huge", "tooluse-eval", ["--task", "TapePulling", "--episodes", "1000000000000", "--out", "{out}"], ("--episodes", "ceiling")),
    Case("seed-negative", "tooluse-eval", ["--task", "TapePulling", "--seed", "-1", "--out", "{out}"], ("--seed", "4294967295")),
    Case("budget-scale-inf", "tooluse-eval", ["--task", "TapePulling", "--budget-scale", "inf", "--out", "{out}"], ("--budget-scale", "finite")),
    Case("workers-thousand", "tooluse-eval", ["--task", "TapePulling", "--workers", "1000", "--out", "{out}"], ("--workers", "ceiling")),
]


def _obj(path, vertices, faces):
    path.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in vertices) + "".join(f"f {a} {b} {c}\n" for a, b, c in faces))


def _l_prism(scale=1.0):
    """A watertight L-shaped prism (20 cm x 10 cm x 3 cm), vertices times ``scale``; faces 1-based."""
    p = [(0, 0), (0.2, 0), (0.2, 0.1), (0.17, 0.1), (0.17, 0.03), (0, 0.03)]
    v = [(x * scale, y * scale, z * scale) for y in (-0.015, 0.015) for x, z in p]
    fan = [(4, 5, 0), (4, 0, 1), (4, 1, 2), (4, 2, 3)]
    f = list(fan) + [(a + 6, c + 6, b + 6) for a, b, c in fan]
    for i in range(6):
        j = (i + 1) % 6
        f += [(i, j + 6, j), (i, i + 6, j + 6)]
    return v, [(a + 1, b + 1, c + 1) for a, b, c in f]


@pytest.fixture(scope="module")
def sandbox(tmp_path_factory):
    """Scratch copies the commands may be pointed at, and the bad files of the cases."""
    box = tmp_path_factory.mktemp("bad_input")
    shutil.copytree(ROOT / "configs", box / "configs")
    (box / "configs" / "tools" / "my_hook.yaml").write_text(
        "builder: mesh_file\nmass: 100 g\nparams: {path: /nowhere/hook.obj}\n")   # a user tool of an earlier run
    shutil.copytree(ROOT / "models", box / "models")
    shutil.copytree(ROOT / "models", box / "models_corrupt")
    (box / "models_corrupt" / "FishScooping" / "fish_slice" / "mee.pt").write_bytes(b"PK\x03\x04 not a checkpoint" * 10)
    for d in ("out", "logs", "cache"):
        (box / d).mkdir()
    existing = box / "existing" / "TapePulling" / "umbrella"
    existing.mkdir(parents=True)
    shutil.copy(ROOT / "data" / "labels" / "TapePulling" / "umbrella" / "mee.parquet", existing)
    corrupt = box / "corrupt" / "TapePulling" / "umbrella"
    corrupt.mkdir(parents=True)
    (corrupt / "mee.parquet").write_bytes(os.urandom(2000))
    files = box / "files"
    files.mkdir()
    (files / "empty.obj").write_bytes(b"")
    (files / "text.obj").write_text("this is a shopping list, not a mesh\n")
    (files / "random.stl").write_bytes(np.random.default_rng(0).bytes(3000))
    _obj(files / "triangle.obj", [(0, 0, 0), (0.1, 0, 0), (0, 0.1, 0)], [(1, 2, 3)])
    _obj(files / "nan.obj", [(0, 0, 0), ("nan", 0, 0), (0, 0.1, 0), (0, 0, 0.1)], [(1, 3, 2), (1, 2, 4), (1, 4, 3), (2, 3, 4)])
    _obj(files / "open.obj", [(0, 0, 0), (0.1, 0, 0), (0, 0.1, 0), (0, 0, 0.1)], [(1, 3, 2), (1, 2, 4), (1, 4, 3)])
    _obj(files / "l.obj", *_l_prism())
    _obj(files / "l_mm.obj", *_l_prism(1000.0))
    _obj(files / "l_huge.obj", *_l_prism(5e6))
    (files / "broken.yaml").write_text("search: [unclosed\n")
    (files / "garbage.rrd").write_bytes(np.random.default_rng(1).bytes(3000))
    (files / "empty.rrd").write_bytes(b"")
    (box / "logs" / "taken.rrd").write_bytes(b"a finished run's recording")   # run id "taken" is used
    places = {"out": box / "out", "files": files, "existing": box / "existing", "corrupt": box / "corrupt",
              "models_corrupt": box / "models_corrupt", "logs": box / "logs"}
    env = command_env(TOOLUSE_CONFIG_DIR=box / "configs", TOOLUSE_MODELS_DIR=box / "models",
                      TOOLUSE_CACHE_DIR=box / "cache")
    watched = [ROOT / d for d in PROTECTED] + [box / d for d in ("configs", "models", "models_corrupt", "out", "logs",
                                                                    "existing", "corrupt", "files")]
    return places, env, watched


@pytest.mark.parametrize("case", [c.param() for c in CASES])
def test_bad_input_is_one_clear_line_and_changes_nothing(case, sandbox):
    places, env, watched = sandbox
    fill = lambda s: s.format(**places, holder="{holder}")   # noqa: E731
    argv = [fill(a) for a in case.argv]
    env = dict(env, **{k: fill(v) for k, v in case.env.items()})
    holder = LockHolder(fill(case.hold), env) if case.hold else None
    try:
        before = fingerprint(*watched)
        p = run_command(case.prog, argv, env)
        after = fingerprint(*watched)
    finally:
        if holder is not None:
            holder.stop()
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert "Traceback" not in p.stderr, p.stderr[-3000:]
    assert p.returncode == 2, (p.returncode, p.stdout[-1000:], p.stderr[-1000:])
    assert len(lines) == 1, p.stderr
    line = lines[0].lower()
    assert line.startswith(f"{case.prog}: error: "), line
    for frag in case.says:
        frag = frag.replace("{holder}", str(holder.pid) if holder else "")
        assert frag.lower() in line, (frag, line)
    assert not changed(before, after), changed(before, after)


def test_the_table_covers_every_command_with_enough_cases():
    assert len(CASES) >= 60
    assert {c.prog for c in CASES} == {"tooluse-label", "tooluse-train", "tooluse-add-tool", "tooluse-replay",
                                       "tooluse-demo", "tooluse-run", "tooluse-eval"}
