"""The virtual top-down camera: an oblique view of a known table and box re-projected, checked
against the geometry itself."""

from __future__ import annotations

import numpy as np
import pytest

from graspbench.learning.virtual_view import TRAINING_VIEW, is_view_of, topdown_observation, view_of
from graspbench.observation import Observation

BOX = (0.28, 0.32, -0.02, 0.02, 0.05)  # x0, x1, y0, y1 (m), top z (m)


def _look_at(eye, target) -> np.ndarray:
    """T_world_camera (OpenCV axes) of a camera at ``eye`` looking at ``target``."""
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    T[:3, 3] = eye
    return T


def _render(T: np.ndarray, K: np.ndarray, h: int, w: int) -> np.ndarray:
    """Depth (m, along the optical axis) of the table z = 0 with BOX standing on it: ray casting."""
    v, u = np.mgrid[0:h, 0:w]
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((h, w))], axis=-1)
    d = rays @ T[:3, :3].T  # world directions, one unit of depth each
    o = T[:3, 3]
    depth = -o[2] / d[..., 2]
    x0, x1, y0, y1, top = BOX
    s_top = (top - o[2]) / d[..., 2]
    px, py = o[0] + s_top * d[..., 0], o[1] + s_top * d[..., 1]
    on_top = (px >= x0) & (px <= x1) & (py >= y0) & (py <= y1)
    depth = np.where(on_top & (s_top < depth), s_top, depth)
    # a ray reaching the table inside the footprint entered through the side facing the camera (x = x1)
    tx, ty = o[0] + depth * d[..., 0], o[1] + depth * d[..., 1]
    under = (tx >= x0) & (tx <= x1) & (ty >= y0) & (ty <= y1) & ~on_top
    depth = np.where(under, (x1 - o[0]) / d[..., 0], depth)
    return np.where(depth > 0, depth, 0).astype(np.float32)


def _oblique(h=576, w=640, f=452.0) -> Observation:
    K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]])
    T = _look_at(np.array([0.72, 0.0, 0.5]), [0.30, 0.0, 0.0])  # the RM65 cell's Kinect: 40 deg off vertical
    rgb = np.zeros((h, w, 3), np.uint8)
    rgb[..., 1] = 200
    return Observation(rgb=rgb, depth=_render(T, K, h, w), K=K, T_world_camera=T, table_height=0.0,
                       workspace_min=np.array([0.18, -0.12, 0.0]), workspace_max=np.array([0.42, 0.12, 0.24]))


def test_the_table_and_the_box_land_where_a_camera_above_would_see_them():
    obs = _oblique()
    v = topdown_observation(obs)
    assert v.depth.shape == (300, 300) and v.K[0, 0] == pytest.approx(TRAINING_VIEW.focal_px)
    assert v.T_world_camera[:3, 3] == pytest.approx([0.30, 0.0, 0.55])
    seen = v.depth > 0
    assert seen.mean() > 0.8  # all but the box's shadow and the edges
    # the virtual camera's true depth of every world point it sees: table 0.55 m, box top 0.50 m
    K, T = v.K, v.T_world_camera
    vv, uu = np.mgrid[0:300, 0:300]
    wx = T[0, 3] + (-1.0) * (uu - K[0, 2]) / K[0, 0] * 0.5  # world x at the box top's depth (+u is world -x)
    wy = T[1, 3] + (vv - K[1, 2]) / K[1, 1] * 0.5
    x0, x1, y0, y1, top = BOX
    box = (wx > x0 + 0.003) & (wx < x1 - 0.003) & (wy > y0 + 0.003) & (wy < y1 - 0.003)
    assert box.sum() > 200
    assert np.allclose(v.depth[box & seen], 0.55 - top, atol=2e-3)
    table = seen & ~((wx > x0 - 0.03) & (wx < x1 + 0.03) & (wy > y0 - 0.03) & (wy < y1 + 0.03))
    assert np.allclose(v.depth[table], 0.55, atol=2e-3)
    assert (v.rgb[seen][:, 1] == 200).all() and (v.rgb[~seen] == 0).all()  # colour follows the points


def test_the_box_hides_the_table_behind_it_as_missing_depth_not_as_table():
    v = topdown_observation(_oblique())
    # the camera is at +x: beyond the box (smaller x, +u in the virtual image) lies its shadow
    row = v.depth[150]
    assert (row == 0).sum() >= 5 and (row[row > 0] >= 0.495).all()


def test_is_view_of_tells_the_training_view_from_others():
    f, n = TRAINING_VIEW.focal_px, TRAINING_VIEW.size_px
    K = np.array([[f, 0, (n - 1) / 2], [0, f, (n - 1) / 2], [0, 0, 1.0]])
    T = TRAINING_VIEW.pose_above(0.45, 0.0, 0.0)
    z = np.zeros((n, n), np.float32)
    obs = Observation(rgb=np.zeros((n, n, 3), np.uint8), depth=z, K=K, T_world_camera=T, table_height=0.0,
                      workspace_min=np.zeros(3), workspace_max=np.ones(3))
    assert is_view_of(obs)
    tilted = T.copy()
    c, s = np.cos(np.radians(10)), np.sin(np.radians(10))
    tilted[:3, :3] = T[:3, :3] @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    assert not is_view_of(Observation(**{**obs.__dict__, "T_world_camera": tilted}))
    higher = T.copy()
    higher[2, 3] = 0.8
    assert not is_view_of(Observation(**{**obs.__dict__, "T_world_camera": higher}))
    assert not is_view_of(_oblique())


def test_the_view_a_weights_file_names():
    assert view_of({}) == "camera" and view_of({}, "topdown") == "topdown"
    assert view_of({"view": "camera"}, "topdown") == "camera" and view_of({"view": "topdown"}) == "topdown"
    with pytest.raises(ValueError, match="unknown view 'side'"):
        view_of({"view": "side"})
