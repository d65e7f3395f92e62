"""The network frame: image pixels <-> a network's S x S input, one geometry for training and policies."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graspbench.learning.net_frame import crop_box, grasp_to_image, image_to_net, mask_to_net, rects_to_net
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
