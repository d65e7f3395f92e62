"""The grasp networks, their targets and post-processing, and the rectangle metric.

The rectangle metric, targets and post-processing need no torch; the network tests skip when
torch is not installed (the optional ``graspbench[learned]`` extra).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from graspbench.learning.grasp_maps import (
    WIDTH_SCALE_PX, decode_width, encode_width, fill_depth_holes, find_peaks, grasp_targets, label_slots,
    maps_to_grasps, network_input, normalise_depth, normalise_rgb, post_scale, targets_to_grasps)
from graspbench.learning.rectangles import (
    GraspRectangle, accuracy, angle_difference, from_image_grasp, is_success, match, max_match, rectangle_iou, sweep)
from graspbench.policies.api import ImageGrasp

REPO = Path(__file__).resolve().parents[2]


def _run_python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=REPO)


# ---------------------------------------------------------------- torch stays optional

def test_graspbench_and_its_non_net_modules_do_not_import_torch():
    names = sorted(".".join(p.relative_to(REPO).with_suffix("").parts).removesuffix(".__init__")
                   for p in (REPO / "graspbench").rglob("*.py")
                   if "nets" not in p.relative_to(REPO / "graspbench").parts and p.name != "__main__.py")
    proc = _run_python(
        "import importlib, sys\n"
        f"for n in {names!r}: importlib.import_module(n)\n"
        "print('torch' in sys.modules)\n")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "False"


def test_nets_without_torch_is_one_clear_line():
    proc = _run_python(
        "import sys\n"
        "sys.modules['torch'] = None  # as if torch were not installed\n"
        "from graspbench.errors import GraspbenchError, TorchMissing\n"
        "try:\n"
        "    import graspbench.learning.nets\n"
        "except TorchMissing as exc:\n"
        "    assert isinstance(exc, GraspbenchError) and isinstance(exc, ImportError)\n"
        "    print(exc)\n"
        "from graspbench.cli import main\n"
        "sys.exit(main(['nets']))\n")
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "pip install 'graspbench[learned]'" in proc.stdout and len(proc.stdout.strip().splitlines()) == 1
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("graspbench nets: ") and "graspbench[learned]" in err[0]


# ---------------------------------------------------------------- the rectangle metric

def test_angle_difference_is_modulo_pi():
    d = math.radians
    assert angle_difference(0.0, 0.0) == 0.0
    assert angle_difference(d(10), d(-10)) == pytest.approx(d(20))
    assert angle_difference(d(0), d(179)) == pytest.approx(d(1))
    assert angle_difference(d(89), d(-89)) == pytest.approx(d(2))
    assert angle_difference(d(0), d(90)) == pytest.approx(d(90))
    assert angle_difference(d(30), d(30) + math.pi) == pytest.approx(0.0, abs=1e-12)
    # element-wise on arrays (graspbench.learning.label_angles bins label pairs with it), in degrees here
    assert np.degrees(angle_difference(d(10), d(170))) == pytest.approx(20.0)
    assert np.degrees(angle_difference(d(-80), d(80))) == pytest.approx(20.0)
    assert np.degrees(angle_difference(np.array([0.0, d(90)]), np.array([d(90), d(-90)]))) == pytest.approx([90.0, 0.0])


def test_rectangle_pixels_and_corners():
    r = GraspRectangle(u=10, v=10, angle=0.0, length=20, jaw=10)
    m = r.mask((30, 40))
    assert m.sum() == 200
    rows, cols = np.nonzero(m)
    assert (cols.min(), cols.max(), rows.min(), rows.max()) == (0, 19, 5, 14)
    # a closing axis along +v (angle pi/2): the opening runs down the rows
    rv = GraspRectangle(u=20, v=15, angle=math.pi / 2, length=21, jaw=5)
    rows, cols = np.nonzero(rv.mask((40, 40)))
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (5, 25, 18, 22)
    c = r.corners()
    assert np.allclose(c, [[0, 5], [20, 5], [20, 15], [0, 15]])


def test_identical_rectangles_have_iou_one_whatever_the_angle():
    for a in (0.0, 0.3, math.pi / 2, -1.2):
        r = GraspRectangle(50.3, 40.7, a, 40, 20)
        assert rectangle_iou(r, r) == 1.0
        assert match(r, GraspRectangle(50.3, 40.7, a + math.pi, 40, 20)) == 1.0  # a and a + pi: one grasp


def test_axis_aligned_overlap_by_hand():
    a = GraspRectangle(10, 10, 0.0, 20, 10)  # u in [0, 20), v in [5, 15): 200 px
    b = GraspRectangle(20, 10, 0.0, 20, 10)  # u in [10, 30): overlap 10 x 10
    assert rectangle_iou(a, b) == pytest.approx(100 / 300)
    c = GraspRectangle(10, 15, 0.0, 20, 10)  # v in [10, 20): overlap 20 x 5
    assert rectangle_iou(a, c) == pytest.approx(100 / 300)
    far = GraspRectangle(100, 100, 0.0, 20, 10)
    assert rectangle_iou(a, far) == 0.0
    # a 10 x 10 square inside the 20 x 10 rectangle
    assert rectangle_iou(a, GraspRectangle(15, 10, 0.0, 10, 10)) == pytest.approx(0.5)


def test_angle_gate():
    d = math.radians
    a = GraspRectangle(50, 50, 0.0, 40, 20)
    assert match(a, GraspRectangle(50, 50, d(31), 40, 20)) == 0.0
    assert match(a, GraspRectangle(50, 50, d(-31), 40, 20)) == 0.0
    at30 = match(a, GraspRectangle(50, 50, d(30), 40, 20))  # not > 30 deg: the IoU counts
    assert 0.4 < at30 < 1.0 and at30 == rectangle_iou(a, GraspRectangle(50, 50, d(30), 40, 20))
    assert match(a, GraspRectangle(50, 50, d(31), 40, 20), angle_threshold=d(35)) > 0.3
    assert match(a, GraspRectangle(50, 50, d(180 - 20), 40, 20)) > 0.4  # 160 deg is 20 deg off


def test_iou_of_exactly_a_quarter_is_not_a_success():
    a = GraspRectangle(10, 10, 0.0, 20, 10)
    b = GraspRectangle(22, 10, 0.0, 20, 10)  # u in [12, 32): overlap 8 x 10 = 80, union 320
    assert rectangle_iou(a, b) == 0.25
    assert not is_success([b], [a])
    b9 = GraspRectangle(21, 10, 0.0, 20, 10)  # overlap 90 / 310
    assert rectangle_iou(a, b9) == pytest.approx(90 / 310)
    assert is_success([b9], [a])


def test_success_uses_the_best_truth_and_the_top_k_predictions():
    truth = [GraspRectangle(100, 100, 0.0, 40, 20), GraspRectangle(30, 30, 1.0, 40, 20)]
    good = GraspRectangle(31, 30, 1.0, 40, 20)
    bad = GraspRectangle(200, 200, 0.0, 40, 20)
    assert max_match(good, truth) > 0.8
    assert max_match(good, []) == 0.0
    assert is_success([good, bad], truth)
    assert not is_success([bad, good], truth)  # top-1 by default
    assert is_success([bad, good], truth, top_k=2)
    assert not is_success([], truth)
    assert accuracy([[good], [bad], []], [truth, truth, truth]) == pytest.approx(1 / 3)


def test_predicted_grasps_are_rectangles_with_half_their_opening_as_jaw():
    g = ImageGrasp(u=40, v=30, angle=0.2, width_px=50, quality=0.9)
    r = from_image_grasp(g)
    assert (r.u, r.v, r.angle, r.length, r.jaw) == (40, 30, 0.2, 50, 25)
    assert match(g, GraspRectangle(40, 30, 0.2, 50, 25)) == 1.0


def test_sweep_over_iou_and_angle_thresholds():
    truth = GraspRectangle(50, 50, 0.0, 20, 10)
    shifted = GraspRectangle(60, 50, 0.0, 20, 10)  # IoU 1/3, same angle
    turned = GraspRectangle(50, 50, math.radians(20), 20, 10)  # 20 deg off
    iou_turned = rectangle_iou(truth, turned)
    assert 0.4 < iou_turned < 1
    s = sweep([[shifted], [turned]], [[truth], [truth]])
    assert s["iou_thresholds"] == [0.20, 0.25, 0.30, 0.35, 0.40]
    assert s["angle_thresholds_deg"] == [10, 15, 20, 25, 30]
    # rows: angle thresholds; shifted passes IoU < 1/3 at every angle, turned passes from 20 deg on
    assert s["accuracy"] == [[0.5, 0.5, 0.5, 0.0, 0.0]] * 2 + [[1.0, 1.0, 1.0, 0.5, 0.5]] * 3
    assert s["accuracy"][-1][1] == accuracy([[shifted], [turned]], [[truth], [truth]])


# ---------------------------------------------------------------- targets and post-processing

def test_width_round_trip_and_clip():
    w = np.linspace(0, WIDTH_SCALE_PX, 301)
    assert np.allclose(decode_width(encode_width(w)), w, atol=1e-9, rtol=0)
    assert encode_width(150) == 1.0 and encode_width(75) == 0.5
    assert encode_width(-3) == 0.0 and encode_width(400) == 1.0


def test_targets_of_a_known_rectangle():
    rect = GraspRectangle(u=40, v=30, angle=math.radians(30), length=60, jaw=14)
    maps = grasp_targets([rect], (64, 80))
    inside = maps.pos > 0
    assert np.array_equal(inside, rect.scaled(length_factor=1 / 3).mask((64, 80)))  # the compact rectangle
    assert abs(inside.sum() - 20 * 14) <= 6
    assert set(np.unique(maps.pos)) == {0.0, 1.0}
    assert np.allclose(maps.cos[inside], math.cos(math.radians(60)), atol=1e-6)
    assert np.allclose(maps.sin[inside], math.sin(math.radians(60)), atol=1e-6)
    assert np.allclose(maps.width[inside], 60 / 150, atol=1e-7)
    assert not maps.cos[~inside].any() and not maps.sin[~inside].any() and not maps.width[~inside].any()
    assert maps.stack().shape == (4, 64, 80) and maps.stack().dtype == np.float32
    # a later rectangle overwrites an earlier one
    other = GraspRectangle(u=40, v=30, angle=0.0, length=30, jaw=6)
    both = grasp_targets([rect, other], (64, 80))
    m = other.scaled(length_factor=1 / 3).mask((64, 80))
    assert np.allclose(both.cos[m], 1.0) and np.allclose(both.width[m], 0.2)


@pytest.mark.parametrize("deg", [0, 30, 60, 89, 90, -45, -75, 135])
def test_targets_post_processed_give_back_the_rectangle(deg):
    """Target maps fed as if they were network outputs: the top grasp is the rectangle's centre,
    angle (mod pi) and opening."""
    rect = GraspRectangle(u=57, v=44, angle=math.radians(deg), length=45, jaw=13)
    (g,) = targets_to_grasps(grasp_targets([rect], (96, 120)), num_grasps=3)  # one peak only
    assert (g.u, g.v) == (57, 44)
    assert angle_difference(g.angle, rect.angle) < 1e-5
    assert -math.pi / 2 <= g.angle <= math.pi / 2
    assert g.width_px == pytest.approx(45, abs=1e-3)
    assert 0.2 < g.quality <= 1.0
    assert match(from_image_grasp(g, jaw=13), rect) > 0.99
    assert 0.5 < match(g, rect) < 0.7  # a prediction's jaw is width / 2: IoU about 13 / 22.5


def test_the_angle_convention_is_image_grasp_s():
    """A rectangle whose closing axis runs along +v (down the rows) comes back at pi/2, one along
    the diagonal from +u towards +v at pi/4 (clockwise on screen)."""
    shape = (96, 96)
    for angle, axis in ((math.pi / 2, (0, 1)), (math.pi / 4, (1, 1))):
        rect = GraspRectangle(48, 48, angle, 45, 13)
        m = rect.mask(shape)
        rows, cols = np.nonzero(m)
        d = np.array([cols - 48, rows - 48], float)
        e = np.linalg.eigh(d @ d.T)[1][:, -1]  # main axis of the rectangle's pixels
        assert abs(abs(e @ np.array(axis) / np.linalg.norm(axis)) - 1) < 1e-3
        (g,) = targets_to_grasps(grasp_targets([rect], shape))
        assert angle_difference(g.angle, angle) < 1e-5


def test_angle_smoothing_survives_the_wrap_at_pi_over_2():
    """A vertical closing axis (angle pi/2): cos 2 theta = -1 and sin 2 theta is noise about 0, so
    atan2 / 2 flips between +pi/2 and -pi/2; smoothing the angle itself (the reference) averages
    that into 0, the perpendicular grasp; smoothing in doubled-angle space keeps pi/2."""
    rect = GraspRectangle(48, 48, math.pi / 2, 45, 13)
    maps = grasp_targets([rect], (96, 96))
    inside = maps.pos > 0
    noise = np.where((np.indices(inside.shape).sum(axis=0) % 2) == 0, 1e-3, -1e-3)
    sin = np.where(inside, noise, 0.0)
    (circ,) = maps_to_grasps(maps.pos, maps.cos, sin, maps.width)
    (raw,) = maps_to_grasps(maps.pos, maps.cos, sin, maps.width, angle_smoothing="raw")
    assert angle_difference(circ.angle, math.pi / 2) < 1e-3
    assert angle_difference(raw.angle, math.pi / 2) > math.radians(45)


def test_outputs_out_of_range_are_clipped():
    rect = GraspRectangle(48, 48, 0.0, 45, 13)
    maps = grasp_targets([rect], (96, 96))
    (g,) = maps_to_grasps(maps.pos * 3, maps.cos, maps.sin, maps.width * 4)
    assert g.quality == 1.0 and g.width_px == WIDTH_SCALE_PX and (g.u, g.v) == (48, 48)
    (g,) = maps_to_grasps(maps.pos, maps.cos, maps.sin, -maps.width)
    assert g.width_px == 1.0  # never 0: ImageGrasp needs width_px > 0
    assert maps_to_grasps(maps.pos * 0.1, maps.cos, maps.sin, maps.width) == []  # below threshold_abs 0.2


def test_peaks_min_distance_threshold_border_and_order():
    q = np.zeros((100, 130))
    q[50, 50] = 0.9
    q[50, 65] = 0.8  # within 20 px of a higher peak: not a local maximum
    q[50, 90] = 0.7  # 25 px from it: kept
    q[10, 50] = 1.0  # within 20 px of the border: excluded
    q[75, 30] = 0.2  # not above threshold_abs
    q[78, 105] = 0.3
    q[85, 60] = 0.95  # within 20 px of the bottom border: excluded
    assert find_peaks(q).tolist() == [[50, 50], [50, 90], [78, 105]]
    assert find_peaks(q, num_peaks=2).tolist() == [[50, 50], [50, 90]]
    assert find_peaks(q, exclude_border=False, num_peaks=1).tolist() == [[10, 50]]
    assert find_peaks(np.zeros((50, 50))).shape == (0, 2)
    plateau = np.zeros((100, 100))
    plateau[40:45, 40:60] = 0.5  # a plateau gives one peak, its first pixel in row-major order
    assert find_peaks(plateau).tolist() == [[40, 40]]


def test_post_processing_lengths_scale_with_the_input_size():
    """A network run on a 112 px resize of its 224 px design frame finds its peaks with half the
    reference's lengths: its border is 10 px, not 20, and peaks 15 px apart (30 at 224) are
    both kept; the grasp found lies where the 224 px maps' grasp does, at half the pixels."""
    assert post_scale(112, 224) == 0.5 and post_scale(300, 300) == 1.0
    with pytest.raises(ValueError, match="positive"):
        post_scale(0, 224)
    rect = GraspRectangle(u=190, v=100, angle=math.radians(30), length=48, jaw=14)  # 34 px from the border
    big = grasp_targets([rect], (224, 224))
    small = grasp_targets([GraspRectangle(95, 50, rect.angle, 24, 7)], (112, 112))  # 17 px from it
    assert maps_to_grasps(small.pos, small.cos, small.sin, small.width) == []  # the 20 px border
    (g,) = maps_to_grasps(small.pos, small.cos, small.sin, small.width, scale=0.5)
    (ref,) = maps_to_grasps(big.pos, big.cos, big.sin, big.width)
    assert (g.u, g.v) == (95, 50) and (ref.u, ref.v) == (190, 100)
    assert angle_difference(g.angle, ref.angle) < 1e-5
    assert g.width_px == pytest.approx(ref.width_px / 2, abs=0.05)  # sigma 1 px reaches the small region's edge
    assert g.quality < ref.quality - 0.05  # the sigmas are not scaled: 2 px of blur span more of the small region
    q = np.zeros((112, 112))
    q[48:53, 38:43], q[48:53, 53:58] = 0.9, 0.8  # 15 px apart: one peak at 224 px lengths, two at 112 px ones
    zero = np.zeros_like(q)
    assert len(maps_to_grasps(q, zero + 1, zero, zero, num_grasps=5)) == 1
    assert len(maps_to_grasps(q, zero + 1, zero, zero, num_grasps=5, scale=0.5)) == 2
    with pytest.raises(ValueError, match="scale"):
        maps_to_grasps(q, zero, zero, zero, scale=0.0)


