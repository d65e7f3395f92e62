"""A free-floating hand for labelling: the suite's gripper on a Cartesian gantry, no arm.

Labelling a candidate with the arm (``dataset generate --hand arm``) spends much of its time
outside the grasp: the joint move from home to the pre-grasp, and mink IK every 5 mm along the
approach and the lift. ``--hand free`` labels in a second world built from the settled scene:
the same table, the same objects at the same poses and speeds, the same gripper (its fingers on
their own slide joints and servos, the same pads, contact pairs and solver settings), carried
by a gantry instead of the arm. The gantry is four joints, slides along world x, y, z and a
hinge about world z (top-down grasps only), each driven by a force-limited position servo, its
carriages and the hand gravity-compensated (passively, by body; the arm routes it through its
joints). Its kinematics are closed form (``GantryKinematics``), so the executor's straight lines
are exact and need no IK.

A candidate starts with the hand at its pre-grasp (``place_at_pregrasp``: the joints and the
fingers set there, at rest, the fingers open to the commanded width), then ``execute_grasp(...,
start="pregrasp", stop_after="hold")`` runs the trial's own approach, close, lift, hold and
verdict. A hand that would start penetrating anything (an object, the table) labels a negative
(``start_contacts``). Nothing holds an object but the pads' contact forces.

What differs from the arm: no sweep from home to the pre-grasp (a brush against a neighbour on
the way), no arm links to touch anything, no reach limit of the arm's (only the gantry's
travel), servos of its own gains (20 kN/m a slide) in place of the arm's joint servos, and
lines that are exact where the arm's IK keeps within 0.2 mm. How often a free-hand positive also succeeds as a full arm
trial, and how often the two label a candidate alike, is measured (``dataset_generate.replay_labels``,
``make bench``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from graspbench.params import TrialParams
from graspbench.transforms import rot_z
from graspbench.trial.grasp import GraspPlan
from graspbench.trial.targets import GraspTarget
from graspbench.world.gripper import add_pad_default, finger_target_for_width
from graspbench.world.motion import top_down_rotation
from graspbench.world.physics import configure, sig
from graspbench.world.robots import add_arm_default
from graspbench.world.spec import TABLE_HEIGHT, SceneSpec
from graspbench.world.state import World
from graspbench.world.scene import bind_world, robot_geoms, set_arm_home
from graspbench.world.compose import add_hand, world_spec

__all__ = ["GANTRY", "GantryKinematics", "GantrySpec", "add_gantry", "free_hand_world", "place_at_pregrasp",
           "plan_free_grasp", "start_contacts"]

_R_DOWN = top_down_rotation(0.0)  # the tool frame at yaw 0: x along world x, z (approach) down


@dataclass(frozen=True)
class GantrySpec:
    """The gantry's joints (slides in m, the hinge in rad), their limits, servo gains and
    carriage mass. ``velocity_limits`` (m/s, rad/s) bound the executor's joint moves as an arm's
    joint speeds do; the Cartesian speeds of the trial's motions are the ones that bind."""

    name: str = "gantry"
    joint_names: tuple[str, ...] = ("gantry_x", "gantry_y", "gantry_z", "gantry_yaw")
    lower: tuple[float, ...] = (-2.0, -2.0, -1.0, -2 * math.pi)
    upper: tuple[float, ...] = (2.0, 2.0, 2.0, 2 * math.pi)
    velocity: tuple[float, ...] = (2.0, 2.0, 2.0, math.pi)
    kp: tuple[float, ...] = (20000.0, 20000.0, 20000.0, 500.0)  # N/m, N m/rad
    force: tuple[float, ...] = (500.0, 500.0, 500.0, 50.0)  # N, N m
    carriage_kg: float = 0.5  # each carriage (kg)
    armature: float = 0.05  # kg (slides), kg m^2 (the hinge)
    # what the servos' damping is sized for (critical damping): the mass the slides carry
    # (carriages, hand, a held object; kg) and the yaw hinge's inertia (kg m^2)
    damped_kg: float = 2.5
    damped_yaw_kg_m2: float = 0.02

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    @property
    def velocity_limits(self) -> np.ndarray:
        return np.array(self.velocity)


GANTRY = GantrySpec()


