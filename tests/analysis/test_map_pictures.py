"""Pictures of a grasp-map policy's input, peaks and quality map, and ``graspbench render-maps`` (needs torch)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("torch")

from graspbench.analysis.map_pictures import map_tiles  # noqa: E402
from graspbench.cli import main  # noqa: E402
from graspbench.learning.net_frame import grasp_to_image  # noqa: E402
from graspbench.policies.learned import LearnedPolicyError  # noqa: E402
from graspbench.policies.registry import load_policy  # noqa: E402
from graspbench.running.runner import trial_seed  # noqa: E402
from graspbench.trial.run import first_observation  # noqa: E402
from graspbench.world.suite import load_suite  # noqa: E402

GREEN = (40, 220, 60)
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def obs():
    """ur5-wrist-single trial 21's first capture: a triangle block at the crop's bottom-right edge."""
    return first_observation(load_suite("ur5-wrist-single").scene, trial_seed(0, 21))[1]


def test_the_tiles_show_the_policy_s_own_peaks_and_the_frame_they_lie_in(obs):
    policy = load_policy("ggcnn")  # the shipped 120 px weights: border 20 x 120 / 300 = 8 px
    t = map_tiles(policy, obs, size=240)
    assert t.input.shape == t.quality.shape == (240, 240, 3) and t.input.dtype == np.uint8
    assert t.border_px == 8 and t.max_quality > 0.2
    predicted = policy.predict(obs)
    assert len(t.grasps) == len(predicted) >= 1
    for g, p in zip(t.grasps, predicted):
        back = grasp_to_image(g, obs.depth.shape, policy.size)
        assert (back.u, back.v) == pytest.approx((p.u, p.v)) and back.quality == pytest.approx(p.quality)
    f = 240 / policy.size
    edge = int(8 * f)  # the frame, drawn where peaks stop being allowed
    assert tuple(t.quality[120, edge]) == GREEN and tuple(t.quality[edge, 120]) == GREEN
    assert tuple(t.quality[120, edge - 3]) != GREEN
    hot = np.unravel_index(np.argmax(t.quality.sum(axis=2)), t.quality.shape[:2])
    assert hot[0] > 180 and hot[1] > 180  # the quality sits on the block at the bottom-right edge
    red = (t.input[..., 0] > 200) & (t.input[..., 1] < 60) & (t.input[..., 2] < 60)
    assert red.sum() > 20  # the jaw line is drawn


def test_the_border_scales_with_the_input_size(obs):
    assert map_tiles(load_policy("grconvnet"), obs, size=112).border_px == 10  # 20 x 112 / 224
    assert map_tiles(load_policy("ggcnn", weights=str(REPO / "results/learned/ggcnn-300.pt")), obs, size=64).border_px == 20


def test_a_policy_without_grasp_maps_is_refused(obs):
    with pytest.raises(LearnedPolicyError, match="not a grasp-map network policy"):
        map_tiles(load_policy("centroid-pca"), obs)


def test_render_maps_writes_a_row_per_trial_and_two_tiles_per_policy(tmp_path, capsys):
    out = tmp_path / "maps.png"
    assert main(["render-maps", "--suite", "ur5-wrist-single", "--policy", "ggcnn", "--policy", "grconvnet",
                 "--first", "21", "--trials", "2", "--size", "96", "--out", str(out)]) == 0
    img = cv2.imread(str(out))
    assert img.shape == (2 * 96, 4 * 96, 3)
    assert "2 trials from trial 21 x 2 policies" in capsys.readouterr().out
    assert main(["render-maps", "--suite", "ur5-wrist-single", "--policy", "random", "--out", str(out)]) == 2
    assert "random: not a grasp-map network policy" in capsys.readouterr().err


def test_the_tiles_show_what_the_policy_sees_on_the_fixed_kinect_and_its_peak_is_the_grasp_it_returns():
    """On the RM65's Kinect, ggcnn runs in the virtual top-down view: the tiles are of that view,
    and their best peak, placed through the virtual camera, is the pose the policy returns."""
    from graspbench.policies.learned import _as_poses
    from graspbench.trial.run import first_observation
    from graspbench.world.suite import load_suite

    obs = first_observation(load_suite("rm65-kinect-single").scene, 0)[1]
    p = load_policy("ggcnn:num_grasps=1")
    t = map_tiles(p, obs)
    seen = p.seen_observation(obs)
    assert seen is not obs and seen.depth.shape == (300, 300)
    (pose,) = _as_poses([grasp_to_image(t.grasps[0], seen.depth.shape, p.size, p.frame)], seen)
    (returned,) = p.predict(obs)
    assert np.allclose(pose.T_world_tcp, returned.T_world_tcp) and pose.width_m == pytest.approx(returned.width_m)
    camera = map_tiles(load_policy("ggcnn:num_grasps=1,view=camera"), obs)
    assert not np.array_equal(camera.input, t.input)  # the camera's own image, not the view
