"""Trials end to end on hand-made scenes: honest success, negative controls, bad policy output."""

import math

import mujoco
import numpy as np
import pytest

from graspbench.params import TrialParams
from graspbench.policies.api import ImageGrasp, Policy, PoseGrasp
from graspbench.policies.oracle import OraclePolicy
from graspbench.record import FAILURE_REASONS, TrialRecord
from graspbench.trial.run import attempt_grasp
from graspbench.world.camera import RGBDRenderer
from graspbench.world.spec import SceneSpec
from tests.helpers import box_object, single_box_world


def _attempt(world, policy, params=None):
    params = params or TrialParams()
    cam = world.spec.camera_name
    r = RGBDRenderer(world.model, world.spec.camera_spec(), cam)
    try:
        rec = TrialRecord(trial_id="t", policy=policy.name, suite="test", arm=world.spec.arm, seed=0)
        return attempt_grasp(world, policy, r, params, rec)[0]
    finally:
        r.close()


class FixedPose(Policy):
    """A top-down grasp at a given world point, yaw and opening (a controlled experiment)."""

    name = "fixed-pose"

    def __init__(self, xyz, yaw, width_m):
        self.xyz, self.yaw, self.width_m = np.asarray(xyz, float), yaw, width_m

    def predict(self, observation):
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        T = np.eye(4)
        T[:3, :3] = np.column_stack([[c, s, 0], [s, -c, 0], [0, 0, -1]])
        T[:3, 3] = self.xyz
        return [PoseGrasp(T, width_m=self.width_m, quality=0.9)]


def _box_grasp(world, yaw_offset=0.0, dx=0.0, dy=0.0, depth=0.025):
    ob = world.objects[0]
    p = world.data.xpos[ob.body_id].copy()
    R = world.data.xmat[ob.body_id].reshape(3, 3)
    short_axis_yaw = math.atan2(R[1, 0], R[0, 0])  # box x (its narrow side here) in the world
    top = p[2] + ob.model.size_m[2] / 2
    return FixedPose([p[0] + dx, p[1] + dy, top - depth], short_axis_yaw + yaw_offset, ob.model.size_m[0])


def test_no_weld_attach_or_mocap_in_any_scene():
    world = single_box_world()
    m = world.model
    assert m.neq == 0  # no equality constraints at all (no weld, no connect)
    assert m.nmocap == 0
    obj = world.objects[0]
    assert m.body_weldid[obj.body_id] == obj.body_id  # the object is a free body
    assert m.jnt_type[m.body_jntadr[obj.body_id]] == mujoco.mjtJoint.mjJNT_FREE


def test_perfect_grasp_lifts_and_holds_by_contact():
    world = single_box_world(obj=box_object(size=(0.05, 0.10, 0.06), mass_kg=0.4))
    rec = _attempt(world, _box_grasp(world))
    assert rec.success, rec.detail
    assert rec.failure == ""
    assert rec.lift_m > 0.09 and rec.slip_m < 0.01 and rec.turn_deg < 15
    # the cycle is a realistic number of seconds, home -> home, and adds up from its stages
    assert 4.0 < rec.motion_s < 12.0
    stages = rec.approach_s + rec.close_s + rec.lift_s + rec.hold_s + rec.place_s + rec.return_s
    assert rec.motion_s == pytest.approx(stages)
    assert rec.hold_s >= 2.0 and rec.cycle_s == pytest.approx(rec.motion_s + rec.perception_s)
    # after the place the object lies at the place location, released: nothing holds it any more
    ob = world.objects[0]
    place = world.data.site_xpos[world.model.site("place").id]
    assert np.linalg.norm(world.data.xpos[ob.body_id][:2] - place[:2]) < 0.08
    assert world.data.xpos[ob.body_id][2] < 0.1


def test_grasp_turned_90_degrees_on_a_long_object_fails():
    world = single_box_world(obj=box_object(size=(0.04, 0.15, 0.05)))
    g = _box_grasp(world, yaw_offset=math.pi / 2)
    g.width_m = 0.15  # "as wide as it is": the jaw cannot open that far
    rec = _attempt(world, g)
    # the fingers come down on the box's top instead of either side of it: no pinch
    assert not rec.success and rec.failure == "missed", rec.detail


