"""One grasp trial: observe, predict, convert, execute with mink IK, decide success from the state.

A trial is a pure function of (scene spec, trial seed, policy): the scene is rebuilt from the
seed, the policy is reset with a seed derived from it, and the motion is simulated with fixed
steps, so ``motion_s`` and the outcome are deterministic. ``perception_s`` is measured on the
host (capture + predict + select) and is the only part that varies between runs.

Where success is decided: ``_judge_hold``. At the end of the hold the object must
  - have risen by at least ``lift_height_m - lift_tol_m`` above its height when the jaw closed,
  - be pressed by both finger pads (normal force >= ``PAD_CONTACT_MIN_FORCE_N`` each),
  - have moved less than ``slip_tol_m`` and turned less than ``turn_tol_deg`` relative to the
    TCP between the start and the end of the hold (seed 004's "held stably without slipping or
    rotating").
Nothing but contact forces holds an object: the scene has no weld, no attach and no kinematic
shortcut, and the grasped object is never touched by the harness during a trial. The stepping,
contact checks and gripper motions live in ``executor.py``.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from graspbench.camera import RGBDRenderer, camera_pose_cv
from graspbench.executor import STAGES, Executor, TrialAbort
from graspbench.gripper import finger_target_for_width
from graspbench.motion import MotionLimits, top_down_rotation
from graspbench.observation import ObjectTruth, Observation
from graspbench.policies.api import Policy
from graspbench.record import Failure, TrialRecord
from graspbench.scene import TABLE_HEIGHT, SceneSpec, World, build_world, diverged, object_speeds
from graspbench.transforms import rotation_angle


@dataclass(frozen=True)
class TrialParams:
    """Protocol parameters of a trial (metres, seconds, degrees, newtons)."""

    lift_height_m: float = 0.12
    lift_tol_m: float = 0.01  # the object may sag this much in the grip while lifting
    hold_s: float = 2.0
    pregrasp_height_m: float = 0.08
    max_candidates: int = 3
    slip_tol_m: float = 0.01
    turn_tol_deg: float = 15.0
    collision_force_n: float = 40.0
    grasp_depth_m: float = 0.025
    width_margin_m: float = 0.02
    close_max_s: float = 1.5
    open_s: float = 0.3
    place_height_m: float = 0.10  # TCP height above the table when releasing at the place site
    mode: str = "single"  # "single" | "clutter"
    max_clutter_attempts: int = 20
    motion: MotionLimits = field(default_factory=MotionLimits)


# ----------------------------------------------------------------------------- observation

def observe(world: World, policy: Policy, renderer: RGBDRenderer, noise_rng: np.random.Generator | None = None,
            want_rgb: bool | None = None) -> Observation:
    """Render the camera and package what the policy may see."""
    from graspbench.depth_noise import DepthNoise

    spec = world.spec
    cam = spec.camera_name
    mujoco.mj_forward(world.model, world.data)
    rgb_needed = ("rgb" in policy.inputs or world.force_rgb) if want_rgb is None else want_rgb
    rgb, depth = renderer.render(world.data, rgb=rgb_needed)
    if rgb is None:
        rgb = np.zeros(depth.shape + (3,), dtype=np.uint8)
    noise = DepthNoise.from_dict(spec.depth_noise)
    if noise.enabled and noise_rng is not None:
        depth = noise.apply(depth, noise_rng).astype(np.float32)
    lo, hi = spec.workspace_bounds()
    truth = object_truth(world) if policy.needs_ground_truth else None
    return Observation(rgb=rgb, depth=depth, K=spec.camera_spec().intrinsics(),
                       T_world_camera=camera_pose_cv(world.model, world.data, cam),
                       table_height=TABLE_HEIGHT, workspace_min=lo, workspace_max=hi,
                       gripper_max_width=spec.gripper.stroke_m, ground_truth=truth)


def object_truth(world: World, active_only: bool = True) -> tuple[ObjectTruth, ...]:
    out = []
    for ob in world.objects:
        if active_only and ob.removed:
            continue
        q = world.data.qpos[ob.qpos_adr: ob.qpos_adr + 7]
        out.append(ObjectTruth(ob.model.name, ob.model.category, q[:3].copy(), q[3:].copy(),
                               ob.model.parts, ob.model.mass_kg, ob.model.friction))
    return tuple(out)


# ----------------------------------------------------------------------------- one attempt

def _object_pose(world: World, ob) -> tuple[np.ndarray, np.ndarray]:
    return world.data.xpos[ob.body_id].copy(), world.data.xmat[ob.body_id].reshape(3, 3).copy()


def _candidate_list(candidates, limit: int) -> tuple[list | None, str]:
    """At most ``limit`` candidates from whatever predict returned; (None, why) if unusable."""
    if candidates is None:
        return [], ""
    if isinstance(candidates, (str, bytes)) or (isinstance(candidates, np.ndarray) and candidates.ndim == 0):
        return None, f"predict returned {type(candidates).__name__}, not a list of grasps"
    try:
        return list(itertools.islice(iter(candidates), limit)), ""
    except TypeError:
        return None, f"predict returned {type(candidates).__name__}, not a list of grasps"


def attempt_grasp(world: World, policy: Policy, renderer: RGBDRenderer, params: TrialParams, rec: TrialRecord,
                  noise_rng: np.random.Generator | None = None) -> TrialRecord:
    """Observe, predict and execute one grasp from home back to home; fills ``rec``."""
    from graspbench.grasp_frame import InvalidPrediction, to_world

    ex = Executor(world, params)
    if np.max(np.abs(ex.q_now - world.home_q)) > 1e-3:  # an earlier attempt could not get home
        ex.stage = "return"
        ex.move_joints(world.home_q)
    world.last_lifted = None
    remaining = [ob for ob in world.objects if not ob.removed]
    if len(remaining) == 1:  # the record names the object even when no grasp is executed
        rec.object, rec.category = remaining[0].model.name, remaining[0].model.category
    t0 = time.perf_counter()
    obs = observe(world, policy, renderer, noise_rng)
    t1 = time.perf_counter()
    rec.capture_s = t1 - t0
    try:
        candidates = policy.predict(obs)
        cand_list, why = _candidate_list(candidates, max(1, params.max_candidates) * 3)
    except (Exception, SystemExit) as exc:  # a policy that raises gets a named failure, never stops the run
        rec.predict_s = time.perf_counter() - t1
        rec.perception_s = rec.capture_s + rec.predict_s
        rec.failure, rec.detail = Failure.POLICY_ERROR, f"policy raised {type(exc).__name__}: {exc}"[:300]
        _finish(ex, rec)
        return rec
    t2 = time.perf_counter()
    rec.predict_s = t2 - t1
    chosen = None
    reasons = [why] if why else []
    if cand_list is None:
        failure = "invalid_prediction"
    elif not cand_list:
        failure = "no_grasp"
    else:
        failure = "invalid_prediction"
        tried_valid = 0
        for cand in cand_list:
            try:
                target = to_world(cand, obs, grasp_depth_m=params.grasp_depth_m,
                                  fingertip_below_tcp_m=world.spec.gripper.fingertip_below_tcp_m,
                                  width_margin_m=params.width_margin_m)
            except InvalidPrediction as exc:
                reasons.append(str(exc))
                continue
            tried_valid += 1
            rec.candidates_tried = tried_valid
            plan = _plan_grasp(ex, target)
            if plan is not None:
                chosen = (cand, target, plan)
                break
            failure = "unreachable"
            reasons.append(f"candidate {tried_valid}: no IK solution within the joint limits")
            if tried_valid >= params.max_candidates:
                break
    rec.select_s = time.perf_counter() - t2
    rec.perception_s = rec.capture_s + rec.predict_s + rec.select_s
    if chosen is None:
        rec.failure = failure
        rec.detail = "; ".join(reasons)[:300]
        _finish(ex, rec)
        return rec
    cand, target, plan = chosen
    world.last_observation, world.last_target = obs, target
    rec.confidence = float(target.quality)
    rec.grasp_x, rec.grasp_y, rec.grasp_z = (float(v) for v in target.position)
    rec.grasp_yaw = float(math.atan2(plan["R"][1, 0], plan["R"][0, 0]))
    rec.grasp_width_m = float(target.width_m)
    try:
        _execute(ex, world, target, plan, params, rec)
    except TrialAbort as abort:
        if rec.success:  # decided at the end of the hold; a later abort does not undo it
            rec.detail = f"after the hold: {abort.failure}: {abort.detail}"[:300]
        else:
            rec.failure, rec.detail = abort.failure, abort.detail
        _recover_home(ex, params, abort.failure)
    _finish(ex, rec)
    return rec


def _finish(ex: Executor, rec: TrialRecord) -> None:
    for stage in STAGES:
        setattr(rec, f"{stage}_s", ex.stage_s[stage])
    rec.motion_s = ex.clock
    rec.cycle_s = rec.motion_s + rec.perception_s


def _plan_grasp(ex: Executor, target) -> dict | None:
    """IK for pre-grasp and grasp (top-down yaw chosen nearest to the wrist); None if unreachable."""
    R_t = target.R_world_tcp
    yaw = math.atan2(R_t[1, 0], R_t[0, 0])
    top_down = abs(R_t[2, 2] + 1.0) < 1e-6
    Rs = []
    if top_down:
        _, R_home = ex.ik.frame_pose(ex.world.home_q)
        home_yaw = math.atan2(R_home[1, 0], R_home[0, 0])
        for y in sorted((yaw, yaw + math.pi), key=lambda a: abs(math.remainder(a - home_yaw, 2 * math.pi))):
            Rs.append(top_down_rotation(y))
    else:
        Rs.append(R_t)
    approach = R_t[:, 2]
    for R in Rs:
        pre = target.position - approach * ex.params.pregrasp_height_m
        q_pre = ex.ik.solve(pre, R, ex.world.home_q, max_iters=300)
        if q_pre is None:
            continue
        q_grasp = ex.ik.solve(target.position, R, q_pre, max_iters=200)
        if q_grasp is None:
            continue
        return {"R": R, "pre": pre, "q_pre": q_pre, "q_grasp": q_grasp}
    return None


def _execute(ex: Executor, world: World, target, plan: dict, params: TrialParams, rec: TrialRecord) -> None:
    lim = params.motion
    opening = finger_target_for_width(target.width_m, world.spec.gripper)
    # home -> pre-grasp (open to the commanded width on the way), straight approach
    ex.stage = "approach"
    ex.move_joints(plan["q_pre"], fingers=np.full(2, opening), watch_table=True)
    ex.move_line(target.position, plan["R"], lim.approach_speed_m_s, watch_table=True)
    _stage(ex, "approach")
    ex.stage = "close"
    ex.close_gripper()
    _stage(ex, "close")
    left, right = ex.pad_contacts()
    active = {ob.body_id: ob for ob in world.objects if not ob.removed}
    gripped = [active[b] for b in sorted(left & right) if b in active]
    touched = [active[b] for b in sorted(left | right) if b in active]
    near = (gripped or touched or [_nearest_object(world, target.position)])[0]
    if near is not None:
        rec.object, rec.category = near.model.name, near.model.category
    if not gripped:
        raise TrialAbort("missed", "closed on nothing" if not touched else "only one pad presses an object")
    start_z = {ob.body_id: float(world.data.xpos[ob.body_id][2]) for ob in gripped}
    ex.stage = "lift"
    ex.move_line(np.asarray(target.position) + np.array([0, 0, params.lift_height_m]), plan["R"],
                 lim.lift_speed_m_s, accel=lim.carry_accel_m_s2)
    ex.stage = "hold"
    rel0 = {ob.body_id: _relative_pose(ex, world, ob) for ob in gripped}
    ex.wait(params.hold_s, fingers=ex.finger_now)
    _stage(ex, "lift")
    verdict = _judge_hold(ex, world, gripped, rel0, start_z, params)
    ob = verdict["object"]
    rec.object, rec.category = ob.model.name, ob.model.category
    rec.lift_m, rec.slip_m, rec.turn_deg = verdict["lift"], verdict["slip"], verdict["turn"]
    rec.success = verdict["success"]
    if rec.success:
        world.last_lifted = ob
    else:
        rec.failure, rec.detail = "slipped", verdict["why"]
    # place and return home (part of the cycle either way)
    ex.stage = "place"
    _place(ex, world, plan, params)
    _stage(ex, "place")
    ex.stage = "return"
    ex.move_joints(world.home_q)
    _stage(ex, "home")


def _stage(ex: Executor, name: str) -> None:
    """Call the world's stage hook (used by render-trial for keyframes)."""
    hook = getattr(ex.world, "stage_hook", None)
    if hook is not None:
        hook(name, ex.world)


