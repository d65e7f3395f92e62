"""Classical baselines (random, centroid-pca, antipodal-depth) on synthetic depth scenes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from graspbench.observation import project
from graspbench.policies._depth_tools import fill_holes, segment, table_offset
from graspbench.policies.antipodal_depth import AntipodalDepthPolicy
from graspbench.policies.api import ImageGrasp, Policy
from graspbench.policies.centroid_pca import CentroidPCAPolicy
from graspbench.policies.random_policy import RandomPolicy
from graspbench.trial.targets import to_world
from graspbench.world.depth_noise import apply_depth_noise
from tests.synthetic import (
    TABLE_Z,
    Box,
    Cylinder,
    axis_angle_deg,
    box_short_axis,
    make_observation,
    tilted_camera,
    top_down_camera,
)

BOX = Box(x=0.52, y=0.03, lx=0.15, ly=0.05, h=0.04, yaw=math.radians(30.0))
POLICIES = (RandomPolicy, CentroidPCAPolicy, AntipodalDepthPolicy)


def _in_box(b: Box, p: np.ndarray, tol: float = 0.0) -> bool:
    c, s = math.cos(b.yaw), math.sin(b.yaw)
    dx, dy = p[0] - b.x, p[1] - b.y
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    return abs(lx) <= b.lx / 2 + tol and abs(ly) <= b.ly / 2 + tol


@pytest.fixture(scope="module")
def box_obs():
    return make_observation([BOX])


@pytest.fixture(scope="module")
def tilted_box_obs():
    return make_observation([BOX], T_world_camera=tilted_camera(30.0, azimuth_deg=200.0))


@pytest.fixture(scope="module")
def empty_obs():
    return make_observation([])


@pytest.mark.parametrize(
    "cls, name",
    [(RandomPolicy, "random"), (CentroidPCAPolicy, "centroid-pca"), (AntipodalDepthPolicy, "antipodal-depth")],
)
def test_policy_identity(cls, name):
    p = cls()
    assert isinstance(p, Policy)
    assert cls.name == name
    assert cls.inputs == frozenset({"depth"})
    assert cls.needs_ground_truth is False


@pytest.mark.parametrize("cls", POLICIES)
def test_predictions_ignore_rgb(cls, box_obs):
    """Depth-only policies: scrambling the RGB image changes nothing."""
    noisy_rgb = np.random.default_rng(0).integers(0, 255, size=box_obs.rgb.shape, dtype=np.uint8)
    a, b = cls(), cls()
    a.reset(3)
    b.reset(3)
    assert a.predict(box_obs) == b.predict(dataclasses.replace(box_obs, rgb=noisy_rgb))


def test_centroid_pca_single_box(box_obs):
    grasps = CentroidPCAPolicy().predict(box_obs)
    assert len(grasps) == 1
    g = grasps[0]
    assert isinstance(g, ImageGrasp) and 0.0 <= g.quality <= 1.0
    u0, v0, d0 = project(box_obs.K, box_obs.T_world_camera, np.array([[BOX.x, BOX.y, TABLE_Z + BOX.h]]))[0]
    assert math.hypot(g.u - u0, g.v - v0) < 2.0  # centre within 2 px
    t = to_world(g, box_obs, width_margin_m=0.0)
    assert axis_angle_deg(t.R_world_tcp[:, 0], box_short_axis(BOX)) < 5.0
    assert _in_box(BOX, t.position) and t.surface_z == pytest.approx(TABLE_Z + BOX.h, abs=1e-3)
    assert BOX.ly <= t.width_m <= BOX.ly + 0.012  # short side + margin, far less than the long side


def test_antipodal_single_box(box_obs):
    pol = AntipodalDepthPolicy()
    pol.reset(0)
    grasps = pol.predict(box_obs)
    assert 3 <= len(grasps) <= 10
    qualities = [g.quality for g in grasps]
    assert qualities == sorted(qualities, reverse=True) and 0.0 < qualities[-1] <= qualities[0] <= 1.0
    for g in grasps:
        t = to_world(g, box_obs, width_margin_m=0.0)
        assert axis_angle_deg(t.R_world_tcp[:, 0], box_short_axis(BOX)) < 10.0
        assert _in_box(BOX, t.position)
        assert t.surface_z == pytest.approx(TABLE_Z + BOX.h, abs=1e-3)
        assert BOX.ly - 0.004 <= t.width_m <= BOX.ly + 0.012
    best = to_world(grasps[0], box_obs)
    assert axis_angle_deg(best.R_world_tcp[:, 0], box_short_axis(BOX)) < 5.0
    # distinct grasps: no two share (almost) the same centre and angle
    centres = np.array([[g.u, g.v] for g in grasps])
    dists = np.linalg.norm(centres[:, None] - centres[None], axis=2) + 1e3 * np.eye(len(grasps))
    assert dists.min() > 1.0


def test_antipodal_is_seeded(box_obs):
    a, b, c = AntipodalDepthPolicy(), AntipodalDepthPolicy(), AntipodalDepthPolicy()
    a.reset(5)
    b.reset(5)
    c.reset(6)
    ga, gb, gc = a.predict(box_obs), b.predict(box_obs), c.predict(box_obs)
    assert ga == gb
    assert ga != gc


def test_cylinder_grasps_span_the_diameter():
    cyl = Cylinder(x=0.47, y=-0.04, radius=0.025, h=0.07)
    obs = make_observation([cyl])
    for pol in (CentroidPCAPolicy(), AntipodalDepthPolicy()):
        grasps = pol.predict(obs)
        assert grasps, pol.name
        for g in grasps[:3]:
            t = to_world(g, obs, width_margin_m=0.0)
            assert math.hypot(t.position[0] - cyl.x, t.position[1] - cyl.y) < 0.01, pol.name
            assert 2 * cyl.radius - 0.006 <= t.width_m <= 2 * cyl.radius + 0.012, pol.name


def test_two_boxes_largest_first():
    big = Box(x=0.44, y=-0.06, lx=0.12, ly=0.06, h=0.05, yaw=0.3)
    small = Box(x=0.58, y=0.08, lx=0.05, ly=0.04, h=0.05, yaw=-0.5)
    obs = make_observation([small, big])
    grasps = CentroidPCAPolicy().predict(obs)
    assert len(grasps) == 2
    t0, t1 = (to_world(g, obs) for g in grasps)
    assert _in_box(big, t0.position) and _in_box(small, t1.position)
    assert axis_angle_deg(t0.R_world_tcp[:, 0], box_short_axis(big)) < 5.0
    for g in AntipodalDepthPolicy().predict(obs):
        p = to_world(g, obs).position
        assert _in_box(big, p) or _in_box(small, p)


def test_too_wide_object_ranked_last():
    wide = Box(x=0.45, y=-0.05, lx=0.14, ly=0.11, h=0.04, yaw=0.0)  # 11 cm: wider than 85 mm
    small = Box(x=0.58, y=0.08, lx=0.05, ly=0.04, h=0.05, yaw=0.0)
    obs = make_observation([wide, small])
    grasps = CentroidPCAPolicy().predict(obs)
    assert len(grasps) == 2
    assert _in_box(small, to_world(grasps[0], obs).position)
    assert grasps[1].quality < grasps[0].quality
    # antipodal never proposes a pair wider than the gripper: only the small box is grasped
    for g in AntipodalDepthPolicy().predict(obs):
        assert _in_box(small, to_world(g, obs).position)


@pytest.mark.parametrize("cls", [CentroidPCAPolicy, AntipodalDepthPolicy])
def test_empty_table_gives_no_grasp(cls, empty_obs):
    assert cls().predict(empty_obs) == []


@pytest.mark.parametrize("cls", [CentroidPCAPolicy, AntipodalDepthPolicy])
def test_objects_outside_workspace_are_ignored(cls):
    outside = Box(x=0.30, y=0.0, lx=0.06, ly=0.04, h=0.05, yaw=0.0)  # workspace x is [0.35, 0.65]
    obs = make_observation([outside])
    assert abs(project(obs.K, obs.T_world_camera, np.array([[0.30, 0.0, TABLE_Z]]))[0, 1] - 149.5) < 150
    assert cls().predict(obs) == []


@pytest.mark.parametrize("cls", [CentroidPCAPolicy, AntipodalDepthPolicy])
def test_tilted_camera_predictions_fall_on_the_object(cls, tilted_box_obs):
    obs = tilted_box_obs
    grasps = cls().predict(obs)
    assert grasps
    for g in grasps:
        t = to_world(g, obs)
        assert _in_box(BOX, t.position), t.position
        assert t.surface_z > TABLE_Z + 0.02  # on the box, not the table
        assert axis_angle_deg(t.R_world_tcp[:, 0], box_short_axis(BOX)) < 10.0


@pytest.mark.parametrize("model", ["dex", "kinect"])
@pytest.mark.parametrize("cls", [CentroidPCAPolicy, AntipodalDepthPolicy])
def test_baselines_survive_depth_noise(model, cls):
    """A ~3 % depth scale error lifts the whole table by ~1.7 cm: the table is re-estimated."""
    clean = make_observation([BOX])
    for seed in range(4):
        depth = apply_depth_noise(clean.depth, np.random.default_rng(seed), model, edge_holes=0.3)
        obs = dataclasses.replace(clean, depth=depth)
        grasps = cls().predict(obs)
        assert grasps
        t = to_world(grasps[0], obs)
        assert _in_box(BOX, t.position)
        assert axis_angle_deg(t.R_world_tcp[:, 0], box_short_axis(BOX)) < 10.0


def _check_random_on_table(obs, grasps):
    f = 0.5 * (obs.K[0, 0] + obs.K[1, 1])
    for g in grasps:
        assert isinstance(g, ImageGrasp)
        d = float(obs.depth[int(g.v), int(g.u)])
        p = obs.backproject(g.u, g.v, d)
        assert abs(p[2] - TABLE_Z) < 0.005
        assert np.all(p[:2] >= obs.workspace_min[:2]) and np.all(p[:2] <= obs.workspace_max[:2])
        assert 0.0 <= g.angle < math.pi and 0.0 <= g.quality <= 1.0
        assert 0.0 < g.width_px * d / f <= obs.gripper_max_width + 1e-9


@pytest.mark.parametrize("cam", ["top", "tilted"])
def test_random_hits_free_table_in_workspace(cam, box_obs, tilted_box_obs):
    obs = box_obs if cam == "top" else tilted_box_obs
    pol = RandomPolicy()
    for seed in range(10):
        pol.reset(seed)
        grasps = pol.predict(obs)
        assert len(grasps) == 5
        _check_random_on_table(obs, grasps)
        assert [g.quality for g in grasps] == sorted((g.quality for g in grasps), reverse=True)
        for g in grasps:  # never on the box
            assert not _in_box(BOX, to_world(g, obs).position, tol=-0.003)


def test_random_is_seeded(box_obs):
    a, b = RandomPolicy(), RandomPolicy()
    a.reset(42)
    b.reset(42)
    first = a.predict(box_obs)
    assert first == b.predict(box_obs)
    a.reset(43)
    assert a.predict(box_obs) != first
    a.reset(42)
    assert a.predict(box_obs) == first  # reset restarts the stream
    # the global RNG is not used
    np.random.seed(0)
    a.reset(42)
    x = a.predict(box_obs)
    np.random.seed(1)
    a.reset(42)
    assert a.predict(box_obs) == x


def test_random_on_empty_table_and_without_table(empty_obs):
    grasps = RandomPolicy().predict(empty_obs)
    assert len(grasps) == 5
    _check_random_on_table(empty_obs, grasps)
    no_depth = dataclasses.replace(empty_obs, depth=np.zeros_like(empty_obs.depth))
    assert RandomPolicy().predict(no_depth) == []


def _in_shape(sh, p: np.ndarray, tol: float = 0.002) -> bool:
    if isinstance(sh, Box):
        return _in_box(sh, p, tol)
    return math.hypot(p[0] - sh.x, p[1] - sh.y) <= sh.radius + tol


@pytest.mark.parametrize("tilt", [0.0, 25.0])
def test_clutter_grasps_land_on_objects(tilt):
    shapes = [
        Box(0.42, -0.09, 0.08, 0.04, 0.05, 0.4),
        Box(0.58, 0.08, 0.10, 0.035, 0.03, -1.0),
        Box(0.60, -0.07, 0.05, 0.05, 0.07, 0.2),
        Cylinder(0.45, 0.07, 0.03, 0.09),
        Cylinder(0.52, -0.01, 0.02, 0.06),
    ]
    T = top_down_camera() if tilt == 0.0 else tilted_camera(tilt, azimuth_deg=160.0)
    obs = make_observation(shapes, T_world_camera=T)
    cp = CentroidPCAPolicy().predict(obs)
    assert len(cp) == 5  # one grasp per object
    hit = set()
    for g in cp:
        p = to_world(g, obs).position
        owners = [i for i, sh in enumerate(shapes) if _in_shape(sh, p)]
        assert len(owners) == 1
        hit.add(owners[0])
    assert hit == set(range(5))
    ap = AntipodalDepthPolicy().predict(obs)
    assert len(ap) == 10
    for g in ap:
        t = to_world(g, obs, width_margin_m=0.0)
        assert any(_in_shape(sh, t.position) for sh in shapes)
        assert t.width_m <= obs.gripper_max_width  # pair width (<= 8 cm) + the policy's 5 mm margin


def test_table_offset_recovers_a_depth_scale_error():
    clean = make_observation([BOX])
    for scale in (0.97, 1.0, 1.04):
        obs = dataclasses.replace(clean, depth=(clean.depth * scale).astype(np.float32))
        seg = segment(obs, estimate_table=False)
        # camera 0.55 m above the table: the table appears at -(scale - 1) * 0.55
        assert table_offset(seg.height, seg.in_ws) == pytest.approx(-(scale - 1.0) * 0.55, abs=1e-3)
        est = segment(obs)
        assert 0.9 < est.mask.sum() / segment(clean).mask.sum() < 1.1
    # without the estimate a 3 % short depth turns the whole workspace into "object"
    obs = dataclasses.replace(clean, depth=(clean.depth * 0.97).astype(np.float32))
    assert segment(obs, estimate_table=False).mask.sum() > 5 * segment(clean).mask.sum()


def test_fill_holes_uses_the_farther_neighbour():
    d = np.full((20, 20), 0.55, dtype=np.float32)
    d[:, :10] = 0.50  # object on the left, table on the right
    d[5, 10] = 0.0  # a hole on the step: neighbours 0.50 and 0.55
    d[12:19, 2:9] = 0.0  # a 7x7 hole inside the object
    d[0, 0] = np.nan
    out = fill_holes(d, iterations=2)
    assert out.dtype == np.float32
    assert out[5, 10] == pytest.approx(0.55)
    assert out[0, 0] == pytest.approx(0.50)
    assert np.all(out[12:19, 2:9][[0, 1, -2, -1], :] > 0)  # two rings filled
    assert np.all(out[14:17, 4:7] == 0.0)  # the core stays a hole
