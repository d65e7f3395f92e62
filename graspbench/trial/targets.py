"""Where a pixel becomes a pose: policy output -> TCP target in the world (Duan et al. 2025 eq. 8).

``to_world`` turns one :class:`~graspbench.policies.api.ImageGrasp` or
:class:`~graspbench.policies.api.PoseGrasp` into a :class:`GraspTarget`, or raises
:class:`InvalidPrediction` (recorded as the ``invalid_prediction`` failure).

Frames and units: world frame z up (metres); camera frame OpenCV (x right, y down, z along the
optical axis); pixels (u = column, v = row) only for image-plane grasps; angles in radians.

Validation (any failure raises ``InvalidPrediction`` with a message)
  - the grasp is an ``ImageGrasp`` or a ``PoseGrasp``;
  - quality (both kinds) is a finite real number in [0, 1] (a confidence, not a logit);
  - ImageGrasp: u, v, angle, width_px and quality are finite real numbers; the pixel (u, v)
    lies inside the image, i.e. -0.5 <= u < W - 0.5 and -0.5 <= v < H - 0.5 (pixel centres at
    integers); width_px > 0;
  - PoseGrasp: T_world_tcp is a finite 4x4 matrix whose rotation block is orthonormal
    (|R^T R - I| <= 1e-4) with det +1 and whose last row is [0, 0, 0, 1]; width_m is finite
    and > 0.

ImageGrasp -> GraspTarget
  1. depth d = ``robust_depth(depth, u, v)``: in a (2r+1)^2 window (r = 3) about the rounded
     pixel, the 10th percentile p of the valid (finite, > 0) depths picks the nearest surface,
     so a centre pixel on an object edge takes the object, not the table behind it; d is the
     median of the valid depths <= p + 1 cm (that surface's pixels), so a surface tilted to
     the camera or per-pixel noise does not bias d towards the camera as a bare percentile
     would. When every pixel in the window is a hole the window doubles (r, 2r, 4r, ...) up
     to 24 px; if still nothing is valid the prediction is invalid.
  2. The centre is back-projected, X_w = R_wc (d K^-1 [u v 1]^T) + t_wc; ``surface_z`` is its
     world z.
  3. Closing axis x: the horizontal world direction whose image through (u, v) is the line at
     ``angle``, i.e. the intersection of the horizontal plane through the grasp point with
     the plane spanned by the camera centre and that image line. For a camera looking
     straight down it is the camera-frame direction (cos angle, sin angle, 0) (square pixels)
     rotated into the world; for a tilted camera, rotating (cos, sin, 0) and flattening it
     onto the horizontal plane ignores foreshortening and perspective and is off by up to
     10 / 26 / 33 deg at 15 / 30 / 35 deg tilt (300 px image, fx 340), so the exact
     construction is used. The approach axis z is world -z, so the target is
     top-down whatever the camera tilt; if the image line is the horizon (no horizontal
     direction projects onto it) the prediction is invalid. Because the jaw is symmetric, x
     is flipped if needed so that its world x component is >= 0 (yaw in (-pi/2, pi/2]);
     angle and angle + pi give the same target. y = z cross x.
  4. Width: the two ends of the image jaw line (u, v) +- width_px/2 (cos angle, sin angle) are
     back-projected onto the horizontal plane z = surface_z and width_m is their distance (for a
     camera looking straight down, width_px * d / f; for a tilted camera it undoes the
     foreshortening); the commanded opening is min(width_m + width_margin_m, obs.gripper_max_width).
  5. TCP height: z = surface_z - min(grasp_depth_m, 0.5 (surface_z - table_height)), but never
     below table_height + fingertip_below_tcp_m + 0.002 (fingertips are not driven into the
     table). x, y are those of the back-projected centre.

PoseGrasp -> GraspTarget
  The pose is kept as given (position = translation, R_world_tcp = rotation block); the width
  is treated like the image grasp's: min(width_m + width_margin_m, obs.gripper_max_width).
  ``surface_z`` is read from the depth image at the pixel the TCP projects to (robust depth,
  back-projected); when that pixel is outside the image, behind the camera or has no valid
  depth nearby, ``surface_z`` is the TCP's own z.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from graspbench.errors import GraspbenchError
from graspbench.gripper_spec import DEFAULT_GRIPPER
from graspbench.observation import Observation, project
from graspbench.params import TABLE_CLEARANCE_M, TrialParams
from graspbench.policies.api import Grasp, ImageGrasp, PoseGrasp

_ROT_TOL = 1e-4


class InvalidPrediction(GraspbenchError, ValueError):
    """A policy output that cannot be turned into a grasp (NaN, outside the image, ...)."""


@dataclass(frozen=True)
class GraspTarget:
    """A TCP target in the world frame.

    ``position`` (3,) TCP position (m, world); ``R_world_tcp`` 3x3 with columns x = closing
    axis, y = z cross x, z = approach direction (world -z for a top-down grasp); ``width_m``
    the jaw opening to command before the approach (m, already clipped to [0, max]);
    ``quality`` the policy's confidence; ``surface_z`` the world z of the surface under the
    grasp centre (m).
    """

    position: np.ndarray
    R_world_tcp: np.ndarray
    width_m: float
    quality: float
    surface_z: float

    @property
    def yaw(self) -> float:
        """Rotation of the closing axis about world z (rad), atan2(x_y, x_x)."""
        return float(math.atan2(self.R_world_tcp[1, 0], self.R_world_tcp[0, 0]))

    @property
    def T_world_tcp(self) -> np.ndarray:
        """4x4 homogeneous pose of the TCP in the world (m)."""
        T = np.eye(4)
        T[:3, :3] = self.R_world_tcp
        T[:3, 3] = self.position
        return T


def _finite_float(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
        raise InvalidPrediction(f"{name} must be a real number, got {type(value).__name__}")
    out = float(value)
    if not math.isfinite(out):
        raise InvalidPrediction(f"{name} is not finite ({out})")
    return out


def _quality(value: object) -> float:
    """The grasp's confidence: a finite real number in [0, 1]."""
    q = _finite_float(value, "quality")
    if not 0.0 <= q <= 1.0:
        raise InvalidPrediction(f"quality must be in [0, 1], got {q}")
    return q


