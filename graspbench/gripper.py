"""A parallel-jaw gripper of the Robotiq 2F-85 class: two prismatic fingers, force-limited.

Gripper frame = the arm's tool frame: z is the approach direction (out of the flange), x the
closing axis, origin on the flange face. The TCP sits midway between the pad centres.

Each finger is a slide joint driven by its own force-limited position servo. To close, both
servo targets ramp at the closing speed to a point past "fully closed": a finger that meets the
object stops there and squeezes with at most ``grip_force_n``; because both fingers saturate at
the same force, the object is squeezed symmetrically and is held by pad friction alone. Nothing
else (no weld, no attach) ever holds an object.

Pad contacts: the pads collide with the table through the ordinary contact filter (contype 4),
and with objects only through explicit contact pairs (``pad_pairs_xml``) whose friction is the
product of the pad's and the object's coefficients, as in Bullet: a slippery object is slippery
in the grip too. Condim 4 adds torsional friction so objects do not spin between the pads.
"""

from __future__ import annotations

from dataclasses import dataclass

from graspbench.physics import contact_attrs
from graspbench.transforms import fmt


@dataclass(frozen=True)
class GripperSpec:
    stroke_m: float = 0.085  # widest opening between the pads
    grip_force_n: float = 60.0  # squeeze force per finger at saturation (2F-85: 20-235 N total)
    closing_speed_m_s: float = 0.10  # opening change rate (2F-85: 20-150 mm/s)
    mass_kg: float = 0.9  # total, palm and fingers (2F-85: about 0.9 kg)
    finger_mass_kg: float = 0.08
    pad_width_m: float = 0.022  # along y
    pad_height_m: float = 0.034  # along z
    pad_thickness_m: float = 0.008  # along x
    pad_friction: float = 1.0
    palm_length_m: float = 0.095  # flange face to the finger roots
    finger_length_m: float = 0.055  # finger root to fingertip
    servo_kp: float = 8000.0  # N/m per finger; saturates at grip_force_n with ~7.5 mm lag

    @property
    def fingertip_z(self) -> float:
        return self.palm_length_m + self.finger_length_m

    @property
    def tcp_z(self) -> float:
        """TCP distance from the flange face along the approach axis (m): the pads' centre."""
        return self.fingertip_z - self.pad_height_m / 2

    @property
    def fingertip_below_tcp_m(self) -> float:
        return self.pad_height_m / 2

    @property
    def finger_travel_m(self) -> float:
        return self.stroke_m / 2


DEFAULT_GRIPPER = GripperSpec()
CLOSE_OVERSHOOT_M = 0.02  # closing targets lie this far past "fully closed" so the squeeze saturates

GRIPPER_DEFAULTS_XML = f"""
<default class="pad">
  <geom contype="4" conaffinity="0" condim="4" {contact_attrs()} group="0" rgba="0.15 0.15 0.15 1"/>
</default>
"""


