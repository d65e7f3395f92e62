"""IK over the workspace, trajectory timing and joint tracking of the position servos."""

import numpy as np
import pytest

from graspbench.params import MotionLimits, TrialParams
from graspbench.world.motion import joint_move_duration, min_jerk, sample_path, top_down_rotation
from graspbench.world.spec import SceneSpec
from graspbench.world.arm_model import home_configuration, home_tcp_target, ik_solver


@pytest.mark.parametrize("arm,mount", [("ur5", "wrist"), ("rm65", "fixed")])
def test_top_down_grasps_reachable_over_the_workspace(arm, mount):
    spec = SceneSpec(arm=arm, camera_mount=mount, camera="d435i" if mount == "wrist" else "azure-kinect")
    ik = ik_solver(spec)
    lo, hi = spec.workspace_bounds()
    home = home_configuration(spec)
    for x in np.linspace(lo[0], hi[0], 3):
        for y in np.linspace(lo[1], hi[1], 3):
            for z in (0.02, 0.12):
                for yaw in (0.0, 1.2):
                    q = ik.solve([x, y, z], top_down_rotation(yaw), home, max_iters=300)
                    if q is None:  # the symmetric jaw may take yaw + pi
                        q = ik.solve([x, y, z], top_down_rotation(yaw + np.pi), home, max_iters=300)
                    assert q is not None, (x, y, z, yaw)
                    p, R = ik.frame_pose(q)
                    assert np.linalg.norm(p - [x, y, z]) < 2e-4


@pytest.mark.parametrize("arm,mount", [("ur5", "wrist"), ("rm65", "fixed")])
def test_home_pose_meets_its_target(arm, mount):
    spec = SceneSpec(arm=arm, camera_mount=mount, camera="d435i" if mount == "wrist" else "azure-kinect")
    frame, pos, R = home_tcp_target(spec)
    p, R_now = ik_solver(spec).frame_pose(home_configuration(spec), frame)
    assert np.linalg.norm(p - pos) < 1e-4
    assert np.degrees(np.arccos(np.clip((np.trace(R.T @ R_now) - 1) / 2, -1, 1))) < 0.1
    if mount == "wrist":
        # camera straight above the workspace centre, looking down (MuJoCo camera looks along -z)
        assert R_now[:, 2] == pytest.approx([0, 0, 1], abs=1e-4)
        assert p[:2] == pytest.approx(spec.arm_spec().workspace_center, abs=1e-4)


def test_min_jerk_profile_and_duration_bounds():
    s = np.linspace(0, 1, 101)
    y = min_jerk(s)
    assert y[0] == 0 and y[-1] == pytest.approx(1) and np.all(np.diff(y) >= 0)
    lim = MotionLimits()
    vmax = np.full(6, np.pi)
    q0, q1 = np.zeros(6), np.array([1.0, 0, 0, 0, 0, 0])
    T = joint_move_duration(q0, q1, vmax, lim)
    path = sample_path(np.vstack([q0, q1]), T, 0.002)
    peak = np.max(np.abs(np.diff(path[:, 0]))) / 0.002
    assert peak <= np.pi * lim.joint_speed_scale * 1.01  # the joint speed bound holds
    assert path[-1] == pytest.approx(q1)


def test_position_servos_track_under_a_millimetre():
    """Steady-state flange error < 1 mm after a move, with gravity compensation and servo gains."""
    from graspbench.params import TrialParams
    from graspbench.trial.executor import Executor
    from graspbench.world.spec import SceneSpec
    from tests.helpers import single_box_world

    for arm, mount in (("ur5", "wrist"), ("rm65", "fixed")):
        world = single_box_world(SceneSpec(arm=arm, camera_mount=mount, camera="d435i" if mount == "wrist" else "azure-kinect"))
        ex = Executor(world, TrialParams())
        lo, hi = world.spec.workspace_bounds()
        target = np.array([hi[0] - 0.02, lo[1] + 0.03, 0.12])
        q = ex.ik.solve(target, top_down_rotation(0.4), world.home_q, max_iters=300)
        assert q is not None
        ex.move_joints(q)
        ex.wait(0.5)
        p, _ = ex.tcp_pose()
        assert np.linalg.norm(p - target) < 1e-3, (arm, np.linalg.norm(p - target))


def test_ik_solver_takes_a_model_and_an_arm():
    """Any MuJoCo model of the arm's joints alone will do (here the bare arm); a model with other
    joints (a world with free objects) is refused, so IK can never move an object."""
    from graspbench.world.motion import IKSolver
    from graspbench.world.robots import forward_kinematics, get_arm, kinematic_model
    from tests.helpers import single_box_world

    arm = get_arm("ur5")
    ik = IKSolver(kinematic_model("ur5"), arm)
    q_goal = np.array([0.3, -1.2, 1.4, -1.7, -1.5, 0.2])
    T = forward_kinematics("ur5", q_goal)
    q = ik.solve(T[:3, 3], T[:3, :3], q_goal + 0.05, frame="site:flange")
    assert q is not None
    p, R = ik.frame_pose(q, "site:flange")
    assert np.linalg.norm(p - T[:3, 3]) < 1e-4
    with pytest.raises(ValueError, match="arm's joints only"):
        IKSolver(single_box_world().model, arm)


def test_a_reused_solver_answers_as_a_fresh_one():
    """Executors and the dataset labeller share one solver: its answers must not depend on what
    it solved before."""
    spec = SceneSpec()
    home = home_configuration(spec)
    lo, hi = spec.workspace_bounds()
    targets = [([lo[0] + 0.05, lo[1] + 0.05, 0.05], 0.3), ([hi[0] - 0.05, hi[1] - 0.05, 0.10], 2.0)]
    used = ik_solver(spec)
    for pos, yaw in targets + targets[::-1]:
        used.solve(pos, top_down_rotation(yaw), home, max_iters=300)
    for pos, yaw in targets:
        a = used.solve(pos, top_down_rotation(yaw), home, max_iters=300)
        b = ik_solver(spec).solve(pos, top_down_rotation(yaw), home, max_iters=300)
        assert a is not None and np.array_equal(a, b)
    from graspbench.trial.executor import Executor
    from tests.helpers import single_box_world

    world = single_box_world()
    shared = ik_solver(world.spec)
    assert Executor(world, TrialParams(), ik=shared).ik is shared
