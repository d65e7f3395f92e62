"""Object boxes: the RGB-D fusion paper's detection targets and their decoding (graspbench.learning.object_boxes)."""

from __future__ import annotations

import numpy as np
import pytest

from graspbench.learning.object_boxes import Box, box_targets, boxes_of_mask, decode_boxes


def _mask():
    m = np.zeros((64, 64), bool)
    m[10:20, 5:35] = True  # 30 x 10
    m[40:60, 44:52] = True  # 8 x 20
    m[2:5, 60:62] = True  # 6 px: too small
    return m


def test_regions_give_their_bounding_boxes_in_pixel_edges():
    boxes = sorted(boxes_of_mask(_mask()), key=lambda b: b.y0)
    assert boxes == [Box(4.5, 9.5, 34.5, 19.5), Box(43.5, 39.5, 51.5, 59.5)]
    assert boxes[0].centre == (19.5, 14.5) and boxes[0].contains(5, 10) and not boxes[0].contains(4, 10)
    one = np.zeros((8, 8), bool)
    one[3, 4] = True
    assert boxes_of_mask(one, min_area_px=1) == [Box(3.5, 2.5, 4.5, 3.5)]


def test_targets_put_a_unit_peak_and_the_size_at_each_centre():
    boxes = boxes_of_mask(_mask())
    y = box_targets(boxes, 64)
    assert y.shape == (3, 64, 64) and y.dtype == np.float32
    centres = np.argwhere(y[0] >= 1.0)
    assert len(centres) == 2 and 0 <= y[0].min() and y[0].max() == 1.0
    for b in boxes:
        u, v = (int(np.floor(c + 0.5)) for c in b.centre)  # centres rounded half up
        assert y[0, v, u] == 1.0
        assert y[1, v, u] == pytest.approx((b.x1 - b.x0) / 64) and y[2, v, u] == pytest.approx((b.y1 - b.y0) / 64)
    assert np.count_nonzero(y[1]) == 2 and y[0, 0, 63] < 1e-3  # sizes only at centres; far pixels cold
    assert not box_targets([], 16).any()


def test_decoding_the_targets_gives_the_boxes_back():
    boxes = boxes_of_mask(_mask())
    y = box_targets(boxes, 64)
    # two confidences: each box's Gaussian scaled, the 30 x 10 box's the higher
    heat = np.maximum(0.9 * box_targets(boxes[:1], 64)[0], 0.7 * box_targets(boxes[1:], 64)[0])
    found = decode_boxes(heat, y[1:])
    assert [round(b.score, 6) for b in found] == [0.9, 0.7]
    for f, b in zip(found, boxes):
        # centred on the centre pixel (half a pixel off for an even size), the size exact
        assert abs(f.centre[0] - b.centre[0]) <= 0.5 and abs(f.centre[1] - b.centre[1]) <= 0.5
        assert f.x1 - f.x0 == pytest.approx(b.x1 - b.x0) and f.y1 - f.y0 == pytest.approx(b.y1 - b.y0)
    assert decode_boxes(heat, y[1:], threshold=0.8) == found[:1] and decode_boxes(heat, y[1:], max_boxes=1) == found[:1]
    assert decode_boxes(np.zeros((8, 8)), np.zeros((2, 8, 8))) == []