def test_ranked_grasps_of_two_rectangles():
    a = GraspRectangle(30, 40, 0.0, 45, 13)
    b = GraspRectangle(90, 40, 1.0, 30, 13)
    maps = grasp_targets([a, b], (80, 120))
    pos = maps.pos * np.where(np.arange(120) < 60, 1.0, 0.7)[None, :]
    gs = maps_to_grasps(pos, maps.cos, maps.sin, maps.width, num_grasps=5)
    assert [(g.u, g.v) for g in gs] == [(30, 40), (90, 40)]
    assert gs[0].quality > gs[1].quality
    assert is_success(gs[:1], [a]) and is_success(gs[1:], [b])


def test_depth_normalisation_and_holes():
    rng = np.random.default_rng(0)
    depth = np.full((40, 50), 0.7, np.float32)
    depth[10:20, 10:30] = 0.6
    depth += rng.normal(0, 1e-3, depth.shape).astype(np.float32)
    holes = np.zeros_like(depth, bool)
    holes[15, 12:15] = True
    holes[0:2, 40:50] = True
    d = depth.copy()
    d[holes] = 0.0
    d[30, 30] = np.nan
    filled = fill_depth_holes(d)
    assert np.isfinite(filled).all() and (filled > 0).all()
    assert np.array_equal(filled[~holes & np.isfinite(d)], d[~holes & np.isfinite(d)])
    assert np.allclose(filled[15, 12:15], 0.6, atol=0.02)  # a hole on the box takes the box's depth
    assert np.allclose(filled[0:2, 40:50], 0.7, atol=0.02)
    n = normalise_depth(d)
    assert n.dtype == np.float32 and n.shape == d.shape
    assert abs(n.mean()) < 1e-6 and np.allclose(n, filled - filled.mean(), atol=1e-6)
    far = np.full((8, 8), 0.5, np.float32)
    far[0, 0] = 5.0
    assert normalise_depth(far).max() == 1.0  # clip(depth - mean, -1, 1)
    assert not normalise_depth(np.zeros((8, 8))).any()  # nothing valid: zeros


