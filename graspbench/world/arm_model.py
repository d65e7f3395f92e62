"""The arm-and-hand model IK is solved on, and the home pose: both cached per (arm, gripper,
camera, mount), so every suite with the same hand shares them.
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np

from graspbench.world.gripper import add_pad_default
from graspbench.world.motion import IKSolver
from graspbench.world.robots import arm_model_spec
from graspbench.world.compose import WRIST_CAMERA_HEIGHT, WRIST_CAMERA_R, add_hand
from graspbench.world.spec import SceneError, SceneSpec, TABLE_HEIGHT


def _hand_key(spec: SceneSpec) -> SceneSpec:
    """The spec reduced to what shapes the arm-and-hand model and its home pose: arm, gripper,
    camera and camera mount (everything else at its default), so every suite with the same hand
    shares one cached IK model and home pose."""
    return SceneSpec(arm=spec.arm, camera=spec.camera, camera_mount=spec.camera_mount, gripper=spec.gripper)


def ik_model_spec(spec: SceneSpec) -> mujoco.MjSpec:
    """The arm + rigid hand (+ wrist camera) alone, base at the origin, as an editable spec."""
    model_spec, tool = arm_model_spec(spec.arm_spec())
    add_pad_default(model_spec)
    add_hand(model_spec, tool, spec, with_joints=False)
    return model_spec


def ik_model(spec: SceneSpec) -> mujoco.MjModel:
    """Arm + hand (+ wrist camera) alone, base at the origin: the model IK is solved on.

    Cached per (arm, gripper, camera, mount); treat it as read-only."""
    return _ik_model_cached(_hand_key(spec))


@functools.lru_cache(maxsize=None)
def _ik_model_cached(key: SceneSpec) -> mujoco.MjModel:
    return ik_model_spec(key).compile()


def ik_solver(spec: SceneSpec) -> IKSolver:
    """A fresh IK solver on the spec's arm-and-hand model (``ik_model``)."""
    return IKSolver(ik_model(spec), spec.arm_spec())


def home_tcp_target(spec: SceneSpec) -> tuple[str, np.ndarray, np.ndarray]:
    """(site, position, rotation) the home configuration puts in place.

    Wrist camera: the camera straight above the table centre, optical axis down. Fixed camera:
    the TCP pointing down, beside the workspace and out of the camera's view.
    """
    cx, cy = spec.arm_spec().workspace_center
    R_down = np.column_stack([[1, 0, 0], [0, -1, 0], [0, 0, -1]]).astype(float)  # tool z down
    if spec.camera_mount == "wrist":
        return "site:wrist_camera", np.array([cx, cy, TABLE_HEIGHT + WRIST_CAMERA_HEIGHT]), R_down @ WRIST_CAMERA_R
    return "site:tcp", np.array([0.15, 0.25, TABLE_HEIGHT + 0.30]), R_down


@functools.lru_cache(maxsize=None)
def _home_cached(key: SceneSpec) -> tuple[float, ...]:
    solver = ik_solver(key)
    frame, pos, R = home_tcp_target(key)
    q = solver.solve(pos, R, q_init=np.array(key.arm_spec().home_q), frame=frame, tol_m=1e-5, tol_rad=1e-4, max_iters=500)
    if q is None:
        raise SceneError(f"no home configuration for {key.arm} with camera mount {key.camera_mount}")
    return tuple(float(x) for x in q)


def home_configuration(spec: SceneSpec) -> np.ndarray:
    """Joint angles (rad) of the home pose (see ``home_tcp_target``); cached per (arm, gripper,
    camera, mount), like ``ik_model``."""
    return np.array(_home_cached(_hand_key(spec)))