def _relative_pose(ex: Executor, world: World, ob) -> tuple[np.ndarray, np.ndarray]:
    p_t, R_t = ex.tcp_pose()
    p_o, R_o = _object_pose(world, ob)
    return R_t.T @ (p_o - p_t), R_t.T @ R_o


def _judge_hold(ex: Executor, world: World, gripped, rel0: dict, start_z: dict, params: TrialParams) -> dict:
    """Where success is decided, from the simulated state at the end of the hold.

    For each object both pads pressed after closing: it has risen by at least
    ``lift_height_m - lift_tol_m`` above its height when the jaw closed (so it slid less than
    ``lift_tol_m`` in the grip while lifting), both pads still press it, and relative to the TCP
    it moved less than ``slip_tol_m`` and turned less than ``turn_tol_deg`` during the hold.
    """
    left, right = ex.pad_contacts()
    best = None
    for ob in gripped:
        p_rel, R_rel = _relative_pose(ex, world, ob)
        p0, R0 = rel0[ob.body_id]
        slip = float(np.linalg.norm(p_rel - p0))
        turn = math.degrees(rotation_angle(R0.T @ R_rel))
        lift = float(world.data.xpos[ob.body_id][2] - start_z[ob.body_id])
        both = ob.body_id in left and ob.body_id in right
        ok_lift = lift >= params.lift_height_m - params.lift_tol_m
        ok = both and ok_lift and slip < params.slip_tol_m and turn < params.turn_tol_deg
        why = []
        if not both:
            why.append("lost contact with a pad")
        if not ok_lift:
            why.append(f"lifted only {lift * 100:.1f} cm")
        if slip >= params.slip_tol_m:
            why.append(f"slipped {slip * 100:.1f} cm in the grip")
        if turn >= params.turn_tol_deg:
            why.append(f"turned {turn:.0f} deg in the grip")
        cand = {"success": ok, "object": ob, "lift": lift, "slip": slip, "turn": turn, "why": ", ".join(why)}
        if ok:
            return cand
        if best is None or lift > best["lift"]:
            best = cand
    return best


