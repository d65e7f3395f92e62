"""The labeller's free-floating hand: the gantry's closed-form kinematics against the compiled
model, the free-hand world as a copy of the settled scene without the arm, grasps decided by
contact forces alone, and `dataset generate --hand free`."""

import math

import mujoco
import numpy as np
import pytest

from graspbench.learning.dataset import Dataset
from graspbench.params import TrialParams
from graspbench.running.dataset_generate import GenerateError, generate
from graspbench.trial.executor import Executor
from graspbench.trial.free_hand import (GANTRY, GantryKinematics, free_hand_world, place_at_pregrasp, plan_free_grasp,
                                        start_contacts)
from graspbench.trial.grasp import execute_grasp
from graspbench.world.motion import top_down_rotation
from graspbench.world.spec import SceneSpec
from tests.helpers import box_object, single_box_world
from tests.trial.test_grasp import truth_target


@pytest.fixture(scope="module")
def box_world():
    return single_box_world(obj=box_object(size=(0.05, 0.10, 0.06), mass_kg=0.4))


def _tcp(world):
    i = world.model.site("tcp").id
    return world.data.site_xpos[i].copy(), world.data.site_xmat[i].reshape(3, 3).copy()


def test_the_closed_form_kinematics_are_the_compiled_model(box_world):
    free = free_hand_world(box_world)
    kin = GantryKinematics(box_world.spec)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = np.array([*rng.uniform(-0.5, 0.8, 2), rng.uniform(0.1, 0.6), rng.uniform(-3, 0)])
        free.data.qpos[free.arm_qpos_adr] = q
        mujoco.mj_kinematics(free.model, free.data)
        p, R = _tcp(free)
        p_k, R_k = kin.frame_pose(q)
        assert np.allclose(p, p_k, atol=1e-9) and np.allclose(R, R_k, atol=1e-9)
        turned = q + np.array([0, 0, 0, 2 * math.pi])  # the same pose a turn further
        assert np.allclose(kin.solve(p_k, R_k, q), q, atol=1e-9)
        assert np.allclose(kin.solve(p_k, R_k, turned - 0.1), turned, atol=1e-9)  # the yaw nearest the seed's
    tilted = top_down_rotation(0.2) @ np.array([[1, 0, 0], [0, math.cos(0.3), -math.sin(0.3)],
                                                  [0, math.sin(0.3), math.cos(0.3)]])
    assert kin.solve(np.array([0.45, 0, 0.2]), tilted, np.zeros(4)) is None  # top-down only
    assert kin.solve(np.array([5.0, 0, 0.2]), top_down_rotation(0.0), np.zeros(4)) is None  # past the slides
    with pytest.raises(ValueError, match="site:tcp"):
        kin.frame_pose(np.zeros(4), frame="camera:wrist")
    kin.offset = np.array([0.03, -0.02, -0.13])  # a TCP off the yaw axis: the yaw turns the offset
    q = np.array([0.4, 0.1, 0.3, 0.7])
    p, R = kin.frame_pose(q)
    c, s_ = math.cos(0.7), math.sin(0.7)
    assert np.allclose(p, [0.4 + 0.03 * c + 0.02 * s_, 0.1 + 0.03 * s_ - 0.02 * c, 0.17], atol=1e-12)
    assert np.allclose(kin.solve(p, R, q), q, atol=1e-12)


def test_the_free_hand_world_is_the_settled_scene_without_the_arm(box_world):
    free = free_hand_world(box_world)
    m = free.model
    names = {m.joint(j).name for j in range(m.njnt)}
    assert not names & set(box_world.spec.arm_spec().joint_names)
    assert set(GANTRY.joint_names) <= names and {"finger_left", "finger_right"} <= names
    assert m.neq == 0 and m.nmocap == 0  # nothing welded, nothing moved kinematically
    for a, b in zip(box_world.objects, free.objects):
        assert np.array_equal(box_world.data.qpos[a.qpos_adr: a.qpos_adr + 7], free.data.qpos[b.qpos_adr: b.qpos_adr + 7])
    moving = single_box_world(obj=box_object(size=(0.05, 0.10, 0.06), mass_kg=0.4))
    dof = moving.model.jnt_dofadr[moving.model.body_jntadr[moving.objects[0].body_id]]
    moving.data.qvel[dof: dof + 6] = [0.01, -0.02, 0.03, 0.1, -0.2, 0.3]
    copy = free_hand_world(moving)
    dof_c = copy.model.jnt_dofadr[copy.model.body_jntadr[copy.objects[0].body_id]]
    assert np.array_equal(copy.data.qvel[dof_c: dof_c + 6], moving.data.qvel[dof: dof + 6])  # speeds too
    p0 = free.data.xpos[free.objects[0].body_id].copy()
    Executor(free, TrialParams(), ik=GantryKinematics(free.spec)).wait(0.5)
    assert np.linalg.norm(free.data.xpos[free.objects[0].body_id] - p0) < 1e-4  # the box stays at rest
    p, _ = _tcp(free)
    assert p[2] > 0.3  # parked high above the table


