"""Where success is decided: the verdict of a grasp at the end of its hold, from the simulated state.

:func:`judge_hold` reads only the physics: the objects' poses relative to the TCP at the start and
the end of the hold, their rise since the jaw closed, and which objects both finger pads press.
A success needs all of: risen by at least ``lift_height_m - lift_tol_m``, both pads pressing (normal
force >= ``PAD_CONTACT_MIN_FORCE_N`` each, :meth:`Executor.pad_contacts`), moved less than
``slip_tol_m`` and turned less than ``turn_tol_deg`` relative to the TCP during the hold (the RGB-D
fusion paper's "held stably without slipping or rotating"). Units: metres, degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from graspbench.params import TrialParams
from graspbench.transforms import rotation_angle
from graspbench.trial.executor import Executor
from graspbench.world.state import PlacedObject, World


def object_pose(world: World, ob: PlacedObject) -> tuple[np.ndarray, np.ndarray]:
    """The object's world position (m) and rotation matrix."""
    return world.data.xpos[ob.body_id].copy(), world.data.xmat[ob.body_id].reshape(3, 3).copy()


def relative_pose(ex: Executor, world: World, ob: PlacedObject) -> tuple[np.ndarray, np.ndarray]:
    """The object's position (m) and rotation in the TCP frame."""
    p_t, R_t = ex.tcp_pose()
    p_o, R_o = object_pose(world, ob)
    return R_t.T @ (p_o - p_t), R_t.T @ R_o


@dataclass(frozen=True)
class HoldVerdict:
    """The verdict on one gripped object: success, the object, its rise (m), slip (m) and turn
    (deg) during the hold, why it failed ("" on a success), and how many finger pads (0-2)
    press it at the end of the hold (a success needs both)."""

    success: bool
    object: PlacedObject
    lift_m: float
    slip_m: float
    turn_deg: float
    why: str
    pads: int = 0


def judge_hold(ex: Executor, world: World, gripped: list[PlacedObject], rel0: dict, start_z: dict,
                params: TrialParams) -> HoldVerdict:
    """Where success is decided, from the simulated state at the end of the hold.

    For each object both pads pressed after closing: it has risen by at least
    ``lift_height_m - lift_tol_m`` above its height when the jaw closed (so it slid less than
    ``lift_tol_m`` in the grip while lifting), both pads still press it, and relative to the TCP
    it moved less than ``slip_tol_m`` and turned less than ``turn_tol_deg`` during the hold.
    The first object that passes is the one held; if none does, the one lifted highest.
    """
    left, right = ex.pad_contacts()
    best = None
    for ob in gripped:
        p_rel, R_rel = relative_pose(ex, world, ob)
        p0, R0 = rel0[ob.body_id]
        slip = float(np.linalg.norm(p_rel - p0))
        turn = math.degrees(rotation_angle(R0.T @ R_rel))
        lift = float(world.data.xpos[ob.body_id][2] - start_z[ob.body_id])
        pads = int(ob.body_id in left) + int(ob.body_id in right)
        both = pads == 2
        ok_lift = lift >= params.lift_height_m - params.lift_tol_m
        ok = both and ok_lift and slip < params.slip_tol_m and turn < params.turn_tol_deg
        why = []
        if not both:
            why.append("lost contact with a pad")
        if not ok_lift:
            why.append(f"lifted only {lift * 100:.1f} cm")
        if slip >= params.slip_tol_m:
            why.append(f"slipped {slip * 100:.1f} cm in the grip")
        if turn >= params.turn_tol_deg:
            why.append(f"turned {turn:.0f} deg in the grip")
        cand = HoldVerdict(ok, ob, lift, slip, turn, ", ".join(why), pads)
        if ok:
            return cand
        if best is None or lift > best.lift_m:
            best = cand
    return best
