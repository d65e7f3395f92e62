"""Rendered depth and back-projection against the known geometry."""

import numpy as np
import pytest

from graspbench.observation import backproject, project
from graspbench.world.camera import AZURE_KINECT, D435I, RGBDRenderer, camera_pose_cv
from graspbench.world.spec import TABLE_HEIGHT, SceneSpec
from tests.helpers import box_object, single_box_world

SPECS = {
    "wrist-d435i": SceneSpec(arm="ur5", camera="d435i", camera_mount="wrist"),
    "fixed-kinect": SceneSpec(arm="rm65", camera="azure-kinect", camera_mount="fixed"),
}


def _capture(spec: SceneSpec, world):
    """(rgb, depth, T_world_camera, K) of the suite camera in ``world``."""
    cam = spec.camera_name
    r = RGBDRenderer(world.model, spec.camera_spec(), cam)
    try:
        rgb, depth = r.render(world.data)
    finally:
        r.close()
    return rgb, depth, camera_pose_cv(world.model, world.data, cam), spec.camera_spec().intrinsics()


def test_intrinsics_from_fov_and_resolution():
    # vertical FOV and resolution give the focal length; the crop keeps it
    assert D435I.focal_px == pytest.approx(240 / np.tan(np.radians(29)))
    K = D435I.intrinsics()
    assert K.shape == (3, 3) and K[0, 2] == pytest.approx(149.5) and K[1, 2] == pytest.approx(149.5)
    assert AZURE_KINECT.width == 640 and AZURE_KINECT.height == 576
    assert AZURE_KINECT.focal_px == pytest.approx(288 / np.tan(np.radians(32.5)))


@pytest.mark.parametrize("name", sorted(SPECS))
def test_table_plane_depth_within_a_millimetre(name):
    spec = SPECS[name]
    world = single_box_world(spec, box_object(size=(0.04, 0.04, 0.05)))
    rgb, depth, T, K = _capture(spec, world)
    assert rgb.dtype == np.uint8 and rgb.shape == depth.shape + (3,)
    assert depth.dtype == np.float32
    H, W = depth.shape
    vs, us = np.mgrid[0:H:7, 0:W:7]
    rays = np.linalg.solve(K, np.stack([us.ravel(), vs.ravel(), np.ones(us.size)]))  # camera frame, z = 1
    dirs_w = T[:3, :3] @ rays
    t = (TABLE_HEIGHT - T[2, 3]) / dirs_w[2]  # depth along the optical axis where each ray meets the table
    hit = T[:3, 3:4] + dirs_w * t
    lo, hi = spec.workspace_bounds()
    # table pixels away from the object (and inside the table top)
    obj_xy = world.data.xpos[world.objects[0].body_id][:2]
    on_table = (np.linalg.norm(hit[:2] - obj_xy[:, None], axis=0) > 0.06) & (np.abs(hit[0] - (lo[0] + hi[0]) / 2) < 0.5) & (np.abs(hit[1]) < 0.5)
    measured = depth[vs.ravel(), us.ravel()]
    sel = on_table & (measured > 0)
    err = measured[sel] - t[sel]
    matching = np.abs(err) < 1e-3
    # where the table is in view its depth is right within 1 mm; the only other pixels are
    # occluders (the arm or the object, seen obliquely), which are nearer, never farther
    assert matching.sum() > 500 and matching.mean() > 0.8
    assert np.all(err < 1e-3)


@pytest.mark.parametrize("name", sorted(SPECS))
def test_back_projection_lands_on_the_true_point(name):
    spec = SPECS[name]
    world = single_box_world(spec, box_object(size=(0.06, 0.06, 0.05)), yaw=0.0)
    _, depth, T, K = _capture(spec, world)
    top = world.data.xpos[world.objects[0].body_id] + np.array([0.0, 0.0, 0.025])
    for dx, dy in [(0, 0), (0.015, 0.01), (-0.01, -0.015)]:
        p = top + np.array([dx, dy, 0.0])
        u, v, d = project(K, T, p)[0]
        d_img = float(depth[int(round(v)), int(round(u))])
        X = backproject(K, T, round(u), round(v), d_img)
        # compare against the true point on the top face under that pixel centre
        assert abs(X[2] - p[2]) < 2e-3
        assert np.linalg.norm(X[:2] - p[:2]) < 2e-3 + d / K[0, 0]  # within the 2 mm + half a pixel


@pytest.mark.parametrize("name", sorted(SPECS))
def test_image_is_not_mirrored(name):
    """An object off the image centre appears where the intrinsics put it, in RGB and in depth."""
    spec = SPECS[name]
    world = single_box_world(spec, box_object(size=(0.03, 0.03, 0.08)), xy_offset=(0.06, 0.05), yaw=0.0)
    rgb, depth, T, K = _capture(spec, world)
    top = world.data.xpos[world.objects[0].body_id] + np.array([0, 0, 0.04])
    u, v, d = project(K, T, top)[0]
    u, v = int(round(u)), int(round(v))
    H, W = depth.shape
    assert abs(u - (W - 1) / 2) > 20 or abs(v - (H - 1) / 2) > 20  # really off-centre
    assert abs(depth[v, u] - d) < 2e-3  # depth: the box top is at this pixel
    mu, mv = W - 1 - u, H - 1 - v  # mirrored pixels see the table, not the box
    assert abs(depth[v, mu] - d) > 0.02 or abs(depth[mv, u] - d) > 0.02
    red = (rgb[..., 0].astype(int) - rgb[..., 1]) > 60  # the test box is red
    assert red[v, u] and not red[mv, mu]


def test_renderer_rejects_a_size_the_model_cannot_render():
    world = single_box_world()
    with pytest.raises(ValueError, match="offscreen buffer"):
        RGBDRenderer(world.model, D435I.with_resolution(2000, 1500, crop=1400), "wrist")


def test_a_full_scene_grows_and_renders_the_same_image(monkeypatch):
    from graspbench.world import camera

    world = single_box_world()
    spec = world.spec
    images = []
    for capacity in (lambda m: 10000, camera.scene_capacity, lambda m: 3):
        monkeypatch.setattr(camera, "scene_capacity", capacity)
        r = RGBDRenderer(world.model, spec.camera_spec(), spec.camera_name)
        try:
            images.append(r.render(world.data))
            assert r._scene.ngeom < r._scene.maxgeom
        finally:
            r.close()
    for rgb, depth in images[1:]:
        assert np.array_equal(rgb, images[0][0]) and np.array_equal(depth, images[0][1])