@pytest.mark.parametrize("dx, held", [(0.0, True), (0.1, False)])
def test_a_free_hand_grasp_is_held_by_the_pads_or_misses(box_world, dx, held):
    free = free_hand_world(box_world)
    params = TrialParams()
    kin = GantryKinematics(free.spec)
    target = truth_target(free, dx=dx)
    plan = plan_free_grasp(target, params, kin)
    place_at_pregrasp(free, plan, target.width_m)
    assert start_contacts(free) == []
    box = free.objects[0].body_id
    z0 = free.data.xpos[box][2]
    out = execute_grasp(free, target, params, plan=plan, stop_after="hold", executor=Executor(free, params, ik=kin),
                        start="pregrasp")
    assert out.success == held, (out.failure, out.detail)
    if held:
        assert free.data.xpos[box][2] - z0 > params.lift_height_m - params.lift_tol_m
        ex = Executor(free, params, ik=kin)
        left, right = ex.pad_contacts()
        assert box in left and box in right  # held up by the two pads' contact forces
        assert out.stage_s["approach"] < 1.0  # no move from home: the straight approach only
    else:
        assert out.failure.value == "missed"


def test_a_hand_placed_inside_the_box_is_a_start_contact(box_world):
    free = free_hand_world(box_world)
    target = truth_target(free, width_m=0.01)  # the jaw nearly shut, its fingers across the box
    plan = plan_free_grasp(target, TrialParams(), GantryKinematics(free.spec))
    inside = plan.__class__(plan.R_world_tcp, target.position, plan.q_grasp, plan.q_grasp)
    place_at_pregrasp(free, inside, target.width_m)
    hits = start_contacts(free)
    assert hits and all(d < 0 for _, _, d in hits)


def test_execute_grasp_from_the_pregrasp_checks_where_the_hand_is(box_world):
    free = free_hand_world(box_world)
    params, kin = TrialParams(), GantryKinematics(free.spec)
    target = truth_target(free)
    plan = plan_free_grasp(target, params, kin)
    with pytest.raises(ValueError, match="not at the plan's pre-grasp"):  # still parked
        execute_grasp(free, target, params, plan=plan, stop_after="hold", executor=Executor(free, params, ik=kin),
                      start="pregrasp")
    place_at_pregrasp(free, plan, target.width_m)
    with pytest.raises(ValueError, match="stop_after='hold'"):
        execute_grasp(free, target, params, plan=plan, executor=Executor(free, params, ik=kin), start="pregrasp")
    with pytest.raises(ValueError, match="start must be"):
        execute_grasp(free, target, params, plan=plan, stop_after="hold", start="above")


def test_only_top_down_targets_are_planned(box_world):
    target = truth_target(box_world)
    tilted = target.__class__(target.position, target.R_world_tcp @ np.array(
        [[1, 0, 0], [0, math.cos(0.3), -math.sin(0.3)], [0, math.sin(0.3), math.cos(0.3)]]), target.width_m,
        target.quality, target.surface_z)
    assert plan_free_grasp(tilted, TrialParams(), GantryKinematics(SceneSpec())) is None


def test_generate_with_the_free_hand(tmp_path):
    """Deterministic across worker counts, the hand recorded and checked on resume, and most
    labels the arm's (the free hand leaves out the arm's sweep from home and its links)."""
    a = generate("ur5-wrist-single", 2, tmp_path / "free", seed=0, candidates_per_object=6, progress=False, hand="free")
    b = generate("ur5-wrist-single", 2, tmp_path / "free2", seed=0, workers=2, candidates_per_object=6, progress=False,
                 hand="free")
    generate("ur5-wrist-single", 2, tmp_path / "arm", seed=0, candidates_per_object=6, progress=False)
    assert a["written"] == b["written"] == 2 and a["positives"] > 0 and a["negatives"] > 0
    la = {sc.seed: sc.grasps for sc in Dataset(tmp_path / "free").scenes(images=False)}
    lb = {sc.seed: sc.grasps for sc in Dataset(tmp_path / "free2").scenes(images=False)}
    lr = {sc.seed: sc.grasps for sc in Dataset(tmp_path / "arm").scenes(images=False)}
    assert la.keys() == lb.keys() == lr.keys() and all(np.array_equal(la[s], lb[s]) for s in la)
    same_rects = all(np.array_equal(la[s][:, :5], lr[s][:, :5]) for s in la)  # the same candidates, labelled twice
    agree = np.mean(np.concatenate([la[s][:, 5] == lr[s][:, 5] for s in la]))
    assert same_rects and agree >= 0.8, agree
    meta = Dataset(tmp_path / "free").meta.metadata
    assert meta["hand"] == "free" and "gantry" in meta["labelling"]
    assert "hand" not in Dataset(tmp_path / "arm").meta.metadata  # an arm dataset's dataset.json as before
    with pytest.raises(GenerateError, match="hand"):
        generate("ur5-wrist-single", 3, tmp_path / "free", seed=0, candidates_per_object=6, progress=False, resume=True)
    with pytest.raises(GenerateError, match="hand 'arm', not 'free'"):
        generate("ur5-wrist-single", 2, tmp_path / "arm", seed=0, candidates_per_object=6, progress=False, resume=True,
                 hand="free")
    assert generate("ur5-wrist-single", 2, tmp_path / "arm", seed=0, candidates_per_object=6, progress=False,
                    resume=True)["already"] == 2
    with pytest.raises(GenerateError, match="hand must be"):
        generate("ur5-wrist-single", 1, tmp_path / "x", seed=0, progress=False, hand="mocap")
