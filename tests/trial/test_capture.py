"""observe(): one capture of a world, independent of any policy."""

import numpy as np
import pytest

from graspbench.trial.capture import object_truth, observe
from graspbench.world.camera import RGBDRenderer
from graspbench.world.depth_noise import DepthNoise
from graspbench.world.spec import SceneSpec
from tests.helpers import single_box_world


@pytest.fixture
def world_and_renderer():
    world = single_box_world(SceneSpec(depth_noise={"model": "dex", "edge_holes": 0.5}))
    r = RGBDRenderer(world.model, world.spec.camera_spec(), world.spec.camera_name)
    yield world, r
    r.close()


def test_observe_without_a_policy(world_and_renderer):
    world, r = world_and_renderer
    obs = observe(world, r, want_rgb=True, with_truth=True)
    assert obs.rgb.dtype == np.uint8 and obs.rgb.any() and obs.rgb.shape == obs.depth.shape + (3,)
    assert obs.depth.dtype == np.float32 and (obs.depth > 0).mean() > 0.9
    assert obs.gripper_max_width == world.spec.gripper.stroke_m
    assert len(obs.ground_truth) == 1 and obs.ground_truth[0].name == world.objects[0].model.name
    assert np.allclose(obs.ground_truth[0].position, world.data.xpos[world.objects[0].body_id])
    lean = observe(world, r, want_rgb=False, with_truth=False)
    assert not lean.rgb.any() and lean.ground_truth is None
    assert np.array_equal(lean.depth, obs.depth)  # no generator: no noise


def test_depth_noise_comes_from_the_spec_and_the_generator_only(world_and_renderer):
    world, r = world_and_renderer
    assert isinstance(world.spec.depth_noise, DepthNoise) and world.spec.depth_noise.model == "dex"
    clean = observe(world, r, want_rgb=False)
    a = observe(world, r, np.random.default_rng(3), want_rgb=False)
    b = observe(world, r, np.random.default_rng(3), want_rgb=True)  # rendering RGB draws nothing
    assert np.array_equal(a.depth, b.depth) and not np.array_equal(a.depth, clean.depth)
    assert (a.depth == 0).sum() > (clean.depth == 0).sum()  # holes at depth edges


def test_object_truth_skips_removed_objects():
    world = single_box_world()
    assert len(object_truth(world)) == 1
    world.objects[0].removed = True
    assert object_truth(world) == () and len(object_truth(world, active_only=False)) == 1
