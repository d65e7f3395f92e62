"""One grasp trial: observe, predict, convert, execute with mink IK, decide success from the state.

A trial is a pure function of (scene spec, trial seed, policy): the scene is rebuilt from the
seed, the policy is reset with a seed derived from it, and the motion is simulated with fixed
steps, so ``motion_s`` and the outcome are deterministic. ``perception_s`` is measured on the
host (capture + predict + select) and is the only part that varies between runs.

One attempt (``attempt_grasp``): ``capture.observe`` -> ``policy.predict`` ->
``targets.to_world`` and ``grasp.plan_grasp`` per candidate -> ``grasp.execute_grasp``,
where success is decided (``success.judge_hold``) from the simulated contact state. Nothing but
contact forces holds an object. A round (``run_trial``) is one attempt in single mode, or
attempts until the table is clear in clutter mode (a held object leaves the scene between
attempts, ``_remove_lifted``).
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable

import mujoco
import numpy as np

from graspbench.errors import describe
from graspbench.observation import Observation
from graspbench.params import TrialParams
from graspbench.policies.api import Policy
from graspbench.record import Failure, TrialRecord
from graspbench.trial.capture import object_truth, observe
from graspbench.trial.executor import STAGES, Executor, StepCallback, TrialAbort
from graspbench.trial.grasp import GraspOutcome, StageCallback, execute_grasp, plan_grasp
from graspbench.trial.targets import GraspTarget
from graspbench.world.camera import RGBDRenderer
from graspbench.world.settle import SETTLE_CHUNK_S, at_rest, diverged
from graspbench.world.state import PlacedObject, World
from graspbench.world.scene import build_world
from graspbench.world.spec import SceneSpec

__all__ = ["TrialParams", "attempt_grasp", "first_observation", "object_truth", "observe", "run_trial", "trial_seeds"]

# called with the observation and the target about to be executed, once per executed attempt
GraspCallback = Callable[[Observation, GraspTarget], None]


# ----------------------------------------------------------------------------- one attempt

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
                  noise_rng: np.random.Generator | None = None, *, on_stage: StageCallback | None = None,
                  on_grasp: GraspCallback | None = None, on_step: StepCallback | None = None,
                  always_rgb: bool = False) -> tuple[TrialRecord, GraspOutcome | None]:
    """Observe, predict and execute one grasp from home back to home.

    Fills ``rec`` and returns it with the execution's outcome (None when no candidate was
    executed). ``on_grasp(observation, target)`` is called before the chosen target is
    executed, ``on_stage`` after each stage of the execution (``grasp.execute_grasp``),
    ``on_step(world)`` after every physics step of the attempt (``Executor``); ``always_rgb``
    renders the colour image even for a depth-only policy (for pictures).
    """
    from graspbench.trial.targets import InvalidPrediction, to_world

    ex = Executor(world, params, on_step=on_step)
    ex.go_home()  # an earlier attempt could not get home
    remaining = [ob for ob in world.objects if not ob.removed]
    if len(remaining) == 1:  # the record names the object even when no grasp is executed
        rec.object, rec.category = remaining[0].model.name, remaining[0].model.category
    t0 = time.perf_counter()
    obs = observe(world, renderer, noise_rng, want_rgb=always_rgb or "rgb" in policy.inputs,
                  with_truth=policy.needs_ground_truth)
    t1 = time.perf_counter()
    rec.capture_s = t1 - t0
    try:
        candidates = policy.predict(obs)
        cand_list, why = _candidate_list(candidates, max(1, params.max_candidates) * 3)
    except BaseException as exc:  # a policy that raises anything gets a named failure, never stops the run
        if not policy_fault(exc):
            raise
        rec.predict_s = time.perf_counter() - t1
        rec.perception_s = rec.capture_s + rec.predict_s
        rec.failure, rec.detail = Failure.POLICY_ERROR, f"policy raised {describe(exc)}"[:300]
        _finish(ex, rec)
        return rec, None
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
            plan = plan_grasp(world, target, params, ik=ex.ik)
            if plan is not None:
                chosen = (target, plan)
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
        return rec, None
    target, plan = chosen
    rec.confidence = float(target.quality)
    rec.grasp_x, rec.grasp_y, rec.grasp_z = (float(v) for v in target.position)
    rec.grasp_yaw = plan.yaw
    rec.grasp_width_m = float(target.width_m)
    if on_grasp is not None:
        on_grasp(obs, target)
    outcome = execute_grasp(world, target, params, plan=plan, on_stage=on_stage, executor=ex)
    if outcome.object is not None:
        rec.object, rec.category = outcome.object.model.name, outcome.object.model.category
    rec.lift_m, rec.slip_m, rec.turn_deg = outcome.lift_m, outcome.slip_m, outcome.turn_deg
    rec.hold_pads = outcome.hold_pads
    rec.success = outcome.success
    rec.failure = outcome.failure.value if outcome.failure is not None else ""
    rec.detail = outcome.detail
    _finish(ex, rec)
    return rec, outcome


def _finish(ex: Executor, rec: TrialRecord) -> None:
    for stage in STAGES:
        setattr(rec, f"{stage}_s", ex.stage_s[stage])
    rec.motion_s = ex.clock
    rec.cycle_s = rec.motion_s + rec.perception_s


# ----------------------------------------------------------------------------- trials

def trial_seeds(seed: int) -> tuple[int, np.random.Generator]:
    """(policy reset seed, depth-noise generator), both derived from the trial seed."""
    ss = np.random.SeedSequence([seed, 0x9E37])
    policy_ss, noise_ss = ss.spawn(2)
    return int(policy_ss.generate_state(1)[0]), np.random.default_rng(noise_ss)


def first_observation(spec: SceneSpec, seed: int, world: World | None = None,
                      with_truth: bool = False) -> tuple[World, Observation]:
    """(world, observation) of trial ``seed``'s first capture: the settled scene (built here unless
    ``world``, freshly built from ``seed``, is given) and its RGB-D render with the trial's own
    depth noise (``trial_seeds``), the true object geometry attached when ``with_truth``."""
    world = world if world is not None else build_world(spec, seed)
    renderer = RGBDRenderer(world.model, spec.camera_spec(), spec.camera_name)
    try:
        obs = observe(world, renderer, trial_seeds(seed)[1], want_rgb=True, with_truth=with_truth)
    finally:
        renderer.close()
    return world, obs


def run_trial(spec: SceneSpec, suite: str, seed: int, policy: Policy, policy_name: str, trial_id: str,
              params: TrialParams | None = None, *, on_stage: StageCallback | None = None,
              on_grasp: GraspCallback | None = None, on_step: StepCallback | None = None,
              always_rgb: bool = False) -> list[TrialRecord]:
    """Run one trial (single pick, or a clutter-removal round) and return its records.

    ``on_stage``, ``on_grasp``, ``on_step`` and ``always_rgb`` are passed to every attempt
    (``attempt_grasp``), e.g. for keyframes or a video; none of them changes the physics or the
    records.
    """
    params = params or TrialParams()
    wall0 = time.perf_counter()
    base = dict(trial_id=trial_id, policy=policy_name, suite=suite, arm=spec.arm, seed=seed, mode=params.mode)
    try:
        world = build_world(spec, seed)
    except Exception as exc:  # a scene that cannot be built is the harness's error, recorded
        return [TrialRecord(**base, failure=Failure.ERROR, detail=f"scene: {describe(exc)}"[:300])]
    policy_seed, noise_rng = trial_seeds(seed)
    n_obj = len(world.objects)
    try:
        policy.reset(policy_seed)
    except BaseException as exc:
        if not policy_fault(exc):
            raise
        return [TrialRecord(**base, failure=Failure.POLICY_ERROR, detail=f"policy reset raised {describe(exc)}"[:300],
                            n_objects=n_obj)]
    records: list[TrialRecord] = []
    renderer = None
    try:
        renderer = RGBDRenderer(world.model, spec.camera_spec(), spec.camera_name)
        hooks = dict(on_stage=on_stage, on_grasp=on_grasp, on_step=on_step, always_rgb=always_rgb)
        if params.mode == "single":
            rec, _ = _safe_attempt(world, policy, renderer, params, TrialRecord(**base, n_objects=n_obj), noise_rng, hooks)
            records.append(rec)
        else:
            fails_in_row = 0
            for k in range(params.max_clutter_attempts):
                if all(ob.removed for ob in world.objects):
                    break
                rec, outcome = _safe_attempt(world, policy, renderer, params,
                                             TrialRecord(**base, attempt=k, n_objects=n_obj), noise_rng, hooks)
                records.append(rec)
                if rec.failure in (Failure.NO_GRASP, Failure.POLICY_ERROR, Failure.ERROR, Failure.SIM_UNSTABLE) or diverged(world.data):
                    break  # (a blow-up after a successful hold ends the round too)
                if rec.success and outcome is not None and outcome.lifted is not None:
                    fails_in_row = 0
                    _remove_lifted(world, outcome.lifted)
                else:
                    fails_in_row += 1
                    if fails_in_row >= 2:
                        break
                _settle_between_attempts(world)
    except Exception as exc:  # the harness itself failed (renderer, ...): recorded, never dropped
        records.append(TrialRecord(**base, attempt=len(records), n_objects=n_obj, failure=Failure.ERROR,
                                   detail=describe(exc)))
    finally:
        if renderer is not None:
            renderer.close()
    wall = time.perf_counter() - wall0
    for r in records:
        r.wall_s = wall / len(records)
        r.round_attempts = len(records)
    return records


_TRIAL_WORKER = False  # set in the backends' worker processes (mark_trial_worker)


def mark_trial_worker() -> None:
    """Mark this process as a backend's trial worker (local or Ray): no user's Ctrl-C or stop
    reaches policy code here as a KeyboardInterrupt, so one raised there is the policy's own."""
    global _TRIAL_WORKER
    _TRIAL_WORKER = True