def robust_depth(
    depth: np.ndarray,
    u: float,
    v: float,
    radius_px: int = 3,
    *,
    percentile: float = 10.0,
    surface_tol_m: float = 0.01,
    max_radius_px: int = 24,
) -> float:
    """Depth (m, along the optical axis) of the nearest surface around pixel (u, v).

    Among the valid (finite, > 0) depths in the (2r+1)^2 window about the rounded pixel, the
    ``percentile``-th percentile p picks the nearest surface; the result is the median of the
    depths <= p + ``surface_tol_m`` (that surface's pixels), which removes the bias a bare low
    percentile has on a surface tilted to the camera or under per-pixel noise. r starts at
    ``radius_px`` and doubles while the window holds only holes, up to ``max_radius_px``.
    Raises ``InvalidPrediction`` if no valid depth is found or the pixel is outside the image.
    """
    h, w = depth.shape[:2]
    iu, iv = int(round(u)), int(round(v))
    if not (0 <= iu < w and 0 <= iv < h):
        raise InvalidPrediction(f"pixel ({u:.1f}, {v:.1f}) is outside the {w}x{h} image")
    r = max(int(radius_px), 0)
    while True:
        win = depth[max(iv - r, 0) : iv + r + 1, max(iu - r, 0) : iu + r + 1]
        vals = win[np.isfinite(win) & (win > 0)]
        if vals.size:
            near = float(np.percentile(vals, percentile, method="lower"))
            return float(np.median(vals[vals <= near + surface_tol_m]))
        if r >= max_radius_px:
            break
        r = min(max(2 * r, 1), max_radius_px)
    raise InvalidPrediction(f"no valid depth within {max_radius_px} px of ({u:.1f}, {v:.1f})")


