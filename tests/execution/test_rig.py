"""Rig files: the shipped ones load, the fake's mirrors the paper rig's envelope, and bad input gives one
clear line naming the file and the key, exit code 2, no traceback (acceptance 4)."""
from __future__ import annotations

import math
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from maniskill_tooluse.config import ConfigError
from maniskill_tooluse.execution.rig import load_rig
from maniskill_tooluse.run import main as run_main

ROOT = Path(__file__).resolve().parents[2]
HW = ROOT / "hardware"
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def test_shipped_rigs_load_in_si_units():
    real, fake = load_rig("xarm7_suction"), load_rig(str(HW / "sim_rig.yaml"))
    assert real.controller_kind == "xarm" and fake.controller_kind == "sim_fake"
    lim = real.limits
    assert lim.tcp_speed == pytest.approx(0.150) and lim.joint_speed == pytest.approx(math.radians(60))
    assert lim.tcp_acc == pytest.approx(1.0) and lim.joint_step == pytest.approx(math.radians(0.8))
    assert real.period == pytest.approx(0.010) and real.mode == 1 and real.collision_sensitivity >= 1
    np.testing.assert_allclose(real.workspace, [[-0.40, 0.28], [-0.40, 0.40], [0.0, 0.65]])
    # base at x = -0.35 m: the world box in the base frame, mm, [x_max, x_min, y_max, y_min, z_max, z_min]
    assert real.controller_boundary() == [630, -50, 400, -400, 650, 0]


def test_the_fakes_rig_file_is_the_paper_rigs_but_for_the_controller():
    """What passes the envelope against the fake passes it on the rig: the files differ in the
    controller section only (and comments)."""
    a = yaml.safe_load((HW / "xarm7_suction.yaml").read_text())
    b = yaml.safe_load((HW / "sim_rig.yaml").read_text())
    a.pop("controller"), b.pop("controller")
    assert a == b
    assert "MEASURE" in (HW / "xarm7_suction.yaml").read_text()


def _rig_file(tmp_path, edit) -> str:
    data = yaml.safe_load((HW / "sim_rig.yaml").read_text())
    edit(data)
    p = tmp_path / "rig.yaml"
    p.write_text(yaml.safe_dump(data))
    return str(p)


@pytest.mark.parametrize("edit,message", [
    (lambda d: d["limits"].__setitem__("joint_speed", 60), "key 'limits.joint_speed': 60 has no unit"),
    (lambda d: d["limits"].__setitem__("tcp_speed", "150 deg/s"), "key 'limits.tcp_speed': unit 'deg/s' is not a speed"),
    (lambda d: d.__setitem__("collision_sensitivity", 0), "key 'collision_sensitivity': 0 is below the minimum 1"),
    (lambda d: d["joint_ranges"].__setitem__("joint2", ["-130 deg", "100 deg"]),
     "key 'joint_ranges.joint2': [-130.0, 100.0] deg is not inside the URDF's [-118.0, 120.0] deg"),
    (lambda d: d["workspace"].__setitem__("z", ["-1 cm", "60 cm"]), "key 'workspace.z': the box reaches -0.010 m, below the table"),
    (lambda d: d["tcp"]["offset"].__setitem__("p", ["0 mm", "0 mm", "60 mm"]), "differs from the robot description's"),
    (lambda d: d.__setitem__("speed_of_light", "3 m/s"), "key 'speed_of_light': is not a known key here"),
    (lambda d: d["controller"].__setitem__("kind", "ros"), "key 'controller.kind': 'ros' is not allowed; allowed: xarm, sim_fake"),
    (lambda d: d.__setitem__("task", "TapePulling"), "key 'task': TapePulling is done by the panda"),
    (lambda d: d["limits"].pop("joint_acc"), "key 'limits.joint_acc': is missing"),
])
def test_a_malformed_rig_file_names_the_file_and_the_key(tmp_path, edit, message, capsys):
    path = _rig_file(tmp_path, edit)
    with pytest.raises(ConfigError, match=None) as e:
        load_rig(path)
    assert message in str(e.value) and path in str(e.value)
    # and through the command line: one line, exit 2, no traceback, before any planning
    assert run_main(["--task", "ScissorsHanging", "--backend", "xarm", "--rig", path, "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_not_yaml_is_a_clear_error(tmp_path, capsys):
    p = tmp_path / "broken.yaml"
    p.write_text("controller: [unclosed\n")
    assert run_main(["--task", "ScissorsHanging", "--backend", "xarm", "--rig", str(p), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "broken.yaml: is not valid YAML" in err and "Traceback" not in err


@pytest.mark.parametrize("argv,message", [
    (["--backend", "xarm"], "--backend xarm needs --rig: a rig file in hardware/ (sim_rig, xarm7_suction)"),
    (["--backend", "xarm", "--rig", "lab_b"], "unknown rig 'lab_b'; allowed: sim_rig, xarm7_suction"),
    (["--backend", "xarm", "--rig", "nowhere.yaml"], "nowhere.yaml: file not found"),
    (["--backend", "sim", "--rig", "sim_rig"], "--rig is for --backend xarm"),
    (["--backend", "xarm", "--rig", "sim_rig", "--pose-source", "pose"], "--pose-source pose needs --object-pose"),
    (["--backend", "xarm", "--rig", "sim_rig", "--object-pose", "0.9,0,0"], "--object-pose: x = 0.9 m is off the table"),
    (["--backend", "xarm", "--rig", "sim_rig", "--object-pose", "0,0"], "--object-pose must be X,Y,YAW"),
])
def test_bad_command_lines_are_one_clear_line(argv, message, capsys):
    assert run_main(["--task", "ScissorsHanging", *argv, "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err


def test_a_real_rig_needs_a_pose_it_cannot_get_from_a_simulator(tmp_path, capsys):
    path = _rig_file(tmp_path, lambda d: d["controller"].update(kind="xarm", address="127.0.0.1"))
    # the controller is tried first (bring-up before planning); 127.0.0.1 refuses at once
    t = time.perf_counter()
    assert run_main(["--task", "ScissorsHanging", "--backend", "xarm", "--rig", path, "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "controller.address 127.0.0.1: cannot connect to the controller" in err
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert time.perf_counter() - t < 5.0


def _silent_listener():
    """A TCP server on 127.0.0.2:502 (the xArm's port) that accepts and never answers, or None."""
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        s.bind(("127.0.0.2", 502))
    except OSError:
        s.close()
        return None
    s.listen(8)
    held = []

    def serve():
        while True:
            try:
                c, _ = s.accept()
            except OSError:
                return
            held.append(c)

    threading.Thread(target=serve, daemon=True).start()
    return s


def test_an_unreachable_controller_is_reported_within_the_timeout(tmp_path, capsys):
    """A host that accepts the connection and never replies (the SDK alone blocks ~12 s): the rig's
    connect_timeout (here 1 s) bounds the wait."""
    srv = _silent_listener()
    if srv is None:
        pytest.skip("cannot listen on 127.0.0.2:502 here")
    try:
        path = _rig_file(tmp_path, lambda d: d["controller"].update(kind="xarm", address="127.0.0.2",
                                                                      connect_timeout="1 s"))
        t = time.perf_counter()
        assert run_main(["--task", "ScissorsHanging", "--backend", "xarm", "--rig", path, "--no-progress"]) == 2
        elapsed = time.perf_counter() - t
    finally:
        srv.close()
    err = capsys.readouterr().err.strip()
    assert "did not answer within 1 s (controller.connect_timeout)" in err, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert elapsed < 3.0
