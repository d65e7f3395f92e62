"""RGB-D cameras: RealSense D435i-like (eye-in-hand) and Azure Kinect DK-like (eye-to-hand).

Intrinsics come from the field of view and the resolution (square pixels, principal point at
the image centre). MuJoCo cameras look along their -z with +y up; graspbench reports the
camera pose in the OpenCV convention (x right, y down, z forward), see ``observation.py``.
Depth is rendered by MuJoCo as distance along the optical axis, in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

# MuJoCo camera frame -> OpenCV camera frame: flip y and z.
R_MJCAM_CV = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class CameraSpec:
    """A depth camera model.

    ``sensor_width`` x ``sensor_height`` with vertical field of view ``fovy_deg`` define the full
    sensor image; ``crop`` (square, centred, pixels) is what the policy receives, as in Duan et al.'s
    300x300 crop. Rendering the crop directly with the sensor's focal length is identical to
    rendering the full image and cropping it.
    """

    name: str
    sensor_width: int
    sensor_height: int
    fovy_deg: float
    min_depth_m: float
    max_depth_m: float
    crop: int | None = None

    @property
    def focal_px(self) -> float:
        return (self.sensor_height / 2) / math.tan(math.radians(self.fovy_deg) / 2)

    @property
    def fovx_deg(self) -> float:
        return math.degrees(2 * math.atan((self.sensor_width / 2) / self.focal_px))

    @property
    def width(self) -> int:
        return self.crop or self.sensor_width

    @property
    def height(self) -> int:
        return self.crop or self.sensor_height

    @property
    def render_fovy_deg(self) -> float:
        """Vertical FOV of the rendered (cropped) image."""
        return math.degrees(2 * math.atan((self.height / 2) / self.focal_px))

    def intrinsics(self) -> np.ndarray:
        """K (3x3, pixels) of the delivered image; pixel centres at integer (u, v)."""
        f = self.focal_px
        return np.array([[f, 0, (self.width - 1) / 2], [0, f, (self.height - 1) / 2], [0, 0, 1.0]])

    def with_resolution(self, width: int, height: int, crop: int | None = None) -> "CameraSpec":
        """Same FOV, other resolution (e.g. 640x480 -> 1280x960)."""
        return CameraSpec(self.name, width, height, self.fovy_deg, self.min_depth_m, self.max_depth_m, crop)


# D435i: depth FOV 87 x 58 deg at 16:9; its 640x480 stream keeps the 58 deg vertical FOV
# (73.1 deg horizontally, square pixels); Duan et al. crop 300x300 about the centre.
D435I = CameraSpec("d435i", 640, 480, 58.0, 0.28, 3.0, crop=300)
# Azure Kinect DK NFOV unbinned: 640x576, 75 x 65 deg nominal; square pixels from the 65 deg
# vertical FOV give 70.6 deg horizontally. Range 0.5-3.86 m.
AZURE_KINECT = CameraSpec("azure-kinect", 640, 576, 65.0, 0.5, 3.86)

CAMERAS: dict[str, CameraSpec] = {"d435i": D435I, "azure-kinect": AZURE_KINECT}


def get_camera(name: str) -> CameraSpec:
    try:
        return CAMERAS[name]
    except KeyError:
        raise ValueError(f"unknown camera {name!r}; known cameras: {', '.join(sorted(CAMERAS))}") from None


def camera_pose_cv(model: mujoco.MjModel, data: mujoco.MjData, camera: str) -> np.ndarray:
    """T_world_camera (4x4) of a MuJoCo camera, in the OpenCV convention."""
    cid = model.camera(camera).id
    T = np.eye(4)
    T[:3, :3] = data.cam_xmat[cid].reshape(3, 3) @ R_MJCAM_CV
    T[:3, 3] = data.cam_xpos[cid]
    return T


_GL_CONTEXT = None


def _shared_gl_context():
    """One offscreen OpenGL context per process, made current.

    Creating a context costs tens of milliseconds; a trial needs only a new MjrContext for its
    model (a few ms), so every renderer of a process shares this one.
    """
    global _GL_CONTEXT
    if _GL_CONTEXT is None:
        _GL_CONTEXT = mujoco.GLContext(1280, 1024)
    _GL_CONTEXT.make_current()
    return _GL_CONTEXT


def scene_capacity(model: mujoco.MjModel) -> int:
    """Room for every geom ``mjv_updateScene`` draws of ``model`` with the default visual
    options: one per geom and site, a few per tendon wrap and range finder, and a margin.

    An ``MjvScene`` costs time in proportion to its capacity (10000 geoms take about 25 ms to
    allocate, 1000 under 1 ms); a scene that still fills up is grown (``RGBDRenderer``)."""
    return 1000 + 2 * (model.ngeom + model.nsite) + 4 * (model.nwrap + model.nsensor)


class RGBDRenderer:
    """Offscreen RGB and depth rendering of one MuJoCo camera (EGL on a headless machine).

    Depth comes from the depth buffer of a segmentation-mode pass (no lighting, exact
    geometry), converted from MuJoCo's reversed-Z window depth w in [0, 1] to metres along the
    optical axis: d = n f / (w (f - n) + n), with n and f the near and far clipping distances.
    """

    def __init__(self, model: mujoco.MjModel, spec: CameraSpec, camera: str):
        self.model, self.spec, self.camera = model, spec, camera
        off_w, off_h = model.vis.global_.offwidth, model.vis.global_.offheight
        if spec.width > off_w or spec.height > off_h:
            raise ValueError(f"{spec.name}: {spec.width}x{spec.height} exceeds the model's offscreen buffer "
                             f"{off_w}x{off_h} (visual/global offwidth, offheight)")
        fovy = float(model.cam_fovy[model.camera(camera).id])
        if abs(fovy - spec.render_fovy_deg) > 1e-3:
            raise ValueError(f"camera {camera!r} has fovy {fovy:.4f} deg in the model, the spec renders "
                             f"{spec.render_fovy_deg:.4f} deg: intrinsics would not match the image")
        _shared_gl_context()
        self._scene = mujoco.MjvScene(model, maxgeom=scene_capacity(model))
        self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        # reversed Z (1 at the near plane, 0 at the far one) keeps float depth precise far away
        self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = model.camera(camera).id
        self._opt = mujoco.MjvOption()
        self._pert = mujoco.MjvPerturb()
        self._rect = mujoco.MjrRect(0, 0, spec.width, spec.height)
        extent = model.stat.extent
        self._near = float(model.vis.map.znear * extent)
        self._far = float(model.vis.map.zfar * extent)

    def _draw(self, data: mujoco.MjData, segment: bool) -> None:
        _shared_gl_context()
        mujoco.mjv_updateScene(self.model, data, self._opt, self._pert, self._cam, mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        while self._scene.ngeom >= self._scene.maxgeom:  # full: geoms may have been left out
            self._scene = mujoco.MjvScene(self.model, maxgeom=4 * self._scene.maxgeom)
            mujoco.mjv_updateScene(self.model, data, self._opt, self._pert, self._cam, mujoco.mjtCatBit.mjCAT_ALL,
                                   self._scene)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = segment
        self._scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = segment
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        mujoco.mjr_render(self._rect, self._scene, self._ctx)

    def _render_rgb(self, data: mujoco.MjData) -> np.ndarray:
        self._draw(data, segment=False)
        rgb = np.empty((self.spec.height, self.spec.width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(rgb, None, self._rect, self._ctx)
        return np.ascontiguousarray(rgb[::-1])

    def _render_depth(self, data: mujoco.MjData) -> np.ndarray:
        self._draw(data, segment=True)
        w = np.empty((self.spec.height, self.spec.width), dtype=np.float32)
        mujoco.mjr_readPixels(None, w, self._rect, self._ctx)
        n, f = self._near, self._far
        depth = (n * f / (w[::-1].astype(np.float64) * (f - n) + n)).astype(np.float32)
        depth[(depth < self.spec.min_depth_m) | (depth > self.spec.max_depth_m)] = 0.0
        return depth

    def render(self, data: mujoco.MjData, rgb: bool = True) -> tuple[np.ndarray | None, np.ndarray]:
        """(rgb uint8 HxWx3 or None, depth float32 HxW metres, 0 outside the sensor's range)."""
        image = self._render_rgb(data) if rgb else None
        return image, self._render_depth(data)

    def close(self) -> None:
        if self._ctx is not None:
            _shared_gl_context()
            self._ctx.free()
            self._ctx = None