def test_rgb_and_rgbd_inputs():
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (16, 20, 3), dtype=np.uint8)
    depth = np.full((16, 20), 0.5, np.float32)
    x = normalise_rgb(rgb)
    assert x.shape == (3, 16, 20) and abs(x.mean()) < 1e-6
    assert np.allclose(x[0] - x[1], (rgb[..., 0].astype(float) - rgb[..., 1]) / 255, atol=1e-6)
    assert network_input(depth).shape == (1, 16, 20)
    xd = network_input(depth, rgb, "rgbd")
    assert xd.shape == (4, 16, 20) and xd.dtype == np.float32
    assert np.array_equal(xd[0], normalise_depth(depth)) and np.array_equal(xd[1:], x)
    with pytest.raises(ValueError):
        network_input(depth, None, "rgbd")
    with pytest.raises(ValueError):
        network_input(depth, rgb[:8], "rgbd")


# ---------------------------------------------------------------- the networks (torch)

try:
    import torch
except ImportError:  # the optional extra is not installed: the network tests skip
    torch = None

needs_torch = pytest.mark.skipif(torch is None, reason="the networks need torch (graspbench[learned])")


@pytest.fixture(autouse=True, scope="module")
def _threads():
    if torch is None:
        yield
        return
    from graspbench.learning.nets.timing import available_threads

    before = torch.get_num_threads()
    torch.set_num_threads(available_threads())
    yield
    torch.set_num_threads(before)


