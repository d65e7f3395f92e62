"""depth_noise: seeded, optional noise models for simulated depth."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from graspbench.world.depth_noise import DepthNoise, apply_depth_noise, depth_edges
from tests.synthetic import Box, Cylinder, make_observation


@pytest.fixture(scope="module")
def scene_depth() -> np.ndarray:
    obs = make_observation(
        [Box(0.5, 0.0, 0.12, 0.05, 0.05, math.radians(20)), Cylinder(0.42, 0.08, 0.03, 0.08)]
    )
    return obs.depth


def _rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)


def test_none_returns_an_identical_copy(scene_depth):
    out = apply_depth_noise(scene_depth, _rng(0), "none")
    assert out is not scene_depth
    np.testing.assert_array_equal(out, scene_depth)
    np.testing.assert_array_equal(DepthNoise().apply(scene_depth, _rng(0)), scene_depth)
    assert not DepthNoise().enabled


@pytest.mark.parametrize("model", ["dex", "kinect"])
def test_seeded_determinism(model, scene_depth):
    a = apply_depth_noise(scene_depth, _rng(7), model, edge_holes=0.3)
    b = apply_depth_noise(scene_depth, _rng(7), model, edge_holes=0.3)
    c = apply_depth_noise(scene_depth, _rng(8), model, edge_holes=0.3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a.dtype == scene_depth.dtype and a.shape == scene_depth.shape
    assert not np.array_equal(a, scene_depth)


def test_dex_is_unbiased_with_a_few_percent_scale_spread(scene_depth):
    ratios = []
    for seed in range(200):
        out = apply_depth_noise(scene_depth, _rng(seed), "dex")
        ratios.append(float(np.mean(out / scene_depth - 1.0)))
    ratios = np.array(ratios)
    assert abs(ratios.mean()) < 0.01  # mean relative error < 1 %
    # one Gamma(1000, 0.001) draw per image: relative std sqrt(1000) * 0.001 = 3.2 %
    assert 0.02 < ratios.std() < 0.045


def test_dex_gaussian_field_is_smooth_and_about_5mm():
    flat = np.full((120, 160), 0.6, dtype=np.float32)
    # make the multiplicative draw negligible and always add the field
    out = apply_depth_noise(flat, _rng(3), "dex", gamma_shape=1e12, gamma_scale=1e-12, gp_prob=1.0)
    r = out.astype(np.float64) - 0.6
    assert 0.002 < r.std() < 0.0065
    neighbour_corr = np.corrcoef(r[:, :-1].ravel(), r[:, 1:].ravel())[0, 1]
    assert neighbour_corr > 0.8  # drawn at 1/4 resolution and upsampled: strongly correlated
    # with gp_prob = 0 only the (negligible) scale remains
    out0 = apply_depth_noise(flat, _rng(3), "dex", gamma_shape=1e12, gamma_scale=1e-12, gp_prob=0.0)
    assert np.max(np.abs(out0 - 0.6)) < 1e-4


def test_dex_field_applied_about_half_the_time():
    flat = np.full((40, 40), 0.6, dtype=np.float32)
    with_field = 0
    for seed in range(200):
        out = apply_depth_noise(flat, _rng(seed), "dex")
        with_field += int(np.std(out) > 1e-4)  # the scale alone leaves the image flat
    assert 70 < with_field < 130


def test_kinect_noise_grows_with_distance_and_is_quantised():
    near = np.full((100, 100), 0.6, dtype=np.float32)
    far = np.full((100, 100), 2.5, dtype=np.float32)
    s_near = np.std(apply_depth_noise(near, _rng(1), "kinect", quant_m=0.0))
    s_far = np.std(apply_depth_noise(far, _rng(1), "kinect", quant_m=0.0))
    assert s_near == pytest.approx(0.0012 + 0.0019 * 0.2**2, rel=0.1)
    assert s_far == pytest.approx(0.0012 + 0.0019 * 2.1**2, rel=0.1)
    out = apply_depth_noise(far, _rng(1), "kinect").astype(np.float64)
    steps = out / 0.001
    assert np.max(np.abs(steps - np.round(steps))) < 1e-3  # multiples of 1 mm (float32 rounding)


def test_edge_holes_only_at_depth_discontinuities(scene_depth):
    d = scene_depth.astype(np.float64)
    out = apply_depth_noise(scene_depth, _rng(5), "none", edge_holes=1.0)
    dropped = (out == 0) & (scene_depth > 0)
    assert dropped.sum() > 100
    # flat pixels (top-down: the table and the object tops have exactly constant depth) survive
    k = np.ones((3, 3), np.uint8)
    spread = cv2.dilate(scene_depth, k) - cv2.erode(scene_depth, k)
    flat = spread < 1e-6
    assert flat.sum() > 0.8 * flat.size
    assert not np.any(dropped & flat)
    np.testing.assert_array_equal(out[flat], scene_depth[flat])
    # every pixel beside a step of more than 2 cm is dropped when p = 1
    step = np.zeros(d.shape, bool)
    big_v = np.abs(np.diff(d, axis=0)) > 0.02
    big_u = np.abs(np.diff(d, axis=1)) > 0.02
    step[1:] |= big_v
    step[:-1] |= big_v
    step[:, 1:] |= big_u
    step[:, :-1] |= big_u
    assert step.sum() > 100 and np.all(dropped[step])
    # with p = 0.5 roughly half of the edge pixels go
    edges = depth_edges(scene_depth)
    half = apply_depth_noise(scene_depth, _rng(5), "none", edge_holes=0.5)
    frac = ((half == 0) & edges).sum() / edges.sum()
    assert 0.4 < frac < 0.6


def test_zeros_stay_zero_and_nan_becomes_hole(scene_depth):
    d = scene_depth.copy()
    holes = _rng(11).random(d.shape) < 0.05
    d[holes] = 0.0
    d[0, 0] = np.nan
    for model in ("none", "dex", "kinect"):
        for seed in range(5):
            out = apply_depth_noise(d, _rng(seed), model, edge_holes=0.5, gp_prob=1.0)
            assert np.all(out[holes] == 0.0), model
            assert np.all(np.isfinite(out)) and np.all(out >= 0.0)
    assert apply_depth_noise(d, _rng(0), "dex")[0, 0] == 0.0


def test_depth_noise_config_from_dict():
    cfg = DepthNoise.from_dict({"model": "dex", "edge_holes": 0.2, "gp_prob": 1})
    assert cfg == DepthNoise(model="dex", edge_holes=0.2, gp_prob=1.0)
    assert cfg.enabled
    assert DepthNoise.from_dict({}) == DepthNoise()
    assert DepthNoise.from_dict(None) == DepthNoise()
    d = np.full((30, 30), 0.7, dtype=np.float32)
    expected = apply_depth_noise(d, _rng(4), "dex", edge_holes=0.2, gp_prob=1.0)
    np.testing.assert_array_equal(cfg.apply(d, _rng(4)), expected)
    with pytest.raises(ValueError, match="sigma"):
        DepthNoise.from_dict({"model": "dex", "sigma": 0.01})
    with pytest.raises(ValueError, match="'gaussian'"):
        DepthNoise.from_dict({"model": "gaussian"})
    with pytest.raises(ValueError, match="edge_holes"):
        DepthNoise.from_dict({"edge_holes": 1.5})
    with pytest.raises(ValueError, match="numbers"):
        DepthNoise.from_dict({"gp_sigma": "lots"})


def test_apply_rejects_unknown_model_and_parameter():
    d = np.full((10, 10), 0.5, dtype=np.float32)
    with pytest.raises(ValueError, match="'perlin'"):
        apply_depth_noise(d, _rng(0), "perlin")
    with pytest.raises(ValueError, match="gp_sgima"):
        apply_depth_noise(d, _rng(0), "dex", gp_sgima=0.01)
