"""One grasp executed on a world: plan, approach, close, lift, hold, judge, place, return home.

``execute_grasp(world, target, params)`` is the execution seam: it takes a world-frame TCP
target (``targets.GraspTarget``), wherever it came from (a policy's prediction through
``targets.to_world``, or a target computed from the ground truth by a dataset generator),
and returns a typed ``GraspOutcome``. It needs no policy and parks nothing on the ``World``.

Where success is decided: :func:`graspbench.trial.success.judge_hold`. At the end of the hold the
object must
  - have risen by at least ``lift_height_m - lift_tol_m`` above its height when the jaw closed,
  - be pressed by both finger pads (normal force >= ``PAD_CONTACT_MIN_FORCE_N`` each),
  - have moved less than ``slip_tol_m`` and turned less than ``turn_tol_deg`` relative to the
    TCP between the start and the end of the hold (the RGB-D fusion paper's "held stably without slipping or
    rotating").
Nothing but contact forces holds an object: the scene has no weld, no attach and no kinematic
shortcut, and the grasped object is never touched by the harness. The stepping, contact checks
and gripper motions live in ``executor.py``, the verdict in ``success.py``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from graspbench.params import TrialParams
from graspbench.record import Failure
from graspbench.trial.executor import STAGES, Executor, TrialAbort
from graspbench.trial.success import judge_hold, relative_pose
from graspbench.trial.targets import GraspTarget
from graspbench.world.gripper import finger_target_for_width
from graspbench.world.motion import IKSolver, top_down_rotation
from graspbench.world.spec import TABLE_HEIGHT
from graspbench.world.state import PlacedObject, World
from graspbench.world.arm_model import ik_solver

# called after each stage of an execution: "approach", "close", "lift", "place", "home"
StageCallback = Callable[[str, World], None]


@dataclass(frozen=True)
class GraspPlan:
    """Joint-space plan of a grasp: the TCP orientation executed (for a top-down target, the
    yaw or yaw + pi nearest the wrist's home yaw), the pre-grasp TCP position (m, world) and the
    joint angles (rad) at the pre-grasp and the grasp."""

    R_world_tcp: np.ndarray
    pregrasp: np.ndarray
    q_pregrasp: np.ndarray
    q_grasp: np.ndarray

    @property
    def yaw(self) -> float:
        """Rotation of the executed closing axis about world z (rad)."""
        return float(math.atan2(self.R_world_tcp[1, 0], self.R_world_tcp[0, 0]))


@dataclass
class GraspOutcome:
    """What one executed grasp did, decided from the simulated state.

    ``success``: held at the end of the hold (the rule in the module docstring); ``failure``
    names why not (None on success); ``detail`` says more (also on a success that a later
    abort followed). ``object``: the object held, or the one the pads touched, or the one
    nearest the target (None before the jaw closed). ``lift_m`` (m), ``slip_m`` (m) and
    ``turn_deg`` (deg) are measured at the end of the hold (NaN if it was not reached), and so is
    ``hold_pads``: the finger pads (0-2) pressing ``object`` then (-1 if the hold was not reached).
    ``stage_s``: simulated seconds per stage (``executor.STAGES``); ``motion_s`` their sum.
    ``plan``: the joint-space plan executed (None when the target was unreachable).
    """

    target: GraspTarget
    success: bool = False
    failure: Failure | None = None
    detail: str = ""
    object: PlacedObject | None = None
    lift_m: float = float("nan")
    slip_m: float = float("nan")
    turn_deg: float = float("nan")
    hold_pads: int = -1
    stage_s: dict[str, float] = field(default_factory=lambda: dict.fromkeys(STAGES, 0.0))
    motion_s: float = 0.0
    plan: GraspPlan | None = None

    @property
    def lifted(self) -> PlacedObject | None:
        """The object lifted and held (None unless ``success``)."""
        return self.object if self.success else None


def plan_grasp(world: World, target: GraspTarget, params: TrialParams | None = None,
               ik: IKSolver | None = None) -> GraspPlan | None:
    """IK for the pre-grasp and the grasp from the home pose; None if no solution lies within
    the joint limits. A top-down target may be executed at yaw + pi (the jaw is symmetric):
    the yaw nearer the wrist's home yaw is tried first."""
    params = params or TrialParams()
    ik = ik or ik_solver(world.spec)
    R_t = target.R_world_tcp
    yaw = math.atan2(R_t[1, 0], R_t[0, 0])
    top_down = abs(R_t[2, 2] + 1.0) < 1e-6
    Rs = []
    if top_down:
        _, R_home = ik.frame_pose(world.home_q)
        home_yaw = math.atan2(R_home[1, 0], R_home[0, 0])
        for y in sorted((yaw, yaw + math.pi), key=lambda a: abs(math.remainder(a - home_yaw, 2 * math.pi))):
            Rs.append(top_down_rotation(y))
    else:
        Rs.append(R_t)
    approach = R_t[:, 2]
    for R in Rs:
        pre = target.position - approach * params.pregrasp_height_m
        q_pre = ik.solve(pre, R, world.home_q, max_iters=300)
        if q_pre is None:
            continue
        q_grasp = ik.solve(target.position, R, q_pre, max_iters=200)
        if q_grasp is None:
            continue
        return GraspPlan(R_world_tcp=R, pregrasp=pre, q_pregrasp=q_pre, q_grasp=q_grasp)
    return None


STOP_AFTER = (None, "hold")  # where ``execute_grasp`` may stop: the full cycle, or once success is decided
STARTS = ("home", "pregrasp")  # where it starts: home (trials), or the plan's pre-grasp (the free-hand labeller)


def execute_grasp(world: World, target: GraspTarget, params: TrialParams | None = None, *,
                  plan: GraspPlan | None = None, on_stage: StageCallback | None = None,
                  executor: Executor | None = None, stop_after: str | None = None,
                  start: str = "home") -> GraspOutcome:
    """Execute a grasp at ``target`` and return its outcome; the arm ends at home.

    From home (driven there first if an earlier motion left it elsewhere): open to the target
    width on the way to the pre-grasp, straight approach, close, lift ``lift_height_m``, hold
    ``hold_s``, judge, carry to the place site, release, return home. An abort (collision,
    unreachable straight line, diverged simulation) opens the hand, backs off and returns home.

    ``plan``: a plan from ``plan_grasp`` (computed here when None; an unreachable target gives
    the ``unreachable`` failure with no motion). ``on_stage(stage, world)`` is called after each
    stage, e.g. to take keyframes. ``executor``: continue the stage clocks of an executor already
    driving this world (the trial's return home before its capture counts in the same attempt);
    ``params`` then defaults to the executor's.

    ``stop_after="hold"``: stop as soon as success is decided, i.e. after the hold is judged,
    or at an abort before it, with no place, release, recovery or return home (the arm and the
    object are left where they are). The outcome's success, failure and lift / slip / turn
    are those of the full cycle; only the later stages' clocks stay at zero. For labelling
    grasps on a restored scene state (``dataset_generate``); trials use the full cycle (None).

    ``start="pregrasp"``: the hand is already at ``plan``'s pre-grasp with the fingers open to
    the target width (``free_hand.place_at_pregrasp``), so the move there is left out; only with
    a plan and ``stop_after="hold"`` (the free-hand labeller).
    """
    if stop_after not in STOP_AFTER:
        raise ValueError(f"execute_grasp: stop_after must be None or 'hold', got {stop_after!r}")
    if start not in STARTS:
        raise ValueError(f"execute_grasp: start must be 'home' or 'pregrasp', got {start!r}")
    if executor is not None and executor.world is not world:
        raise ValueError("execute_grasp: the executor drives another world")
    params = params or (executor.params if executor is not None else TrialParams())
    ex = executor or Executor(world, params)
    if start == "pregrasp":
        opening = finger_target_for_width(target.width_m, world.spec.gripper)
        if plan is None or stop_after != "hold":
            raise ValueError("execute_grasp: start='pregrasp' needs a plan and stop_after='hold'")
        if not (np.allclose(ex.q_now, plan.q_pregrasp) and np.allclose(ex.finger_now, opening)):
            raise ValueError("execute_grasp: start='pregrasp', but the hand is not at the plan's pre-grasp, open "
                             "to the target width")
    else:
        ex.go_home()
    out = GraspOutcome(target=target)
    if plan is None:
        plan = plan_grasp(world, target, params, ik=ex.ik)
    if plan is None:
        out.failure, out.detail = Failure.UNREACHABLE, "no IK solution within the joint limits"
    else:
        out.plan = plan
        try:
            _execute(ex, world, target, plan, params, out, on_stage, stop_after, start)
        except TrialAbort as abort:
            if out.success:  # decided at the end of the hold; a later abort does not undo it
                out.detail = f"after the hold: {abort.failure.value}: {abort.detail}"[:300]
            else:
                out.failure, out.detail = abort.failure, abort.detail
            if stop_after is None:
                _recover_home(ex, params, abort.failure)
    out.stage_s = dict(ex.stage_s)
    out.motion_s = ex.clock
    return out


def _execute(ex: Executor, world: World, target: GraspTarget, plan: GraspPlan, params: TrialParams,
             out: GraspOutcome, on_stage: StageCallback | None, stop_after: str | None = None,
             start: str = "home") -> None:
    def stage_done(name: str) -> None:
        if on_stage is not None:
            on_stage(name, world)

    lim = params.motion
    opening = finger_target_for_width(target.width_m, world.spec.gripper)
    # home -> pre-grasp (open to the commanded width on the way), straight approach
    ex.stage = "approach"
    if start == "home":
        ex.move_joints(plan.q_pregrasp, fingers=np.full(2, opening), watch_table=True)
    ex.move_line(target.position, plan.R_world_tcp, lim.approach_speed_m_s, watch_table=True)
    stage_done("approach")
    ex.stage = "close"
    ex.close_gripper()
    stage_done("close")
    left, right = ex.pad_contacts()
    active = {ob.body_id: ob for ob in world.objects if not ob.removed}
    gripped = [active[b] for b in sorted(left & right) if b in active]
    touched = [active[b] for b in sorted(left | right) if b in active]
    near = (gripped or touched or [_nearest_object(world, target.position)])[0]
    if near is not None:
        out.object = near
    if not gripped:
        raise TrialAbort(Failure.MISSED, "closed on nothing" if not touched else "only one pad presses an object")
    start_z = {ob.body_id: float(world.data.xpos[ob.body_id][2]) for ob in gripped}
    ex.stage = "lift"
    ex.move_line(np.asarray(target.position) + np.array([0, 0, params.lift_height_m]), plan.R_world_tcp,
                 lim.lift_speed_m_s, accel=lim.carry_accel_m_s2)
    ex.stage = "hold"
    rel0 = {ob.body_id: relative_pose(ex, world, ob) for ob in gripped}
    ex.wait(params.hold_s, fingers=ex.finger_now)
    stage_done("lift")
    verdict = judge_hold(ex, world, gripped, rel0, start_z, params)
    out.object = verdict.object
    out.lift_m, out.slip_m, out.turn_deg = verdict.lift_m, verdict.slip_m, verdict.turn_deg
    out.hold_pads = verdict.pads
    out.success = verdict.success
    if not out.success:
        out.failure, out.detail = Failure.SLIPPED, verdict.why
    if stop_after == "hold":
        return
    # place and return home (part of the cycle either way)
    ex.stage = "place"
    _place(ex, world, plan, params)
    stage_done("place")
    ex.stage = "return"
    ex.move_joints(world.home_q)
    stage_done("home")


def _place(ex: Executor, world: World, plan: GraspPlan, params: TrialParams) -> None:
    place = world.data.site_xpos[world.model.site("place").id].copy()
    place[2] = TABLE_HEIGHT + params.place_height_m
    q_place = ex.ik.solve(place, plan.R_world_tcp, ex.q_now, max_iters=300)
    if q_place is None:
        q_place = ex.ik.solve(place, top_down_rotation(0.0), ex.q_now, max_iters=300)
    if q_place is not None:
        ex.move_joints(q_place, cart_speed=params.motion.carry_speed_m_s, accel=params.motion.carry_accel_m_s2)
    ex.open_gripper()


def _recover_home(ex: Executor, params: TrialParams, failure: Failure) -> None:
    """After an abort: open, back off upwards, go home (the time counts in the cycle)."""
    if failure == Failure.SIM_UNSTABLE:
        return
    try:
        ex.stage = "return"
        ex.open_gripper()
        p, R = ex.tcp_pose()
        q_up = ex.ik.solve(p + np.array([0, 0, params.pregrasp_height_m]), R, ex.q_now, max_iters=100)
        if q_up is not None:
            ex.move_joints(q_up)
        ex.move_joints(ex.world.home_q)
    except TrialAbort:
        pass  # the next attempt (clutter mode) starts by driving home from wherever the arm is


def _nearest_object(world: World, p: np.ndarray) -> PlacedObject | None:
    best, dist = None, float("inf")
    for ob in world.objects:
        if ob.removed:
            continue
        d = float(np.linalg.norm(world.data.xpos[ob.body_id][:2] - np.asarray(p)[:2]))
        if d < dist:
            best, dist = ob, d
    return best