EXPECTED = {"ggcnn": (62_420, "depth", 1, 300), "ggcnn2": (66_676, "depth", 1, 300),
            "grconvnet": (1_900_900, "rgbd", 4, 224), "grconvnet16": (479_156, "rgbd", 4, 224),
            "grasp-dsc": (36_388, "rgbd", 4, 300),
            "dcsfc-grasp": (3_033_750, "rgbd", 4, 224),
            "se-resunet": (16_318_308, "rgbd", 4, 224), "tf-grasp": (6_812_108, "rgbd", 4, 224),
            "sgnet": (1_118_144, "rgbd", 4, 224),
            "cascade-detector": (72_501, "rgbd", 4, 300), "angle-net": (2_202_929, "rgbd", 4, 300),
            "rgbd-fusion": (396_761, "rgbd", 4, 224)}
MAP_NETS = [n for n in EXPECTED if n != "angle-net"]  # angle-net takes patches (tests/learning/test_angle_net.py)


@needs_torch
def test_registry_and_parameter_counts():
    from graspbench.errors import GraspbenchError
    from graspbench.learning.nets import GRConvNet, UnknownNet, available_nets, build_net, net_info, nets_table

    assert available_nets() == list(EXPECTED)
    for name, (params, channels, in_ch, size) in EXPECTED.items():
        info = net_info(name)
        net = build_net(name)
        assert net.parameter_count() == params == info.parameters, name
        assert (net.spec.channels, net.spec.in_channels, net.spec.size) == (channels, in_ch, size)
        assert (info.channels, info.input_size) == (channels, size)
    assert GRConvNet(channels="depth").parameter_count() == 1_893_124
    assert [(r["name"], r["parameters"], r["channels"], r["input_size"]) for r in nets_table()] == [
        (n, p, c, s) for n, (p, c, _, s) in EXPECTED.items()]
    with pytest.raises(UnknownNet, match="unknown network 'nope'") as e:
        build_net("nope")
    assert isinstance(e.value, GraspbenchError)


LAYER_SIZES = {  # output side of each layer at the design input size (the reference's tables)
    "ggcnn": [("conv1", 100), ("conv2", 50), ("conv3", 25), ("convt1", 50), ("convt2", 100), ("convt3", 301)],
    "ggcnn2": [("features.0", 300), ("features.2", 300), ("features.4", 150), ("features.5", 150),
               ("features.7", 150), ("features.9", 75), ("features.10", 75), ("features.12", 75),
               ("features.14", 150), ("features.15", 150), ("features.17", 300), ("features.18", 300)],
    "grconvnet16": [("conv1", 224), ("conv2", 112), ("conv3", 56), ("res.4", 56), ("conv4", 113), ("conv5", 225),
                    ("conv6", 225)],
    "dcsfc-grasp": [("dcn1", 224), ("down1", 112), ("dcn2", 112), ("down2", 56), ("sfc", 56), ("res.4", 56),
                    ("up1", 112), ("up2", 224), ("final", 224)],
}


@needs_torch
@pytest.mark.parametrize("name", MAP_NETS)
def test_output_shapes_at_the_stated_input_size(name):
    from graspbench.learning.nets import build_net

    torch.manual_seed(0)
    net = build_net(name).eval()
    sizes = {}
    hooks = [net.get_submodule(layer).register_forward_hook(
        lambda m, i, o, layer=layer: sizes.__setitem__(layer, tuple(o.shape[-2:])))
        for layer, _ in LAYER_SIZES.get(name, [])]
    s = net.spec.size
    with torch.inference_mode():
        out = net(torch.randn(1, net.spec.in_channels, s, s))
    assert len(out) == 4 and all(tuple(o.shape) == (1, 1, s, s) for o in out)
    assert sizes == {layer: (n, n) for layer, n in LAYER_SIZES.get(name, [])}
    for h in hooks:
        h.remove()


@needs_torch
def test_other_sizes_and_bad_inputs():
    from graspbench.learning.nets import NetInputError, build_net

    for name, h, w in (("ggcnn", 96, 120), ("ggcnn", 12, 24), ("ggcnn2", 32, 48), ("grconvnet16", 36, 20)):
        net = build_net(name).eval()
        with torch.inference_mode():
            out = net(torch.zeros(2, net.spec.in_channels, h, w))
        assert all(tuple(o.shape) == (2, 1, h, w) for o in out), name
    net = build_net("ggcnn")
    with pytest.raises(NetInputError, match="multiples of 12"):
        net(torch.zeros(1, 1, 100, 96))
    with pytest.raises(NetInputError, match="expected 1 input channel"):
        net(torch.zeros(1, 4, 96, 96))
    with pytest.raises(NetInputError, match="B x C x H x W"):
        net(torch.zeros(1, 96, 96))


