"""Synthetic Observations for tests: a pinhole camera over a table with boxes and cylinders.

Depth is ray-cast analytically (no MuJoCo): every pixel's ray is intersected with the table
plane, each box (slab test in the box frame) and each vertical cylinder (top disk + side); the
nearest hit wins. Frames and units as in ``graspbench.observation``: world z up, metres;
camera frame OpenCV; depth in metres along the optical axis, 0 = no hit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from graspbench.observation import Observation

TABLE_Z = 0.20  # table top, world z (m)
WS_CENTRE = np.array([0.50, 0.0])  # workspace centre on the table, world x-y (m)
WS_SIZE = 0.30  # workspace cube edge (m), as the VGN protocol
IMAGE = 300  # square image side (px), Duan et al.'s crop
FOCAL = 340.0  # px; about a D435 depth stream (87 deg HFOV at 640 px) cropped to 300 x 300
CAM_HEIGHT = 0.55  # camera above the table for the top-down view (m)


@dataclass(frozen=True)
class Box:
    """Box standing on the table: centre (x, y) world (m), size (lx, ly, h) (m), yaw (rad)."""

    x: float
    y: float
    lx: float
    ly: float
    h: float
    yaw: float = 0.0


@dataclass(frozen=True)
class Cylinder:
    """Upright cylinder on the table: axis at (x, y) world (m), radius and height (m)."""

    x: float
    y: float
    radius: float
    h: float


def intrinsics(width: int = IMAGE, height: int = IMAGE, fx: float = FOCAL, fy: float | None = None) -> np.ndarray:
    """3x3 pinhole intrinsics (px) with the principal point at the image centre."""
    fy = fx if fy is None else fy
    return np.array([[fx, 0.0, (width - 1) / 2.0], [0.0, fy, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = np.array([1.0, 0.0, 0.0])) -> np.ndarray:
    """4x4 T_world_camera of an OpenCV camera at ``eye`` looking at ``target`` (world, m).

    ``up`` is the world direction that appears towards the top of the image (image -v).
    """
    eye, target, up = (np.asarray(a, dtype=float) for a in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    y = -(up - np.dot(up, z) * z)
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye
    return T


def top_down_camera(height: float = CAM_HEIGHT, centre: np.ndarray = WS_CENTRE) -> np.ndarray:
    """T_world_camera looking straight down at ``centre`` from ``height`` m above the table."""
    eye = np.array([centre[0], centre[1], TABLE_Z + height])
    return look_at(eye, np.array([centre[0], centre[1], TABLE_Z]))


def tilted_camera(tilt_deg: float = 30.0, distance: float = 0.6, azimuth_deg: float = 180.0) -> np.ndarray:
    """T_world_camera ``tilt_deg`` from vertical, ``distance`` m from the workspace centre.

    The camera sits towards world direction (cos az, sin az) from the centre and looks at it.
    """
    t, a = math.radians(tilt_deg), math.radians(azimuth_deg)
    target = np.array([WS_CENTRE[0], WS_CENTRE[1], TABLE_Z])
    eye = target + distance * np.array([math.sin(t) * math.cos(a), math.sin(t) * math.sin(a), math.cos(t)])
    up = np.array([-math.cos(a), -math.sin(a), 0.0]) if tilt_deg > 1e-6 else np.array([1.0, 0.0, 0.0])
    return look_at(eye, target, up)


def _hit_box(o: np.ndarray, d: np.ndarray, b: Box) -> np.ndarray:
    c, s = math.cos(b.yaw), math.sin(b.yaw)
    Rt = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # world -> box frame
    ob = Rt @ (o - np.array([b.x, b.y, TABLE_Z]))
    db = d @ Rt.T
    lo = np.array([-b.lx / 2, -b.ly / 2, 0.0])
    hi = np.array([b.lx / 2, b.ly / 2, b.h])
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - ob) / db
        t2 = (hi - ob) / db
    tmin = np.nanmax(np.minimum(t1, t2), axis=1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=1)
    hit = (tmax >= tmin) & (tmin > 0)
    return np.where(hit, tmin, np.inf)


def _hit_cylinder(o: np.ndarray, d: np.ndarray, cyl: Cylinder) -> np.ndarray:
    top = TABLE_Z + cyl.h
    best = np.full(d.shape[0], np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        st = (top - o[2]) / d[:, 2]
    px = o[0] + st * d[:, 0] - cyl.x
    py = o[1] + st * d[:, 1] - cyl.y
    ok = (st > 0) & (px**2 + py**2 <= cyl.radius**2)
    best = np.where(ok, st, best)
    ox, oy = o[0] - cyl.x, o[1] - cyl.y
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    bq = 2 * (ox * d[:, 0] + oy * d[:, 1])
    cq = ox**2 + oy**2 - cyl.radius**2
    disc = bq**2 - 4 * a * cq
    with np.errstate(divide="ignore", invalid="ignore"):
        ss = (-bq - np.sqrt(np.maximum(disc, 0.0))) / (2 * a)
    zs = o[2] + ss * d[:, 2]
    ok = (disc >= 0) & (a > 1e-12) & (ss > 0) & (zs >= TABLE_Z) & (zs <= top)
    return np.where(ok & (ss < best), ss, best)


def render_depth(K: np.ndarray, T_world_camera: np.ndarray, width: int, height: int, shapes) -> np.ndarray:
    """H x W float32 depth (m along the optical axis) of the table plane plus ``shapes``."""
    u, v = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    rays = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], axis=1) @ np.linalg.inv(K).T  # z = 1
    R, o = T_world_camera[:3, :3], T_world_camera[:3, 3]
    d = rays @ R.T  # world direction per pixel, scaled so camera-frame z = 1
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (TABLE_Z - o[2]) / d[:, 2]
    best = np.where(s > 0, s, np.inf)
    for sh in shapes:
        hit = _hit_box(o, d, sh) if isinstance(sh, Box) else _hit_cylinder(o, d, sh)
        best = np.minimum(best, hit)
    depth = np.where(np.isfinite(best), best, 0.0)  # ray parameter = camera z since ray z = 1
    return depth.reshape(height, width).astype(np.float32)


def make_observation(
    shapes=(),
    *,
    T_world_camera: np.ndarray | None = None,
    K: np.ndarray | None = None,
    width: int = IMAGE,
    height: int = IMAGE,
    depth: np.ndarray | None = None,
) -> Observation:
    """Observation of ``shapes`` on the table (default: the top-down camera, 300 x 300)."""
    T = top_down_camera() if T_world_camera is None else T_world_camera
    K = intrinsics(width, height) if K is None else K
    if depth is None:
        depth = render_depth(K, T, width, height, shapes)
    ws_min = np.array([WS_CENTRE[0] - WS_SIZE / 2, WS_CENTRE[1] - WS_SIZE / 2, TABLE_Z])
    ws_max = np.array([WS_CENTRE[0] + WS_SIZE / 2, WS_CENTRE[1] + WS_SIZE / 2, TABLE_Z + WS_SIZE])
    gray = np.clip(255 * (1.0 - depth / max(float(depth.max()), 1e-6)), 0, 255).astype(np.uint8)
    return Observation(
        rgb=np.repeat(gray[:, :, None], 3, axis=2),
        depth=depth,
        K=K,
        T_world_camera=T,
        table_height=TABLE_Z,
        workspace_min=ws_min,
        workspace_max=ws_max,
    )


def box_short_axis(b: Box) -> np.ndarray:
    """Unit world-frame direction (x, y) of the box's shorter horizontal side."""
    c, s = math.cos(b.yaw), math.sin(b.yaw)
    return np.array([-s, c]) if b.ly <= b.lx else np.array([c, s])


def axis_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (deg, in [0, 90]) between two undirected 2D/3D axes."""
    a, b = np.asarray(a, float)[:2], np.asarray(b, float)[:2]
    c = abs(float(np.dot(a, b))) / (np.linalg.norm(a) * np.linalg.norm(b))
    return math.degrees(math.acos(min(c, 1.0)))