def closing_axis_from_image_angle(
    K: np.ndarray, T_world_camera: np.ndarray, u: float, v: float, angle: float
) -> np.ndarray:
    """Horizontal unit closing axis (world, (3,)) whose image through pixel (u, v) has ``angle``.

    The image line through (u, v) at ``angle`` (rad, +u towards +v) and the camera centre span
    a plane with normal n = r(u, v) x r(u + cos, v + sin) (r = K^-1 [u v 1], rotated to the
    world); the horizontal line through the grasp point in that plane has direction n x e_z.
    For a camera looking straight down this is the camera direction (cos/fx, sin/fy, 0). The
    sign is chosen with x >= 0 (a jaw is symmetric). Raises ``InvalidPrediction`` when the
    image line is the horizon (no horizontal direction projects onto it).
    """
    Kinv = np.linalg.inv(K)
    r0 = Kinv @ np.array([u, v, 1.0])
    r1 = Kinv @ np.array([u + math.cos(angle), v + math.sin(angle), 1.0])
    n = T_world_camera[:3, :3] @ np.cross(r0, r1)
    n /= np.linalg.norm(n)
    d = np.array([n[1], -n[0], 0.0])  # n x e_z
    norm = float(np.linalg.norm(d))
    if norm < 1e-3:
        raise InvalidPrediction("the image closing line is the horizon: no horizontal closing axis projects onto it")
    d /= norm
    if d[0] < -1e-12 or (abs(d[0]) <= 1e-12 and d[1] < 0):
        d = -d
    d[np.abs(d) < 1e-15] = 0.0
    return d


def image_angle_from_closing_axis(
    K: np.ndarray, T_world_camera: np.ndarray, point_world: np.ndarray, axis_world: np.ndarray
) -> float:
    """Image angle (rad, in [0, pi)) of the world line through ``point_world`` along ``axis_world``.

    Inverse of :func:`closing_axis_from_image_angle` at the pixel ``point_world`` projects to:
    the line's image is the line through the projections of the point and of the point moved
    1 cm along the axis. Raises ``ValueError`` if either lies behind the camera.
    """
    p = np.asarray(point_world, dtype=float)
    a = np.asarray(axis_world, dtype=float)
    uvd = project(K, T_world_camera, np.stack([p, p + 0.01 * a / np.linalg.norm(a)]))
    if np.any(uvd[:, 2] <= 0):
        raise ValueError("grasp point or axis behind the camera")
    du, dv = uvd[1, :2] - uvd[0, :2]
    return float(math.atan2(dv, du) % math.pi)


def _top_down_rotation(x_axis: np.ndarray) -> np.ndarray:
    z = np.array([0.0, 0.0, -1.0])
    y = np.cross(z, x_axis)
    return np.column_stack([x_axis, y, z])