@needs_torch
def test_a_net_built_at_another_size_post_processes_in_its_design_lengths(monkeypatch):
    """The registry's nets keep their design size whatever size they are built for, and
    ``predict_grasps`` scales the post-processing to the input it was given."""
    from graspbench.learning.nets import build_net

    net = build_net("grconvnet16", size=112).eval()
    assert net.spec.size == 112 and net.design_size == 224 and net.post_scale(112) == 0.5
    assert build_net("ggcnn", size=120).post_scale(120) == 0.4 and build_net("ggcnn").post_scale(300) == 1.0
    t = grasp_targets([GraspRectangle(95, 50, 0.5, 24, 7)], (112, 112))  # 17 px from the border
    maps = np.stack([t.pos, t.cos, t.sin, t.width])[None].astype(np.float32)
    monkeypatch.setattr(type(net), "predict_maps", lambda self, x: maps)
    ((g,),) = net.predict_grasps(np.zeros((1, 4, 112, 112), np.float32))
    assert (g.u, g.v) == (95, 50)
    assert net.predict_grasps(np.zeros((1, 4, 112, 112), np.float32), scale=1.0) == [[]]


@needs_torch
def test_xavier_init_and_dropout():
    from graspbench.learning.nets import build_net

    torch.manual_seed(0)
    for name in ("ggcnn", "ggcnn2", "grconvnet16"):
        net = build_net(name)
        for m in net.modules():
            if isinstance(m, (torch.nn.Conv2d, torch.nn.ConvTranspose2d)):
                fan_in, fan_out = torch.nn.init._calculate_fan_in_and_fan_out(m.weight)
                bound = math.sqrt(6 / (fan_in + fan_out))
                assert m.weight.abs().max() <= bound and m.weight.abs().max() > 0.8 * bound, name
    g = build_net("grconvnet16")
    assert g.dropout == 0.1
    x = torch.randn(1, 4, 16, 16)
    with torch.no_grad():
        g.train()
        a, b = g(x), g(x)
        assert not torch.equal(a[0], b[0])  # dropout is on in training
        g.eval()
        a, b = g(x), g(x)
        assert all(torch.equal(p, q) for p, q in zip(a, b))


@needs_torch
def test_fused_batch_norm_gives_the_same_outputs():
    from graspbench.learning.nets import build_net

    torch.manual_seed(0)
    net = build_net("grconvnet16")
    for m in net.modules():  # batch-norm statistics that are not the identity
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.5, 0.5)
            m.running_var.uniform_(0.5, 2.0)
            m.weight.data.uniform_(0.5, 1.5)
            m.bias.data.uniform_(-0.2, 0.2)
    net.eval()
    x = torch.randn(2, 4, 32, 32)
    with torch.inference_mode():
        ref = net(x)
        net.fuse_batchnorm()
        assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in net.modules())
        fused = net(x)
    for r, f in zip(ref, fused):
        assert torch.allclose(r, f, atol=1e-4, rtol=1e-4)


@needs_torch
def test_inference_optimisations_give_the_same_outputs():
    """Stacked heads = the four heads; sub-pixel transposed convolutions, folded batch norms and
    channels-last = the plain network (eval mode), at non-square sizes too."""
    from graspbench.learning.nets import build_net
    from graspbench.learning.nets.base import SubPixelConvTranspose2d

    torch.manual_seed(0)
    for name, h, w in (("ggcnn", 96, 60), ("ggcnn2", 32, 48), ("grconvnet16", 36, 20)):
        net = build_net(name).eval()
        x = torch.randn(2, net.spec.in_channels, h, w)
        with torch.inference_mode():
            ref = net(x)
            heads = (net.pos_output, net.cos_output, net.sin_output, net.width_output)
            feats = {}
            last = list(net.named_children())[-5][1]  # the layer before the four heads
            hook = last.register_forward_hook(lambda m, i, o, feats=feats: feats.__setitem__("x", o))
            net(x)
            hook.remove()
            f = feats["x"] if name != "ggcnn" else torch.relu(feats["x"])
            for r, hd in zip(ref, heads):
                assert torch.allclose(r, hd(f), atol=1e-5), name
            strided = sum(isinstance(m, torch.nn.ConvTranspose2d) and m.stride[0] > 1 for m in net.modules())
            net.optimise_for_inference()
            assert sum(isinstance(m, SubPixelConvTranspose2d) for m in net.modules()) == strided
            assert not any(isinstance(m, torch.nn.BatchNorm2d) or
                           (isinstance(m, torch.nn.ConvTranspose2d) and m.stride[0] > 1) for m in net.modules())
            out = net(x.contiguous(memory_format=torch.channels_last))
        for r, o in zip(ref, out):
            assert o.shape == r.shape and torch.allclose(r, o, atol=1e-4, rtol=1e-4), name


@needs_torch
def test_sub_pixel_transposed_convolution_matches_pytorch_s():
    from graspbench.learning.nets.base import SubPixelConvTranspose2d

    torch.manual_seed(0)
    for cin, cout, k, s, p, op, h, w in ((3, 5, 9, 3, 3, 1, 7, 9), (3, 4, 5, 3, 1, 2, 6, 5), (2, 3, 4, 2, 1, 1, 8, 3),
                                         (2, 3, 4, 2, 2, 1, 5, 6), (2, 2, 3, 2, 0, 0, 4, 4), (2, 2, (3, 5), 2, (1, 2), 1, 5, 4)):
        ct = torch.nn.ConvTranspose2d(cin, cout, k, s, p, op)
        x = torch.randn(2, cin, h, w)
        with torch.no_grad():
            ref, out = ct(x), SubPixelConvTranspose2d(ct)(x)
        assert out.shape == ref.shape and torch.allclose(out, ref, atol=1e-5), (k, s, p, op)


@needs_torch
def test_losses_are_the_references():
    from graspbench.learning.nets import build_net, grasp_loss

    torch.manual_seed(0)
    pred = tuple(torch.randn(2, 1, 8, 8) for _ in range(4))
    target = torch.randn(2, 4, 8, 8)
    total, terms = grasp_loss(pred, target, "mse")
    assert list(terms) == ["pos", "cos", "sin", "width"]
    manual = sum(((p - target[:, i:i + 1]) ** 2).mean() for i, p in enumerate(pred))
    assert torch.allclose(total, manual)
    total, _ = grasp_loss(pred, target, "smooth_l1")
    manual = sum(torch.nn.functional.smooth_l1_loss(p, target[:, i:i + 1]) for i, p in enumerate(pred))
    assert torch.allclose(total, manual)
    assert build_net("ggcnn").loss_kind == build_net("ggcnn2").loss_kind == "mse"
    assert build_net("grconvnet16").loss_kind == "smooth_l1"


