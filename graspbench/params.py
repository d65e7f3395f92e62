"""Protocol parameters: the figures that define a grasp trial, and the fixed thresholds it uses.

``TrialParams`` (with its ``MotionLimits``) is what a suite's ``[trial]`` table may change;
the module constants are the protocol's fixed definitions of "pressed by a pad", "at rest" and
"inside the workspace". This module imports nothing of graspbench, so every layer (the
executor, the scene, the trial, the policies, the grasp-frame conversion) can read it without
an import cycle. Units: metres, seconds, degrees, newtons, m/s, m/s^2.
"""

from __future__ import annotations

from dataclasses import dataclass, field

PAD_CONTACT_MIN_FORCE_N = 1.0  # a pad "presses" an object with at least this normal force (N)
AT_REST_SPEED_M_S = 0.005  # every object moves slower than this (m/s) ...
AT_REST_SPIN_RAD_S = 0.05  # ... and turns slower than this (rad/s): the scene is at rest
WORKSPACE_MARGIN_M = 0.03  # a settled object's centre may lie this far outside the workspace (m)
TABLE_CLEARANCE_M = 0.002  # extra gap kept between the fingertips and the table top (m)
ENCLOSE_CLEARANCE_M = 0.012  # the open jaws pass an object only this much wider than it (m; 6 mm a side)


@dataclass(frozen=True)
class MotionLimits:
    """Speed and acceleration bounds of the arm's motions (fractions, m/s, m/s^2, s)."""

    joint_speed_scale: float = 0.8  # fraction of the vendor's max joint speed used
    free_speed_m_s: float = 1.0  # TCP speed bound for free moves
    approach_speed_m_s: float = 0.25  # straight approach to the grasp
    lift_speed_m_s: float = 0.25  # lift with an object
    carry_speed_m_s: float = 0.6  # transport to the place location with the object
    max_accel_m_s2: float = 3.0  # TCP acceleration bound for free moves
    carry_accel_m_s2: float = 2.0  # ... and with an object in the hand
    min_segment_s: float = 0.2  # shortest duration of one joint move


@dataclass(frozen=True)
class TrialParams:
    """Protocol parameters of a trial (metres, seconds, degrees, newtons).

    Success (decided at the end of the hold, see ``grasp.execute_grasp``): the object has risen
    by at least ``lift_height_m - lift_tol_m`` since the jaw closed, both pads press it, and
    relative to the TCP it moved less than ``slip_tol_m`` and turned less than ``turn_tol_deg``
    during the ``hold_s`` hold.
    """

    lift_height_m: float = 0.12  # TCP rise after closing
    lift_tol_m: float = 0.01  # the object may sag this much in the grip while lifting
    hold_s: float = 2.0  # hold at the top before success is judged
    pregrasp_height_m: float = 0.08  # pre-grasp point this far back along the approach axis
    max_candidates: int = 3  # valid candidates tried for an IK solution, best first
    slip_tol_m: float = 0.01  # object motion relative to the TCP during the hold
    turn_tol_deg: float = 15.0  # object rotation relative to the TCP during the hold
    collision_force_n: float = 40.0  # hand-table contact force that aborts the approach
    grasp_depth_m: float = 0.025  # TCP this far below the grasped surface (image grasps)
    width_margin_m: float = 0.02  # clearance added to the predicted opening
    close_max_s: float = 1.5  # longest closing ramp
    open_s: float = 0.3  # duration of an opening
    place_height_m: float = 0.10  # TCP height above the table when releasing at the place site
    mode: str = "single"  # "single" | "clutter"
    max_clutter_attempts: int = 20  # attempts of one clutter-removal round at most
    motion: MotionLimits = field(default_factory=MotionLimits)
