"""Scenes: determinism, validity at every clutter level, layouts, the built model's facts."""

import numpy as np
import pytest

from graspbench.params import WORKSPACE_MARGIN_M
from graspbench.world.spec import SceneError, SceneSpec
from graspbench.world.scene import build_world
from graspbench.world.settle import check_valid, object_speeds
from graspbench.world.suite import available_suites, load_suite


def _state(world):
    return np.concatenate([world.data.qpos, world.data.qvel])


def test_same_seed_gives_bit_identical_settled_state():
    spec = load_suite("clutter-medium").scene
    a, b = build_world(spec, 11), build_world(spec, 11)
    assert np.array_equal(_state(a), _state(b))
    assert [o.model.name for o in a.objects] == [o.model.name for o in b.objects]
    c = build_world(spec, 12)
    assert not np.array_equal(_state(a)[: len(_state(c))], _state(c)[: len(_state(a))])


def test_same_seed_same_scene_for_every_policy_run():
    """The scene does not depend on anything but (suite, seed): same objects, same poses."""
    spec = load_suite("ur5-wrist-single").scene
    poses = [build_world(spec, 5).object_poses() for _ in range(2)]
    assert poses[0] == poses[1]


@pytest.mark.parametrize("suite", ["clutter-low", "clutter-medium", "clutter-high", "vgn-pile", "vgn-packed",
                                   "ur5-wrist-multi"])
def test_scenes_are_valid_at_every_clutter_level(suite):
    spec = load_suite(suite).scene
    lo, hi = spec.workspace_bounds()
    for seed in range(3):
        w = build_world(spec, seed)
        ok, why = check_valid(w)
        assert ok, why
        n_lo, n_hi = spec.n_objects
        assert n_lo <= len(w.objects) <= n_hi
        lin, ang = object_speeds(w)
        assert lin < 0.01 and ang < 0.1
        for ob in w.objects:
            p = w.data.xpos[ob.body_id]
            assert p[2] > -0.005  # on the table
            assert np.all(p[:2] > lo[:2] - WORKSPACE_MARGIN_M) and np.all(p[:2] < hi[:2] + WORKSPACE_MARGIN_M)
        # no deep interpenetration anywhere
        assert all(w.data.contact[i].dist > -0.003 for i in range(w.data.ncon))


def test_every_shipped_suite_builds_without_any_holding_shortcut():
    import mujoco

    for name in available_suites():
        w = build_world(load_suite(name).scene, 0)
        m = w.model
        assert len(w.objects) >= 1
        assert m.neq == 0 and m.nmocap == 0  # no weld, connect or mocap anywhere
        for ob in w.objects:
            assert m.jnt_type[m.body_jntadr[ob.body_id]] == mujoco.mjtJoint.mjJNT_FREE
            assert m.body_gravcomp[ob.body_id] == 0.0  # objects feel gravity in full


def test_global_options_for_stable_grasps_are_set():
    w = build_world(SceneSpec(), 0)
    import mujoco

    assert w.model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert w.model.opt.impratio == pytest.approx(10)
    # every arm body is gravity compensated
    for name in ("shoulder_pan_link", "wrist_3_link", "gripper", "finger_left"):
        assert w.model.body_gravcomp[w.model.body(name).id] == 1.0


def test_gripper_facts():
    w = build_world(SceneSpec(), 0)
    m = w.model
    total = sum(m.body_mass[m.body(n).id] for n in ("gripper", "finger_left", "finger_right"))
    assert total == pytest.approx(0.9, abs=0.01)
    for side in ("left", "right"):
        lo, hi = m.jnt_range[m.joint(f"finger_{side}").id]
        assert hi - lo == pytest.approx(0.0425)  # 85 mm stroke between two fingers
        frc = m.actuator_forcerange[m.actuator(f"finger_{side}").id]
        assert 20 <= 2 * frc[1] <= 235  # the squeeze of both fingers inside the 2F-85's 20-235 N
        pad = m.geom(f"pad_{side}").id
        assert m.geom_size[pad][1] * 2 == pytest.approx(0.022)


def test_impossible_layout_raises_clearly():
    spec = SceneSpec(n_objects=(30, 30), min_spacing_m=0.2, max_layout_tries=2)
    with pytest.raises(SceneError, match="no valid layout"):
        build_world(spec, 0)


