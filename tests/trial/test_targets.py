"""targets.to_world: pixel -> TCP pose (Duan et al. 2025 eq. 8) on synthetic cameras."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from graspbench.observation import project
from graspbench.policies.api import ImageGrasp, PoseGrasp
from graspbench.trial.targets import (
    GraspTarget,
    InvalidPrediction,
    closing_axis_from_image_angle,
    image_angle_from_closing_axis,
    robust_depth,
    to_world,
)
from tests.synthetic import TABLE_Z, Box, intrinsics, make_observation, tilted_camera, top_down_camera

BOX = Box(x=0.50, y=0.02, lx=0.12, ly=0.08, h=0.04, yaw=0.0)
TOP = TABLE_Z + BOX.h


def _pixel_of(obs, p_world) -> tuple[float, float]:
    u, v, _ = project(obs.K, obs.T_world_camera, np.asarray(p_world, float)[None, :])[0]
    return float(u), float(v)


@pytest.fixture(scope="module")
def top_obs():
    return make_observation([BOX])


@pytest.fixture(scope="module")
def tilted_obs():
    return make_observation([BOX], T_world_camera=tilted_camera(35.0, azimuth_deg=150.0))


@pytest.mark.parametrize("cam", ["top", "tilted"])
def test_box_top_pixel_backprojects_onto_box_top(cam, top_obs, tilted_obs):
    obs = top_obs if cam == "top" else tilted_obs
    p = np.array([BOX.x + 0.013, BOX.y - 0.011, TOP])
    u, v = _pixel_of(obs, p)
    t = to_world(ImageGrasp(u=u, v=v, angle=0.3, width_px=20.0), obs)
    assert isinstance(t, GraspTarget)
    assert abs(t.surface_z - TOP) < 1e-3
    assert np.linalg.norm(t.position[:2] - p[:2]) < 1e-3
    # TCP goes min(grasp_depth 25 mm, half the 40 mm height) below the top surface
    assert t.position[2] == pytest.approx(TOP - 0.020, abs=1e-3)


@pytest.mark.parametrize("deg", [0.0, 45.0, 90.0, 135.0, 17.0])
def test_yaw_matches_image_angle_top_down(deg, top_obs):
    obs = top_obs
    a = math.radians(deg)
    u, v = _pixel_of(obs, [BOX.x, BOX.y, TOP])
    t = to_world(ImageGrasp(u=u, v=v, angle=a, width_px=30.0), obs)
    x = t.R_world_tcp[:, 0]
    # independent check: two points on the closing axis project onto the image line at `angle`
    ends = project(obs.K, obs.T_world_camera, np.stack([t.position - 0.02 * x, t.position + 0.02 * x]))
    d = ends[1, :2] - ends[0, :2]
    img_angle = math.atan2(d[1], d[0]) % math.pi
    diff = abs((img_angle - a + math.pi / 2) % math.pi - math.pi / 2)
    assert math.degrees(diff) < 0.01
    # the top-down camera of tests.synthetic shows world -y along +u, world -x along +v
    expected = np.array([-math.sin(a), -math.cos(a)])
    assert abs(abs(float(x[:2] @ expected)) - 1.0) < 1e-9
    assert x[0] >= 0.0  # canonical sign: yaw in (-pi/2, pi/2]


@pytest.mark.parametrize("deg", [0.0, 30.0, 90.0, 160.0])
def test_angle_plus_pi_is_the_same_grasp(deg, top_obs, tilted_obs):
    for obs in (top_obs, tilted_obs):
        a = math.radians(deg)
        t1 = to_world(ImageGrasp(u=150, v=150, angle=a, width_px=30.0), obs)
        t2 = to_world(ImageGrasp(u=150, v=150, angle=a + math.pi, width_px=30.0), obs)
        t3 = to_world(ImageGrasp(u=150, v=150, angle=a - 3 * math.pi, width_px=30.0), obs)
        np.testing.assert_allclose(t1.R_world_tcp, t2.R_world_tcp, atol=1e-9)
        np.testing.assert_allclose(t1.R_world_tcp, t3.R_world_tcp, atol=1e-9)


def test_rotation_is_proper_and_top_down_for_tilted_camera(tilted_obs):
    obs = tilted_obs
    for a in np.linspace(0.0, math.pi, 13):
        t = to_world(ImageGrasp(u=140, v=160, angle=float(a), width_px=25.0), obs)
        R = t.R_world_tcp
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        assert R[2, 0] == pytest.approx(0.0, abs=1e-12)  # closing axis horizontal
        np.testing.assert_allclose(R[:, 2], [0.0, 0.0, -1.0])  # approach straight down
        np.testing.assert_allclose(R[:, 1], np.cross(R[:, 2], R[:, 0]), atol=1e-12)


def test_tilted_camera_closing_axis_follows_the_image_line(tilted_obs):
    """On a tilted view the world axis is the one whose image is the commanded line.

    Rotating (cos, sin, 0) into the world and flattening it would miss by several degrees here.
    """
    obs = tilted_obs
    p = np.array([BOX.x, BOX.y, TOP])
    u, v = _pixel_of(obs, p)
    for a in np.linspace(0.0, math.pi, 7, endpoint=False):
        t = to_world(ImageGrasp(u=u, v=v, angle=float(a), width_px=25.0), obs)
        x = t.R_world_tcp[:, 0]
        ends = project(obs.K, obs.T_world_camera, np.stack([p - 0.003 * x, p + 0.003 * x]))
        d = ends[1, :2] - ends[0, :2]
        diff = abs((math.atan2(d[1], d[0]) - a + math.pi / 2) % math.pi - math.pi / 2)
        assert math.degrees(diff) < 1e-4


def test_image_angle_round_trip():
    K = intrinsics(fx=330.0, fy=350.0)
    for T in (top_down_camera(), tilted_camera(30.0), tilted_camera(40.0, azimuth_deg=70.0)):
        for u, v in ((150.0, 150.0), (30.0, 260.0), (280.0, 10.0)):
            p = T[:3, :3] @ (0.5 * np.linalg.solve(K, [u, v, 1.0])) + T[:3, 3]
            for a in np.linspace(0.0, math.pi, 9, endpoint=False):
                axis = closing_axis_from_image_angle(K, T, u, v, float(a))
                assert abs(axis[2]) < 1e-12 and np.linalg.norm(axis) == pytest.approx(1.0)
                back = image_angle_from_closing_axis(K, T, p, axis)
                assert abs((back - a + math.pi / 2) % math.pi - math.pi / 2) < 1e-6


def test_horizon_line_is_invalid():
    """A camera looking horizontally: a horizontal image line through the centre is the horizon."""
    T = np.eye(4)
    T[:3, :3] = np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])  # looks along +x
    T[:3, 3] = [0.0, 0.0, 0.5]
    with pytest.raises(InvalidPrediction, match="horizon"):
        closing_axis_from_image_angle(intrinsics(), T, 149.5, 149.5, 0.0)
    # a vertical image line through the centre is the image of the viewing direction (world x)
    axis = closing_axis_from_image_angle(intrinsics(), T, 149.5, 149.5, math.pi / 2)
    np.testing.assert_allclose(axis, [1.0, 0.0, 0.0], atol=1e-12)
    # a row below the centre is the image of floor lines along world y
    axis = closing_axis_from_image_angle(intrinsics(), T, 149.5, 250.0, 0.0)
    np.testing.assert_allclose(np.abs(axis), [0.0, 1.0, 0.0], atol=1e-12)


def test_width_conversion_and_clipping(top_obs):
    obs = top_obs
    u, v = _pixel_of(obs, [BOX.x, BOX.y, TOP])
    d = 0.55 - BOX.h  # camera 0.55 m above the table, looking straight down
    f = obs.K[0, 0]
    t = to_world(ImageGrasp(u=u, v=v, angle=0.0, width_px=30.0), obs, width_margin_m=0.0)
    assert t.width_m == pytest.approx(30.0 * d / f, rel=1e-3)
    t = to_world(ImageGrasp(u=u, v=v, angle=0.0, width_px=30.0), obs)
    assert t.width_m == pytest.approx(30.0 * d / f + 0.02, rel=1e-3)
    t = to_world(ImageGrasp(u=u, v=v, angle=0.0, width_px=200.0), obs)
    assert t.width_m == obs.gripper_max_width
    # non-square pixels: each image axis converts with its own focal length
    K = intrinsics(fx=320.0, fy=360.0)
    obs2 = make_observation([BOX], K=K)
    u2, v2 = _pixel_of(obs2, [BOX.x, BOX.y, TOP])
    t = to_world(ImageGrasp(u=u2, v=v2, angle=1.0, width_px=34.0), obs2, width_margin_m=0.0)
    assert t.width_m == pytest.approx(34.0 * d * math.hypot(math.cos(1.0) / 320.0, math.sin(1.0) / 360.0), rel=1e-3)


@pytest.mark.parametrize("axis_deg", [0.0, 60.0, 90.0])
def test_width_on_a_tilted_camera_is_metric(tilted_obs, axis_deg):
    """A 5 cm jaw line on the box top, seen 35 deg off vertical, converts back to 5 cm."""
    obs = tilted_obs
    a = math.radians(axis_deg)
    c = np.array([BOX.x, BOX.y, TOP])
    ends = np.stack([c - 0.025 * np.array([math.cos(a), math.sin(a), 0]), c + 0.025 * np.array([math.cos(a), math.sin(a), 0])])
    (u0, v0, _), (u1, v1, _) = project(obs.K, obs.T_world_camera, ends)
    u, v = _pixel_of(obs, c)
    g = ImageGrasp(u=u, v=v, angle=math.atan2(v1 - v0, u1 - u0), width_px=math.hypot(u1 - u0, v1 - v0))
    t = to_world(g, obs, width_margin_m=0.0)
    assert t.width_m == pytest.approx(0.05, rel=0.03)


@pytest.mark.parametrize(
    "h, expected_drop",
    [
        (0.060, 0.025),  # tall: grasp_depth (25 mm) below the top
        (0.045, 0.0225),  # half the height (22.5 mm) is less than grasp_depth
        (0.030, 0.011),  # 15 mm would put the fingertips 2 mm into the table: held at 19 mm above it
    ],
)
def test_tcp_height_rules(h, expected_drop):
    obs = make_observation([Box(x=0.5, y=0.0, lx=0.1, ly=0.1, h=h, yaw=0.0)])
    u, v = _pixel_of(obs, [0.5, 0.0, TABLE_Z + h])
    t = to_world(ImageGrasp(u=u, v=v, angle=0.0, width_px=20.0), obs)
    assert t.surface_z == pytest.approx(TABLE_Z + h, abs=1e-3)
    assert t.position[2] == pytest.approx(TABLE_Z + h - expected_drop, abs=1e-3)
    assert t.position[2] >= TABLE_Z + 0.017 + 0.002 - 1e-12


def test_tcp_never_below_fingertip_clearance_on_the_table():
    obs = make_observation([])
    u, v = _pixel_of(obs, [0.62, 0.1, TABLE_Z])
    t = to_world(ImageGrasp(u=u, v=v, angle=0.0, width_px=20.0), obs)
    assert t.surface_z == pytest.approx(TABLE_Z, abs=1e-3)
    assert t.position[2] == pytest.approx(TABLE_Z + 0.017 + 0.002, abs=1e-9)
    t = to_world(ImageGrasp(u=u, v=v, angle=0.0, width_px=20.0), obs, fingertip_below_tcp_m=0.05)
    assert t.position[2] == pytest.approx(TABLE_Z + 0.052, abs=1e-9)


def test_edge_pixel_takes_the_object_depth(top_obs):
    obs = top_obs
    top_depth = 0.55 - BOX.h
    # the last box-top pixel before the +y edge (image -u side) and the first table pixel past it
    u_edge, v_edge = _pixel_of(obs, [BOX.x, BOX.y + BOX.ly / 2, TOP])
    u_in, u_out = math.ceil(u_edge), math.floor(u_edge)
    assert obs.depth[int(v_edge), u_in] == pytest.approx(top_depth, abs=1e-4)
    assert obs.depth[int(v_edge), u_out] == pytest.approx(0.55, abs=1e-4)
    for u in (u_in, u_out):
        assert robust_depth(obs.depth, u, v_edge) == pytest.approx(top_depth, abs=1e-4)
        t = to_world(ImageGrasp(u=u, v=v_edge, angle=0.0, width_px=20.0), obs)
        assert t.surface_z == pytest.approx(TOP, abs=1e-3)
    # far from the box the table is found
    assert robust_depth(obs.depth, u_out - 6, v_edge) == pytest.approx(0.55, abs=1e-4)


def test_holes_are_skipped_and_the_window_grows(top_obs):
    obs = top_obs
    u, v = (int(round(c)) for c in _pixel_of(obs, [BOX.x, BOX.y, TOP]))
    depth = obs.depth.copy()
    depth[v - 2 : v + 3, u - 2 : u + 3] = 0.0  # holes around the centre (inside the 7x7 window)
    depth[v, u + 3] = np.nan  # NaN counts as a hole too
    assert robust_depth(depth, u, v) == pytest.approx(0.55 - BOX.h, abs=1e-4)
    depth[v - 8 : v + 9, u - 8 : u + 9] = 0.0  # 17x17 hole: needs r = 12
    assert robust_depth(depth, u, v) == pytest.approx(0.55 - BOX.h, abs=1e-4)
    t = to_world(ImageGrasp(u=u, v=v, angle=0.0, width_px=20.0), dataclasses.replace(obs, depth=depth))
    assert t.surface_z == pytest.approx(TOP, abs=1e-3)
    with pytest.raises(InvalidPrediction, match="no valid depth"):
        robust_depth(np.zeros_like(depth), u, v)
    with pytest.raises(InvalidPrediction):
        to_world(ImageGrasp(u=u, v=v, angle=0.0, width_px=20.0), dataclasses.replace(obs, depth=np.zeros_like(depth)))


@pytest.mark.parametrize(
    "grasp, message",
    [
        (ImageGrasp(u=float("nan"), v=10, angle=0.0, width_px=10.0), "u is not finite"),
        (ImageGrasp(u=10, v=10, angle=float("inf"), width_px=10.0), "angle"),
        (ImageGrasp(u=10, v=10, angle=0.0, width_px=10.0, quality=float("nan")), "quality"),
        (ImageGrasp(u=10, v=10, angle=0.0, width_px=10.0, quality=1.5), r"quality must be in \[0, 1\], got 1.5"),
        (ImageGrasp(u=10, v=10, angle=0.0, width_px=10.0, quality=-0.01), r"quality must be in \[0, 1\]"),
        (ImageGrasp(u=-1.0, v=10, angle=0.0, width_px=10.0), "outside"),
        (ImageGrasp(u=10, v=300.0, angle=0.0, width_px=10.0), "outside"),
        (ImageGrasp(u=299.6, v=10, angle=0.0, width_px=10.0), "outside"),
        (ImageGrasp(u=10, v=10, angle=0.0, width_px=-5.0), "width_px"),
        (ImageGrasp(u=10, v=10, angle=0.0, width_px=0.0), "width_px"),
        (ImageGrasp(u="10", v=10, angle=0.0, width_px=10.0), "real number"),  # type: ignore[arg-type]
        ((150, 150, 0.0, 10.0), "ImageGrasp or PoseGrasp"),
    ],
)
def test_invalid_image_grasps_raise(grasp, message, top_obs):
    with pytest.raises(InvalidPrediction, match=message):
        to_world(grasp, top_obs)


def _pose(R=np.eye(3), p=(0.5, 0.0, 0.25)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


@pytest.mark.parametrize(
    "grasp, message",
    [
        (PoseGrasp(T_world_tcp=_pose(R=1.1 * np.eye(3)), width_m=0.03), "orthonormal"),
        (PoseGrasp(T_world_tcp=_pose(R=np.diag([1.0, 1.0, -1.0])), width_m=0.03), "det"),
        (PoseGrasp(T_world_tcp=_pose(R=np.array([[1, 0.2, 0], [0, 1, 0], [0, 0, 1.0]])), width_m=0.03), "orthonormal"),
        (PoseGrasp(T_world_tcp=_pose(p=(np.nan, 0, 0)), width_m=0.03), "non-finite"),
        (PoseGrasp(T_world_tcp=np.eye(3), width_m=0.03), "4x4"),
        (PoseGrasp(T_world_tcp=_pose(), width_m=0.0), "width_m"),
        (PoseGrasp(T_world_tcp=_pose(), width_m=-0.01), "width_m"),
        (PoseGrasp(T_world_tcp=_pose(), width_m=float("nan")), "width_m"),
        (PoseGrasp(T_world_tcp=_pose(), width_m=0.03, quality=float("inf")), "quality"),
        (PoseGrasp(T_world_tcp=_pose(), width_m=0.03, quality=1.5), r"quality must be in \[0, 1\], got 1.5"),
        (PoseGrasp(T_world_tcp=_pose(), width_m=0.03, quality=-2.0), r"quality must be in \[0, 1\]"),
    ],
)
def test_invalid_pose_grasps_raise(grasp, message, top_obs):
    with pytest.raises(InvalidPrediction, match=message):
        to_world(grasp, top_obs)


@pytest.mark.parametrize("quality", [0.0, 1.0, np.float32(0.5)])
def test_quality_bounds_are_inclusive(quality, top_obs):
    T = _pose(R=np.diag([1.0, -1.0, -1.0]), p=(BOX.x, BOX.y, TOP - 0.02))
    assert to_world(PoseGrasp(T_world_tcp=T, width_m=0.03, quality=quality), top_obs).quality == float(quality)


def test_pose_grasp_keeps_pose_and_clips_width(top_obs):
    c, s = math.cos(0.4), math.sin(0.4)
    R = np.array([[c, -s, 0.0], [-s, -c, 0.0], [0.0, 0.0, -1.0]])  # top-down, yaw -0.4 rad
    assert np.linalg.det(R) == pytest.approx(1.0)
    T = _pose(R=R, p=(BOX.x + 0.01, BOX.y, TOP - 0.02))
    t = to_world(PoseGrasp(T_world_tcp=T, width_m=0.03, quality=0.7), top_obs)
    np.testing.assert_allclose(t.R_world_tcp, R)
    np.testing.assert_allclose(t.position, T[:3, 3])
    assert t.width_m == pytest.approx(0.05)
    assert t.quality == 0.7
    assert t.surface_z == pytest.approx(TOP, abs=1e-3)  # read from the depth under the TCP
    assert t.yaw == pytest.approx(-0.4)
    t = to_world(PoseGrasp(T_world_tcp=T, width_m=0.08), top_obs)
    assert t.width_m == top_obs.gripper_max_width
    # outside the camera's view: surface_z falls back to the TCP's own z
    far = _pose(p=(3.0, 0.0, 0.3))
    assert to_world(PoseGrasp(T_world_tcp=far, width_m=0.03), top_obs).surface_z == pytest.approx(0.3)