def add_gantry(ms: mujoco.MjSpec, gantry: GantrySpec = GANTRY) -> mujoco.MjsBody:
    """Add the gantry (carriages, joints, servos) at the world origin; returns the tool body the
    hand mounts on (z down at yaw 0). A ``scene.world_spec`` mount."""
    body = ms.worldbody
    axes = ((1, 0, 0), (0, 1, 0), (0, 0, 1), (0, 0, 1))
    for k, name in enumerate(gantry.joint_names):
        body = body.add_body(name=f"{name}_carriage", gravcomp=1.0)
        body.explicitinertial = True
        body.mass, body.inertia = gantry.carriage_kg, [1e-3, 1e-3, 1e-3]
        kind = mujoco.mjtJoint.mjJNT_HINGE if k == 3 else mujoco.mjtJoint.mjJNT_SLIDE
        body.add_joint(name=name, type=kind, axis=list(axes[k]), range=[gantry.lower[k], gantry.upper[k]],
                       armature=gantry.armature)
    for k, name in enumerate(gantry.joint_names):
        inertia = gantry.damped_kg if k < 3 else gantry.damped_yaw_kg_m2
        act = ms.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                              ctrlrange=[gantry.lower[k], gantry.upper[k]],
                              forcerange=[-gantry.force[k], gantry.force[k]])
        act.set_to_position(kp=gantry.kp[k], kv=sig([2.0 * math.sqrt(gantry.kp[k] * inertia)], 4)[0])
    tool = body.add_body(name="tool", quat=[0.0, 1.0, 0.0, 0.0], gravcomp=1.0)  # pi about x: z down
    tool.add_site(name="tool", size=[0.004, 0.005, 0.005], rgba=[0, 0, 1, 1], group=5)
    return tool


class GantryKinematics:
    """Closed-form kinematics of the gantry and hand of a scene spec, with ``IKSolver``'s
    interface (``solve``, ``frame_pose``, ``arm``) for the executor.

    The TCP sits at ``offset`` from the yaw joint's axis at yaw 0; at joints (x, y, z, yaw) it
    is at (x, y, z) + Rz(yaw) offset, rotated Rz(yaw) from z down. Only the TCP frame and
    top-down rotations are solved."""

    def __init__(self, spec: SceneSpec, gantry: GantrySpec = GANTRY):
        self.arm = gantry
        self.lower, self.upper = np.array(gantry.lower), np.array(gantry.upper)
        ms = configure(mujoco.MjSpec())
        add_arm_default(ms)
        add_pad_default(ms)
        add_hand(ms, add_gantry(ms, gantry), spec, with_joints=False)
        model = ms.compile()
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        tcp = model.site("tcp").id
        self.offset = data.site_xpos[tcp].copy()
        if not np.allclose(data.site_xmat[tcp].reshape(3, 3), _R_DOWN, atol=1e-9):
            raise ValueError("gantry: the hand's TCP is not z down at yaw 0")

    def frame_pose(self, q, frame: str = "site:tcp") -> tuple[np.ndarray, np.ndarray]:
        """(position m, rotation) of the TCP, world frame, for joints ``q``."""
        _tcp_only(frame)
        Rz = rot_z(q[3])
        return np.asarray(q[:3], dtype=float) + Rz @ self.offset, Rz @ _R_DOWN

    def solve(self, pos, R, q_init, frame: str = "site:tcp", tol_m: float = 1e-4, tol_rad: float = 1e-3,
              max_iters: int = 200, dt: float = 0.2) -> np.ndarray | None:
        """Joints putting the TCP at (``pos``, ``R``): the yaw nearest ``q_init``'s (modulo 2 pi);
        None for a rotation that is not top-down or a pose outside the joint limits. The
        tolerances and iteration settings of ``IKSolver.solve`` are accepted and unused."""
        _tcp_only(frame)
        R = np.asarray(R, dtype=float)
        if abs(R[2, 2] + 1.0) > 1e-6:
            return None
        yaw = math.atan2(R[1, 0], R[0, 0])
        yaw += 2 * math.pi * round((float(q_init[3]) - yaw) / (2 * math.pi))
        q = np.array([*(np.asarray(pos, dtype=float) - rot_z(yaw) @ self.offset), yaw])
        if np.any(q < self.lower) or np.any(q > self.upper):
            return None
        return q


def _tcp_only(frame: str) -> None:
    if frame != "site:tcp":
        raise ValueError(f"GantryKinematics: only the TCP frame 'site:tcp' is modelled, got {frame!r}")


