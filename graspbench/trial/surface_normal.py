"""The RGB-D fusion paper's execution-time pose refinement: the approach along the local surface normal (its eq. 21).

``surface_normal(obs, u, v)``: the points of the observation's depth image around pixel (u, v)
(a (2 r + 1)^2 window, r = ``radius_px``; only the pixels within ``surface_tol_m`` of the robust
depth at the centre, :func:`graspbench.trial.targets.robust_depth`, so the table behind an edge is
left out), back-projected to the world; their covariance Sigma = 1/N sum (X - mean)(X - mean)^T;
the eigenvector of its smallest eigenvalue is the normal, turned to face the camera. None when
fewer than ``MIN_POINTS`` points remain.

``tilt_to_normal(target, normal, max_tilt_rad, table_height)``: the top-down ``GraspTarget`` of an
image grasp turned so that it approaches against the normal (z = -n): the rotation taking world
-z onto -n, its angle capped at ``max_tilt_rad`` (the RGB-D fusion paper gives no cap; a parallel jaw tilted
far from the vertical on a table reaches into it), applied to the target's orientation (the
closing axis turns with it) and to its position about the surface point under the grasp centre,
so the TCP stays as deep below the surface along the new approach as it was along the vertical.
Then, if a corner of a finger pad at the commanded opening would lie lower than
``TABLE_CLEARANCE_M`` above the table, the TCP backs off along the approach until none does. A
normal within ``MIN_TILT_RAD`` of the vertical (depth noise on a flat top), or a cap below it,
leaves the target as it is (top-down, so the trial may still turn the symmetric jaw by pi towards the wrist's home).

Units: metres, radians; world frame z up.
"""

from __future__ import annotations

import math

import numpy as np

from graspbench.gripper_spec import DEFAULT_GRIPPER, GripperSpec
from graspbench.observation import Observation
from graspbench.params import TABLE_CLEARANCE_M
from graspbench.trial.targets import GraspTarget, InvalidPrediction, robust_depth

RADIUS_PX = 7
SURFACE_TOL_M = 0.01
MIN_POINTS = 10
#: A normal closer than this to the vertical (rad) is taken as vertical.
MIN_TILT_RAD = math.radians(5.0)


def surface_normal(obs: Observation, u: float, v: float, radius_px: int = RADIUS_PX,
                   surface_tol_m: float = SURFACE_TOL_M) -> np.ndarray | None:
    """Unit world-frame normal (3,) of the surface seen at pixel (u, v), facing the camera, or None."""
    depth = obs.depth
    h, w = depth.shape
    iu, iv = int(round(u)), int(round(v))
    if not (0 <= iu < w and 0 <= iv < h):
        return None
    try:
        d0 = robust_depth(depth, u, v)
    except InvalidPrediction:  # no valid depth near the pixel
        return None
    y0, y1, x0, x1 = max(0, iv - radius_px), min(h, iv + radius_px + 1), max(0, iu - radius_px), min(w, iu + radius_px + 1)
    win = depth[y0:y1, x0:x1].astype(np.float64)
    vv, uu = np.mgrid[y0:y1, x0:x1]
    keep = np.isfinite(win) & (win > 0) & (np.abs(win - d0) <= surface_tol_m)
    if keep.sum() < MIN_POINTS:
        return None
    pix = np.stack([uu[keep], vv[keep], np.ones(int(keep.sum()))]).astype(np.float64)
    p_cam = np.linalg.solve(obs.K, pix) * win[keep]
    pts = (obs.T_world_camera[:3, :3] @ p_cam).T + obs.T_world_camera[:3, 3]
    centred = pts - pts.mean(axis=0)
    sigma = centred.T @ centred / len(pts)
    _, vecs = np.linalg.eigh(sigma)  # ascending eigenvalues
    n = vecs[:, 0]
    to_camera = obs.T_world_camera[:3, 3] - pts.mean(axis=0)
    return -n if n @ to_camera < 0 else n


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    k = axis / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def tilt_to_normal(target: GraspTarget, normal: np.ndarray, max_tilt_rad: float, table_height: float,
                   gripper: GripperSpec = DEFAULT_GRIPPER) -> GraspTarget:
    """``target`` (top-down) turned to approach against ``normal``, the tilt capped at ``max_tilt_rad``,
    backed off along the approach where a pad would reach below the table (module docstring)."""
    down = np.array([0.0, 0.0, -1.0])
    approach = -np.asarray(normal, dtype=np.float64)
    approach /= np.linalg.norm(approach)
    axis = np.cross(down, approach)
    s, c = float(np.linalg.norm(axis)), float(down @ approach)
    tilt = math.atan2(s, c)
    angle = min(tilt, max_tilt_rad)
    if angle < MIN_TILT_RAD or tilt > math.pi / 2:  # (nearly) vertical, or a normal facing down: keep the target
        return target
    turn = _axis_angle(axis, angle)
    R = turn @ target.R_world_tcp
    pivot = np.array([target.position[0], target.position[1], target.surface_z])
    position = pivot + turn @ (np.asarray(target.position) - pivot)
    lowest = min(_pad_corners_z(position, R, target.width_m, gripper))
    deficit = table_height + TABLE_CLEARANCE_M - lowest
    if deficit > 0:  # back off along the approach (its z component is negative)
        position = position - R[:, 2] * (deficit / -R[2, 2])
    return GraspTarget(position=position, R_world_tcp=R, width_m=target.width_m, quality=target.quality,
                       surface_z=target.surface_z)


def _pad_corners_z(position: np.ndarray, R: np.ndarray, width_m: float, gripper: GripperSpec) -> list[float]:
    """World z (m) of the eight lower corners of the two pads (their tips, outer and inner faces) of
    a jaw open to ``width_m`` with its TCP at ``position``, orientation ``R``."""
    x, y, z = R[:, 0], R[:, 1], R[:, 2]
    tip = position + gripper.fingertip_below_tcp_m * z
    out = []
    for sx in (-1.0, 1.0):
        for across in (width_m / 2, width_m / 2 + gripper.pad_thickness_m):
            for sy in (-1.0, 1.0):
                out.append(float((tip + sx * across * x + sy * gripper.pad_width_m / 2 * y)[2]))
    return out


def tilt_angle(R_world_tcp: np.ndarray) -> float:
    """Angle (rad) between a TCP's approach axis (its z column) and world -z."""
    return float(math.acos(np.clip(-R_world_tcp[2, 2], -1.0, 1.0)))