def test_grasp_5cm_beside_the_object_misses():
    world = single_box_world(obj=box_object(size=(0.05, 0.05, 0.06)), yaw=0.0)
    rec = _attempt(world, _box_grasp(world, dy=0.05 + 0.025 + 0.011 + 0.01))
    assert not rec.success and rec.failure == "missed"


def test_heavy_slippery_object_slips():
    heavy = box_object(size=(0.06, 0.06, 0.08), mass_kg=3.0, friction=0.1)
    world = single_box_world(obj=heavy)
    rec = _attempt(world, _box_grasp(world))
    assert not rec.success and rec.failure == "slipped", rec.detail
    # the same box at 0.3 kg and ordinary friction is held: the failure is physics, not geometry
    world = single_box_world(obj=box_object(size=(0.06, 0.06, 0.08), mass_kg=0.3, friction=0.8))
    assert _attempt(world, _box_grasp(world)).success


def test_oracle_on_a_box_succeeds():
    world = single_box_world(obj=box_object(size=(0.045, 0.12, 0.07)))
    rec = _attempt(world, OraclePolicy())
    assert rec.success, rec.detail


class Raises(Policy):
    name = "raises"

    def predict(self, observation):
        raise RuntimeError("network exploded")


class Returns(Policy):
    name = "returns"

    def __init__(self, value):
        self.value = value

    def predict(self, observation):
        return self.value


@pytest.mark.parametrize("policy,failure", [
    (Raises(), "policy_error"),
    (Returns([]), "no_grasp"),
    (Returns(None), "no_grasp"),
    (Returns([ImageGrasp(u=float("nan"), v=10, angle=0, width_px=20)]), "invalid_prediction"),
    (Returns([ImageGrasp(u=5000, v=10, angle=0, width_px=20)]), "invalid_prediction"),
    (Returns([ImageGrasp(u=150, v=150, angle=0, width_px=-3)]), "invalid_prediction"),
    (Returns(["not a grasp"]), "invalid_prediction"),
    (Returns(42), "invalid_prediction"),
])
def test_bad_policy_output_gets_a_named_failure(policy, failure):
    world = single_box_world()
    rec = _attempt(world, policy)
    assert not rec.success and rec.failure == failure
    assert rec.failure in FAILURE_REASONS


def test_unreachable_grasp_is_named():
    world = single_box_world()
    rec = _attempt(world, FixedPose([1.6, 0.0, 0.05], 0.0, 0.05))
    assert rec.failure == "unreachable"


def test_collision_with_table_is_named():
    world = single_box_world()
    # a TCP target 2 cm under the table top drives the fingertips into it
    lo, hi = world.spec.workspace_bounds()
    rec = _attempt(world, FixedPose([lo[0] + 0.03, lo[1] + 0.03, -0.02], 0.0, 0.05))
    assert rec.failure == "collision", rec.detail


def test_rm65_perfect_grasp_succeeds():
    spec = SceneSpec(arm="rm65", camera="azure-kinect", camera_mount="fixed")
    world = single_box_world(spec, box_object(size=(0.05, 0.09, 0.06)))
    rec = _attempt(world, _box_grasp(world))
    assert rec.success, rec.detail


def test_divergence_is_sim_unstable_not_a_miss():
    from graspbench.trial.executor import Executor, TrialAbort

    world = single_box_world()
    ex = Executor(world, TrialParams())
    ob = world.objects[0]
    dof = world.model.jnt_dofadr[world.model.body_jntadr[ob.body_id]]
    world.data.qvel[dof: dof + 3] = [1e9, 0, 0]  # MuJoCo resets such a state silently
    with pytest.raises(TrialAbort) as info:
        ex.wait(0.1)
    assert info.value.failure == "sim_unstable"


@pytest.mark.parametrize("qvel,aborts", [((150.0, 150.0), False), ((-200.0,), False), ((200.5,), True),
                                         ((200.01,), True), ((-201.0, 0.0), True), ((float("nan"),), True)])