def free_hand_world(world: World, kin: GantryKinematics | None = None) -> World:
    """A world with ``world``'s table and objects, at their current poses and speeds, and the
    suite's gripper on the gantry of ``kin`` (a fresh ``GantryKinematics`` of ``GANTRY`` when
    None) instead of the arm: parked 0.4 m above the workspace centre, yaw 0, open, at rest. Its
    ``home_q`` and ``arm_*`` fields are the gantry's."""
    spec, d = world.spec, world.data
    placements = [(ob.model, d.qpos[ob.qpos_adr: ob.qpos_adr + 3].copy(), d.qpos[ob.qpos_adr + 3: ob.qpos_adr + 7].copy())
                  for ob in world.objects]
    kin = kin if kin is not None else GantryKinematics(spec)
    gantry = kin.arm
    ms = world_spec(spec, placements, mount=lambda ms: add_gantry(ms, gantry))
    ms.modelname = "graspbench-free-hand"
    model = ms.compile()
    data = mujoco.MjData(model)
    cx, cy = spec.arm_spec().workspace_center
    home = kin.solve(np.array([cx, cy, TABLE_HEIGHT + 0.4]), _R_DOWN, np.zeros(4))
    free = bind_world(spec, model, data, [ob.model for ob in world.objects], world.seed,
                      joints=gantry.joint_names, home_q=home)
    for src, dst in zip(world.objects, free.objects):
        data.qpos[dst.qpos_adr: dst.qpos_adr + 7] = d.qpos[src.qpos_adr: src.qpos_adr + 7]
        v_src = world.model.jnt_dofadr[world.model.body_jntadr[src.body_id]]
        v_dst = model.jnt_dofadr[model.body_jntadr[dst.body_id]]
        data.qvel[v_dst: v_dst + 6] = d.qvel[v_src: v_src + 6]
    set_arm_home(free)
    mujoco.mj_forward(model, data)
    return free


def plan_free_grasp(target: GraspTarget, params: TrialParams, kin: GantryKinematics) -> GraspPlan | None:
    """The pre-grasp and grasp joints of a top-down target, at the target's yaw wrapped into
    [-pi/2, pi/2) (the jaw is symmetric); None if the target is not top-down or out of reach."""
    R_t = np.asarray(target.R_world_tcp, dtype=float)
    if abs(R_t[2, 2] + 1.0) > 1e-6:
        return None
    yaw = math.atan2(R_t[1, 0], R_t[0, 0])
    yaw = (yaw + math.pi / 2) % math.pi - math.pi / 2
    R = top_down_rotation(yaw)
    pre = np.asarray(target.position, dtype=float) - R[:, 2] * params.pregrasp_height_m
    q_pre = kin.solve(pre, R, np.zeros(4))
    q_grasp = None if q_pre is None else kin.solve(target.position, R, q_pre)
    if q_grasp is None:
        return None
    return GraspPlan(R_world_tcp=R, pregrasp=pre, q_pregrasp=q_pre, q_grasp=q_grasp)


def place_at_pregrasp(world: World, plan: GraspPlan, width_m: float) -> None:
    """Set the gantry at the plan's pre-grasp and the fingers open to ``width_m`` (m), joints
    and servo targets alike, the hand at rest; then ``mj_forward``."""
    m, d = world.model, world.data
    d.qpos[world.arm_qpos_adr] = plan.q_pregrasp
    d.ctrl[world.arm_actuators] = plan.q_pregrasp
    d.qvel[world.arm_dof_adr] = 0.0
    opening = finger_target_for_width(width_m, world.spec.gripper)
    d.ctrl[world.finger_actuators] = opening
    d.qpos[world.finger_qpos_adr] = opening
    for side in ("left", "right"):
        d.qvel[m.jnt_dofadr[m.joint(f"finger_{side}").id]] = 0.0
    mujoco.mj_forward(m, d)


def start_contacts(world: World) -> list[tuple[str, str, float]]:
    """Contacts of the hand that penetrate (distance < 0) in the current state: (hand geom,
    other geom, distance m) each. A hand placed inside an object or the table starts no grasp
    (the labeller's ``start_contact`` negative); at its pre-grasp, 8 cm back from the target,
    a hand clear of everything has none."""
    m, d = world.model, world.data
    hand = set(np.flatnonzero(robot_geoms(world)).tolist())
    out = []
    for i in range(d.ncon):
        c = d.contact[i]
        g1, g2 = int(c.geom1), int(c.geom2)
        if c.dist < 0 and (g1 in hand) != (g2 in hand):
            h, o = (g1, g2) if g1 in hand else (g2, g1)
            out.append((m.geom(h).name, m.geom(o).name, float(c.dist)))
    return out
