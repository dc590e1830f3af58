"""The software safety envelope: every control sample of a joint trajectory checked against a rig file
before anything is sent (SPEC §5).

:func:`check_envelope` takes the exact list of joint targets the backend would stream (one per control
period) and checks, sample by sample:

* ``start``: the first target within ``tolerances.start`` of the measured joints;
* ``joint_range``: every joint inside the rig's ``joint_ranges``;
* ``workspace``: the TCP (forward kinematics of the targets, the simulator's kinematics) inside the
  ``workspace`` box shrunk by its ``margin``;
* ``reach``: the TCP within the robot's reach tolerance of the planned pose (the IK solution does what
  the plan asked);
* ``joint_speed``, ``joint_acc``, ``tcp_speed``, ``tcp_acc``: finite differences between samples under
  the ``limits`` caps (the robot at rest before the first sample and after the last);
* ``joint_step``, ``tcp_step``: no step between consecutive samples above the per-period cap;
* ``period``: the samples exactly one control period apart.

The result, :class:`EnvelopeReport`, names for each quantity its worst sample, value and limit, and for
a failure the first offending sample: ``sample 412 (t = 4.12 s): joint4 speed 71.3 deg/s above the cap
60 deg/s (hardware/sim_rig.yaml: limits.joint_speed)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..planning.arm_path import sample_rates
from ..robots.kinematics import rotation_angle

MARGINS = ("period", "joint_range", "workspace")
QUANTITIES = ("period", "start", "joint_range", "workspace", "reach", "joint_speed", "joint_acc", "tcp_speed",
              "tcp_acc", "joint_step", "tcp_step")


@dataclass
class Check:
    """One quantity: its worst ``value`` over the samples against ``limit`` (both in ``unit``), at
    ``sample`` (time ``time`` s), ``what`` (e.g. the joint's name), the rig key, and whether it holds."""

    quantity: str
    key: str
    value: float
    limit: float
    unit: str
    sample: int
    time: float
    what: str = ""
    ok: bool = True
    first: str = ""
    """For a failure: the first offending sample, in words."""


@dataclass
class EnvelopeReport:
    """Every check of one trajectory (see the module docstring)."""

    rig_file: str
    samples: int
    period: float
    checks: list[Check] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    @property
    def failures(self) -> list[Check]:
        return [c for c in self.checks if not c.ok]

    def reason(self) -> str:
        """The first failure in words ("" when every check holds)."""
        f = self.failures
        return f[0].first if f else ""

    def format(self) -> str:
        """A table of every quantity: worst value, limit, where, verdict."""
        lines = [f"envelope ({self.rig_file}): {self.samples} samples at {self.period * 1e3:.0f} ms, "
                 f"{max(self.samples - 1, 0) * self.period:.2f} s"]
        lines.append(f"  {'quantity':<12} {'worst sample':<34} {'at sample':>9}  {'where':<7} verdict")
        for c in self.checks:
            if c.quantity in MARGINS:
                # value = how far past the bound (negative: inside by that much)
                worst = (f"{-c.value:.4g} {c.unit} inside" if c.value <= 0 else f"{c.value:.4g} {c.unit} outside")
                worst += {"workspace": " the box", "joint_range": " its range", "period": " off"}.get(c.quantity, "")
                if c.quantity == "period":
                    worst = f"{c.value:.3g} {c.unit} off the period"
            else:
                worst = f"{c.value:.4g} {c.unit} (limit {c.limit:.4g})"
            lines.append(f"  {c.quantity:<12} {worst:<34} {c.sample:>9d}  {c.what:<7} {'ok' if c.ok else 'EXCEEDED'}")
        for c in self.failures:
            lines.append(f"  refused: {c.first}")
        lines.append("  verdict: " + ("every sample inside the envelope" if self.ok else "REFUSED, nothing is sent"))
        return "\n".join(lines)

    def as_dict(self) -> dict:
        return {"ok": self.ok, "samples": self.samples, "period_s": self.period, "reason": self.reason(),
                "checks": {c.quantity: {"value": c.value, "limit": c.limit, "unit": c.unit, "sample": c.sample,
                                        "what": c.what, "ok": c.ok} for c in self.checks}}


DEG = 180.0 / math.pi


def check_envelope(rig, arm, times, q, planned=None, q_measured=None) -> EnvelopeReport:
    """Check joint targets ``q`` (N, n) rad at ``times`` (N,) s against ``rig`` (:class:`~.rig.Rig`);
    ``arm`` (:class:`~maniskill_tooluse.planning.arm_path.ArmPath` rooted at the rig's base) gives the TCP
    by forward kinematics; ``planned`` (N, 4, 4) the poses the targets should reach (or None);
    ``q_measured`` (n,) the joints the robot stands at (or None: the start is not checked)."""
    q = np.asarray(q, dtype=float)
    t = np.asarray(times, dtype=float)
    n_s = len(t)
    rep = EnvelopeReport(rig.file, n_s, rig.period)
    names = list(rig.robot.arm_joints)
    lim = rig.limits

    def at(k: int) -> str:
        return f"sample {k} (t = {t[k]:.2f} s)"

    def add(quantity, key, excess, value, limit, unit, what_of, words):
        """excess (N,) > 0 where the check fails; value/limit in display units; the worst sample is the
        largest excess (or the smallest margin)."""
        k = int(np.argmax(excess)) if len(excess) else 0
        ok = not (len(excess) and excess[k] > 0)
        first = ""
        if not ok:
            k0 = int(np.flatnonzero(excess > 0)[0])
            first = words(k0)
            k_show = k
        else:
            k_show = k
        v = float(value[k_show]) if len(value) else 0.0
        lm = float(limit[k_show]) if np.ndim(limit) else float(limit)
        rep.checks.append(Check(quantity, key, v, lm, unit, k_show, float(t[min(k_show, n_s - 1)]),
                                what_of(k_show), ok, first))

    if q.ndim != 2 or q.shape != (n_s, len(names)) or not np.isfinite(q).all():
        rep.checks.append(Check("joints", "", float("nan"), float("nan"), "", 0, 0.0, "", False,
                                f"the joint targets are not a finite ({n_s}, {len(names)}) array"))
        return rep

    # period: exactly one control period between samples
    gaps = np.diff(t) if n_s > 1 else np.zeros(0)
    err = np.abs(gaps - rig.period)
    add("period", "control.period", err - 1e-9, err * 1e3, 0.0, "ms", lambda k: "",
        lambda k: f"{at(k)}: {gaps[k] * 1e3:.3f} ms to the next sample, the control period is "
                  f"{rig.period * 1e3:.3f} ms ({rig.file}: control.period)")

    # start
    if q_measured is not None:
        d = np.abs(q[0] - np.asarray(q_measured, float))
        j = int(np.argmax(d))
        ok = d[j] <= rig.start_tolerance
        rep.checks.append(Check("start", "tolerances.start", d[j] * DEG, rig.start_tolerance * DEG, "deg", 0, float(t[0]),
                                names[j], bool(ok), "" if ok else
                                f"{at(0)}: {names[j]} starts {d[j] * DEG:.2f} deg from where the robot stands, more "
                                f"than {rig.start_tolerance * DEG:.2f} deg ({rig.file}: tolerances.start)"))

    # joint ranges: the excess over either bound, per sample (worst joint)
    lo, hi = rig.joint_ranges[:, 0], rig.joint_ranges[:, 1]
    over = np.maximum(lo - q, q - hi)                       # > 0 outside
    jj = np.argmax(over, axis=1)
    ex = over[np.arange(n_s), jj]
    add("joint_range", "joint_ranges", ex, ex * DEG, 0.0, "deg", lambda k: names[jj[k]],
        lambda k: f"{at(k)}: {names[jj[k]]} at {q[k, jj[k]] * DEG:.2f} deg is outside its range "
                  f"[{lo[jj[k]] * DEG:.1f}, {hi[jj[k]] * DEG:.1f}] deg ({rig.file}: joint_ranges.{names[jj[k]]})")

    # workspace: TCP by forward kinematics, inside the shrunk box
    poses = arm.world_poses(q)
    p = poses[:, :3, 3]
    box = rig.shrunk_box()
    out = np.maximum(box[:, 0] - p, p - box[:, 1])          # (N, 3) > 0 outside
    ax = np.argmax(out, axis=1)
    ex = out[np.arange(n_s), ax]

    def box_words(k):
        a = int(ax[k])
        side = "below" if p[k, a] < box[a, 0] else "above"
        bound = box[a, 0] if side == "below" else box[a, 1]
        return (f"{at(k)}: the TCP at {np.round(p[k], 3).tolist()} m is {abs(p[k, a] - bound) * 1e3:.1f} mm "
                f"{side} the workspace's {'xyz'[a]} bound {bound:.3f} m (the box less its margin "
                f"{rig.workspace_margin * 1e3:.0f} mm; {rig.file}: workspace.{'xyz'[a]})")
    add("workspace", "workspace", ex, ex * 1e3, 0.0, "mm", lambda k: "xyz"[int(ax[k])], box_words)

    # reach: the targets put the TCP on the planned poses
    if planned is not None:
        planned = np.asarray(planned, float)
        dp = np.linalg.norm(poses[:, :3, 3] - planned[:, :3, 3], axis=1)
        dr = rotation_angle(poses[:, :3, :3], planned[:, :3, :3])
        tp, tr = rig.robot.reach_tolerance
        ex = np.maximum(dp / tp, dr / tr) - 1.0
        add("reach", "robot tolerances.reach", ex, dp * 1e3, tp * 1e3, "mm", lambda k: "",
            lambda k: f"{at(k)}: the joints put the TCP {dp[k] * 1e3:.1f} mm / {dr[k]:.3f} rad from the planned "
                      f"pose (tolerance {tp * 1e3:.1f} mm / {tr:.3f} rad, {rig.robot.file}: tolerances.reach)")

    r = sample_rates(q, t, p)
    for quantity, key, arr, cap, scale, unit in (
            ("joint_speed", "limits.joint_speed", r["joint_speed"], lim.joint_speed, DEG, "deg/s"),
            ("joint_acc", "limits.joint_acc", r["joint_acc"], lim.joint_acc, DEG, "deg/s^2"),
            ("joint_step", "limits.joint_step", r["joint_step"], lim.joint_step, DEG, "deg")):
        if not len(arr):
            continue
        jj_ = np.argmax(arr, axis=1)
        worst = arr[np.arange(len(arr)), jj_]
        label = {"joint_speed": "speed", "joint_acc": "acceleration", "joint_step": "step"}[quantity]
        add(quantity, key, worst - cap, worst * scale, cap * scale, unit,
            lambda k, jj_=jj_: names[jj_[k]],
            lambda k, jj_=jj_, worst=worst, cap=cap, scale=scale, unit=unit, label=label, key=key:
                f"{at(k)}: {names[jj_[k]]} {label} {worst[k] * scale:.3g} {unit} above the cap "
                f"{cap * scale:.3g} {unit} ({rig.file}: {key})")
    for quantity, key, arr, cap, scale, unit, label in (
            ("tcp_speed", "limits.tcp_speed", r["tcp_speed"], lim.tcp_speed, 1e3, "mm/s", "speed"),
            ("tcp_acc", "limits.tcp_acc", r["tcp_acc"], lim.tcp_acc, 1e3, "mm/s^2", "acceleration"),
            ("tcp_step", "limits.tcp_step", r["tcp_step"], lim.tcp_step, 1e3, "mm", "step")):
        if not len(arr):
            continue
        add(quantity, key, arr - cap, arr * scale, cap * scale, unit, lambda k: "TCP",
            lambda k, arr=arr, cap=cap, scale=scale, unit=unit, label=label, key=key:
                f"{at(k)}: TCP {label} {arr[k] * scale:.3g} {unit} above the cap {cap * scale:.3g} {unit} "
                f"({rig.file}: {key})")
    order = {qn: i for i, qn in enumerate(QUANTITIES)}
    rep.checks.sort(key=lambda c: order.get(c.quantity, -1))
    return rep
