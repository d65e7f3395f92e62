"""The arms: UR5 and Realman RM65-B as MuJoCo models built from their published kinematics.

Every number comes from ``ArmSpec`` below, which transcribes the vendors' URDF joint origins,
limits, velocity limits, efforts and link masses (see the project's reference facts). The MuJoCo
model is built from the spec with ``mujoco.MjSpec`` (``add_arm``); nothing is copied from
third-party model files.

Frames
------
- The arm's base frame is the URDF ``base_link`` frame; in a scene it sits at ``base_pos``.
- The flange frame is the vendor's tool-flange frame: for the UR5 the URDF ``ee_link`` (x out of
  the flange), for the RM65 the ``Link6`` frame (z out of the flange). ``ArmSpec.R_flange_tool``
  rotates the flange frame to the *tool frame* (z out of the flange), where the gripper mounts.
- Joint angles in radians, lengths in metres, masses in kg.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np

from graspbench.transforms import mat_to_quat, quat_from_rpy
from graspbench.world.physics import configure, sig


@dataclass(frozen=True)
class JointSpec:
    """One revolute joint: origin of the child link in the parent link frame (URDF xyz/rpy)."""

    name: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float  # rad
    upper: float  # rad
    velocity: float  # rad/s
    effort: float  # N m
    child_mass: float  # kg, mass of the link this joint moves
    # collision/visual capsules of the child link, in the child frame: (from, to, radius)
    capsules: tuple[tuple[tuple[float, float, float], tuple[float, float, float], float], ...]


@dataclass(frozen=True)
class ArmSpec:
    name: str
    base_mass: float
    base_capsules: tuple
    joints: tuple[JointSpec, ...]
    flange_xyz: tuple[float, float, float]  # flange origin in the last link frame
    flange_rpy: tuple[float, float, float]
    R_flange_tool: tuple[tuple[float, ...], ...]  # 3x3, flange frame -> tool frame (z out)
    reach_m: float
    payload_kg: float
    home_q: tuple[float, ...]  # rad; seed for the IK that finds the home pose (scene.home_configuration)
    workspace_center: tuple[float, float]  # x, y (m) of the table centre in the base frame
    workspace_size: float  # edge (m) of the workspace cube the arm reaches top-down
    kp: tuple[float, ...]  # position-servo gains, N m / rad
    armature: tuple[float, ...]  # kg m^2 (rotor inertia reflected through the gearbox)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def lower(self) -> np.ndarray:
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        return np.array([j.upper for j in self.joints])

    @property
    def velocity_limits(self) -> np.ndarray:
        return np.array([j.velocity for j in self.joints])

    @property
    def dof(self) -> int:
        return len(self.joints)


PI = np.pi
_2PI = 2 * np.pi

UR5 = ArmSpec(
    name="ur5",
    base_mass=4.0,
    base_capsules=(((0, 0, 0.005), (0, 0, 0.07), 0.075),),
    joints=(
        JointSpec("shoulder_pan", (0, 0, 0.089159), (0, 0, 0), (0, 0, 1), -_2PI, _2PI, PI, 150, 3.7,
                  (((0, 0, -0.025), (0, 0, 0.05), 0.06), ((0, 0, 0), (0, 0.10, 0), 0.06))),
        JointSpec("shoulder_lift", (0, 0.13585, 0), (0, PI / 2, 0), (0, 1, 0), -_2PI, _2PI, PI, 150, 8.393,
                  (((0, -0.03, 0), (0, 0.03, 0), 0.062), ((0, 0, 0.05), (0, 0, 0.40), 0.054),
                   ((0, 0, 0.425), (0, -0.09, 0.425), 0.052))),
        JointSpec("elbow", (0, -0.1197, 0.425), (0, 0, 0), (0, 1, 0), -_2PI, _2PI, PI, 150, 2.275,
                  (((0, 0.0, 0.04), (0, 0.0, 0.37), 0.04), ((0, 0.0, 0.39225), (0, 0.06, 0.39225), 0.04))),
        JointSpec("wrist_1", (0, 0, 0.39225), (0, PI / 2, 0), (0, 1, 0), -_2PI, _2PI, PI, 28, 1.219,
                  (((0, 0.01, 0), (0, 0.093, 0), 0.04),)),
        JointSpec("wrist_2", (0, 0.093, 0), (0, 0, 0), (0, 0, 1), -_2PI, _2PI, PI, 28, 1.219,
                  (((0, 0, 0.01), (0, 0, 0.09465), 0.04),)),
        JointSpec("wrist_3", (0, 0, 0.09465), (0, 0, 0), (0, 1, 0), -_2PI, _2PI, PI, 28, 0.1879,
                  (((0, 0.01, 0), (0, 0.075, 0), 0.038),)),
    ),
    flange_xyz=(0, 0.0823, 0),
    flange_rpy=(0, 0, PI / 2),
    # UR ee_link has x out of the flange: tool z = flange x, tool x = flange y... (right-handed)
    R_flange_tool=((0, 0, 1), (1, 0, 0), (0, 1, 0)),
    reach_m=0.85,
    payload_kg=5.0,
    home_q=(0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0),  # IK seed of the home pose
    workspace_center=(0.45, 0.0),
    workspace_size=0.30,
    kp=(6000, 6000, 4000, 1500, 1500, 1000),
    armature=(0.2, 0.2, 0.1, 0.05, 0.05, 0.05),
)

_RM65_HALF = 1.5708
RM65 = ArmSpec(
    name="rm65",
    base_mass=1.862,
    base_capsules=(((0, 0, 0.005), (0, 0, 0.16), 0.055),),
    joints=(
        JointSpec("joint1", (0, 0, 0.2405), (0, 0, 0), (0, 0, 1), -3.1, 3.1, 3.14, 60, 1.51,
                  (((0, 0, -0.07), (0, 0, 0.0), 0.05),)),
        JointSpec("joint2", (0, 0, 0), (_RM65_HALF, -_RM65_HALF, 0), (0, 0, 1), -2.268, 2.268, 3.14, 60, 1.653,
                  (((0, 0, -0.04), (0, 0, 0.04), 0.05), ((0.03, 0, 0), (0.23, 0, 0), 0.042))),
        JointSpec("joint3", (0.256, 0, 0), (0, 0, _RM65_HALF), (0, 0, 1), -2.355, 2.355, 3.92, 30, 0.726,
                  (((0, 0, -0.04), (0, 0, 0.04), 0.042), ((0, -0.03, 0), (0, -0.19, 0), 0.035))),
        JointSpec("joint4", (0, -0.21, 0), (_RM65_HALF, 0, 0), (0, 0, 1), -3.1, 3.1, 3.92, 10, 0.671,
                  (((0, 0, -0.06), (0, 0, 0.0), 0.035),)),
        JointSpec("joint5", (0, 0, 0), (-_RM65_HALF, 0, 0), (0, 0, 1), -2.233, 2.233, 3.92, 10, 0.647,
                  (((0, 0, -0.03), (0, 0, 0.03), 0.035), ((0, -0.02, 0), (0, -0.11, 0), 0.032))),
        JointSpec("joint6", (0, -0.144, 0), (_RM65_HALF, 0, 0), (0, 0, 1), -6.28, 6.28, 3.92, 10, 0.104,
                  (((0, 0, -0.025), (0, 0, -0.005), 0.032),)),
    ),
    flange_xyz=(0, 0, 0),
    flange_rpy=(0, 0, 0),
    R_flange_tool=((1, 0, 0), (0, 1, 0), (0, 0, 1)),
    reach_m=0.61,
    payload_kg=5.0,
    home_q=(0.9, -0.3, -1.9, 0.0, -0.9, 0.0),  # IK seed (elbow up, wrist down)
    workspace_center=(0.30, 0.0),
    workspace_size=0.24,
    kp=(3000, 3000, 2000, 800, 800, 500),
    armature=(0.1, 0.1, 0.05, 0.03, 0.03, 0.02),
)

ARMS: dict[str, ArmSpec] = {"ur5": UR5, "rm65": RM65}


def get_arm(name: str) -> ArmSpec:
    try:
        return ARMS[name]
    except KeyError:
        raise ValueError(f"unknown arm {name!r}; known arms: {', '.join(sorted(ARMS))}") from None


def _capsule_inertia(mass: float, capsules) -> tuple[np.ndarray, np.ndarray]:
    """Centre of mass and diagonal inertia (kg m^2) of a link approximated by its capsules."""
    pts = np.array([np.add(a, b) / 2 for a, b, _ in capsules])
    lengths = np.array([np.linalg.norm(np.subtract(b, a)) + 2 * r for a, b, r in capsules])
    w = lengths / lengths.sum()
    com = (w[:, None] * pts).sum(0)
    span = np.ptp(np.vstack([np.array(c[:2]).reshape(-1, 3) for c in capsules]), axis=0)
    r = max(c[2] for c in capsules)
    ext = span + 2 * r
    # solid box of the same extents: a simple, positive-definite estimate
    ix = mass * (ext[1] ** 2 + ext[2] ** 2) / 12
    iy = mass * (ext[0] ** 2 + ext[2] ** 2) / 12
    iz = mass * (ext[0] ** 2 + ext[1] ** 2) / 12
    return com, np.array([ix, iy, iz])


ARM_CLASS = "arm"  # default class of arm and hand link geoms (contact bit 2, see scene.py)
_LINK_RGBA = ((0.25, 0.3, 0.35, 1.0), (0.7, 0.72, 0.75, 1.0))


def add_arm_default(spec: mujoco.MjSpec) -> mujoco.MjsDefault:
    """The ``"arm"`` default class: link geoms collide with the table and objects, not each other."""
    d = spec.add_default(ARM_CLASS, spec.default)
    d.geom.contype, d.geom.conaffinity, d.geom.condim, d.geom.group = 2, 1, 3, 0
    d.geom.friction = [0.6, 0.005, 0.0001]
    return d


def _add_capsules(body: mujoco.MjsBody, default: mujoco.MjsDefault, capsules, prefix: str, rgba) -> None:
    for i, (a, b, r) in enumerate(capsules):
        body.add_geom(default, name=f"{prefix}_c{i}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                      fromto=sig(a) + sig(b), size=[r, 0.0, 0.0], rgba=list(rgba))


def _set_inertial(body: mujoco.MjsBody, mass: float, capsules) -> None:
    com, inertia = _capsule_inertia(mass, capsules)
    body.explicitinertial = True
    body.ipos, body.mass, body.inertia = sig(com), mass, sig(inertia)


def add_arm(spec: mujoco.MjSpec, parent: mujoco.MjsBody, arm: ArmSpec) -> mujoco.MjsBody:
    """Add the arm's body tree (base at ``parent``'s frame) to ``spec``; returns the tool body,
    where a hand mounts. Needs the ``"arm"`` default class (``add_arm_default``)."""
    default = spec.find_default(ARM_CLASS)
    body = parent.add_body(name="base", gravcomp=1.0)
    _set_inertial(body, arm.base_mass, arm.base_capsules)
    _add_capsules(body, default, arm.base_capsules, "base", _LINK_RGBA[0])
    for i, j in enumerate(arm.joints):
        body = body.add_body(name=f"{j.name}_link", pos=sig(j.xyz), quat=sig(quat_from_rpy(j.rpy)), gravcomp=1.0)
        _set_inertial(body, j.child_mass, j.capsules)
        body.add_joint(name=j.name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=sig(j.axis), range=[j.lower, j.upper],
                       armature=arm.armature[i], damping=sig([0.5 * arm.armature[i] * 100], 3)[0],
                       actgravcomp=1)
        _add_capsules(body, default, j.capsules, j.name, _LINK_RGBA[(i + 1) % 2])
    flange = body.add_body(name="flange", pos=sig(arm.flange_xyz), quat=sig(quat_from_rpy(arm.flange_rpy)), gravcomp=1.0)
    flange.add_site(name="flange", size=[0.005, 0.005, 0.005], rgba=[1, 0, 0, 1], group=5)
    tool = flange.add_body(name="tool", quat=sig(mat_to_quat(np.array(arm.R_flange_tool, dtype=float))), gravcomp=1.0)
    tool.add_site(name="tool", size=[0.004, 0.005, 0.005], rgba=[0, 0, 1, 1], group=5)
    return tool


def add_arm_actuators(spec: mujoco.MjSpec, arm: ArmSpec) -> None:
    """A force-limited joint position servo per joint (N m / rad, about critically damped)."""
    for i, j in enumerate(arm.joints):
        kp = arm.kp[i]
        kv = sig([2.0 * np.sqrt(kp * (arm.armature[i] + 0.05))], 4)[0]
        act = spec.add_actuator(name=j.name, target=j.name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                                ctrlrange=[j.lower, j.upper], forcerange=[-j.effort, j.effort])
        act.set_to_position(kp=kp, kv=kv)


def arm_model_spec(arm: ArmSpec, name: str | None = None) -> tuple[mujoco.MjSpec, mujoco.MjsBody]:
    """(spec, tool body) of the arm alone, base at the world origin: kinematics and IK models."""
    spec = configure(mujoco.MjSpec())
    spec.modelname = name or arm.name
    add_arm_default(spec)
    return spec, add_arm(spec, spec.worldbody, arm)


@functools.lru_cache(maxsize=None)
def kinematic_model(arm: str) -> mujoco.MjModel:
    """The bare arm (no gripper) with its base at the origin; cached per process."""
    return arm_model_spec(get_arm(arm))[0].compile()


def forward_kinematics(arm: str, q) -> np.ndarray:
    """Flange pose (4x4) in the arm's base frame for joint angles ``q`` (rad), from the MuJoCo model."""
    spec = get_arm(arm)
    q = np.asarray(q, dtype=float)
    if q.shape != (spec.dof,):
        raise ValueError(f"{arm}: expected {spec.dof} joint angles, got shape {q.shape}")
    model = kinematic_model(arm)
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    sid = model.site("flange").id
    T = np.eye(4)
    T[:3, :3] = data.site_xmat[sid].reshape(3, 3)
    T[:3, 3] = data.site_xpos[sid]
    return T
