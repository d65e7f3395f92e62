"""Grasp-DSC: its parallel depthwise-separable block, the residual shrinkage unit, the network."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from graspbench.learning.nets import NetInputError, build_net, net_info  # noqa: E402
from graspbench.learning.nets.grasp_dsc import GraspDSC, ParallelDSC, ShrinkageUnit  # noqa: E402


def test_parallel_dsc_keeps_the_size_and_is_lighter_than_a_plain_3x3_convolution():
    block = ParallelDSC(128, 256)
    y = block(torch.randn(1, 128, 9, 11))
    assert y.shape == (1, 256, 9, 11)
    plain = torch.nn.Conv2d(128, 256, 3, padding=1)
    params = sum(p.numel() for p in block.parameters())
    # the paper's comparison (128 channels in, 256 out): the parallel block costs less than one 3 x 3 conv
    assert params < 0.7 * sum(p.numel() for p in plain.parameters())  # 201,728 vs 295,168
    assert (block.dw3.groups, block.dw5.groups) == (128, 128)
    assert (block.dw3.kernel_size, block.dw5.kernel_size) == ((3, 3), (5, 5))
    dilated = ParallelDSC(8, 8, dilation=4)
    assert dilated(torch.randn(2, 8, 20, 20)).shape == (2, 8, 20, 20)


def test_the_shrinkage_unit_soft_thresholds_below_each_channels_mean_magnitude():
    torch.manual_seed(0)
    unit = ShrinkageUnit(4, 8).eval()
    x = torch.randn(3, 4, 12, 12)
    y = unit.conv2(torch.relu(unit.bn2(unit.conv1(torch.relu(unit.bn1(x))))))
    tau = unit.threshold(y)
    assert tau.shape == (3, 8, 1, 1)
    assert torch.all(tau >= 0) and torch.all(tau <= y.abs().mean(dim=(2, 3), keepdim=True) + 1e-6)
    out = unit(x)
    identity = torch.cat([x, torch.zeros(3, 4, 12, 12)], dim=1)  # zero-padded channels
    shrunk = out - identity
    small = y.abs() <= tau
    assert small.any() and torch.all(shrunk[small] == 0)
    big = ~small
    assert torch.allclose(shrunk[big].abs(), (y.abs() - tau.expand_as(y))[big], atol=1e-5)
    assert torch.all(torch.sign(shrunk[big]) == torch.sign(y[big]))
    with pytest.raises(ValueError, match="widens or keeps"):
        ShrinkageUnit(8, 4)


def test_grasp_dsc_maps_have_the_input_size_and_the_registry_count():
    net = build_net("grasp-dsc").eval()
    assert isinstance(net, GraspDSC) and net.parameter_count() == net_info("grasp-dsc").parameters
    assert net_info("grasp-dsc").paper_parameters is None  # the paper states none
    assert (net.spec.channels, net.spec.size, net.loss_kind) == ("rgbd", 300, "smooth_l1")
    with torch.inference_mode():
        for side in (300, 96):
            out = net(torch.randn(1, 4, side, side))
            assert len(out) == 4 and all(o.shape == (1, 1, side, side) for o in out)
    with pytest.raises(NetInputError, match="multiples of 4"):
        net(torch.randn(1, 4, 30, 30))
    with pytest.raises(NetInputError, match="4 input channel"):
        net(torch.randn(1, 1, 96, 96))


def test_grasp_dsc_optimised_for_inference_gives_the_same_maps():
    torch.manual_seed(1)
    net = build_net("grasp-dsc")
    x = torch.randn(2, 4, 48, 48)
    for _ in range(2):  # non-trivial batch-norm statistics
        net(x)
    net.eval()
    with torch.inference_mode():
        ref = torch.cat(net(x), dim=1)
        fast = torch.cat(net.optimise_for_inference()(x.contiguous(memory_format=torch.channels_last)), dim=1)
    assert torch.allclose(ref, fast, atol=1e-5)


def test_a_training_batch_of_one_image_runs():
    """A dataset's last batch may hold one image; its threshold net's batch norm then uses the running statistics."""
    net = build_net("grasp-dsc").train()
    loss, _ = net.compute_loss(torch.randn(1, 4, 48, 48), torch.zeros(1, 4, 48, 48))
    loss.backward()
    assert torch.isfinite(loss)