@needs_torch
def test_the_region_map_loss_fits_angle_and_width_on_the_grasp_region_only():
    from graspbench.learning.nets import grasp_loss

    target = torch.zeros(2, 4, 8, 8)
    target[0, 0, 2:4, 3] = 1.0  # the batch's grasp region: 2 pixels of image 0 ...
    target[0, 1, 2:4, 3] = 0.6  # ... with cos 2t 0.6, sin 2t 0.8 and width 0.5 there
    target[0, 2, 2:4, 3] = 0.8
    target[0, 3, 2:4, 3] = 0.5
    pred = [torch.zeros(2, 1, 8, 8) for _ in range(4)]
    pred[1][0, 0, 2, 3] = 0.6  # right on one region pixel, 0 on the other
    pred[2][1] = 5.0  # far off on the background: the region loss does not see it
    _, full = grasp_loss(pred, target, "mse")
    total, region = grasp_loss(pred, target, "mse", map_loss="region")
    assert region["pos"] == full["pos"]  # quality: every pixel either way
    assert region["cos"].item() == pytest.approx(0.36 / 2)
    assert region["sin"].item() == pytest.approx(0.64)
    assert region["width"].item() == pytest.approx(0.25)
    assert full["sin"].item() == pytest.approx((25 * 64 + 2 * 0.64) / 128)
    assert total.item() == pytest.approx(sum(t.item() for t in region.values()))
    empty = torch.zeros(1, 4, 8, 8)
    _, none = grasp_loss([torch.ones(1, 1, 8, 8)] * 4, empty, "smooth_l1", map_loss="region")
    assert none["cos"].item() == none["width"].item() == 0.0 and none["pos"].item() > 0
    with pytest.raises(ValueError, match="map_loss must be one of full, region"):
        grasp_loss(pred, target, map_loss="masked")


def test_label_slots_keep_every_label_covering_a_pixel_in_order():
    a = GraspRectangle(20, 20, 0.0, 30, 12)  # compact: 10 x 12 px around (20, 20)
    b = GraspRectangle(20, 20, math.pi / 2, 30, 12)  # the same centre, turned 90 deg
    c = GraspRectangle(60, 20, 0.3, 45, 12)  # elsewhere
    shape = (40, 80)
    slots = label_slots([a, b, c], shape, 2).reshape(4, 2, *shape)
    cs, ss, ws, valid = slots
    assert valid[:, 20, 20].tolist() == [1, 1]  # both labels at the shared centre, a first
    assert cs[:, 20, 20] == pytest.approx([1.0, -1.0]) and ss[:, 20, 20] == pytest.approx([0.0, 0.0], abs=1e-6)
    assert ws[:, 20, 20] == pytest.approx(encode_width([30, 30]))
    assert valid[:, 20, 60].tolist() == [1, 0] and cs[0, 20, 60] == pytest.approx(math.cos(0.6))
    assert ss[0, 20, 60] == pytest.approx(math.sin(0.6)) and ws[0, 20, 60] == pytest.approx(encode_width(45))
    assert valid[:, 0, 0].tolist() == [0, 0] and not cs[:, 0, 0].any() and not ws[:, 0, 0].any()
    drawn = grasp_targets([a, b, c], shape)
    assert ((valid[0] > 0) == (drawn.pos > 0)).all()  # slot 0 covers exactly the drawn region
    one = label_slots([a, b], shape, 1).reshape(4, 1, *shape)  # past the K-th label: not kept
    assert one[0, 0, 20, 20] == pytest.approx(1.0) and one[3, 0].sum() == valid[0][:, :40].sum()
    with pytest.raises(ValueError, match="slots must be >= 1"):
        label_slots([a], shape, 0)


@needs_torch
def test_the_nearest_map_loss_fits_the_label_nearest_the_prediction():
    from graspbench.learning.nets import grasp_loss
    from graspbench.learning.nets.base import nearest_label_targets

    # one pixel, two labels 90 deg apart (opposite doubled angles) of widths 0.2 and 0.6; the drawn
    # target holds the second (drawn last)
    target = torch.zeros(1, 4 + 4 * 2, 4, 4)
    target[0, :4, 1, 1] = torch.tensor([1.0, -1.0, 0.0, 0.6])
    target[0, 4:, 1, 1] = torch.tensor([1.0, -1.0, 0.0, 0.0, 0.2, 0.6, 1.0, 1.0])  # cos k, sin k, width k, valid k
    pred = [torch.zeros(1, 1, 4, 4) for _ in range(4)]
    pred[1][0, 0, 1, 1] = 0.9  # near the first label
    pos, cos, sin, width = nearest_label_targets(pred, target)
    assert cos[0, 0, 1, 1] == 1.0 and width[0, 0, 1, 1] == pytest.approx(0.2) and pos[0, 0, 1, 1] == 1.0
    assert cos.abs().sum() == 1.0 and width.sum() == pytest.approx(0.2)  # 0 outside the grasp region
    _, near = grasp_loss(pred, target, "mse", map_loss="nearest")
    _, full = grasp_loss(pred, target[:, :4], "mse")
    assert near["cos"].item() == pytest.approx(0.01 / 16) and full["cos"].item() == pytest.approx(1.9 ** 2 / 16)
    _, region = grasp_loss(pred, target, "mse", map_loss="nearest-region")  # the one region pixel only
    assert region["cos"].item() == pytest.approx(0.01) and region["width"].item() == pytest.approx(0.04)
    assert region["pos"] == near["pos"]
    pred[1][0, 0, 1, 1] = -0.9  # near the second: the drawn one
    _, near = grasp_loss(pred, target, "mse", map_loss="nearest")
    assert near["cos"].item() == pytest.approx(0.01 / 16) and near["width"].item() == pytest.approx(0.36 / 16)
    target[0, 4 + 7, 1, 1] = 0.0  # the second slot empty: only the first label is there
    assert nearest_label_targets(pred, target)[1][0, 0, 1, 1] == 1.0
    with pytest.raises(ValueError, match="label slots"):
        grasp_loss(pred, target[:, :4], map_loss="nearest")
    with pytest.raises(ValueError, match="label slots"):
        grasp_loss(pred, tuple(target.split(1, dim=1)), map_loss="nearest")