def test_stability_check_bounds_every_speed(qvel, aborts):
    """Speeds up to 200 pass however many there are; one beyond it, or a NaN, aborts."""
    from graspbench.trial.executor import Executor, TrialAbort

    world = single_box_world()
    ex = Executor(world, TrialParams())
    world.data.qvel[: len(qvel)] = qvel
    if aborts:
        with pytest.raises(TrialAbort) as info:
            ex._check_stable()
        assert info.value.failure == "sim_unstable"
    else:
        ex._check_stable()
    world.data.qvel[:] = 0
    world.data.qpos[0] = float("inf")
    with pytest.raises(TrialAbort):
        ex._check_stable()


def test_a_reset_during_the_close_is_sim_unstable():
    """MuJoCo resets a state past its limits and zeroes the speeds, which the stall test would
    take for fingers at rest: the close must stop on the warning instead."""
    from graspbench.trial.executor import Executor, TrialAbort

    world = single_box_world()
    ex = Executor(world, TrialParams())
    ob = world.objects[0]
    world.data.qvel[world.model.jnt_dofadr[world.model.body_jntadr[ob.body_id]]] = 1e12
    with pytest.raises(TrialAbort, match="MuJoCo warning") as info:
        ex.close_gripper()
    assert info.value.failure == "sim_unstable" and ex.stage_s[ex.stage] == pytest.approx(ex.dt)


def test_motion_time_counts_every_simulated_step_even_on_abort():
    world = single_box_world()
    lo, _ = world.spec.workspace_bounds()
    t0 = world.data.time
    rec = _attempt(world, FixedPose([lo[0] + 0.03, lo[1] + 0.03, -0.02], 0.0, 0.05))
    assert rec.failure == "collision"
    assert rec.motion_s == pytest.approx(world.data.time - t0, abs=1e-6)
    assert rec.motion_s == pytest.approx(rec.approach_s + rec.return_s, abs=1e-6) and rec.return_s > 0
    # the arm got back home after the abort
    assert np.allclose(world.data.qpos[world.arm_qpos_adr], world.home_q, atol=2e-3)


def test_a_bad_candidate_then_a_good_one():
    world = single_box_world(obj=box_object(size=(0.05, 0.10, 0.06)))
    good = _box_grasp(world).predict(None)[0]
    rec = _attempt(world, Returns([ImageGrasp(u=float("nan"), v=1, angle=0, width_px=5), good]))
    assert rec.success and rec.candidates_tried == 1


def test_max_candidates_caps_unreachable_tries():
    world = single_box_world()
    far = FixedPose([1.6, 0.0, 0.05], 0.0, 0.05).predict(None)[0]
    rec = _attempt(world, Returns([far] * 6), TrialParams(max_candidates=2))
    assert rec.failure == "unreachable" and rec.candidates_tried == 2


def _endless():
    while True:
        yield ImageGrasp(u=float("nan"), v=0, angle=0, width_px=1)


@pytest.mark.parametrize("value,failure", [
    (_endless(), "invalid_prediction"),  # an endless generator is cut off, not looped on
    ((g for g in []), "no_grasp"),
    (np.array(3.0), "invalid_prediction"),
    ("grasp", "invalid_prediction"),
])
def test_odd_return_values(value, failure):
    rec = _attempt(single_box_world(), Returns(value))
    assert rec.failure == failure


def test_frictionless_object_cannot_be_held():
    world = single_box_world(obj=box_object(size=(0.05, 0.05, 0.06), mass_kg=0.2, friction=0.0))
    rec = _attempt(world, _box_grasp(world))
    assert not rec.success and rec.failure in ("slipped", "missed")


def test_policy_reset_raising_and_unbuildable_scene_are_recorded():
    from graspbench.trial.run import run_trial

    class BadReset(Returns):
        name = "bad-reset"

        def reset(self, seed):
            raise SystemExit("no")

    spec = SceneSpec()
    recs = run_trial(spec, "test", 0, BadReset([]), "bad-reset", "t0")
    assert [r.failure for r in recs] == ["policy_error"] and "reset" in recs[0].detail
    impossible = SceneSpec(n_objects=(30, 30), min_spacing_m=0.2, max_layout_tries=1)
    recs = run_trial(impossible, "test", 0, Returns([]), "returns", "t1")
    assert [r.failure for r in recs] == ["error"] and "scene" in recs[0].detail


