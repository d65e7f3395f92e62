"""The RGB-D fusion paper's network: fusion, cross-modal attention, the detection and grasp losses (needs torch)."""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from graspbench.learning.nets import build_net  # noqa: E402
from graspbench.learning.nets.fusion_grasp import CrossModalAttention, FusionGrasp, ciou, focal_loss  # noqa: E402
from graspbench.learning.object_boxes import Box, box_targets  # noqa: E402
from tests.net_checks import adam_losses, plain_and_optimised, randomise_batchnorm, tiny_batch  # noqa: E402


def _targets(size: int, n: int = 2, seed: int = 0):
    """tiny_batch's inputs and grasp targets with the box targets of the box each view shows."""
    x, y = tiny_batch(size, n=n, seed=seed)
    boxes = []
    for i in range(n):
        vs, us = np.nonzero(x[i, 0].numpy() < x[i, 0].numpy().max() - 0.03)  # the box stands 8 cm up
        boxes.append(box_targets([Box(us.min() - 0.5, vs.min() - 0.5, us.max() + 0.5, vs.max() + 0.5)], size))
    return x, torch.cat([y, torch.as_tensor(np.stack(boxes))], dim=1)


def test_shapes_the_quality_in_0_1_and_rgbd_only():
    torch.manual_seed(0)
    net = build_net("rgbd-fusion").eval()
    x = torch.randn(2, 4, 64, 48)
    with torch.inference_mode():
        pos, cos, sin, width = net(x)
        o = net.outputs(x)
    assert all(t.shape == (2, 1, 64, 48) for t in (pos, cos, sin, width)) and o["box"].shape == (2, 2, 64, 48)
    assert 0 <= float(pos.min()) and float(pos.max()) <= 1 and torch.allclose(pos, torch.sigmoid(o["q_logit"]))
    assert float(o["box"].min()) >= 0  # sizes are softplus
    with pytest.raises(ValueError, match="must be 'rgbd'"):
        FusionGrasp(channels="depth")


def test_cross_modal_attention_reads_values_from_depth_where_colour_asks():
    """With every depth token alike, attention returns that one value whatever the colour queries,
    so F - F_rgb is the same everywhere; with two kinds of depth token it changes with the queries."""
    torch.manual_seed(0)
    att = CrossModalAttention(8, dim=4).eval()
    f_rgb = torch.randn(1, 8, 5, 6)
    f_d = torch.randn(1, 8, 1, 1).expand(1, 8, 5, 6)
    with torch.no_grad():
        delta = att(f_rgb, f_d) - f_rgb
        assert torch.allclose(delta, delta[..., :1, :1].expand_as(delta), atol=1e-6)
        f_d2 = f_d.clone()
        f_d2[..., :2, :] = torch.randn(1, 8, 1, 1)
        delta2 = att(f_rgb, f_d2) - f_rgb
        assert not torch.allclose(delta2, delta2[..., :1, :1].expand_as(delta2), atol=1e-3)
        # by hand: softmax(Q K^T / sqrt(d)) V, then the output projection
        q = att.q(f_rgb).flatten(2).transpose(1, 2)
        k = att.k(f_d2).flatten(2).transpose(1, 2)
        v = att.v(f_d2).flatten(2).transpose(1, 2)
        a = torch.softmax(q @ k.transpose(1, 2) / 2.0, dim=-1) @ v
        assert torch.allclose(delta2, att.out(a.transpose(1, 2).reshape(1, 8, 5, 6)), atol=1e-5)


def test_focal_loss_by_hand():
    logit = torch.tensor([[0.0, 2.0], [-1.0, 1.0]])
    target = torch.tensor([[1.0, 0.5], [0.0, 1.0]])
    p = torch.sigmoid(logit)
    by_hand = -((1 - p[0, 0]) ** 2 * torch.log(p[0, 0]) + (1 - p[1, 1]) ** 2 * torch.log(p[1, 1])
                + (1 - 0.5) ** 4 * p[0, 1] ** 2 * torch.log(1 - p[0, 1]) + p[1, 0] ** 2 * torch.log(1 - p[1, 0])) / 2
    assert float(focal_loss(logit, target)) == pytest.approx(float(by_hand), rel=1e-6)
    assert float(focal_loss(torch.tensor([20.0, -20.0]), torch.tensor([1.0, 0.0]))) < 1e-8