def _slot_target(doubled_deg: float, with_zero_label: bool):
    """(a 1 x (4 + 4 * 2) x 4 x 4 label-slot target, cos, sin): pixel (1, 1) holds two labels 90 deg
    apart (opposite doubled angles; widths 0.2 and 0.6, the second drawn), pixel (2, 2) one at
    2 theta = ``doubled_deg`` (width 0.4, drawn), after one at 0 when ``with_zero_label``."""
    target = torch.zeros(1, 4 + 4 * 2, 4, 4)
    target[0, :4, 1, 1] = torch.tensor([1.0, -1.0, 0.0, 0.6])
    target[0, 4:, 1, 1] = torch.tensor([1.0, -1.0, 0.0, 0.0, 0.2, 0.6, 1.0, 1.0])
    c, s = math.cos(math.radians(doubled_deg)), math.sin(math.radians(doubled_deg))
    target[0, :4, 2, 2] = torch.tensor([1.0, c, s, 0.4])
    slots = [1.0, c, 0.0, s, 0.4, 0.4, 1.0, 1.0] if with_zero_label else [c, 0.0, s, 0.0, 0.4, 0.0, 1.0, 0.0]
    target[0, 4:, 2, 2] = torch.tensor(slots)
    return target, c, s


@needs_torch
def test_the_agree_map_loss_leaves_out_the_angle_where_the_labels_disagree():
    from graspbench.learning.nets import grasp_loss
    from graspbench.learning.nets.base import ambiguous_angle_mask

    # pixel (1, 1): two labels 90 deg apart (they disagree); pixel (2, 2): two labels 10 deg apart
    target, c, s = _slot_target(20, with_zero_label=True)
    mask = ambiguous_angle_mask(target)
    assert mask[0, 0, 1, 1] and not mask[0, 0, 2, 2] and mask.sum() == 1
    pred = [torch.zeros(1, 1, 4, 4) for _ in range(4)]
    _, agree = grasp_loss(pred, target, "mse", map_loss="agree")
    _, full = grasp_loss(pred, target[:, :4], "mse")
    assert full["cos"].item() == pytest.approx((1.0 + c * c) / 16)
    assert agree["cos"].item() == pytest.approx(c * c / 16)  # the disagreeing pixel left out
    assert agree["sin"].item() == pytest.approx(s * s / 16) == full["sin"].item()
    assert agree["pos"] == full["pos"] and agree["width"] == full["width"]  # only the angle terms change
    target[0, 4 + 7, 1, 1] = 0.0  # one label left there: nothing to disagree with
    assert not ambiguous_angle_mask(target)[0, 0, 1, 1]
    with pytest.raises(ValueError, match="label slots"):
        grasp_loss(pred, target[:, :4], map_loss="agree")


@needs_torch
def test_receptive_field_of_stacked_convolutions_by_hand():
    from torch import nn

    from graspbench.learning.nets import GraspNet, InputSpec, build_net
    from graspbench.learning.nets.base import receptive_field_px

    class Stack(GraspNet):
        def __init__(self, *layers):
            super().__init__(InputSpec("depth", 32, 1))
            self.body = nn.Sequential(*layers)

        def _forward(self, x):
            y = self.body(x)
            return y, y, y, y

    assert receptive_field_px(Stack(nn.Conv2d(1, 1, 3, padding=1))) == 3
    assert receptive_field_px(Stack(nn.Conv2d(1, 2, 3, padding=1), nn.Conv2d(2, 1, 5, padding=2))) == 7
    # a 3 x 3 after a stride-2 3 x 3: 3 + 2 x 2 = 7 input pixels, and the upsampling back adds none here
    down = Stack(nn.Conv2d(1, 2, 3, stride=2, padding=1), nn.Conv2d(2, 1, 3, padding=1), nn.Upsample(scale_factor=2))
    assert receptive_field_px(down) == 7
    net = build_net("ggcnn").train()
    # GG-CNN by hand: 9 x 9 / 3, 5 x 5 / 2, 3 x 3 / 2 down, the transposed ones back up: 45 px at the centre
    assert receptive_field_px(net) == 45 and net.training  # the mode is restored
    assert receptive_field_px(build_net("ggcnn2")) > 45


@needs_torch
def test_nets_cli_prints_the_receptive_field_and_marks_one_as_large_as_the_input(monkeypatch, capsys):
    import graspbench.learning.nets as nets
    from graspbench.cli import main

    def table(receptive_field=False):
        row = {"parameters": 10, "paper_parameters": None, "channels": "depth", "in_channels": 1,
               "input_size": 300, "description": "d"}
        rows = [dict(row, name="small", receptive_field_px=45), dict(row, name="global", receptive_field_px=300),
                dict(row, name="patches", receptive_field_px=None)]
        return rows if receptive_field else [{k: v for k, v in r.items() if k != "receptive_field_px"} for r in rows]

    monkeypatch.setattr(nets, "nets_table", table)
    assert main(["nets", "--receptive-field"]) == 0
    lines = {ln.split()[0]: ln for ln in capsys.readouterr().out.splitlines()}
    assert "receptive field" in lines["name"] and " 45 px " in lines["small"] and ">= 300 px" in lines["global"]
    assert lines["patches"].split()[5] == "-"
    assert main(["nets"]) == 0
    assert "receptive" not in capsys.readouterr().out


