"""`tooluse-run --backend xarm` end to end through the real backend code against the sim-backed fake:
the scissors are picked, carried and released on the selected hook, success counted by the simulator,
and the recording has every field the simulator backend's has (acceptance 2); the dry run sends
nothing. The ten-seed run is marked slow."""
from __future__ import annotations

import numpy as np
import pytest

from maniskill_tooluse.recording.replay import analyse, read_recording
from maniskill_tooluse.run import main as run_main

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")
QUICK = ["--task", "ScissorsHanging", "--method", "norob", "--budget-scale", "0.3", "--workers", "1", "--no-progress"]


def _fields(path):
    rec = read_recording(path)
    return rec, {"events": {e.kind for e in rec.events}, "scalars": set(rec.scalars), "poses": set(rec.poses),
                 "trajectories": set(rec.trajectories), "meshes": {m.path for m in rec.meshes}}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("runs")
    out = {}
    for backend, extra in (("sim", []), ("xarm", ["--rig", "hardware/sim_rig.yaml"])):
        code = run_main([*QUICK, "--backend", backend, *extra, "--logs-dir", str(d), "--run-id", backend])
        out[backend] = (code, d / f"{backend}.rrd")
    return out


def test_the_fake_rig_picks_carries_and_hangs_the_scissors(runs, capsys):
    code, path = runs["xarm"]
    assert code == 0
    rec, _ = _fields(path)
    report = analyse(rec)
    assert report["success"]["value"] is True and report["verdict"] == "success"
    ev = {e.kind: e for e in rec.events}
    assert ev["envelope"].data["ok"] is True
    assert [e.kind for e in rec.events].index("suction_on") < [e.kind for e in rec.events].index("suction_off")
    # the simulator's own verdict after release (the task's evaluate): hanging on the hook, released
    steps, escaped = rec.scalars["object/escaped"]
    assert escaped[-1] == 0.0
    # the controller was brought up in the SDK's order, every code 0
    assert [c for _, c in ev["rig_connected"].data["bringup"]] == [0] * len(ev["rig_connected"].data["bringup"])
    # streamed within the rig's tracking tolerance
    _, err = rec.scalars["execution/tracking_error"]
    assert np.nanmax(err) < 0.01


def test_the_recording_has_every_field_of_the_simulator_backends(runs):
    (code_sim, sim), (code_x, xarm) = runs["sim"], runs["xarm"]
    assert code_sim == 0 and code_x == 0
    _, a = _fields(sim)
    _, b = _fields(xarm)
    for k in a:
        assert a[k] <= b[k], (k, a[k] - b[k])
    assert {"rig_connected", "envelope", "rig_trajectory"} <= b["events"]


def test_a_dry_run_sends_no_motion_and_prints_the_envelope(tmp_path, monkeypatch, capsys):
    """The paper rig's file with a controller that answers (a fake standing in for it): the dry run only
    reads from it, and runs the plan on the sim-backed fake with the rig's envelope."""
    from maniskill_tooluse.execution import xarm
    from maniskill_tooluse.execution.xarm_fake import ControllerKinematics, FakeXArmAPI

    controllers = []

    def fake_controller(rig):
        controllers.append(FakeXArmAPI(rig.address, is_radian=True, kinematics=ControllerKinematics()))
        return controllers[-1]

    monkeypatch.setattr(xarm, "open_controller", fake_controller)
    code = run_main([*QUICK, "--backend", "xarm", "--rig", "xarm7_suction", "--dry-run",
                     "--logs-dir", str(tmp_path), "--run-id", "dry"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "envelope (" in out and "verdict: every sample inside the envelope" in out
    assert "dry run     nothing was sent to a robot" in out
    assert "the controller's reduced mode matches the rig file" not in out    # never set: it differs
    assert "DIFFERS from the rig file (a run sets it at bring-up and compares again): reduced mode is off" in out
    assert "kinematics  sample 0: controller FK vs ours 0.00 mm" in out
    (real,) = controllers
    names = {c.name for c in real.calls}
    assert names <= {"register_error_warn_changed_callback", "register_connect_changed_callback", "get_err_warn_code",
                     "get_servo_angle", "get_reduced_states", "get_forward_kinematics", "get_inverse_kinematics",
                     "release_error_warn_changed_callback", "release_connect_changed_callback", "disconnect"}, names
    assert not real.motion_calls()
    assert analyse(read_recording(tmp_path / "dry.rrd"))["success"]["value"] is True


@pytest.mark.slow
def test_ten_random_placements_are_hung_on_the_selected_hook(tmp_path, capsys):
    """Seeds 0–9 (the scissors placed at random within the task's jitter), MEE at the paper's budgets,
    through the real backend against the sim-backed fake; success is the simulator's evaluate()."""
    results = {}
    for seed in range(10):
        code = run_main(["--task", "ScissorsHanging", "--backend", "xarm", "--rig", "hardware/sim_rig.yaml",
                         "--seed", str(seed), "--workers", "1", "--no-progress", "--logs-dir", str(tmp_path),
                         "--run-id", f"s{seed}"])
        rep = analyse(read_recording(tmp_path / f"s{seed}.rrd"))
        results[seed] = (code, rep["success"]["value"], rep["tool"]["chosen"])
    out = capsys.readouterr().out
    print(results)
    assert all(code == 0 and ok for code, ok, _ in results.values()), (results, out[-3000:])


@pytest.mark.slow
def test_a_pose_given_on_the_command_line_is_where_the_scissors_are_picked(tmp_path, capsys):
    code = run_main([*QUICK, "--backend", "xarm", "--rig", "sim_rig",
                     "--object-pose", "0.01,-0.21,10deg", "--logs-dir", str(tmp_path), "--run-id", "pose"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "object      given pose x 0.01 m, y -0.21 m, yaw 10.0 deg" in out
    rec = read_recording(tmp_path / "pose.rrd")
    steps, poses = rec.poses["world/object/ring_a"] if "world/object/ring_a" in rec.poses else next(iter(
        v for k, v in rec.poses.items() if k.startswith("world/object/")))
    np.testing.assert_allclose(poses[0][:2, 3], [0.01, -0.21], atol=1e-3)