def _place(ex: Executor, world: World, plan: dict, params: TrialParams) -> None:
    place = world.data.site_xpos[world.model.site("place").id].copy()
    place[2] = TABLE_HEIGHT + params.place_height_m
    q_place = ex.ik.solve(place, plan["R"], ex.q_now, max_iters=300)
    if q_place is None:
        q_place = ex.ik.solve(place, top_down_rotation(0.0), ex.q_now, max_iters=300)
    if q_place is not None:
        ex.move_joints(q_place, cart_speed=params.motion.carry_speed_m_s, accel=params.motion.carry_accel_m_s2)
    ex.open_gripper()


def _recover_home(ex: Executor, params: TrialParams, failure: str) -> None:
    """After an abort: open, back off upwards, go home (the time counts in the cycle)."""
    if failure == "sim_unstable":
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


def _nearest_object(world: World, p: np.ndarray):
    best, dist = None, float("inf")
    for ob in world.objects:
        if ob.removed:
            continue
        d = float(np.linalg.norm(world.data.xpos[ob.body_id][:2] - np.asarray(p)[:2]))
        if d < dist:
            best, dist = ob, d
    return best


# ----------------------------------------------------------------------------- trials

def trial_seeds(seed: int) -> tuple[int, np.random.Generator]:
    """(policy reset seed, depth-noise generator), both derived from the trial seed."""
    ss = np.random.SeedSequence([seed, 0x9E37])
    policy_ss, noise_ss = ss.spawn(2)
    return int(policy_ss.generate_state(1)[0]), np.random.default_rng(noise_ss)


