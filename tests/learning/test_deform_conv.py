"""The plain-PyTorch modulated deformable convolution: the ordinary convolution at zero offsets
and unit masks, shifted sampling at integer offsets, bilinear at fractional ones, gradients to
the offsets and masks, batch-norm folding and one-line errors."""

import pytest

torch = pytest.importorskip("torch")
F = torch.nn.functional

from graspbench.learning.nets.base import NetInputError  # noqa: E402
from graspbench.learning.nets.deform_conv import DeformableConv2d, ModulatedDeformConv2d  # noqa: E402

GEOMETRIES = [  # kernel, stride, padding, dilation
    (3, 1, 1, 1), (3, 2, 1, 1), (3, 2, 0, 1), (4, 2, 1, 1), (5, 1, 2, 2), ((3, 5), 2, (1, 2), 1), (1, 1, 0, 1)]


def _conv_and_dcn(cin, cout, k, s, p, d):
    conv = torch.nn.Conv2d(cin, cout, k, s, p, d)
    dcn = ModulatedDeformConv2d(cin, cout, k, s, p, d)
    with torch.no_grad():
        dcn.weight.copy_(conv.weight)
        dcn.bias.copy_(conv.bias)
    return conv, dcn


def _zeros(dcn, x):
    ho, wo = dcn.output_size(*x.shape[-2:])
    return (torch.zeros(x.shape[0], 2 * dcn.taps, ho, wo), torch.ones(x.shape[0], dcn.taps, ho, wo))


@pytest.mark.parametrize("k,s,p,d", GEOMETRIES)
def test_zero_offsets_and_unit_masks_are_the_ordinary_convolution(k, s, p, d):
    torch.manual_seed(0)
    conv, dcn = _conv_and_dcn(3, 5, k, s, p, d)
    x = torch.randn(2, 3, 11, 9)
    offset, mask = _zeros(dcn, x)
    with torch.no_grad():
        ref = conv(x)
        for m in (mask, None):
            out = dcn(x, offset, m)
            assert out.shape == ref.shape and torch.allclose(out, ref, atol=1e-5), (k, s, p, d)
        half = dcn(x, offset, 0.5 * mask)  # masks scale every tap: the convolution without bias, halved
        assert torch.allclose(half - conv.bias[:, None, None], 0.5 * (ref - conv.bias[:, None, None]), atol=1e-5)


def test_the_shared_weight_is_one_projection_for_every_tap():
    torch.manual_seed(0)
    dcn = ModulatedDeformConv2d(3, 4, 3, stride=2, padding=1, shared_weight=True)
    assert tuple(dcn.weight.shape) == (4, 3)
    x = torch.randn(1, 3, 10, 8)
    offset, mask = _zeros(dcn, x)
    with torch.no_grad():
        ref = F.conv2d(x, dcn.weight[:, :, None, None].expand(4, 3, 3, 3), dcn.bias, stride=2, padding=1)
        assert torch.allclose(dcn(x, offset, mask), ref, atol=1e-5)


def test_an_integer_offset_shifts_the_sampling():
    """Offset (dy, dx) = (1, -2) on every tap: output (i, j) is sum_ab w[a, b] x[i + a, j + b - 3]
    (zero outside the image), the convolution read 1 row lower and 2 columns to the left; a 1 x 1
    kernel reads x[i + 1, j - 2]."""
    torch.manual_seed(0)
    conv, dcn = _conv_and_dcn(2, 3, 3, 1, 1, 1)
    x = torch.randn(1, 2, 8, 10)
    offset, mask = _zeros(dcn, x)
    offset[:, 0::2], offset[:, 1::2] = 1.0, -2.0
    with torch.no_grad():
        # a valid convolution on the input padded by 4: out[u, v] = sum_ab w[a, b] x[u + a - 4, v + b - 4]
        ref = F.conv2d(F.pad(x, (4, 4, 4, 4)), conv.weight, conv.bias)[:, :, 4:12, 1:11]
        assert torch.allclose(dcn(x, offset, mask), ref, atol=1e-5)
        one = ModulatedDeformConv2d(2, 2, 1, bias=False)
        one.weight.copy_(torch.eye(2)[:, :, None, None])
        off = torch.zeros(1, 2, 8, 10)
        off[:, 0], off[:, 1] = 1.0, -2.0
        out = one(x, off)
        assert torch.allclose(out[..., :7, 2:], x[..., 1:, :8], atol=1e-6)
        assert not out[..., 7, :].any() and not out[..., :, :2].any()
        # a per-pixel offset: only the offset pixel reads elsewhere
        off = torch.zeros(1, 2, 8, 10)
        off[0, :, 3, 4] = torch.tensor([2.0, 3.0])
        out = one(x, off)
        assert torch.allclose(out[..., 3, 4], x[..., 5, 7], atol=1e-6)
        out[..., 3, 4] = x[..., 3, 4]
        assert torch.allclose(out, x, atol=1e-6)
        # half a pixel along x: the mean of two neighbours (bilinear)
        off = torch.zeros(1, 2, 8, 10)
        off[:, 1] = 0.5
        assert torch.allclose(one(x, off)[..., :9], 0.5 * (x[..., :9] + x[..., 1:]), atol=1e-6)


