"""Rotated patches, Angle-Net's training pairs and the cascade's angle rule (no torch)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graspbench.learning.angle_patches import CLASS_SPACING, angle_pairs, refine_angle, rotated_patch, wrap_angle
from graspbench.learning.rectangles import GraspRectangle


def _bar(angle: float, size: int = 100, length: float = 60, width: float = 6) -> np.ndarray:
    """A 1 x size x size input with a bar of ones through the centre along image direction ``angle``."""
    x = np.zeros((1, size, size), np.float32)
    x[0][GraspRectangle(size / 2, size / 2, angle, length, width).mask((size, size))] = 1.0
    return x


def _axis_angle(img: np.ndarray) -> float:
    """The principal axis (rad, from +u towards +v) of an image's bright pixels."""
    v, u = np.nonzero(img > 0.5)
    cov = np.cov(np.stack([u - u.mean(), v - v.mean()]))
    w, vec = np.linalg.eigh(cov)
    return float(wrap_angle(math.atan2(vec[1, -1], vec[0, -1])))


def _diff_deg(a: float, b: float) -> float:
    return math.degrees(abs(float(wrap_angle(a - b))))


@pytest.mark.parametrize("deg", [0, 30, -60, 90, 135])
def test_the_patch_turns_the_reference_direction_onto_its_u_axis(deg):
    a = math.radians(deg)
    p = rotated_patch(_bar(a), 50, 50, a, window=48, patch=32)
    assert p.shape == (1, 32, 32) and p.dtype == np.float32
    assert _diff_deg(_axis_angle(p[0]), 0.0) < 3  # the bar lies along the patch's rows
    # a reference 40 deg short of the bar leaves the bar at +40 deg in the patch
    p = rotated_patch(_bar(a), 50, 50, a - math.radians(40), window=48, patch=32)
    assert _diff_deg(_axis_angle(p[0]), math.radians(40)) < 3


def test_the_patch_is_centred_on_the_point_and_zero_outside_the_frame():
    x = np.zeros((2, 60, 80), np.float32)
    x[:, 20, 70] = 5.0  # one bright pixel at (u, v) = (70, 20)
    p = rotated_patch(x, 70, 20, 0.0, window=16, patch=16)
    assert p.shape == (2, 16, 16)
    peak = np.unravel_index(np.argmax(p[0]), p[0].shape)
    assert abs(peak[0] - 7.5) <= 0.5 and abs(peak[1] - 7.5) <= 0.5
    assert np.all(p[:, :, -3:] == 0)  # u > 79 is outside the frame


def test_wrap_angle_keeps_axes_in_the_half_open_range():
    a = np.array([0.0, math.pi / 2, -math.pi / 2, math.pi, 3 * math.pi / 4, -3 * math.pi / 4, 7.0])
    w = wrap_angle(a)
    assert np.all(w > -math.pi / 2 - 1e-12) and np.all(w <= math.pi / 2 + 1e-12)
    assert np.allclose(np.cos(2 * w), np.cos(2 * a)) and np.allclose(np.sin(2 * w), np.sin(2 * a))
    assert w[2] == pytest.approx(math.pi / 2) and w[3] == pytest.approx(0.0, abs=1e-12)


def test_refine_angle_keeps_the_fine_angle_within_one_class_spacing_only():
    assert refine_angle(math.pi / 4, math.radians(10)) == pytest.approx(math.radians(55))
    assert refine_angle(math.pi / 2, math.radians(20)) == pytest.approx(math.radians(-70))  # wrapped
    assert refine_angle(math.pi / 4, CLASS_SPACING + 1e-6) == pytest.approx(math.pi / 4)  # falls back
    assert refine_angle(0.0, -math.radians(50)) == 0.0


def test_training_pairs_are_residuals_from_offset_references():
    x = _bar(math.radians(25), size=120)
    rects = [GraspRectangle(60 + t, 60 + t * 0.4, math.radians(25), 30, 8) for t in (-20, 0, 20)]
    patches, targets, refs = angle_pairs(x, rects, np.random.default_rng(3), per_image=8, window=48, patch=32)
    assert patches.shape == (3, 1, 32, 32) and targets.shape == (3,) and refs.shape == (3,)
    assert np.all(np.abs(targets) <= CLASS_SPACING + 1e-6)
    for p, t, r in zip(patches, targets, refs):
        assert _diff_deg(r + t, math.radians(25)) < 1e-4  # reference + residual = the label's angle
        assert _diff_deg(_axis_angle(p[0]), t) < 4  # the bar lies at the residual in the patch
    again = angle_pairs(x, rects, np.random.default_rng(3), per_image=8, window=48, patch=32)
    assert all(np.array_equal(a, b) for a, b in zip((patches, targets, refs), again))
    two = angle_pairs(x, rects, np.random.default_rng(3), per_image=2, window=48, patch=32)
    assert two[0].shape[0] == 2
    none = angle_pairs(x, [], np.random.default_rng(3))
    assert none[0].shape == (0, 1, 32, 32) and none[1].shape == (0,)