def test_ciou_by_hand():
    one = torch.tensor([1.0])
    assert float(ciou(2 * one, one, 2 * one, one)) == pytest.approx(1.0)
    iou = 0.5  # a 2 x 1 box in a 1 x 1 one's place: intersection 1, union 2
    v = 4 / math.pi ** 2 * (math.atan(1.0) - math.atan(2.0)) ** 2
    assert float(ciou(2 * one, one, one, one)) == pytest.approx(iou - v / ((1 - iou) + v) * v, rel=1e-6)
    w = torch.tensor([1.5], requires_grad=True)
    (1 - ciou(w, one, one, one)).sum().backward()
    assert float(w.grad) > 0  # shrinking towards the target lowers the loss


@torch.no_grad()
def test_the_angle_and_width_losses_count_the_grasp_region_only():
    torch.manual_seed(0)
    net = FusionGrasp(size=32)
    x, y = _targets(32)
    _, terms = net.compute_loss(x, y)
    outside = y.clone()
    region = y[:, :1] > 0
    outside[:, 1:3] = torch.where(region, y[:, 1:3], torch.full_like(y[:, 1:3], 0.7))  # angles off the region
    _, terms2 = net.compute_loss(x, outside)
    assert float(terms2["angle"]) == pytest.approx(float(terms["angle"]))
    inside = y.clone()
    inside[:, 1:3] = torch.where(region, -y[:, 1:3], y[:, 1:3])
    assert float(net.compute_loss(x, inside)[1]["angle"]) != pytest.approx(float(terms["angle"]))
    widths = y.clone()
    widths[:, 3:4] = torch.where(region, y[:, 3:4], torch.full_like(y[:, 3:4], 0.9))  # openings off the region
    assert float(net.compute_loss(x, widths)[1]["width"]) == pytest.approx(float(terms["width"]))
    widths[:, 3:4] = torch.where(region, y[:, 3:4] + 0.2, y[:, 3:4])
    assert float(net.compute_loss(x, widths)[1]["width"]) != pytest.approx(float(terms["width"]))
    assert set(terms) == {"quality", "angle", "width", "grasp", "heat", "box", "det"}


@torch.no_grad()
def test_the_total_is_eq_20_of_the_two_tasks():
    torch.manual_seed(0)
    net = FusionGrasp(size=32)
    x, y = _targets(32)
    net.log_sigma.copy_(torch.tensor([0.3, -0.2]))
    total, t = net.compute_loss(x, y)
    expect = t["det"] / (2 * math.exp(0.3)) + 0.3 + t["grasp"] / (2 * math.exp(-0.2)) - 0.2
    assert float(total) == pytest.approx(float(expect), rel=1e-6)


def test_a_few_adam_steps_learn_the_grasp_and_the_box():
    torch.manual_seed(0)
    net = FusionGrasp(size=32)
    x, y = _targets(32, n=4)
    with torch.no_grad():
        _, before = net.compute_loss(x, y)
    adam_losses(net, x, y, steps=120, lr=3e-3)
    net.eval()
    with torch.no_grad():
        _, after = net.compute_loss(x, y)
    for term in ("grasp", "heat", "box"):
        assert float(after[term]) < 0.5 * float(before[term]), term
    with torch.inference_mode():
        heat = torch.sigmoid(net.outputs(x)["heat_logit"])[:, 0]
    for i in range(4):  # the hottest pixel is within 2 px of the box's centre
        v, u = np.unravel_index(int(heat[i].argmax()), heat[i].shape)
        cv, cu = np.unravel_index(int(y[i, 4].argmax()), heat[i].shape)
        assert abs(int(u) - int(cu)) <= 2 and abs(int(v) - int(cv)) <= 2


def test_the_optimised_network_equals_the_plain_one():
    torch.manual_seed(0)
    net = build_net("rgbd-fusion")
    randomise_batchnorm(net)
    x = torch.randn(2, 4, 48, 40)
    plain = net.eval().predict_all(x)
    ref, out = plain_and_optimised(net, x)
    for r, o in zip(ref, out):
        assert torch.allclose(r, o, atol=1e-4, rtol=1e-4)
    fast = net.predict_all(x.contiguous(memory_format=torch.channels_last))
    for k in ("heat", "box"):  # the detector's maps too
        assert np.allclose(plain[k], fast[k], atol=1e-4, rtol=1e-4), k