def run_trial(spec: SceneSpec, suite: str, seed: int, policy: Policy, policy_name: str, trial_id: str,
              params: TrialParams | None = None, stage_hook=None) -> list[TrialRecord]:
    """Run one trial (single pick, or a clutter-removal round) and return its records."""
    params = params or TrialParams()
    wall0 = time.perf_counter()
    base = dict(trial_id=trial_id, policy=policy_name, suite=suite, arm=spec.arm, seed=seed, mode=params.mode)
    try:
        world = build_world(spec, seed)
    except Exception as exc:  # a scene that cannot be built is the harness's error, recorded
        return [TrialRecord(**base, failure="error", detail=f"scene: {type(exc).__name__}: {exc}"[:300])]
    world.stage_hook = stage_hook
    world.force_rgb = stage_hook is not None
    policy_seed, noise_rng = trial_seeds(seed)
    n_obj = len(world.objects)
    try:
        policy.reset(policy_seed)
    except (Exception, SystemExit) as exc:
        return [TrialRecord(**base, failure=Failure.POLICY_ERROR, detail=f"policy reset raised {exc}"[:300], n_objects=n_obj)]
    records: list[TrialRecord] = []
    renderer = None
    try:
        renderer = RGBDRenderer(world.model, spec.camera_spec(), spec.camera_name)
        if params.mode == "single":
            records.append(_safe_attempt(world, policy, renderer, params, TrialRecord(**base, n_objects=n_obj), noise_rng))
        else:
            fails_in_row = 0
            for k in range(params.max_clutter_attempts):
                if all(ob.removed for ob in world.objects):
                    break
                rec = _safe_attempt(world, policy, renderer, params, TrialRecord(**base, attempt=k, n_objects=n_obj), noise_rng)
                records.append(rec)
                if rec.failure in ("no_grasp", "error", "sim_unstable") or diverged(world.data):
                    break  # (a blow-up after a successful hold ends the round too)
                if rec.success and world.last_lifted is not None:
                    fails_in_row = 0
                    _remove_lifted(world, world.last_lifted)
                else:
                    fails_in_row += 1
                    if fails_in_row >= 2:
                        break
                _settle_between_attempts(world)
    except Exception as exc:  # the harness itself failed (renderer, ...): recorded, never dropped
        records.append(TrialRecord(**base, attempt=len(records), n_objects=n_obj, failure="error",
                                   detail=f"{type(exc).__name__}: {exc}"[:300]))
    finally:
        if renderer is not None:
            renderer.close()
    wall = time.perf_counter() - wall0
    for r in records:
        r.wall_s = wall / len(records)
        r.round_attempts = len(records)
    return records