def policy_fault(exc: BaseException) -> bool:
    """Whether ``exc``, raised from a policy's ``reset`` or ``predict``, is that policy's failure:
    anything it raises (SystemExit, a BaseException of its own, a KeyboardInterrupt in a trial
    worker), but not the harness standing in for it (:class:`TrialAbort`) nor, in any other
    process, a KeyboardInterrupt (a user's Ctrl-C, or a stop the command line turns into one)."""
    if isinstance(exc, TrialAbort):
        return False
    if isinstance(exc, KeyboardInterrupt):
        return _TRIAL_WORKER
    return True


def _safe_attempt(world, policy, renderer, params, rec, noise_rng, hooks) -> tuple[TrialRecord, GraspOutcome | None]:
    try:
        return attempt_grasp(world, policy, renderer, params, rec, noise_rng, **hooks)
    except TrialAbort as abort:
        rec.failure, rec.detail = abort.failure.value, abort.detail
    except Exception as exc:  # the harness itself failed: recorded, never silently dropped
        rec.failure, rec.detail = Failure.ERROR, describe(exc)
    rec.success = False
    return rec, None


def _remove_lifted(world: World, ob: PlacedObject) -> None:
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
    chunk = int(round(SETTLE_CHUNK_S / m.opt.timestep))
    for _ in range(int(round(max_s / SETTLE_CHUNK_S))):
        mujoco.mj_step(m, d, nstep=chunk)
        if diverged(d):
            return  # the next attempt's executor reports it as sim_unstable
        if at_rest(world):
            break
