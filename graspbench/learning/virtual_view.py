"""A virtual top-down camera: an RGB-D observation re-projected as if taken from straight above.

graspbench's networks are trained on the wrist D435i's view from the UR5's home pose: looking
straight down from 0.55 m above the table, 433 px focal length, 300 x 300 px. A fixed oblique
camera (the RM65 cell's Azure Kinect, 40 deg from the vertical) sees the same table foreshortened,
from farther away and from the side. :func:`topdown_observation` re-projects such an observation
into :data:`TRAINING_VIEW` placed above the workspace centre, so a network sees the table at the
geometry it learned; the grasps it finds there are poses in the world
(:func:`graspbench.trial.targets.to_world` through the virtual camera), so nothing maps back
through the real image.

Re-projection: every pixel with depth is back-projected through the camera's K and pose
(OpenCV convention, depth along the optical axis, metres), transformed into the virtual camera
and splatted to its nearest pixel, the nearest point winning (a z-buffer). The virtual view then
has two kinds of holes, both 0 like a sensor's missing depth:

- the gaps between the splats, where the real camera samples the table more coarsely than the
  virtual one: every unseen pixel with a seen one in its 3 x 3 window takes the nearest (to the
  camera) of them, which also fills the 1 px rim of every larger hole;
- the rest of the regions the real camera does not see (behind objects, off its image): left as
  holes, which the network input fills as it fills a sensor's.

Colour follows the same winners. Nothing here moves a camera in the scene: the policy computes
this from its own observation (K, camera pose, table height and workspace are what a calibrated
cell knows).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from graspbench.observation import Observation
from graspbench.world.camera import D435I
from graspbench.world.compose import WRIST_CAMERA_HEIGHT

#: The wrist camera's rotation at the UR5's home pose (world <- camera, OpenCV axes): the image's
#: +u is world -x, +v is world +y, the optical axis points down.
R_WORLD_TOPDOWN = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])


@dataclass(frozen=True)
class VirtualCamera:
    """A pinhole camera looking straight down: ``focal_px``, a ``size_px`` square image and its
    height above the table (m)."""

    focal_px: float
    size_px: int
    height_m: float

    def K(self) -> np.ndarray:
        c = (self.size_px - 1) / 2
        return np.array([[self.focal_px, 0.0, c], [0.0, self.focal_px, c], [0.0, 0.0, 1.0]])

    def pose_above(self, x: float, y: float, table_height: float) -> np.ndarray:
        """T_world_camera of this camera above world point (x, y) on the table."""
        T = np.eye(4)
        T[:3, :3] = R_WORLD_TOPDOWN
        T[:3, 3] = (x, y, table_height + self.height_m)
        return T


#: The view graspbench's weights were trained on: the wrist D435i at the UR5's home pose
#: (58 deg vertical FOV over 480 px, 300 x 300 centre crop, 0.55 m above the table).
TRAINING_VIEW = VirtualCamera(focal_px=D435I.focal_px, size_px=D435I.crop, height_m=WRIST_CAMERA_HEIGHT)


def reproject(depth: np.ndarray, rgb: np.ndarray | None, K: np.ndarray, T_world_camera: np.ndarray,
              K_to: np.ndarray, T_world_to: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray | None]:
    """(size x size depth (m, 0 = unseen), its RGB) of ``depth``/``rgb`` seen from camera
    (``K_to``, ``T_world_to``); rules in the module docstring."""
    v, u = np.nonzero(depth > 0)
    z = depth[v, u].astype(np.float64)
    pts = np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z])
    world = T_world_camera[:3, :3] @ pts + T_world_camera[:3, 3:4]
    T_to_world = np.linalg.inv(T_world_to)
    p = T_to_world[:3, :3] @ world + T_to_world[:3, 3:4]
    ahead = p[2] > 1e-6
    p, u, v = p[:, ahead], u[ahead], v[ahead]
    uu = np.rint(K_to[0, 0] * p[0] / p[2] + K_to[0, 2]).astype(np.int64)
    vv = np.rint(K_to[1, 1] * p[1] / p[2] + K_to[1, 2]).astype(np.int64)
    inside = (uu >= 0) & (uu < size) & (vv >= 0) & (vv < size)
    uu, vv, zz, su, sv = uu[inside], vv[inside], p[2, inside], u[inside], v[inside]
    order = np.argsort(-zz, kind="stable")  # farthest first: the nearest point is written last and wins
    flat = vv[order] * size + uu[order]
    out = np.zeros(size * size)
    out[flat] = zz[order]
    src = np.full(size * size, -1, dtype=np.int64)
    src[flat] = (sv[order] * depth.shape[1] + su[order])
    out, src = out.reshape(size, size), src.reshape(size, size)
    out, src = _fill_single_holes(out, src)
    colour = None
    if rgb is not None:
        colour = np.zeros((size, size, 3), dtype=np.uint8)
        seen = src >= 0
        colour[seen] = rgb.reshape(-1, 3)[src[seen]]
    return out.astype(np.float32), colour


def _fill_single_holes(d: np.ndarray, src: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each unseen pixel with a seen neighbour (3 x 3) takes the depth and source of the nearest
    (to the camera) of them."""
    h, w = d.shape
    best = np.where(d > 0, d, np.inf)
    pad = np.pad(best, 1, constant_values=np.inf)
    pads = np.pad(src, 1, constant_values=-1)
    nd, ns = np.full((h, w), np.inf), np.full((h, w), -1, dtype=np.int64)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            cand = pad[1 + dy:1 + dy + h, 1 + dx:1 + dx + w]
            better = cand < nd
            nd = np.where(better, cand, nd)
            ns = np.where(better, pads[1 + dy:1 + dy + h, 1 + dx:1 + dx + w], ns)
    hole = (d <= 0) & np.isfinite(nd)
    return np.where(hole, nd, d), np.where(hole, ns, src)