def gripper_xml(spec: GripperSpec = DEFAULT_GRIPPER, prefix: str = "", with_joints: bool = True) -> str:
    """Bodies of the gripper, to be placed inside the arm's tool body.

    ``with_joints=False`` gives a rigid hand (fingers open) for the kinematic IK model.
    """
    palm_mass = spec.mass_kg - 2 * spec.finger_mass_kg
    half_open = spec.stroke_m / 2
    pz = spec.tcp_z
    t = spec.pad_thickness_m
    root_z = spec.palm_length_m
    finger_half_len = spec.finger_length_m / 2
    fingers = []
    for side, sign in (("left", 1.0), ("right", -1.0)):
        # the finger's slide axis points inward (closing); q = 0 is fully open
        pad_x = sign * (half_open + t / 2)
        link_x = sign * (half_open + t + 0.006)
        joint = (f'<joint name="{prefix}finger_{side}" type="slide" axis="{fmt((-sign, 0, 0))}" '
                 f'range="0 {spec.finger_travel_m}" damping="5" armature="0.01"/>') if with_joints else ""
        fingers.append(
            f"""
<body name="{prefix}finger_{side}" gravcomp="1">
  <inertial pos="{fmt((link_x, 0, root_z + finger_half_len))}" mass="{spec.finger_mass_kg}" diaginertia="2e-5 2e-5 1e-5"/>
  {joint}
  <geom name="{prefix}finger_{side}_link" class="arm" type="box" size="0.006 {spec.pad_width_m / 2 + 0.002} {finger_half_len}"
        pos="{fmt((link_x, 0, root_z + finger_half_len))}" rgba="0.3 0.3 0.32 1"/>
  <geom name="{prefix}pad_{side}" class="pad" type="box" size="{t / 2} {spec.pad_width_m / 2} {spec.pad_height_m / 2}"
        pos="{fmt((pad_x, 0, pz))}" friction="{spec.pad_friction} 0.02 0.0001"/>
</body>"""
        )
    return f"""
<body name="{prefix}gripper" gravcomp="1">
  <inertial pos="0 0 {root_z / 2}" mass="{palm_mass}" diaginertia="0.002 0.002 0.001"/>
  <geom name="{prefix}gripper_coupling" class="arm" type="cylinder" size="0.038 0.012" pos="0 0 0.012" rgba="0.2 0.2 0.2 1"/>
  <geom name="{prefix}gripper_palm" class="arm" type="box" size="0.055 0.032 {(root_z - 0.024) / 2}"
        pos="0 0 {0.024 + (root_z - 0.024) / 2}" rgba="0.2 0.2 0.22 1"/>
  <site name="{prefix}tcp" pos="0 0 {pz}" size="0.004" rgba="0 1 0 1" group="5"/>
  {''.join(fingers)}
</body>"""


PAD_TORSIONAL_FRICTION_M = 0.01  # torsional friction length scale of pad contacts (m)


def pad_pairs_xml(object_geoms: list[tuple[str, float]], spec: GripperSpec = DEFAULT_GRIPPER, prefix: str = "") -> str:
    """Explicit pad-object contact pairs: ``object_geoms`` is (geom name, sliding friction) each."""
    out = []
    for geom, mu_obj in object_geoms:
        mu = spec.pad_friction * mu_obj
        for side in ("left", "right"):
            out.append(f'<pair geom1="{prefix}pad_{side}" geom2="{geom}" condim="4" '
                       f'friction="{mu:.4g} {mu:.4g} {PAD_TORSIONAL_FRICTION_M * mu:.4g} 0.0001 0.0001" '
                       f'{contact_attrs()}/>')
    return "\n".join(out)


def gripper_actuators_xml(spec: GripperSpec = DEFAULT_GRIPPER, prefix: str = "") -> str:
    kv = 2.0 * (spec.servo_kp * (spec.finger_mass_kg + 0.01)) ** 0.5
    over = closed_target(spec)  # targets may lie past "closed" so the squeeze saturates
    return "\n".join(
        f'<position name="{prefix}finger_{side}" joint="{prefix}finger_{side}" kp="{spec.servo_kp}" kv="{kv:.4g}" '
        f'ctrlrange="0 {over}" forcerange="{-spec.grip_force_n} {spec.grip_force_n}"/>'
        for side in ("left", "right")
    )


def finger_target_for_width(width_m: float, spec: GripperSpec = DEFAULT_GRIPPER) -> float:
    """Finger slide target (m from open) that leaves ``width_m`` between the pads."""
    w = min(max(width_m, 0.0), spec.stroke_m)
    return (spec.stroke_m - w) / 2


def closed_target(spec: GripperSpec = DEFAULT_GRIPPER) -> float:
    """Finger slide target (m from open) of a closing: ``CLOSE_OVERSHOOT_M`` past fully closed."""
    return spec.finger_travel_m + CLOSE_OVERSHOOT_M
