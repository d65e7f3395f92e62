"""Whether a recorded success is one the trial can have produced: the lift and the hold the
executor runs, and both finger pads pressing at the end of the hold.

A success is decided only after the hand has lifted ``lift_height_m`` and held still ``hold_s``
(``grasp.execute_grasp``), so its record carries those stages' simulated durations:

- ``hold_s``: the hold is ``executor.wait_steps(hold_s, dt)`` physics steps of ``dt`` (a hold of
  0 s is one step); the record must show that duration to within half a step.
- ``lift_s``: the lift is a straight TCP line of ``lift_height_m`` at ``lift_speed_m_s`` under
  ``carry_accel_m_s2`` (``executor.move_line``); it starts within ``executor.LINE_IK_TOL_M`` of the
  grasp point, so it is at least ``lift_height_m - LINE_IK_TOL_M`` long and takes at least the
  minimum-jerk duration of that distance (``motion.joint_move_duration`` with no joint motion; the
  arm's joint speed limits can only make it longer), rounded up to whole steps; the record must
  show no less, to within half a step.
- ``motion_s`` is the sum of the six stage durations (as the executor's clock is).
- ``hold_pads`` is 2 (both pads press the object at the end of the hold; ``success.judge_hold``).

A harness patched to report successes without running the lift and the hold (as a policy that
replaces ``execute_grasp`` would) fails these checks. Units: seconds, metres.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any, Mapping

import numpy as np

from graspbench.params import MotionLimits, TrialParams
from graspbench.trial.executor import LINE_IK_TOL_M, STAGES, wait_steps
from graspbench.world.motion import joint_move_duration
from graspbench.world.physics import TIMESTEP_S

#: How far (s) ``motion_s`` may lie from the sum of the stage durations (float rounding only).
MOTION_SUM_TOL_S = 1e-6


def trial_params(trial: Any = None) -> TrialParams:
    """A ``TrialParams`` from one, from a dict such as a manifest's ``config["trial"]`` (keys it
    lacks take their defaults, keys it has that ``TrialParams`` lacks are ignored), or None (the
    protocol's defaults)."""
    if trial is None:
        return TrialParams()
    if isinstance(trial, TrialParams):
        return trial
    if not isinstance(trial, Mapping):
        raise TypeError(f"expected TrialParams, a mapping or None, got {type(trial).__name__}")
    names = {f.name for f in fields(TrialParams)} - {"motion"}
    kw = {k: v for k, v in trial.items() if k in names}
    motion = trial.get("motion")
    if isinstance(motion, Mapping):
        kw["motion"] = MotionLimits(**{k: v for k, v in motion.items() if k in asdict(MotionLimits())})
    return TrialParams(**kw)


@dataclass(frozen=True)
class SuccessEvidence:
    """What a success must carry under one trial's parameters and physics step.

    ``hold_s``: the hold's duration (s); ``min_lift_s``: the shortest lift (s); ``step_s``: the
    physics step (s): a recorded duration may lie half a step off these.
    """

    hold_s: float
    min_lift_s: float
    step_s: float

    @classmethod
    def from_trial(cls, trial: Any = None, timestep_s: float | None = None) -> "SuccessEvidence":
        """From the trial parameters (:func:`trial_params` takes what it takes) and the scene's
        physics step ``timestep_s`` (s; default: the scene's default)."""
        p = trial_params(trial)
        dt = float(timestep_s if timestep_s is not None else TIMESTEP_S)
        lim = p.motion
        dist = max(0.0, p.lift_height_m - LINE_IK_TOL_M)
        still = np.zeros(1)
        t_lift = joint_move_duration(still, still, np.ones(1), lim, cart_dist=dist, cart_speed=lim.lift_speed_m_s,
                                     accel=lim.carry_accel_m_s2)
        lift_steps = max(1, math.ceil(t_lift / dt))
        return cls(hold_s=wait_steps(p.hold_s, dt) * dt, min_lift_s=lift_steps * dt, step_s=dt)

    def violations(self, row: Mapping[str, Any]) -> list[tuple[str, str]]:
        """(field, why) for each way the success ``row`` (a checked record) is not one the trial
        can have produced; empty for a plausible one (and for any failure)."""
        if not row.get("success"):
            return []
        out = []
        half = self.step_s / 2
        lift_s, hold_s, pads = row.get("lift_s"), row.get("hold_s"), row.get("hold_pads")
        if not _number(lift_s) or lift_s < self.min_lift_s - half:
            out.append(("lift_s", f"lift_s = {_fmt(lift_s)} s, shorter than the protocol's lift "
                                  f"(at least {self.min_lift_s:.4f} s)"))
        if not _number(hold_s) or abs(hold_s - self.hold_s) > half:
            out.append(("hold_s", f"hold_s = {_fmt(hold_s)} s, not the protocol's hold of {self.hold_s:.4f} s"))
        if pads != 2:
            out.append(("hold_pads", f"hold_pads = {pads!r}, not both finger pads pressing the object at the end "
                                     f"of the hold"))
        stages = [row.get(f"{s}_s") for s in STAGES]
        motion = row.get("motion_s")
        if all(_number(v) for v in [*stages, motion]) and abs(motion - sum(stages)) > MOTION_SUM_TOL_S:
            out.append(("motion_s", f"motion_s = {motion:.4f} s, not the sum of its stages ({sum(stages):.4f} s)"))
        return out


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _fmt(v: Any) -> str:
    return f"{v:.4f}" if _number(v) else repr(v)
