"""Pictures: a scene's observation (RGB | depth | overview) and a trial's keyframes, as PNG."""

from __future__ import annotations

from pathlib import Path

import cv2
import mujoco
import numpy as np

from graspbench.observation import project


def depth_to_colour(depth: np.ndarray) -> np.ndarray:
    """Depth (m, 0 = hole) as an RGB uint8 image (near = bright), holes black."""
    valid = depth > 0
    out = np.zeros(depth.shape + (3,), dtype=np.uint8)
    if valid.any():
        lo, hi = np.percentile(depth[valid], [1, 99])
        x = np.clip((hi - depth) / max(hi - lo, 1e-6), 0, 1)
        cm = cv2.applyColorMap((x * 255).astype(np.uint8), cv2.COLORMAP_VIRIDIS)[:, :, ::-1]
        out[valid] = cm[valid]
    return out


class CellCamera:
    """A free camera on one model with its renderer kept open, for many frames of one world.

    ``lookat`` (world, m), ``distance`` (m), ``azimuth`` and ``elevation`` (deg) place the camera
    as ``mujoco.MjvCamera`` does; ``height`` x ``width`` is the image size (px). ``close`` frees
    the render context.
    """

    def __init__(self, model: mujoco.MjModel, height: int = 480, width: int = 640, lookat=(0.35, 0.0, 0.15),
                 distance: float = 1.5, azimuth: float = 145.0, elevation: float = -28.0) -> None:
        self._renderer = mujoco.Renderer(model, height, width)
        self._cam = mujoco.MjvCamera()
        self._cam.lookat[:] = lookat
        self._cam.distance, self._cam.azimuth, self._cam.elevation = distance, azimuth, elevation

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """The RGB uint8 image (height x width x 3) of ``data``'s current state."""
        self._renderer.update_scene(data, self._cam)
        return self._renderer.render().copy()

    def close(self) -> None:
        self._renderer.close()


def overview(model: mujoco.MjModel, data: mujoco.MjData, height: int = 480, width: int = 640,
             lookat=(0.35, 0.0, 0.15), distance: float = 1.5, azimuth: float = 145.0, elevation: float = -28.0) -> np.ndarray:
    """An RGB view of the whole cell from a free camera."""
    cam = CellCamera(model, height, width, lookat, distance, azimuth, elevation)
    try:
        return cam.render(data)
    finally:
        cam.close()


def trial_view(world) -> dict:
    """The camera of a trial's keyframes and video: ``overview``/``CellCamera`` keyword arguments
    looking at a point 15 cm above the workspace centre from 1 m away."""
    centre = world.data.site_xpos[world.model.site("workspace").id].copy()
    centre[2] += 0.15
    return dict(lookat=centre, distance=1.0, azimuth=150.0, elevation=-22.0)


def _fit(img: np.ndarray, h: int) -> np.ndarray:
    return cv2.resize(img, (int(round(img.shape[1] * h / img.shape[0])), h), interpolation=cv2.INTER_AREA)


def side_by_side(images: list[np.ndarray], height: int = 360, labels: list[str] | None = None) -> np.ndarray:
    tiles = []
    for i, im in enumerate(images):
        t = _fit(im, height).copy()
        if labels:
            (tw, th), _ = cv2.getTextSize(labels[i], cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)
            cv2.rectangle(t, (0, 0), (tw + 12, th + 12), (25, 25, 25), -1)
            cv2.putText(t, labels[i], (6, th + 6), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (240, 240, 240), 1, cv2.LINE_AA)
        tiles.append(t)
    return np.hstack(tiles)


def draw_grasp(rgb: np.ndarray, obs, target) -> np.ndarray:
    """The executed grasp drawn on the observation: jaw line (red) and pads (yellow)."""
    img = rgb.copy()
    x = target.R_world_tcp[:, 0]
    half = target.width_m / 2
    p = np.asarray(target.position)
    pts = np.array([p - x * half, p + x * half, p])
    uvd = project(obs.K, obs.T_world_camera, pts)
    (u0, v0), (u1, v1), (uc, vc) = uvd[:, :2]
    cv2.line(img, (int(u0), int(v0)), (int(u1), int(v1)), (230, 30, 30), 2, cv2.LINE_AA)
    for u, v in ((u0, v0), (u1, v1)):
        cv2.circle(img, (int(u), int(v)), 4, (250, 220, 30), -1, cv2.LINE_AA)
    cv2.drawMarker(img, (int(uc), int(vc)), (30, 200, 30), cv2.MARKER_CROSS, 10, 2)
    return img


def save_png(path: str | Path, rgb: np.ndarray) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), rgb[:, :, ::-1]):
        raise OSError(f"could not write {path}")
    return path