def _synthetic_scene(size: int, rng: np.random.Generator, rgbd: bool = False):
    """A box on a table seen from above, labelled with a grasp across its short side."""
    depth = np.full((size, size), 0.70, np.float32) + rng.normal(0, 5e-4, (size, size)).astype(np.float32)
    c = size // 2 + int(rng.integers(-3, 4))
    angle = float(rng.uniform(-math.pi / 2, math.pi / 2))
    box = GraspRectangle(c, c, angle + math.pi / 2, 2 * size // 5, size // 5)  # long side across the grasp
    depth[box.mask(depth.shape)] = 0.62
    label = GraspRectangle(c, c, angle, size // 5 + 16, 12)
    rgb = np.where(box.mask(depth.shape)[..., None], 200, 60).astype(np.uint8).repeat(3, axis=2)
    x = network_input(depth, rgb if rgbd else None, "rgbd" if rgbd else "depth")
    return x, grasp_targets([label], depth.shape).stack(), label


@needs_torch
@pytest.mark.parametrize("name,size", [("ggcnn", 48), ("ggcnn2", 48), ("grconvnet", 32), ("grconvnet16", 32),
                                       ("grasp-dsc", 48)])
def test_a_few_adam_steps_lower_the_loss(name, size):
    from graspbench.learning.nets import build_net

    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    net = build_net(name).train()
    samples = [_synthetic_scene(size, rng, net.spec.channels == "rgbd") for _ in range(4)]
    x = torch.as_tensor(np.stack([s[0] for s in samples]))
    y = torch.as_tensor(np.stack([s[1] for s in samples]))
    opt = torch.optim.Adam(net.parameters())
    losses = []
    for _ in range(20):
        loss, _ = net.compute_loss(x, y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert np.mean(losses[-3:]) < 0.8 * losses[0], losses


@needs_torch
def test_overfitting_one_image_until_the_top_grasp_matches_its_label():
    from graspbench.learning.nets import build_net

    torch.manual_seed(0)
    x, y, label = _synthetic_scene(96, np.random.default_rng(3))
    net = build_net("ggcnn")
    xt, yt = torch.as_tensor(x[None]), torch.as_tensor(y[None])
    opt = torch.optim.Adam(net.parameters())  # the reference's default learning rate, 1e-3
    matched_at = None
    for step in range(1, 401):
        loss, _ = net.compute_loss(xt, yt)
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % 10 == 0:
            (grasps,) = net.eval().predict_grasps(x)
            net.train()
            if is_success(grasps, [label]):
                matched_at = step
                break
    assert matched_at is not None, f"no match after 400 steps (loss {float(loss):.4f})"
    g = grasps[0]
    assert math.hypot(g.u - label.u, g.v - label.v) < 6
    assert angle_difference(g.angle, label.angle) < math.radians(30)


@needs_torch
def test_time_inference():
    from graspbench.learning.nets import time_inference

    before = torch.get_num_threads()
    ms = time_inference("ggcnn", repeats=2, size=48, warmup=1, threads=1)
    assert 0 < ms < 1000
    assert torch.get_num_threads() == before
    assert time_inference("grconvnet16", repeats=1, size=32, warmup=0, fuse_bn=True, channels_last=True,
                          subpixel=True, bfloat16=True) > 0
    with pytest.raises(ValueError):
        time_inference("ggcnn", repeats=0)


@needs_torch
def test_time_training_step():
    from graspbench.learning.nets import time_training_step

    before, rng = torch.get_num_threads(), torch.get_rng_state()
    s = time_training_step("ggcnn", repeats=2, size=48, batch=2, warmup=1, threads=1)
    assert 0 < s < 10
    assert torch.get_num_threads() == before and torch.equal(torch.get_rng_state(), rng)  # dropout draws aside
    for name in ("rgbd-fusion", "angle-net"):  # the object-box targets; a patch network's residual angles
        assert time_training_step(name, repeats=1, size=32, batch=2, warmup=0, channels_last=True, bfloat16=True) > 0
    with pytest.raises(ValueError):
        time_training_step("ggcnn", repeats=0)


@needs_torch
def test_nets_command(capsys):
    from graspbench.cli import main

    assert main(["nets"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].split()[:5] == ["name", "parameters", "channels", "input", "paper"]
    assert [ln.split()[:4] for ln in lines[1:]] == [
        [n, f"{p:,}", c, f"{s}x{s}"] for n, (p, c, _, s) in EXPECTED.items()]
    assert main(["nets", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [(r["name"], r["parameters"], r["in_channels"], r["input_size"]) for r in rows] == [
        (n, p, i, s) for n, (p, _, i, s) in EXPECTED.items()]


@needs_torch
def test_the_bins_map_loss_rewards_any_one_label_s_angle_and_not_their_mean():
    from graspbench.learning.nets import grasp_loss
    from graspbench.learning.nets.base import ANGLE_BIN_SCALE, ANGLE_BINS, angle_bin_nll

    # pixel (1, 1): two labels 90 deg apart (opposite doubled angles); pixel (2, 2): one label at
    # 2 theta = 40 deg (two bins of 20 deg from 0)
    target, c, s = _slot_target(40, with_zero_label=False)

    def nll(cos, sin):
        p = [torch.full((1, 1, 4, 4), float(v), requires_grad=True) for v in (cos, sin)]
        out, mask = angle_bin_nll(*p, target)
        return out, mask, p

    out, mask, _ = nll(0.0, 0.0)  # no angle at all: every bin equally likely
    assert mask.sum() == 2 and mask[0, 0, 1, 1] and mask[0, 0, 2, 2]
    assert out[0, 0, 1, 1].item() == pytest.approx(math.log(ANGLE_BINS / 2))  # two of 18 bins are right
    assert out[0, 0, 2, 2].item() == pytest.approx(math.log(ANGLE_BINS))
    assert out[~mask].abs().sum() == 0
    first, _, _ = nll(1.0, 0.0)  # pointing at the first label of (1, 1)
    second, _, _ = nll(-1.0, 0.0)  # at the second
    assert first[0, 0, 1, 1].item() == pytest.approx(second[0, 0, 1, 1].item())
    assert first[0, 0, 1, 1] < out[0, 0, 1, 1]  # committing to either beats saying nothing, least squares' answer
    logits = ANGLE_BIN_SCALE * torch.cos(torch.arange(ANGLE_BINS) * 2 * math.pi / ANGLE_BINS)
    p = torch.softmax(logits, 0)
    assert first[0, 0, 1, 1].item() == pytest.approx(-math.log(p[0] + p[ANGLE_BINS // 2]), rel=1e-5)
    at, _, grads = nll(c, s)  # (2, 2)'s own angle: its most likely bin
    assert at[0, 0, 2, 2] < first[0, 0, 2, 2]
    at.sum().backward()
    assert all(torch.isfinite(g.grad).all() and g.grad[~mask[0:1, 0:1].expand_as(g)].abs().sum() == 0 for g in grads)
    # in grasp_loss: the cos and sin terms leave out those pixels and a "bins" term is added
    pred = [torch.zeros(1, 1, 4, 4) for _ in range(4)]
    total, terms = grasp_loss(pred, target, "mse", map_loss="bins")
    _, full = grasp_loss(pred, target[:, :4], "mse")
    assert terms["pos"] == full["pos"] and terms["width"] == full["width"] and terms["cos"] == 0 == terms["sin"]
    assert terms["bins"].item() == pytest.approx((math.log(9) + math.log(18)) / 16)
    assert total.item() == pytest.approx(sum(terms.values()).item())
    with pytest.raises(ValueError, match="label slots"):
        grasp_loss(pred, target[:, :4], map_loss="bins")
