"""The fake cannot drift from the SDK: its methods, their parameters and every call the backend makes are
checked against the real ``xarm.wrapper.XArmAPI`` with ``inspect.signature`` (no controller needed)."""
from __future__ import annotations

import inspect
import re
from pathlib import Path

import numpy as np
import pytest

from maniskill_tooluse.execution.rig import load_rig
from maniskill_tooluse.execution.xarm import XArmExecutor, import_sdk
from maniskill_tooluse.execution.xarm_fake import FakeXArmAPI, Fault, SimXArmAPI
from maniskill_tooluse.motion import TimedTrajectory

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")
XArmAPI, _ = import_sdk()
ROOT = Path(__file__).resolve().parents[2]
FAKE_ONLY = {"motion_calls", "sim_truth", "evaluate", "place_object", "place_arm", "set_tool", "close_scene"}
"""The fakes' own helpers (the scene's truth, fault bookkeeping): never called on a real controller."""


def _real(name):
    return inspect.signature(getattr(XArmAPI, name))


def _fake_methods(cls):
    out = {}
    for klass in reversed(cls.__mro__):
        for name, v in vars(klass).items():
            if not name.startswith("_") and callable(v) and name not in FAKE_ONLY:
                out[name] = getattr(v, "__wrapped__", v)
    return out


@pytest.mark.parametrize("cls", [FakeXArmAPI, SimXArmAPI])
def test_every_fake_method_is_an_sdk_method_with_the_sdks_parameters(cls):
    bad = []
    for name, fn in _fake_methods(cls).items():
        if not hasattr(XArmAPI, name):
            bad.append(f"{name}: not an XArmAPI method")
            continue
        real = _real(name).parameters
        var_kw = any(p.kind is p.VAR_KEYWORD for p in real.values())
        for pname, p in inspect.signature(fn).parameters.items():
            if pname == "self" or p.kind in (p.VAR_KEYWORD, p.VAR_POSITIONAL):
                continue
            if pname not in real:
                if not var_kw:
                    bad.append(f"{name}({pname}=…): XArmAPI.{name}{_real(name)} has no such parameter")
                continue
            if p.default is not inspect.Parameter.empty and p.default != real[pname].default:
                bad.append(f"{name}({pname}={p.default!r}): the SDK's default is {real[pname].default!r}")
        # positional order of the shared leading parameters
        fake_pos = [q for q in inspect.signature(fn).parameters if q != "self"]
        real_pos = [q for q in real if q != "self"]
        common = [q for q in fake_pos if q in real_pos]
        if common != [q for q in real_pos if q in common]:
            bad.append(f"{name}: parameter order {common} differs from the SDK's {real_pos}")
    for prop in ("connected", "error_code", "warn_code", "state", "mode", "default_is_radian"):
        if not isinstance(getattr(XArmAPI, prop, None), property):
            bad.append(f"{prop}: not an XArmAPI property")
    assert not bad, bad


def test_every_call_the_backend_makes_binds_to_the_real_signature():
    """Bring-up, a suction pick, streaming, a fault and the stop, the dry run's read-only look: each
    recorded call is bound with inspect.signature(XArmAPI.<name>).bind(…)."""
    rig = load_rig("sim_rig")

    class Kin:
        from maniskill_tooluse.robots.kinematics import arm_kinematics

        kin = arm_kinematics("xarm7_suction")

        def fk(self, q):
            return self.kin.fk(q)

        def ik(self, pose, seed):
            return self.kin.ik_one(pose, seed)[0]

    fake = FakeXArmAPI("fake", is_radian=True, faults=[Fault("error", at=40, code=31)], kinematics=Kin())
    ex = XArmExecutor(rig, api=fake)
    ex.connect()
    q0 = ex.measured_joints()
    u = np.linspace(0, 1, 80)
    q = q0[None] + (u * u * (3 - 2 * u))[:, None] * np.full(7, 0.05)[None]     # rest to rest
    traj = TimedTrajectory(np.arange(80) * rig.period, ex.arm.world_poses(q), "tcp", q, [(0.2, "suction_on")])
    res = ex.execute(traj)
    assert res.stopped and "controller error 31" in res.reason
    ex.compare_kinematics(q)
    ex.connect_read_only()
    ex.close()
    names = set()
    for call in fake.calls:
        names.add(call.name)
        try:
            _real(call.name).bind(None, *call.args, **call.kwargs)
        except TypeError as e:
            pytest.fail(f"{call.name}(*{call.args}, **{call.kwargs}) does not bind to XArmAPI.{call.name}"
                        f"{_real(call.name)}: {e}")
    for needed in ("set_servo_angle_j", "set_vacuum_gripper", "get_vacuum_gripper", "get_reduced_states",
                   "set_reduced_joint_range", "set_state", "get_inverse_kinematics", "get_forward_kinematics",
                   "register_error_warn_changed_callback", "register_connect_changed_callback"):
        assert needed in names, needed


def test_the_backend_source_calls_only_sdk_methods():
    """Code paths a test run may not reach: every ``api.<name>(`` in the backend is an XArmAPI method
    (the fakes' scene helpers are looked up with getattr and a default)."""
    src = (ROOT / "maniskill_tooluse" / "execution" / "xarm.py").read_text()
    called = set(re.findall(r"\bapi\.([a-z_]+)\(", src))
    assert {"set_servo_angle_j", "set_vacuum_gripper", "set_state", "get_reduced_states"} <= called
    missing = sorted(n for n in called if not hasattr(XArmAPI, n))
    assert not missing, missing
    # the suction calls the issue names by their aliases resolve to these methods in the SDK
    assert XArmAPI.__init__ is not None and "set_suction_cup" in inspect.getsource(XArmAPI.__init__)
