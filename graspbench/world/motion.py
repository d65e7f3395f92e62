"""Motion: mink differential IK on the arm's joints, and smooth joint trajectories under limits.

``IKSolver`` takes a MuJoCo model whose joints are exactly the arm's (the arm and hand alone,
``scene.ik_model``) and the arm's ``ArmSpec`` for its joint limits: the scene's object free
joints never enter it, so IK can move nothing but the arm. Trajectories are joint
waypoints joined by minimum-jerk time scaling whose duration respects the joint velocity limits
(scaled by ``joint_speed_scale``), a Cartesian speed and an acceleration bound, so that cycle
times come out as on a real arm (seconds, not instants).
"""

from __future__ import annotations

from typing import Any, Protocol

import mink
import mujoco
import numpy as np

from graspbench.params import MotionLimits
from graspbench.world.robots import ArmSpec

__all__ = ["IKSolver", "Kinematics", "MotionLimits", "joint_move_duration", "min_jerk", "sample_path",
           "top_down_rotation"]

MIN_JERK_PEAK_VEL = 1.875  # peak / mean velocity of a minimum-jerk profile
MIN_JERK_PEAK_ACC = 5.7735  # peak acceleration x T^2 / distance


def min_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk progress 0 -> 1 for normalised time s in [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


class Kinematics(Protocol):
    """What an ``executor.Executor`` asks of the joints that carry the hand: ``IKSolver`` (an
    arm), or ``free_hand.GantryKinematics`` (the labeller's gantry, in closed form). ``arm``
    has ``velocity_limits`` (rad/s or m/s per joint)."""

    arm: Any

    def solve(self, pos, R, q_init, frame: str = "site:tcp", tol_m: float = 1e-4, tol_rad: float = 1e-3,
              max_iters: int = 200, dt: float = 0.2) -> np.ndarray | None: ...

    def frame_pose(self, q, frame: str = "site:tcp") -> tuple[np.ndarray, np.ndarray]: ...


class IKSolver:
    """Differential IK (mink, daqp) for a site or camera target on an arm.

    ``model``: a MuJoCo model whose configuration is the arm's joint angles alone (``nq`` =
    ``arm.dof``), base at the origin; ``arm``: its spec, whose joint limits (rad) a solution
    must respect.
    """

    def __init__(self, model: mujoco.MjModel, arm: ArmSpec):
        if model.nq != arm.dof:
            raise ValueError(f"IK model has nq = {model.nq}, the {arm.name} arm {arm.dof} joints: "
                             "it must hold the arm's joints only")
        self.model, self.arm = model, arm
        self.lower, self.upper = arm.lower, arm.upper
        self.configuration = mink.Configuration(self.model)
        self.limits = [mink.ConfigurationLimit(self.model, gain=0.9)]
        self._tasks: dict[str, mink.FrameTask] = {}
        self._data = mujoco.MjData(self.model)

    def _task(self, frame: str) -> mink.FrameTask:
        if frame not in self._tasks:
            kind, name = frame.split(":")
            self._tasks[frame] = mink.FrameTask(name, kind, position_cost=1.0, orientation_cost=0.5, lm_damping=1e-3)
        return self._tasks[frame]

    def solve(self, pos, R, q_init, frame: str = "site:tcp", tol_m: float = 1e-4, tol_rad: float = 1e-3,
              max_iters: int = 200, dt: float = 0.2) -> np.ndarray | None:
        """Joint angles (rad) putting ``frame`` at (pos, R) in the arm base frame, or None."""
        task = self._task(frame)
        task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(np.asarray(R, float)), np.asarray(pos, float)))
        q_init = np.asarray(q_init, dtype=float)
        self.configuration.update(q_init)
        tasks = [task]
        for _ in range(max_iters):
            err = task.compute_error(self.configuration)
            if np.linalg.norm(err[:3]) < tol_m and np.linalg.norm(err[3:]) < tol_rad:
                q = self.configuration.q.copy()
                if np.all(q >= self.lower - 1e-6) and np.all(q <= self.upper + 1e-6):
                    return q
                return None
            try:
                v = mink.solve_ik(self.configuration, tasks, dt, solver="daqp", damping=1e-4, limits=self.limits)
            except mink.NoSolutionFound:
                return None
            self.configuration.integrate_inplace(v, dt)
        return None

    def frame_pose(self, q, frame: str = "site:tcp") -> tuple[np.ndarray, np.ndarray]:
        """(position, rotation) of a site or camera for joint angles q, arm base frame."""
        d = self._data
        d.qpos[:] = q
        mujoco.mj_kinematics(self.model, d)
        kind, name = frame.split(":")
        if kind == "site":
            i = self.model.site(name).id
            return d.site_xpos[i].copy(), d.site_xmat[i].reshape(3, 3).copy()
        i = self.model.camera(name).id
        return d.cam_xpos[i].copy(), d.cam_xmat[i].reshape(3, 3).copy()


def joint_move_duration(q0: np.ndarray, q1: np.ndarray, vmax: np.ndarray, limits: MotionLimits,
                        cart_dist: float = 0.0, cart_speed: float | None = None, accel: float | None = None) -> float:
    """Shortest minimum-jerk duration (s) that respects joint, Cartesian and acceleration bounds."""
    t_joint = MIN_JERK_PEAK_VEL * float(np.max(np.abs(q1 - q0) / (vmax * limits.joint_speed_scale)))
    t_cart = MIN_JERK_PEAK_VEL * cart_dist / (cart_speed or limits.free_speed_m_s)
    a = accel or limits.max_accel_m_s2
    t_acc = float(np.sqrt(MIN_JERK_PEAK_ACC * cart_dist / a)) if cart_dist > 0 else 0.0
    return max(t_joint, t_cart, t_acc, limits.min_segment_s)


def sample_path(q_points: np.ndarray, duration: float, dt: float) -> np.ndarray:
    """Joint targets at every control step along waypoints ``q_points`` (K x n), minimum-jerk in
    normalised path length. Returns (steps x n); the last row is the final waypoint."""
    q_points = np.atleast_2d(q_points)
    steps = max(1, int(np.ceil(duration / dt)))
    s = min_jerk(np.arange(1, steps + 1) / steps)
    if len(q_points) == 1:
        return np.repeat(q_points, steps, axis=0)
    seg = np.linalg.norm(np.diff(q_points, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] < 1e-12:
        return np.repeat(q_points[-1:], steps, axis=0)
    x = s * cum[-1]
    return np.column_stack([np.interp(x, cum, q_points[:, j]) for j in range(q_points.shape[1])])


def top_down_rotation(yaw: float) -> np.ndarray:
    """TCP rotation for a top-down grasp: z down, closing axis x at ``yaw`` about world z."""
    c, s = np.cos(yaw), np.sin(yaw)
    x = np.array([c, s, 0.0])
    z = np.array([0.0, 0.0, -1.0])
    y = np.cross(z, x)
    return np.column_stack([x, y, z])
