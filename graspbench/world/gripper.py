"""A parallel-jaw gripper of the Robotiq 2F-85 class: two prismatic fingers, force-limited.

Gripper frame = the arm's tool frame: z is the approach direction (out of the flange), x the
closing axis, origin on the flange face. The TCP sits midway between the pad centres.

Each finger is a slide joint driven by its own force-limited position servo. To close, both
servo targets ramp at the closing speed to a point past "fully closed": a finger that meets the
object stops there and squeezes with at most ``grip_force_n``; because both fingers saturate at
the same force, the object is squeezed symmetrically and is held by pad friction alone. Nothing
else (no weld, no attach) ever holds an object.

Pad contacts: the pads collide with the table through the ordinary contact filter (contype 4),
and with objects only through explicit contact pairs (``add_pad_pairs``) whose friction is the
product of the pad's and the object's coefficients, as in Bullet: a slippery object is slippery
in the grip too. Condim 4 adds torsional friction so objects do not spin between the pads.
"""

from __future__ import annotations

import mujoco

from graspbench.gripper_spec import DEFAULT_GRIPPER, GripperSpec
from graspbench.world.physics import sig, soften
from graspbench.world.robots import ARM_CLASS


CLOSE_OVERSHOOT_M = 0.02  # closing targets lie this far past "fully closed" so the squeeze saturates

PAD_CLASS = "pad"  # default class of the finger pads (contact bit 4, see scene.py)
PAD_TORSIONAL_FRICTION_M = 0.01  # torsional friction length scale of pad contacts (m)


def add_pad_default(spec: mujoco.MjSpec) -> mujoco.MjsDefault:
    """The ``"pad"`` default class: pads hit the table through the contact filter (bit 4) and
    objects only through explicit pairs (``add_pad_pairs``)."""
    d = spec.add_default(PAD_CLASS, spec.default)
    d.geom.contype, d.geom.conaffinity, d.geom.condim, d.geom.group = 4, 0, 4, 0
    soften(d.geom)
    d.geom.rgba = [0.15, 0.15, 0.15, 1.0]
    return d


def add_gripper(spec: mujoco.MjSpec, tool: mujoco.MjsBody, gripper: GripperSpec = DEFAULT_GRIPPER,
                with_joints: bool = True) -> mujoco.MjsBody:
    """Add the gripper's bodies to the arm's ``tool`` body; returns the gripper body.

    ``with_joints=False`` gives a rigid hand (fingers open) for the kinematic IK model. Needs the
    ``"arm"`` and ``"pad"`` default classes.
    """
    arm_default, pad_default = spec.find_default(ARM_CLASS), spec.find_default(PAD_CLASS)
    palm_mass = gripper.mass_kg - 2 * gripper.finger_mass_kg
    half_open = gripper.stroke_m / 2
    pz = gripper.tcp_z
    t = gripper.pad_thickness_m
    root_z = gripper.palm_length_m
    finger_half_len = gripper.finger_length_m / 2
    body = tool.add_body(name="gripper", gravcomp=1.0)
    body.explicitinertial = True
    body.ipos, body.mass, body.inertia = [0.0, 0.0, root_z / 2], palm_mass, [0.002, 0.002, 0.001]
    body.add_geom(arm_default, name="gripper_coupling", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.038, 0.012, 0.0],
                  pos=[0.0, 0.0, 0.012], rgba=[0.2, 0.2, 0.2, 1.0])
    body.add_geom(arm_default, name="gripper_palm", type=mujoco.mjtGeom.mjGEOM_BOX,
                  size=[0.055, 0.032, (root_z - 0.024) / 2], pos=[0.0, 0.0, 0.024 + (root_z - 0.024) / 2],
                  rgba=[0.2, 0.2, 0.22, 1.0])
    body.add_site(name="tcp", pos=[0.0, 0.0, pz], size=[0.004, 0.005, 0.005], rgba=[0, 1, 0, 1], group=5)
    for side, sign in (("left", 1.0), ("right", -1.0)):
        # the finger's slide axis points inward (closing); q = 0 is fully open
        pad_x = sign * (half_open + t / 2)
        link_x = sign * (half_open + t + 0.006)
        finger = body.add_body(name=f"finger_{side}", gravcomp=1.0)
        finger.explicitinertial = True
        finger.ipos = sig((link_x, 0, root_z + finger_half_len))
        finger.mass, finger.inertia = gripper.finger_mass_kg, [2e-5, 2e-5, 1e-5]
        if with_joints:
            finger.add_joint(name=f"finger_{side}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=sig((-sign, 0, 0)),
                             range=[0.0, gripper.finger_travel_m], damping=5.0, armature=0.01)
        finger.add_geom(arm_default, name=f"finger_{side}_link", type=mujoco.mjtGeom.mjGEOM_BOX,
                        size=[0.006, gripper.pad_width_m / 2 + 0.002, finger_half_len],
                        pos=sig((link_x, 0, root_z + finger_half_len)), rgba=[0.3, 0.3, 0.32, 1.0])
        finger.add_geom(pad_default, name=f"pad_{side}", type=mujoco.mjtGeom.mjGEOM_BOX,
                        size=[t / 2, gripper.pad_width_m / 2, gripper.pad_height_m / 2], pos=sig((pad_x, 0, pz)),
                        friction=[gripper.pad_friction, 0.02, 0.0001])
    return body