def _safe_attempt(world, policy, renderer, params, rec, noise_rng) -> TrialRecord:
    try:
        return attempt_grasp(world, policy, renderer, params, rec, noise_rng)
    except TrialAbort as abort:
        rec.failure, rec.detail = abort.failure, abort.detail
    except Exception as exc:  # the harness itself failed: recorded, never silently dropped
        rec.failure, rec.detail = "error", f"{type(exc).__name__}: {exc}"[:300]
    rec.success = False
    return rec


def _remove_lifted(world: World, ob) -> None:
    """Clutter removal: a successfully grasped and placed object leaves the scene (as in VGN).

    It is moved, after the trial decided success, to a parking spot below the floor and its
    collisions are switched off; it never helps or hinders a later grasp.
    """
    m, d = world.model, world.data
    i = world.objects.index(ob)
    ob.removed = True
    d.qpos[ob.qpos_adr: ob.qpos_adr + 3] = [5.0 + i, 5.0, -5.0]
    dof = m.jnt_dofadr[m.body_jntadr[ob.body_id]]
    d.qvel[dof: dof + 6] = 0
    for g in ob.geom_ids:
        m.geom_contype[g] = 0
        m.geom_conaffinity[g] = 0
        m.geom_rgba[g, 3] = 0.0
    m.body_gravcomp[ob.body_id] = 1.0  # parked objects float where they are put
    mujoco.mj_forward(m, d)


def _settle_between_attempts(world: World, max_s: float = 1.0) -> None:
    """Let the remaining objects come to rest (arm holding its pose) before the next capture."""
    m, d = world.model, world.data
    chunk = int(round(0.1 / m.opt.timestep))
    for _ in range(int(round(max_s / 0.1))):
        mujoco.mj_step(m, d, nstep=chunk)
        if diverged(d):
            return  # the next attempt's executor reports it as sim_unstable
        lin, ang = object_speeds(world)
        if lin < 0.005 and ang < 0.05:
            break