def test_gradients_reach_the_offsets_masks_and_input():
    torch.manual_seed(0)
    dcn = ModulatedDeformConv2d(2, 3, 3, stride=2, padding=1).double()
    x = torch.randn(1, 2, 6, 5, dtype=torch.float64, requires_grad=True)
    ho, wo = dcn.output_size(6, 5)
    offset = (torch.rand(1, 18, ho, wo, dtype=torch.float64) * 2 - 1).mul(0.7).add(0.13).requires_grad_()
    mask = torch.rand(1, 9, ho, wo, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda o, m, xx: dcn(xx, o, m), (offset, mask, x), eps=1e-6, atol=1e-5)
    # the module with its predictor: the zero-initialised predictor still gets a gradient
    block = DeformableConv2d(2, 3, 3, padding=1, separable_predictor=True)
    y = block(torch.randn(2, 2, 7, 7))
    assert y.shape == (2, 3, 7, 7)
    (y ** 2).sum().backward()
    assert block.predictor.project.weight.grad.abs().sum() > 0
    assert block.predictor.depthwise.weight.grad is not None


def test_a_fresh_block_starts_as_the_convolution_at_half_gain():
    torch.manual_seed(0)
    for separable in (False, True):
        block = DeformableConv2d(3, 4, 3, stride=2, padding=1, bias=False, separable_predictor=separable)
        x = torch.randn(1, 3, 9, 9)
        offset, mask = block.predictor(x)
        assert not offset.any() and torch.all(mask == 0.5)
        with torch.no_grad():
            assert torch.allclose(block(x), 0.5 * F.conv2d(x, block.conv.weight, stride=2, padding=1), atol=1e-5)


def test_a_folded_batch_norm_gives_the_same_output():
    torch.manual_seed(0)
    for shared in (False, True):
        dcn = ModulatedDeformConv2d(3, 4, 3, padding=1, bias=False, shared_weight=shared)
        bn = torch.nn.BatchNorm2d(4).eval()
        bn.running_mean.uniform_(-0.5, 0.5)
        bn.running_var.uniform_(0.5, 2.0)
        bn.weight.data.uniform_(0.5, 1.5)
        bn.bias.data.uniform_(-0.2, 0.2)
        x = torch.randn(2, 3, 6, 7)
        offset = torch.randn(2, 18, 6, 7)
        mask = torch.rand(2, 9, 6, 7)
        with torch.no_grad():
            assert torch.allclose(dcn.folded(bn)(x, offset, mask), bn(dcn(x, offset, mask)), atol=1e-5)


def test_bad_inputs_are_one_clear_line():
    dcn = ModulatedDeformConv2d(3, 4, 3, padding=1)
    x = torch.zeros(1, 3, 6, 6)
    offset, mask = _zeros(dcn, x)
    for args, msg in (((torch.zeros(1, 2, 6, 6), offset, mask), "expected a B x 3 x H x W"),
                      ((x, offset[:, :9], mask), r"offset must be \(1, 18, 6, 6\)"),
                      ((x, offset, mask[:, :, :5]), r"mask must be \(1, 9, 6, 6\)"),
                      ((torch.zeros(1, 3, 1, 1), offset, mask), "offset must be")):
        with pytest.raises(NetInputError, match=msg) as e:
            dcn(*args)
        assert "\n" not in str(e.value)
    with pytest.raises(NetInputError, match="smaller than the kernel"):
        ModulatedDeformConv2d(3, 4, 3)(torch.zeros(1, 3, 2, 2), offset, mask)


def test_bfloat16_samples_at_float32_positions():
    """Pixel positions do not fit bfloat16's 8-bit mantissa: the sampling runs in float32."""
    torch.manual_seed(0)
    dcn = ModulatedDeformConv2d(2, 2, 1, bias=False)
    with torch.no_grad():
        dcn.weight.copy_(torch.eye(2)[:, :, None, None])
    x = torch.randn(1, 2, 4, 300)
    off = torch.zeros(1, 2, 4, 300)
    off[:, 1] = 0.25
    with torch.no_grad():
        ref = dcn(x, off)
        out = dcn.to(torch.bfloat16)(x.bfloat16(), off.bfloat16())
    assert out.dtype == torch.bfloat16
    assert torch.allclose(out.float(), ref, atol=0.05)
