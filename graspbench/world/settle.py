"""Settling a world and judging it: objects at rest, a diverged simulation, a valid scene.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np

from graspbench.params import AT_REST_SPEED_M_S, AT_REST_SPIN_RAD_S, WORKSPACE_MARGIN_M
from graspbench.world.spec import TABLE_HEIGHT

if TYPE_CHECKING:
    from graspbench.world.state import World


# MuJoCo counts these and silently resets a diverged state: any of them means "unstable"
DIVERGENCE_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
                       mujoco.mjtWarning.mjWARN_BADQVEL)
_DIVERGENCE_IDS = np.array([int(w) for w in DIVERGENCE_WARNINGS])  # indices into MjData.warning
# a freshly settled scene is valid only when every object moves slower than these (m/s, rad/s)
VALID_SPEED_M_S = 0.01
VALID_SPIN_RAD_S = 0.1
SETTLE_CHUNK_S = 0.1  # settling steps this long between at-rest checks (s)


def object_speeds(world: World) -> tuple[float, float]:
    """Largest linear (m/s) and angular (rad/s) speed of any object."""
    lin, ang = 0.0, 0.0
    m, d = world.model, world.data
    for ob in world.objects:
        dof = m.jnt_dofadr[m.body_jntadr[ob.body_id]]
        v = d.qvel[dof: dof + 6]
        lin = max(lin, float(np.linalg.norm(v[:3])))
        ang = max(ang, float(np.linalg.norm(v[3:])))
    return lin, ang


def at_rest(world: World) -> bool:
    """Every object moves slower than ``AT_REST_SPEED_M_S`` and turns slower than
    ``AT_REST_SPIN_RAD_S`` (the protocol's "at rest", ``params.py``)."""
    lin, ang = object_speeds(world)
    return lin < AT_REST_SPEED_M_S and ang < AT_REST_SPIN_RAD_S


def settle(world: World, walls: bool = False) -> float:
    """Step with the arm holding home until every object is at rest; returns simulated seconds."""
    m, d, spec = world.model, world.data, world.spec
    steps = int(round(spec.settle_s / m.opt.timestep))
    t = 0.0
    if walls:
        mujoco.mj_step(m, d, nstep=int(round(0.8 / m.opt.timestep)))
        t += 0.8
        for k in range(4):
            g = m.geom(f"wall{k}").id
            m.geom_contype[g] = 0
            m.geom_conaffinity[g] = 0
    mujoco.mj_step(m, d, nstep=steps)
    t += spec.settle_s
    chunk = int(round(SETTLE_CHUNK_S / m.opt.timestep))
    while t < spec.max_settle_s:
        if at_rest(world):
            break
        mujoco.mj_step(m, d, nstep=chunk)
        t += SETTLE_CHUNK_S
    return t


def diverged(data: mujoco.MjData) -> bool:
    """True once MuJoCo has flagged (and silently reset) a diverged state in this data.

    A valid world starts with no such warning (``check_valid``), so any count above zero
    during its life means the simulation blew up at some point."""
    return bool(data.warning.number[_DIVERGENCE_IDS].any())


def check_valid(world: World, penetration_tol: float = 0.003) -> tuple[bool, str]:
    """All objects on the table, inside the workspace, at rest, no deep interpenetration."""
    d, spec = world.data, world.spec
    lo, hi = spec.workspace_bounds()
    if diverged(d) or not np.all(np.isfinite(d.qpos)):
        return False, "simulation diverged while settling"
    margin = WORKSPACE_MARGIN_M
    for ob in world.objects:
        p = d.xpos[ob.body_id]
        if p[2] < TABLE_HEIGHT - 0.01:
            return False, f"{ob.model.name} fell off the table"
        if np.any(p[:2] < lo[:2] - margin) or np.any(p[:2] > hi[:2] + margin):
            return False, f"{ob.model.name} left the workspace"
    lin, ang = object_speeds(world)
    if lin > VALID_SPEED_M_S or ang > VALID_SPIN_RAD_S:
        return False, f"objects still moving ({lin:.3f} m/s, {ang:.3f} rad/s)"
    obj_geoms = {g for ob in world.objects for g in ob.geom_ids}
    for i in range(d.ncon):
        c = d.contact[i]
        if (c.geom1 in obj_geoms or c.geom2 in obj_geoms) and c.dist < -penetration_tol:
            return False, f"interpenetration {-c.dist * 1000:.1f} mm"
    return True, ""


def placed_grasp_width(world: World, index: int) -> float:
    """The narrowest jaw opening (m) that encloses object ``index`` as it lies, closing from above
    where the pads reach (:func:`graspbench.objects.graspability.narrowest_grasp_width` with the
    world's gripper, on the object's parts in its settled pose); ``inf`` when none does."""
    from graspbench.objects.graspability import narrowest_grasp_width
    from graspbench.transforms import quat_to_mat

    ob = world.objects[index]
    R = quat_to_mat(world.data.xquat[ob.body_id])
    p = world.data.xpos[ob.body_id]
    parts = [part @ R.T + p for part in ob.model.parts]
    grip = world.spec.gripper
    return narrowest_grasp_width(parts, pad_width_m=grip.pad_width_m,
                                 fingertip_below_tcp_m=grip.fingertip_below_tcp_m)[0]


def check_graspable(world: World) -> tuple[bool, str]:
    """Whether the settled scene is one its spec keeps (``SceneSpec.graspable``): "from-above",
    every object as it lies narrower, somewhere the pads reach from above, than the gripper's
    widest opening (``stroke_m``) less the clearance the open jaws need to pass it
    (:data:`graspbench.params.ENCLOSE_CLEARANCE_M`, the oracle's); "too-wide", every object
    wider; "any", every scene."""
    from graspbench.params import ENCLOSE_CLEARANCE_M

    mode = world.spec.graspable
    if mode == "any":
        return True, ""
    limit = world.spec.gripper.stroke_m - ENCLOSE_CLEARANCE_M
    for i, ob in enumerate(world.objects):
        width = placed_grasp_width(world, i)
        fits = width <= limit
        if fits != (mode == "from-above"):
            shown = "no" if not np.isfinite(width) else f"{width * 1000:.0f} mm"
            return False, (f"{ob.model.name} as it lies: narrowest grasp {shown}, "
                           f"{'wider' if not fits else 'narrower'} than the {limit * 1000:g} mm the jaws enclose ({mode})")
    return True, ""
