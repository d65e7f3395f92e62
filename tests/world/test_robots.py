"""The arm models against the published facts (../shared/reference/robots-and-sensors.md)."""

import numpy as np
import pytest

from graspbench.transforms import make_T, rot_x, rot_z, rotation_angle
from graspbench.world.robots import ARMS, forward_kinematics, get_arm, kinematic_model

# ---- the reference facts, transcribed independently of graspbench.world.robots
UR5_DH_D = [0.089159, 0, 0, 0.10915, 0.09465, 0.0823]
UR5_DH_A = [0, -0.42500, -0.39225, 0, 0, 0]
UR5_DH_ALPHA = [np.pi / 2, 0, 0, np.pi / 2, -np.pi / 2, 0]
UR5_MASSES = [4.0, 3.7, 8.393, 2.275, 1.219, 1.219, 0.1879]
RM65_ORIGINS = [  # xyz, rpy; every axis local z
    ((0, 0, 0.2405), (0, 0, 0)),
    ((0, 0, 0), (1.5708, -1.5708, 0)),
    ((0.256, 0, 0), (0, 0, 1.5708)),
    ((0, -0.21, 0), (1.5708, 0, 0)),
    ((0, 0, 0), (-1.5708, 0, 0)),
    ((0, -0.144, 0), (1.5708, 0, 0)),
]
RM65_LIMITS = [3.1, 2.268, 2.355, 3.1, 2.233, 6.28]
RM65_VEL = [3.14, 3.14, 3.92, 3.92, 3.92, 3.92]
RM65_EFFORT = [60, 60, 30, 10, 10, 10]
RM65_MASSES = [1.862, 1.51, 1.653, 0.726, 0.671, 0.647, 0.104]


def ur5_dh(q):
    """Standard-DH chain; DH base = URDF base_link turned pi about z; ee_link = tool0 Rx(pi/2) Rz(pi/2)."""
    T = make_T(rot_z(np.pi), np.zeros(3))
    for i in range(6):
        ct, st = np.cos(q[i]), np.sin(q[i])
        ca, sa = np.cos(UR5_DH_ALPHA[i]), np.sin(UR5_DH_ALPHA[i])
        T = T @ np.array([[ct, -st * ca, st * sa, UR5_DH_A[i] * ct], [st, ct * ca, -ct * sa, UR5_DH_A[i] * st],
                          [0, sa, ca, UR5_DH_D[i]], [0, 0, 0, 1]])
    return T @ make_T(rot_x(np.pi / 2) @ rot_z(np.pi / 2), np.zeros(3))


def _rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def rm65_urdf(q):
    T = np.eye(4)
    for (xyz, rpy), qi in zip(RM65_ORIGINS, q):
        T = T @ make_T(_rpy(*rpy), xyz) @ make_T(rot_z(qi), np.zeros(3))
    return T


@pytest.mark.parametrize("arm,reference", [("ur5", ur5_dh), ("rm65", rm65_urdf)])
def test_forward_kinematics_matches_independent_chain(arm, reference):
    spec = get_arm(arm)
    rng = np.random.default_rng(7)
    for _ in range(200):
        q = rng.uniform(spec.lower, spec.upper)
        T = forward_kinematics(arm, q)
        T_ref = reference(q)
        assert np.linalg.norm(T[:3, 3] - T_ref[:3, 3]) < 1e-3
        assert np.degrees(rotation_angle(T[:3, :3].T @ T_ref[:3, :3])) < 0.1


def test_forward_kinematics_rejects_wrong_shape():
    with pytest.raises(ValueError, match="6 joint angles"):
        forward_kinematics("ur5", np.zeros(5))
    with pytest.raises(ValueError, match="known arms"):
        forward_kinematics("ur10", np.zeros(6))


def test_ur5_limits_speeds_and_masses():
    m = kinematic_model("ur5")
    spec = ARMS["ur5"]
    for j in spec.joint_names:
        lo, hi = m.jnt_range[m.joint(j).id]
        assert lo == pytest.approx(-2 * np.pi) and hi == pytest.approx(2 * np.pi)
    assert np.allclose(spec.velocity_limits, np.pi)
    masses = [m.body_mass[m.body(n).id] for n in ["base"] + [f"{j}_link" for j in spec.joint_names]]
    assert masses == pytest.approx(UR5_MASSES)


def test_rm65_limits_speeds_efforts_and_masses():
    m = kinematic_model("rm65")
    spec = ARMS["rm65"]
    for j, lim in zip(spec.joint_names, RM65_LIMITS):
        lo, hi = m.jnt_range[m.joint(j).id]
        assert (lo, hi) == pytest.approx((-lim, lim))
    assert list(spec.velocity_limits) == pytest.approx(RM65_VEL)
    assert [j.effort for j in spec.joints] == pytest.approx(RM65_EFFORT)
    masses = [m.body_mass[m.body(n).id] for n in ["base"] + [f"{j}_link" for j in spec.joint_names]]
    assert masses == pytest.approx(RM65_MASSES)
