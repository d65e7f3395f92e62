"""What a policy sees: one RGB-D capture plus the scene facts a real cell would know.

Frames and units
----------------
- World frame: z up, origin at the arm base, which stands on the table top; metres.
- Camera frame (OpenCV convention): x right in the image, y down in the image, z forward along
  the optical axis. ``T_world_camera`` maps camera-frame points to the world frame.
- Pixel (u, v): u is the column, v the row, origin at the top-left pixel's centre.
- ``depth[v, u]`` is the distance along the optical axis (camera z) in metres; 0 marks a
  missing measurement (a hole), as on a real depth sensor.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from graspbench.gripper_spec import DEFAULT_GRIPPER


@dataclass(frozen=True)
class ObjectTruth:
    """Privileged ground truth for one object (oracle policies only).

    ``position`` (m) and ``quat_wxyz`` give the object frame in the world. ``parts`` are the
    object's convex parts as vertex arrays (N_i x 3, metres, object frame).
    """

    name: str
    category: str
    position: np.ndarray
    quat_wxyz: np.ndarray
    parts: tuple[np.ndarray, ...]
    mass_kg: float
    friction: float


@dataclass(frozen=True)
class Observation:
    """One capture. ``ground_truth`` is None unless the policy declares it needs it.

    ``rgb`` is rendered only for policies whose ``inputs`` include "rgb" (it costs most of the
    capture time); for depth-only policies it is an all-zero image of the same size.
    """

    rgb: np.ndarray  # H x W x 3 uint8
    depth: np.ndarray  # H x W float32, metres along the optical axis, 0 = missing
    K: np.ndarray  # 3 x 3 intrinsics (pixels)
    T_world_camera: np.ndarray  # 4 x 4, camera (OpenCV) frame -> world
    table_height: float  # world z of the table top (m)
    workspace_min: np.ndarray  # (3,) world-frame lower corner of the graspable workspace (m)
    workspace_max: np.ndarray  # (3,) world-frame upper corner (m)
    gripper_max_width: float = DEFAULT_GRIPPER.stroke_m  # widest opening (m); the trial passes its gripper's
    ground_truth: tuple[ObjectTruth, ...] | None = field(default=None)

    @property
    def height(self) -> int:
        return int(self.depth.shape[0])

    @property
    def width(self) -> int:
        return int(self.depth.shape[1])

    def backproject(self, u: float, v: float, depth: float) -> np.ndarray:
        """World point (m) of pixel (u, v) at ``depth`` metres along the optical axis."""
        return backproject(self.K, self.T_world_camera, u, v, depth)


def backproject(K: np.ndarray, T_world_camera: np.ndarray, u: float, v: float, depth: float) -> np.ndarray:
    """X_w = R_wc (d K^-1 [u v 1]^T) + t_wc (Duan et al. 2025 eq. 8)."""
    p_cam = depth * np.linalg.solve(K, np.array([u, v, 1.0]))
    return T_world_camera[:3, :3] @ p_cam + T_world_camera[:3, 3]


def project(K: np.ndarray, T_world_camera: np.ndarray, p_world: np.ndarray) -> np.ndarray:
    """Pixel (u, v) and depth (m) of world points ``p_world`` (N x 3) -> N x 3 array [u, v, d]."""
    p_world = np.atleast_2d(p_world)
    R, t = T_world_camera[:3, :3], T_world_camera[:3, 3]
    p_cam = (p_world - t) @ R  # R^T (p - t), row-wise
    uvw = p_cam @ K.T
    d = p_cam[:, 2]
    return np.column_stack([uvw[:, 0] / d, uvw[:, 1] / d, d])
