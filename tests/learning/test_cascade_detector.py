"""Weng et al.'s coarse stage: the four-class grasp-region detector (needs torch)."""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from graspbench.learning.grasp_maps import grasp_targets  # noqa: E402
from graspbench.learning.nets import build_net  # noqa: E402
from graspbench.learning.nets.cascade_detector import CLASS_ANGLES, CascadeDetector, angle_class  # noqa: E402
from graspbench.learning.rectangles import GraspRectangle  # noqa: E402
from tests.net_checks import adam_losses, tiny_batch  # noqa: E402


def test_angle_classes_are_the_nearest_of_the_four_with_period_pi():
    deg = torch.tensor([0.0, 22.0, 23.0, 44.0, 90.0, 112.0, 135.0, 160.0, -10.0, -40.0, -80.0, 180.0])
    assert angle_class(torch.deg2rad(deg)).tolist() == [0, 0, 1, 1, 2, 2, 3, 0, 0, 3, 2, 0]
    assert [round(math.degrees(a)) for a in CLASS_ANGLES] == [0, 45, 90, 135]


def test_class_targets_come_from_the_rectangles_angles():
    """A rectangle at 50 deg sets class 45 inside its compact rectangle, nothing else; the loss of
    class maps equal to those targets (and the width target) is zero."""
    net = CascadeDetector(size=48)
    y = torch.as_tensor(grasp_targets([GraspRectangle(24, 24, math.radians(50), 24, 8)], (48, 48)).stack())[None]
    inside = y[0, 0] > 0
    classes, width = torch.zeros(1, 4, 48, 48), y[:, 3:4].clone()
    classes[0, 1][inside] = 1.0
    net.class_maps = lambda x: (classes, width)  # the loss of chosen outputs
    loss, terms = net.compute_loss(torch.zeros(1, 4, 48, 48), y)
    assert float(loss) == 0.0 and set(terms) == {"classes", "width"}
    classes[0, 2][inside] = 1.0  # class 90 as well: wrong, and the loss says so
    loss, terms = net.compute_loss(torch.zeros(1, 4, 48, 48), y)
    assert float(terms["classes"]) == pytest.approx(float(inside.float().mean()))


def test_forward_gives_the_four_maps_of_the_largest_class():
    torch.manual_seed(0)
    net = build_net("cascade-detector").eval()
    x = torch.randn(2, 4, 64, 64)
    with torch.inference_mode():
        classes, width = net.class_maps(x)
        pos, cos, sin, w = net(x)
    assert classes.shape == (2, 4, 64, 64) and all(t.shape == (2, 1, 64, 64) for t in (pos, cos, sin, w))
    assert torch.allclose(pos[:, 0], classes.sum(1)) and torch.equal(w, width)
    k = classes.argmax(1)
    angle = torch.atan2(sin[:, 0], cos[:, 0]) / 2
    assert torch.equal(angle_class(angle), k)


def test_a_few_adam_steps_lower_the_loss_and_it_learns_the_class():
    torch.manual_seed(0)
    net = CascadeDetector(size=32)
    x, y = tiny_batch(32, n=4)
    losses = adam_losses(net, x, y, steps=150, lr=3e-3)
    assert losses[-1] < 0.5 * losses[0]
    net.eval()
    with torch.inference_mode():
        classes, _ = net.class_maps(x)
    inside = y[:, 0] > 0
    want = angle_class(torch.atan2(y[:, 2], y[:, 1]) / 2)
    agree = (classes.argmax(1) == want)[inside].float().mean()
    assert agree > 0.7, float(agree)


def test_fused_and_optimised_outputs_equal_the_plain_network():
    torch.manual_seed(1)
    net = build_net("cascade-detector").eval()
    x = torch.randn(1, 4, 96, 96)
    with torch.inference_mode():
        plain = net(x)
        net.optimise_for_inference()
        fast = net(x.contiguous(memory_format=torch.channels_last))
    assert torch.allclose(plain[0], fast[0], atol=1e-4) and all(torch.equal(a, b) for a, b in zip(plain[1:3], fast[1:3]))
    assert np.isfinite(fast[3].numpy()).all()