def test_clutter_removal_removes_the_lifted_copy_not_its_twin():
    from graspbench.transforms import mat_to_quat
    from graspbench.trial.run import _remove_lifted
    from graspbench.world.scene import world_from_placements

    box = box_object()
    spec = SceneSpec()
    cx, cy = spec.arm_spec().workspace_center
    q = mat_to_quat(np.eye(3))
    world = world_from_placements(spec, [(box, np.array([cx, cy - 0.06, 0.031]), q),
                                         (box, np.array([cx, cy + 0.06, 0.031]), q)])
    before = world.data.xpos[world.objects[0].body_id].copy()
    _remove_lifted(world, world.objects[1])
    assert world.objects[1].removed and not world.objects[0].removed
    assert np.allclose(world.data.xpos[world.objects[0].body_id], before)
    assert world.data.xpos[world.objects[1].body_id][2] < -1.0


def test_divergence_during_a_watched_approach_is_not_a_collision():
    """A diverged state that MuJoCo resets throws the UR5 to q = 0, into the table: that is
    sim_unstable, not the policy's collision."""
    from graspbench.trial.executor import Executor, TrialAbort

    world = single_box_world()
    ex = Executor(world, TrialParams())
    ob = world.objects[0]
    dof = world.model.jnt_dofadr[world.model.body_jntadr[ob.body_id]]
    world.data.qvel[dof: dof + 3] = [1e12, 0, 0]
    q = np.repeat(world.home_q[None], 300, axis=0)
    with pytest.raises(TrialAbort) as info:
        ex.run(q, watch_table=True)
    assert info.value.failure == "sim_unstable"


class RaisesBase(Policy):
    name = "raises-base"

    def __init__(self, exc):
        self.exc = exc

    def predict(self, observation):
        raise self.exc


class OwnBaseException(BaseException):
    pass


@pytest.mark.parametrize("exc", [KeyboardInterrupt(), SystemExit(3), OwnBaseException("mine")])
def test_anything_a_policy_raises_is_its_failure_where_ctrl_c_cannot_reach(exc, monkeypatch):
    """In a trial worker (local or Ray) a KeyboardInterrupt from predict is the policy's own, like
    SystemExit or a BaseException of its own: a policy_error, counted."""
    import graspbench.trial.run as run_module

    monkeypatch.setattr(run_module, "_TRIAL_WORKER", True)  # as mark_trial_worker sets it in a worker
    rec = _attempt(single_box_world(), RaisesBase(exc))
    assert rec.failure == "policy_error" and type(exc).__name__ in rec.detail


def test_a_users_ctrl_c_still_stops_an_in_process_trial():
    import graspbench.trial.run as run_module

    assert not run_module._TRIAL_WORKER  # pytest's own process: a KeyboardInterrupt is a stop
    with pytest.raises(KeyboardInterrupt):
        _attempt(single_box_world(), RaisesBase(KeyboardInterrupt()))


def test_a_keyboardinterrupt_in_a_workers_policy_is_a_policy_error_not_a_harness_error(tmp_path):
    from graspbench.running.runner import run
    from graspbench.running.store import load

    src = tmp_path / "kbd.py"
    src.write_text("from graspbench.policies.random_policy import RandomPolicy\n"
                   "class Kbd(RandomPolicy):\n"
                   "    name = 'kbd'\n"
                   "    def predict(self, observation):\n"
                   "        raise KeyboardInterrupt\n")
    df = load(run("ur5-wrist-single", [f"{src}:Kbd"], 2, seed=0, workers=1, out=tmp_path / "run", progress=False,
                  isolation="none"))  # in the worker itself (isolated, its host says what it raised)
    assert list(df["failure"]) == ["policy_error", "policy_error"]
    assert df["detail"].str.contains("KeyboardInterrupt").all()
