"""Trials end to end on hand-made scenes: honest success, negative controls, bad policy output."""

import math

import mujoco
import numpy as np
import pytest

from graspbench.camera import RGBDRenderer
from graspbench.policies.api import ImageGrasp, Policy, PoseGrasp
from graspbench.policies.oracle import OraclePolicy
from graspbench.record import FAILURE_REASONS, TrialRecord
from graspbench.scene import SceneSpec
from graspbench.trial import TrialParams, attempt_grasp
from tests.helpers import box_object, single_box_world


def _attempt(world, policy, params=None):
    params = params or TrialParams()
    cam = "wrist" if world.spec.camera_mount == "wrist" else "fixed"
    r = RGBDRenderer(world.model, world.spec.camera_spec(), cam)
    try:
        rec = TrialRecord(trial_id="t", policy=policy.name, suite="test", arm=world.spec.arm, seed=0)
        return attempt_grasp(world, policy, r, params, rec)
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
    assert not rec.success
    assert rec.failure in ("missed", "collision", "slipped")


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
    (Raises(), "error"),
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
