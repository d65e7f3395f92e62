"""CARAFE upsampling in plain PyTorch: shapes, normalised kernels, and the reassembly against
an unfold of the nearest-upsampled input and, with uniform kernels, a local mean."""

import pytest

torch = pytest.importorskip("torch")
F = torch.nn.functional

from graspbench.learning.nets.base import NetInputError  # noqa: E402
from graspbench.learning.nets.carafe import CARAFE, reassemble  # noqa: E402


def _unfold_reference(x, kernels, scale, k):
    """Unfold the nearest-upsampled input with dilation ``scale`` and weigh the k^2 neighbours."""
    b, c, h, w = x.shape
    up = F.interpolate(x, scale_factor=scale, mode="nearest")
    cols = F.unfold(up, k, dilation=scale, padding=(k // 2) * scale).reshape(b, c, k * k, scale * h, scale * w)
    return (cols * kernels[:, None]).sum(dim=2)


def test_shape_and_defaults():
    torch.manual_seed(0)
    up = CARAFE(8)
    assert (up.scale, up.up_kernel, up.compressor.out_channels, up.encoder.kernel_size) == (2, 5, 64, (3, 3))
    assert up.encoder.out_channels == 4 * 25
    x = torch.randn(2, 8, 5, 7)
    assert up(x).shape == (2, 8, 10, 14)
    assert CARAFE(3, scale=3, up_kernel=3, compressed_channels=4)(torch.randn(1, 3, 4, 2)).shape == (1, 3, 12, 6)


def test_kernels_are_positive_and_sum_to_one():
    torch.manual_seed(0)
    up = CARAFE(6)
    torch.nn.init.normal_(up.encoder.weight, std=0.5)  # far from uniform
    with torch.no_grad():
        k = up.kernels(torch.randn(2, 6, 4, 5))
    assert k.shape == (2, 25, 8, 10)
    assert torch.all(k > 0) and torch.allclose(k.sum(dim=1), torch.ones(2, 8, 10), atol=1e-6)
    assert k.std() > 0.01


def test_uniform_kernels_give_the_local_mean_of_the_nearest_upsampled_input():
    torch.manual_seed(0)
    up = CARAFE(4)
    torch.nn.init.zeros_(up.encoder.weight)
    torch.nn.init.zeros_(up.encoder.bias)
    x = torch.randn(2, 4, 6, 5)
    with torch.no_grad():
        out = up(x)
    # the 5 x 5 mean around each source pixel (zeros outside, counted), then nearest x2
    mean = F.interpolate(F.avg_pool2d(x, 5, stride=1, padding=2, count_include_pad=True), scale_factor=2,
                         mode="nearest")
    assert torch.allclose(out, mean, atol=1e-6)
    assert torch.allclose(out, _unfold_reference(x, torch.full((2, 25, 12, 10), 1 / 25), 2, 5), atol=1e-6)


def test_reassembly_equals_the_unfold_of_the_upsampled_input():
    torch.manual_seed(0)
    for scale, k in ((2, 5), (3, 3), (2, 1)):
        x = torch.randn(2, 3, 4, 6)
        kernels = torch.softmax(torch.randn(2, k * k, scale * 4, scale * 6), dim=1)
        assert torch.allclose(reassemble(x, kernels, scale), _unfold_reference(x, kernels, scale, k), atol=1e-6)
        # with gradients (the batched-matrix form): the same values, and gradients that match finite differences
        xg, kg = x.double().requires_grad_(), kernels.double().requires_grad_()
        out = reassemble(xg, kg, scale)
        assert torch.allclose(out.float(), _unfold_reference(x, kernels, scale, k), atol=1e-6)
        assert torch.autograd.gradcheck(lambda a, b, scale=scale: reassemble(a, b, scale), (xg[:1, :2], kg[:1]))
    # gradients reach the input and the kernel predictor
    up = CARAFE(3)
    x = torch.randn(1, 3, 4, 4, requires_grad=True)
    up(x).pow(2).sum().backward()
    assert x.grad.abs().sum() > 0 and up.encoder.weight.grad.abs().sum() > 0


def test_bad_inputs_are_one_clear_line():
    up = CARAFE(4)
    with pytest.raises(NetInputError, match="expected a B x 4 x H x W input"):
        up(torch.zeros(1, 3, 4, 4))
    with pytest.raises(NetInputError, match="kernels must be"):
        reassemble(torch.zeros(1, 2, 4, 4), torch.zeros(1, 24, 8, 8), 2)
    with pytest.raises(ValueError, match="odd"):
        CARAFE(4, up_kernel=4)