def _check_pose(T: object) -> np.ndarray:
    try:
        T = np.asarray(T, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidPrediction(f"T_world_tcp is not numeric: {exc}") from None
    if T.shape != (4, 4):
        raise InvalidPrediction(f"T_world_tcp must be 4x4, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise InvalidPrediction("T_world_tcp has non-finite entries")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise InvalidPrediction(f"T_world_tcp last row must be [0 0 0 1], got {T[3]}")
    R = T[:3, :3]
    err = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if err > _ROT_TOL:
        raise InvalidPrediction(f"T_world_tcp rotation is not orthonormal (max |R^T R - I| = {err:.2e})")
    det = float(np.linalg.det(R))
    if det < 0:
        raise InvalidPrediction(f"T_world_tcp rotation is a reflection (det = {det:.3f})")
    return T


def _commanded_width(width_m: float, margin_m: float, max_width_m: float) -> float:
    return float(min(max(width_m + margin_m, 0.0), max_width_m))


def to_world(
    grasp: Grasp,
    obs: Observation,
    *,
    grasp_depth_m: float = TrialParams.grasp_depth_m,
    fingertip_below_tcp_m: float = DEFAULT_GRIPPER.fingertip_below_tcp_m,
    width_margin_m: float = TrialParams.width_margin_m,
) -> GraspTarget:
    """World-frame TCP target of a policy's grasp (rules in the module docstring).

    ``grasp_depth_m``: how far below the surface the TCP goes (m); ``fingertip_below_tcp_m``:
    how far the fingertips reach below the TCP (m); ``width_margin_m``: clearance added to the
    predicted opening (m). Raises ``InvalidPrediction``.
    """
    if isinstance(grasp, ImageGrasp):
        return _image_to_world(grasp, obs, grasp_depth_m, fingertip_below_tcp_m, width_margin_m)
    if isinstance(grasp, PoseGrasp):
        return _pose_to_world(grasp, obs, width_margin_m)
    raise InvalidPrediction(f"expected ImageGrasp or PoseGrasp, got {type(grasp).__name__}")


def _image_to_world(
    g: ImageGrasp, obs: Observation, grasp_depth_m: float, fingertip_below_tcp_m: float, width_margin_m: float
) -> GraspTarget:
    u = _finite_float(g.u, "u")
    v = _finite_float(g.v, "v")
    angle = _finite_float(g.angle, "angle")
    width_px = _finite_float(g.width_px, "width_px")
    quality = _quality(g.quality)
    if not (-0.5 <= u < obs.width - 0.5 and -0.5 <= v < obs.height - 0.5):
        raise InvalidPrediction(f"pixel ({u:.1f}, {v:.1f}) is outside the {obs.width}x{obs.height} image")
    if width_px <= 0:
        raise InvalidPrediction(f"width_px must be > 0, got {width_px}")

    d = robust_depth(obs.depth, u, v)
    centre = obs.backproject(u, v, d)
    surface_z = float(centre[2])
    x_axis = closing_axis_from_image_angle(obs.K, obs.T_world_camera, u, v, angle)

    width_m = _width_on_plane(obs, u, v, angle, width_px, surface_z, d)
    table = float(obs.table_height)
    z = surface_z - min(grasp_depth_m, 0.5 * (surface_z - table))
    z = max(z, table + fingertip_below_tcp_m + TABLE_CLEARANCE_M)
    return GraspTarget(
        position=np.array([centre[0], centre[1], z]),
        R_world_tcp=_top_down_rotation(x_axis),
        width_m=_commanded_width(width_m, width_margin_m, obs.gripper_max_width),
        quality=quality,
        surface_z=surface_z,
    )


def _width_on_plane(obs: Observation, u: float, v: float, angle: float, width_px: float, plane_z: float,
                    depth: float) -> float:
    """Metric jaw opening (m): the two ends of the image jaw line, back-projected onto the
    horizontal plane z = ``plane_z`` through the grasp point. For a camera looking straight
    down this is width_px x depth / f; for a tilted one it undoes the foreshortening. Falls
    back to width_px x depth / f when an end's ray does not meet the plane in front."""
    Kinv = np.linalg.inv(obs.K)
    R, t = obs.T_world_camera[:3, :3], obs.T_world_camera[:3, 3]
    half = 0.5 * width_px * np.array([math.cos(angle), math.sin(angle)])
    ends = []
    for sign in (-1.0, 1.0):
        ray = R @ (Kinv @ np.array([u + sign * half[0], v + sign * half[1], 1.0]))
        if abs(ray[2]) < 1e-9:
            break
        s = (plane_z - t[2]) / ray[2]
        if s <= 0:
            break
        ends.append(t + s * ray)
    if len(ends) == 2:
        return float(np.linalg.norm(ends[1] - ends[0]))
    return width_px * depth / (0.5 * (float(obs.K[0, 0]) + float(obs.K[1, 1])))


def _pose_to_world(g: PoseGrasp, obs: Observation, width_margin_m: float) -> GraspTarget:
    T = _check_pose(g.T_world_tcp)
    width_m = _finite_float(g.width_m, "width_m")
    quality = _quality(g.quality)
    if width_m <= 0:
        raise InvalidPrediction(f"width_m must be > 0, got {width_m}")
    position = T[:3, 3].copy()
    surface_z = float(position[2])
    u, v, dz = project(obs.K, obs.T_world_camera, position[None, :])[0]
    if dz > 0 and -0.5 <= u < obs.width - 0.5 and -0.5 <= v < obs.height - 0.5:
        try:
            d = robust_depth(obs.depth, u, v)
            surface_z = float(obs.backproject(u, v, d)[2])
        except InvalidPrediction:
            pass
    return GraspTarget(
        position=position,
        R_world_tcp=T[:3, :3].copy(),
        width_m=_commanded_width(width_m, width_margin_m, obs.gripper_max_width),
        quality=quality,
        surface_z=surface_z,
    )