#: What a weights file expects to see (its ``view``): "topdown", the training view (a camera that
#: is not one is re-projected into it), or "camera", the camera's own image as it is.
VIEWS = ("topdown", "camera")


def view_of(meta: dict, default: str = "camera") -> str:
    """The view a weights file expects: its ``view``, else ``default`` (the learned policies pass
    "topdown" for the weights graspbench ships, trained on the wrist camera's view before files
    recorded it; any other file without a view runs in the camera's own image)."""
    v = meta.get("view", default)
    if v not in VIEWS:
        raise ValueError(f"unknown view {v!r}; known: {', '.join(VIEWS)}")
    return v


def is_view_of(obs: Observation, camera: VirtualCamera = TRAINING_VIEW, tilt_deg: float = 2.0,
               height_tol: float = 0.05, focal_tol: float = 0.01) -> bool:
    """Whether ``obs`` was already taken from ``camera``'s geometry: its optical axis within
    ``tilt_deg`` of straight down, its height above the table within ``height_tol`` (relative) of
    ``camera.height_m``, its focal length within ``focal_tol`` and its image the same size."""
    axis = np.asarray(obs.T_world_camera, float)[:3, 2]
    tilt = np.degrees(np.arccos(np.clip(-axis[2] / np.linalg.norm(axis), -1.0, 1.0)))
    height = float(obs.T_world_camera[2, 3]) - float(obs.table_height)
    return bool(tilt <= tilt_deg and abs(height - camera.height_m) <= height_tol * camera.height_m
                and abs(float(obs.K[0, 0]) - camera.focal_px) <= focal_tol * camera.focal_px
                and obs.depth.shape == (camera.size_px, camera.size_px))


def topdown_observation(obs: Observation, camera: VirtualCamera = TRAINING_VIEW) -> Observation:
    """``obs`` as ``camera`` would see it from straight above the workspace centre: a new
    Observation (depth, RGB, K, camera pose), its table, workspace and gripper unchanged."""
    x, y = (np.asarray(obs.workspace_min[:2], float) + np.asarray(obs.workspace_max[:2], float)) / 2
    T = camera.pose_above(float(x), float(y), float(obs.table_height))
    K = camera.K()
    depth, rgb = reproject(obs.depth, obs.rgb, obs.K, obs.T_world_camera, K, T, camera.size_px)
    return replace(obs, rgb=rgb if rgb is not None else np.zeros((camera.size_px,) * 2 + (3,), np.uint8),
                   depth=depth, K=K, T_world_camera=T)


def in_training_view(obs: Observation) -> Observation:
    """What a ``view=topdown`` network sees of ``obs``: ``obs`` itself where it already is the
    training view (:func:`is_view_of`), else its :func:`topdown_observation`."""
    return obs if is_view_of(obs) else topdown_observation(obs)
