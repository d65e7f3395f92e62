"""The support plane of a depth image and the object mask standing on it (graspbench.learning.support_plane)."""

from __future__ import annotations

import numpy as np

from graspbench.learning.support_plane import fit_support_plane, object_mask, plane_depth
from tests import synthetic as syn

SHAPES = (syn.Box(0.45, -0.05, 0.06, 0.04, 0.05, yaw=0.4), syn.Cylinder(0.56, 0.06, 0.03, 0.08))


def _truth(obs, shapes=SHAPES):
    """The pixels where the rendered scene differs from the bare table (the objects)."""
    table = syn.render_depth(obs.K, obs.T_world_camera, obs.width, obs.height, ())
    return np.abs(obs.depth - table) > 1e-6


def test_the_plane_is_the_table_and_the_mask_the_objects_from_above():
    obs = syn.make_observation(SHAPES)
    table = syn.render_depth(obs.K, obs.T_world_camera, obs.width, obs.height, ())
    coef = fit_support_plane(obs.depth)
    assert np.allclose(plane_depth(coef, obs.depth.shape), table, atol=1e-4)  # the objects pulled nothing
    mask, truth = object_mask(obs.depth), _truth(obs)
    assert truth.sum() > 1000
    # every object pixel but a rim of the opening, and nothing of the table
    assert (mask & truth).sum() >= 0.95 * truth.sum() and not (mask & ~truth).any()


def test_a_tilted_camera_sees_a_tilted_plane_and_the_same_objects():
    obs = syn.make_observation(SHAPES, T_world_camera=syn.tilted_camera(35.0))
    table = syn.render_depth(obs.K, obs.T_world_camera, obs.width, obs.height, ())
    depth_range = float(table.max() - table.min())
    assert depth_range > 0.1  # the table's depth varies a lot across the image
    mask, truth = object_mask(obs.depth), _truth(obs)
    assert (mask & truth).sum() >= 0.9 * truth.sum() and not (mask & ~truth).any()


def test_low_things_and_noise_are_not_objects():
    obs = syn.make_observation((syn.Box(0.5, 0.0, 0.05, 0.05, 0.004),))  # a 4 mm card
    rng = np.random.default_rng(0)
    noisy = obs.depth + rng.normal(0, 0.001, obs.depth.shape).astype(np.float32)
    assert not object_mask(noisy).any()


def test_an_image_without_readings_has_no_plane_and_no_objects():
    empty = np.zeros((20, 30), np.float32)
    assert fit_support_plane(empty) is None and not object_mask(empty).any()
    obs = syn.make_observation(SHAPES)
    truth = _truth(obs)
    vs, us = np.nonzero(truth)
    v, u = int(np.median(vs)), int(np.median(us))
    holes = obs.depth.copy()
    holes[v - 4:v + 4, u - 4:u + 4] = np.nan  # holes are no readings, not objects
    mask = object_mask(holes)
    assert not mask[v - 4:v + 4, u - 4:u + 4].any() and (mask & truth).sum() >= 0.9 * truth.sum()
