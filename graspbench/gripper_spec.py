"""The parallel-jaw gripper's figures (Robotiq 2F-85 class): :class:`GripperSpec`, :data:`DEFAULT_GRIPPER`.

A frozen dataclass and nothing else (no mujoco), so that the object library (sizing,
graspability), ``Observation`` and the policy API read the gripper without the simulation;
:mod:`graspbench.world.gripper` builds the MuJoCo model from it. Units: metres, kilograms,
newtons, m/s, N/m.
"""

from __future__ import annotations

from dataclasses import dataclass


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
