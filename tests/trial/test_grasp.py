"""The execution seam: a ground-truth target executed without any policy, a typed outcome."""

import dataclasses
import math

import numpy as np
import pytest

from graspbench.params import TrialParams
from graspbench.record import Failure
from graspbench.trial.executor import STAGES, Executor
from graspbench.trial.grasp import GraspOutcome, GraspPlan, execute_grasp, plan_grasp
from graspbench.trial.targets import GraspTarget
from graspbench.world.motion import top_down_rotation
from graspbench.world.state import World
from tests.helpers import box_object, single_box_world


def truth_target(world: World, width_m: float | None = None, dx: float = 0.0, depth_m: float = 0.025) -> GraspTarget:
    """A top-down target across the box's narrow side, from its true pose (what a dataset
    generator would compute without a policy)."""
    ob = world.objects[0]
    p = world.data.xpos[ob.body_id].copy()
    R = world.data.xmat[ob.body_id].reshape(3, 3)
    top = p[2] + ob.model.size_m[2] / 2
    yaw = math.atan2(R[1, 0], R[0, 0])
    width = ob.model.size_m[0] + 0.02 if width_m is None else width_m
    return GraspTarget(position=np.array([p[0] + dx, p[1], top - depth_m]), R_world_tcp=top_down_rotation(yaw),
                       width_m=width, quality=1.0, surface_z=top)


def test_execute_a_ground_truth_target_without_a_policy():
    world = single_box_world(obj=box_object(size=(0.05, 0.10, 0.06), mass_kg=0.4))
    stages = []
    out = execute_grasp(world, truth_target(world), TrialParams(),
                        on_stage=lambda stage, w: stages.append((stage, w is world)))
    assert isinstance(out, GraspOutcome) and isinstance(out.plan, GraspPlan)
    assert out.success and out.failure is None and out.detail == ""
    assert out.lifted is world.objects[0] and out.object is world.objects[0]
    assert out.lift_m > 0.11 and out.slip_m < 0.01 and out.turn_deg < 15
    assert stages == [(s, True) for s in ("approach", "close", "lift", "place", "home")]
    assert set(out.stage_s) == set(STAGES) and out.stage_s["hold"] >= 2.0
    assert out.motion_s == pytest.approx(sum(out.stage_s.values()))
    # the arm is home again and the world holds nothing of the attempt
    assert np.allclose(world.data.qpos[world.arm_qpos_adr], world.home_q, atol=2e-3)


def test_world_holds_no_per_attempt_state():
    fields = {f.name for f in dataclasses.fields(World)}
    for name in ("last_observation", "last_target", "stage_hook", "force_rgb", "last_lifted"):
        assert name not in fields
    world = single_box_world()
    before = set(vars(world))
    execute_grasp(world, truth_target(world), TrialParams())
    assert set(vars(world)) == before


def test_a_miss_names_the_object_nearest_the_target():
    world = single_box_world(obj=box_object(size=(0.05, 0.05, 0.06)), yaw=0.0)
    out = execute_grasp(world, truth_target(world, dx=0.1), TrialParams())
    assert not out.success and out.failure is Failure.MISSED and out.lifted is None
    assert out.object is world.objects[0]
    assert math.isnan(out.lift_m) and math.isnan(out.slip_m) and math.isnan(out.turn_deg)


def test_an_unreachable_target_executes_no_motion():
    world = single_box_world()
    far = GraspTarget(position=np.array([1.6, 0.0, 0.05]), R_world_tcp=top_down_rotation(0.0), width_m=0.05,
                      quality=1.0, surface_z=0.05)
    assert plan_grasp(world, far) is None
    t0 = world.data.time
    out = execute_grasp(world, far)
    assert out.failure is Failure.UNREACHABLE and out.plan is None and out.motion_s == 0.0
    assert world.data.time == t0


def test_plan_takes_the_yaw_nearest_the_wrist():
    world = single_box_world()
    target = truth_target(world)
    flipped = dataclasses.replace(target, R_world_tcp=top_down_rotation(target.yaw + math.pi))
    a, b = plan_grasp(world, target), plan_grasp(world, flipped)
    assert a is not None and b is not None
    assert np.allclose(a.q_grasp, b.q_grasp) and a.yaw == pytest.approx(b.yaw)  # the jaw is symmetric


def test_an_executor_passed_in_keeps_its_clock():
    """The trial drives home and captures before executing: that time counts in the outcome."""
    world = single_box_world(obj=box_object(size=(0.05, 0.10, 0.06)))
    ex = Executor(world, TrialParams())
    ex.stage = "return"
    ex.wait(0.5)
    out = execute_grasp(world, truth_target(world), TrialParams(), executor=ex)
    assert out.success
    assert out.motion_s == pytest.approx(ex.clock) and out.stage_s["return"] > 0.5