def test_simulation_settings_come_from_one_place():
    """Time step, solver options and contact softness: physics.py, in every compiled model."""
    import mujoco

    from graspbench.world import physics
    from graspbench.world.arm_model import ik_model

    spec = SceneSpec()
    w = build_world(spec, 0)
    for m in (w.model, ik_model(spec)):
        assert m.opt.timestep == physics.TIMESTEP_S
        assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and m.opt.impratio == physics.IMPRATIO
    m = w.model
    geoms = [m.geom("pad_left").id, m.geom("pad_right").id, *w.objects[0].geom_ids]
    for g in geoms:
        assert tuple(m.geom_solref[g]) == physics.CONTACT_SOLREF
        assert tuple(m.geom_solimp[g][:3]) == physics.CONTACT_SOLIMP
    assert m.npair > 0
    for i in range(m.npair):
        assert tuple(m.pair_solref[i]) == physics.CONTACT_SOLREF
        assert tuple(m.pair_solimp[i][:3]) == physics.CONTACT_SOLIMP


def test_ik_model_and_home_are_keyed_on_the_gripper_too():
    from dataclasses import replace

    from graspbench.gripper_spec import DEFAULT_GRIPPER
    from graspbench.world.arm_model import home_configuration, home_tcp_target, ik_model, ik_solver

    base = SceneSpec(arm="ur5", camera="azure-kinect", camera_mount="fixed")
    long = replace(base, gripper=replace(DEFAULT_GRIPPER, finger_length_m=0.075))
    assert ik_model(base) is ik_model(replace(base, n_objects=(2, 3)))  # one model per hand
    assert ik_model(long) is not ik_model(base)
    tcp = [ik_model(s).site_pos[ik_model(s).site("tcp").id][2] for s in (base, long)]
    assert tcp[1] - tcp[0] == pytest.approx(0.02)
    # the fixed-camera home puts the TCP at its target: with the longer fingers too
    for s in (base, long):
        frame, pos, _ = home_tcp_target(s)
        p, _ = ik_solver(s).frame_pose(home_configuration(s), frame)
        assert np.linalg.norm(p - pos) < 1e-4
    assert not np.allclose(home_configuration(base), home_configuration(long))


def test_depth_noise_is_parsed_once_into_the_spec():
    from graspbench.world.depth_noise import DepthNoise

    spec = SceneSpec(depth_noise={"model": "kinect", "edge_holes": 0.2}, categories=["box"])
    assert spec.depth_noise == DepthNoise(model="kinect", edge_holes=0.2)
    assert spec.categories == ("box",)
    hash(spec)  # a spec can key a cache
    assert SceneSpec().depth_noise == DepthNoise() and not SceneSpec().depth_noise.enabled
    with pytest.raises(ValueError, match="unknown depth_noise key"):
        SceneSpec(depth_noise={"sigma": 1.0})
    suite = load_suite("vgn-pile")
    assert suite.scene.depth_noise == DepthNoise(model="dex", edge_holes=0.5)


def test_at_rest_is_the_protocol_threshold():
    from graspbench import params
    from graspbench.world.settle import at_rest

    w = build_world(SceneSpec(), 0)
    assert at_rest(w)
    ob = w.objects[0]
    dof = w.model.jnt_dofadr[w.model.body_jntadr[ob.body_id]]
    w.data.qvel[dof] = params.AT_REST_SPEED_M_S * 1.01
    assert not at_rest(w)
    w.data.qvel[dof] = params.AT_REST_SPEED_M_S * 0.99
    assert at_rest(w)
    w.data.qvel[dof + 3] = params.AT_REST_SPIN_RAD_S * 1.01
    assert not at_rest(w)


@pytest.mark.parametrize("arm,mount", [("ur5", "wrist"), ("rm65", "fixed")])
def test_ik_model_is_the_world_s_arm_and_hand(arm, mount):
    """Both are composed by the same builders (MjSpec): at home, the TCP and the camera sites
    agree to the micrometre, and the IK model has no joint but the arm's."""
    import mujoco

    from graspbench.world.arm_model import ik_model
    from graspbench.world.compose import world_spec

    spec = SceneSpec(arm=arm, camera_mount=mount, camera="d435i" if mount == "wrist" else "azure-kinect")
    w = build_world(spec, 0)
    ik = ik_model(spec)
    assert ik.nq == spec.arm_spec().dof and ik.nu == 0
    d = mujoco.MjData(ik)
    d.qpos[:] = w.home_q
    mujoco.mj_kinematics(ik, d)
    wd = mujoco.MjData(w.model)
    wd.qpos[:] = w.model.qpos0
    wd.qpos[w.arm_qpos_adr] = w.home_q
    mujoco.mj_kinematics(w.model, wd)
    sites = ["tcp", "flange"] + (["wrist_camera"] if mount == "wrist" else [])
    for site in sites:
        assert np.allclose(d.site_xpos[ik.site(site).id], wd.site_xpos[w.model.site(site).id], atol=1e-6), site
    # the world is an editable spec: one more body compiles into the same scene plus that body
    ms = world_spec(spec, [])
    ms.worldbody.add_body(name="extra").add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.01, 0, 0])
    assert ms.compile().nbody == w.model.nbody - len(w.objects) + 1