def add_pad_pairs(spec: mujoco.MjSpec, object_geoms: list[tuple[str, float]],
                  gripper: GripperSpec = DEFAULT_GRIPPER) -> None:
    """Explicit pad-object contact pairs: ``object_geoms`` is (geom name, sliding friction) each.

    Friction = pad x object coefficient (4 significant digits), condim 4 with torsional friction
    ``PAD_TORSIONAL_FRICTION_M`` x that; the shared contact softness (``physics.py``).
    """
    for geom, mu_obj in object_geoms:
        mu = sig([gripper.pad_friction * mu_obj], 4)[0]
        torsion = sig([PAD_TORSIONAL_FRICTION_M * mu], 4)[0]
        for side in ("left", "right"):
            pair = spec.add_pair(geomname1=f"pad_{side}", geomname2=geom, condim=4,
                                 friction=[mu, mu, torsion, 0.0001, 0.0001])
            soften(pair)


def add_gripper_actuators(spec: mujoco.MjSpec, gripper: GripperSpec = DEFAULT_GRIPPER) -> None:
    """A force-limited position servo per finger (``servo_kp`` N/m, saturating at ``grip_force_n``)."""
    kv = sig([2.0 * (gripper.servo_kp * (gripper.finger_mass_kg + 0.01)) ** 0.5], 4)[0]
    over = closed_target(gripper)  # targets may lie past "closed" so the squeeze saturates
    for side in ("left", "right"):
        act = spec.add_actuator(name=f"finger_{side}", target=f"finger_{side}", trntype=mujoco.mjtTrn.mjTRN_JOINT,
                                ctrlrange=[0.0, over], forcerange=[-gripper.grip_force_n, gripper.grip_force_n])
        act.set_to_position(kp=gripper.servo_kp, kv=kv)


def finger_target_for_width(width_m: float, spec: GripperSpec = DEFAULT_GRIPPER) -> float:
    """Finger slide target (m from open) that leaves ``width_m`` between the pads."""
    w = min(max(width_m, 0.0), spec.stroke_m)
    return (spec.stroke_m - w) / 2


def closed_target(spec: GripperSpec = DEFAULT_GRIPPER) -> float:
    """Finger slide target (m from open) of a closing: ``CLOSE_OVERSHOOT_M`` past fully closed."""
    return spec.finger_travel_m + CLOSE_OVERSHOOT_M
