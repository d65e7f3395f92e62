"""The network frame: image pixels <-> a network's S x S input, one geometry for training and policies."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graspbench.learning.grasp_maps import GRASPBENCH_MAPS, MapConvention, maps_to_grasps
from graspbench.learning.net_frame import (NATIVE, SQUARE, NetFrameError, crop_box, frame_of, grasp_to_image,
                                           image_to_net, mask_to_net, rects_to_net)
from graspbench.learning.rectangles import GraspRectangle
from graspbench.policies.api import ImageGrasp


@pytest.mark.parametrize("shape,size", [((60, 80), 48), ((300, 300), 300), ((480, 640), 224), ((90, 40), 36)])
def test_grasp_to_image_inverts_rects_to_net(shape, size):
    rng = np.random.default_rng(3)
    h, w = shape
    side, x0, y0 = crop_box(h, w)
    for _ in range(50):
        u, v = x0 + rng.uniform(0, side - 1), y0 + rng.uniform(0, side - 1)
        r = GraspRectangle(u, v, rng.uniform(-math.pi / 2, math.pi / 2), rng.uniform(5, 40), 8.0)
        (n,) = rects_to_net([r], shape, size)
        back = grasp_to_image(ImageGrasp(n.u, n.v, n.angle, n.length, 0.5), shape, size)
        assert back.u == pytest.approx(u, abs=1e-9) and back.v == pytest.approx(v, abs=1e-9)
        assert back.width_px == pytest.approx(r.length) and back.angle == pytest.approx(r.angle)
        assert back.quality == 0.5


def test_crop_is_the_centred_square_and_the_input_is_its_resize():
    assert crop_box(60, 80) == (60, 10, 0) and crop_box(80, 60) == (60, 0, 10) and crop_box(60, 80, 0.5) == (30, 25, 15)
    depth = np.full((60, 80), 0.7, np.float32)
    depth[:, :10] = 0.3  # outside the crop: must not reach the input
    depth[20:40, 30:50] = 0.6  # the centre of the image
    x = image_to_net(depth, None, "depth", 30)
    assert x.shape == (1, 30, 30) and x.dtype == np.float32
    assert x[0, 15, 15] < x[0, 2, 2]  # the raised block, nearer than the table, at the centre
    assert np.allclose(x[0, :, :3], x[0, 0, 0])  # no trace of the left strip
    rgb = np.zeros((60, 80, 3), np.uint8)
    assert image_to_net(depth, rgb, "rgbd", 30).shape == (4, 30, 30)


@pytest.mark.parametrize("shape,size,zoom", [((60, 80), 48, 1.0), ((120, 90), 36, 1.0), ((100, 100), 120, 0.7)])
def test_a_point_lands_in_the_input_where_its_rectangle_goes(shape, size, zoom):
    """The pixels themselves: a blob drawn at (u, v) in the image peaks in the network input at
    the centre rects_to_net gives its rectangle (so the two cannot share a wrong convention)."""
    h, w = shape
    side, x0, y0 = crop_box(h, w, zoom)
    for u, v in ((x0 + 0.3 * side, y0 + 0.6 * side), (x0 + 0.71 * side, y0 + 0.25 * side)):
        vv, uu = np.mgrid[0:h, 0:w]
        depth = (0.7 - 0.1 * np.exp(-((uu - u) ** 2 + (vv - v) ** 2) / (2 * (0.08 * side) ** 2))).astype(np.float32)
        x = -image_to_net(depth, None, "depth", size, zoom)[0]  # nearer = higher
        (n,) = rects_to_net([GraspRectangle(u, v, 0.0, 10, 5)], shape, size, zoom)
        wts = np.clip(x - np.percentile(x, 90), 0, None)
        r, c = np.mgrid[0:size, 0:size]
        assert (wts * c).sum() / wts.sum() == pytest.approx(n.u, abs=0.15)
        assert (wts * r).sum() / wts.sum() == pytest.approx(n.v, abs=0.15)


@pytest.mark.parametrize("zoom,rot", [(1.0, 0), (0.7, 1), (0.5, 3)])
def test_a_mask_goes_where_the_image_and_the_rectangles_go(zoom, rot):
    """A blob's mask through mask_to_net lands where image_to_net puts the blob's pixels and where
    rects_to_net puts a rectangle at its centre."""
    h, w, size = 90, 120, 48
    mask = np.zeros((h, w), bool)
    mask[40:52, 55:75] = True  # centre (64.5, 45.5)
    depth = np.where(mask, 0.6, 0.7).astype(np.float32)
    m = mask_to_net(mask, size, zoom, rot)
    x = image_to_net(depth, None, "depth", size, zoom, rot)[0]
    assert m.shape == (size, size) and m.dtype == bool
    assert np.mean(m == (x < x.mean())) > 0.97  # the same pixels, to the resampling at the blob's rim
    (r,) = rects_to_net([GraspRectangle(64.5, 45.5, 0.0, 10, 4)], (h, w), size, zoom, rot)
    vs, us = np.nonzero(m)
    assert abs(us.mean() - r.u) < 1.0 and abs(vs.mean() - r.v) < 1.0


@pytest.mark.parametrize("shape,size", [((576, 640), 300), ((300, 300), 224), ((480, 640), 224)])
def test_the_native_frame_is_a_centred_crop_of_the_network_s_side_with_no_resize(shape, size):
    h, w = shape
    side, x0, y0 = crop_box(h, w, size=size, frame=NATIVE)
    assert (side, x0, y0) == (size, (w - size) // 2, (h - size) // 2)
    rng = np.random.default_rng(1)
    depth = rng.uniform(0.5, 0.9, shape).astype(np.float32)
    x = image_to_net(depth, None, "depth", size, frame=NATIVE)[0]
    inside = depth[y0:y0 + size, x0:x0 + size]
    assert np.allclose(x - x.mean(), inside - inside.mean(), atol=1e-5)  # pixel for pixel
    for _ in range(20):  # and a grasp maps back by the crop's offset alone
        u, v = rng.uniform(0, size - 1, 2)
        back = grasp_to_image(ImageGrasp(u, v, 0.3, 40.0, 0.9), shape, size, NATIVE)
        assert (back.u, back.v, back.width_px, back.angle) == pytest.approx((u + x0, v + y0, 40.0, 0.3))


def test_a_native_crop_larger_than_the_image_is_missing_depth_outside_it():
    depth = np.full((200, 260), 0.8, np.float32)
    side, x0, y0 = crop_box(200, 260, size=224, frame=NATIVE)
    assert (side, x0, y0) == (224, 18, -12)
    x = image_to_net(depth, np.zeros((200, 260, 3), np.uint8), "rgbd", 224, frame=NATIVE)
    assert x.shape == (4, 224, 224) and np.isfinite(x).all()  # the missing band filled as holes are


def test_the_frame_a_weights_file_names():
    assert frame_of({}) == SQUARE and frame_of({"frame": {"kind": "native"}}) == NATIVE
    with pytest.raises(NetFrameError, match="unknown network frame 'metric'"):
        frame_of({"frame": {"kind": "metric"}})
    with pytest.raises(NetFrameError, match="needs the network's input size"):
        crop_box(100, 100, frame=NATIVE)


def test_a_counter_clockwise_convention_reads_the_angle_mirrored_and_the_width_at_its_scale():
    """Maps of one grasp at angle t in the authors' convention (ccw on screen, width / 112 px)
    decode to graspbench's -t and the same opening in px."""
    size, t, opening = 64, 0.4, 50.0
    pos = np.zeros((size, size), np.float32)
    pos[30:35, 28:33] = 1.0
    conv = MapConvention("ccw", 112.0)
    maps = np.stack([pos, np.full_like(pos, math.cos(2 * t)), np.full_like(pos, math.sin(2 * t)),
                     np.full_like(pos, opening / 112.0)])
    (g,) = maps_to_grasps(*conv.to_graspbench(maps), num_grasps=1, min_distance=2)
    assert g.angle == pytest.approx(-t, abs=1e-4) and g.width_px == pytest.approx(opening, rel=1e-4)
    (same,) = maps_to_grasps(*GRASPBENCH_MAPS.to_graspbench(maps), num_grasps=1, min_distance=2)
    assert same.angle == pytest.approx(t, abs=1e-4)
    assert GRASPBENCH_MAPS.to_graspbench(maps) is maps
    assert MapConvention.of({"maps": {"angle": "ccw", "width_scale_px": 112}}) == conv
    with pytest.raises(ValueError, match="angle must be one of cw, ccw"):
        MapConvention("clockwise")
