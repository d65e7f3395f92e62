"""Modulated deformable convolution (DCNv2, Zhu et al. 2019) in plain PyTorch.

For output pixel p0 and kernel tap k (K = kh x kw taps at offsets p_k of the regular grid):

  DCNv2:          y(p0) = sum_k  W_k  m_k x(p0 + p_k + dp_k)      W_k: out x in, one per tap
  shared weight:  y(p0) =  W  sum_k  m_k x(p0 + p_k + dp_k)       W: out x in, shared by the taps

(the shared form is the "position-independent projection weight" of DCSFC-Grasp's improved DCN).
Each tap's input is sampled at the fractional position with ``F.grid_sample`` (bilinear, zero
outside the image, ``align_corners=False`` with pixel centres at integer pixel coordinates),
multiplied by the tap's mask, and the K stacked samples go through one 1 x 1 convolution.

Layouts follow torchvision's ``deform_conv2d``: offset B x 2K x Ho x Wo, the pair (dy, dx) of
tap k = i kw + j (row i, column j of the kernel) in channels 2k, 2k + 1, in input pixels; mask
B x K x Ho x Wo. Zero offsets and unit masks give exactly the ordinary convolution.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from graspbench.learning.nets.base import NetInputError


def _pair(v) -> tuple[int, int]:
    return (v, v) if isinstance(v, int) else tuple(v)


class ModulatedDeformConv2d(nn.Module):
    """The convolution itself; offsets and masks come from the caller (see :class:`DeformableConv2d`).

    ``weight``: out x in x kh x kw (DCNv2) or, with ``shared_weight``, out x in (one projection
    for all taps). No groups: every offset and mask applies to all input channels."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size=3, stride=1, padding=0, dilation=1,
                 bias: bool = True, shared_weight: bool = False):
        super().__init__()
        self.in_channels, self.out_channels = in_channels, out_channels
        self.kernel_size, self.stride = _pair(kernel_size), _pair(stride)
        self.padding, self.dilation = _pair(padding), _pair(dilation)
        self.shared_weight = shared_weight
        shape = (out_channels, in_channels) if shared_weight else (out_channels, in_channels, *self.kernel_size)
        self.weight = nn.Parameter(torch.empty(shape))
        self.bias = nn.Parameter(torch.empty(out_channels)) if bias else None
        self.reset_parameters()

    @property
    def taps(self) -> int:
        return self.kernel_size[0] * self.kernel_size[1]

    def reset_parameters(self) -> None:
        """nn.Conv2d's default initialisation, with the fan-in of all taps (in x kh x kw)."""
        fan_in = self.in_channels * self.taps
        bound = 1 / math.sqrt(fan_in)
        nn.init.uniform_(self.weight, -bound, bound)  # kaiming_uniform with a = sqrt 5, as nn.Conv2d
        if self.bias is not None:
            nn.init.uniform_(self.bias, -bound, bound)

    def output_size(self, h: int, w: int) -> tuple[int, int]:
        (kh, kw), (sh, sw), (ph, pw), (dh, dw) = self.kernel_size, self.stride, self.padding, self.dilation
        return (h + 2 * ph - dh * (kh - 1) - 1) // sh + 1, (w + 2 * pw - dw * (kw - 1) - 1) // sw + 1

    def sample(self, x: torch.Tensor, offset: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        """The masked samples: B x C x K x Ho x Wo (tap k's input at p0 + p_k + dp_k, times m_k)."""
        if x.dim() != 4 or x.shape[1] != self.in_channels:
            raise NetInputError(f"deformable convolution: expected a B x {self.in_channels} x H x W input, "
                                f"got shape {tuple(x.shape)}")
        b, c, h, w = x.shape
        ho, wo = self.output_size(h, w)
        k = self.taps
        if ho < 1 or wo < 1:
            raise NetInputError(f"deformable convolution: input {h} x {w} px is smaller than the kernel")
        if tuple(offset.shape) != (b, 2 * k, ho, wo):
            raise NetInputError(f"deformable convolution: offset must be {(b, 2 * k, ho, wo)}, got {tuple(offset.shape)}")
        if mask is not None and tuple(mask.shape) != (b, k, ho, wo):
            raise NetInputError(f"deformable convolution: mask must be {(b, k, ho, wo)}, got {tuple(mask.shape)}")
        (kh, kw), (sh, sw), (ph, pw), (dh, dw) = self.kernel_size, self.stride, self.padding, self.dilation
        dev, dt = x.device, x.dtype
        if dt in (torch.float16, torch.bfloat16):  # positions need more than 8 bits of mantissa: sample in float32
            return self.sample(x.float(), offset.float(), None if mask is None else mask.float()).to(dt)
        # regular sampling positions of each tap and output pixel in grid_sample's [-1, 1]: pixel
        # centre i sits at (2 i + 1) / n - 1 (align_corners=False); K x Ho x Wo x 2, (x, y) last
        rows = (torch.arange(ho, device=dev, dtype=dt) * sh - ph)[None, :] \
            + (torch.arange(kh, device=dev, dtype=dt) * dh).repeat_interleave(kw)[:, None]  # K x Ho
        cols = (torch.arange(wo, device=dev, dtype=dt) * sw - pw)[None, :] \
            + (torch.arange(kw, device=dev, dtype=dt) * dw).repeat(kh)[:, None]  # K x Wo
        base = torch.stack(torch.broadcast_tensors(((2 * cols + 1) / w - 1)[:, None, :],
                                                   ((2 * rows + 1) / h - 1)[:, :, None]), dim=-1)
        # offsets (dy, dx) px -> (dx, dy) in grid units, added to the regular positions
        off = offset.reshape(b, k, 2, ho, wo).flip(2).permute(0, 1, 3, 4, 2)
        grid = torch.addcmul(base, off, torch.tensor([2.0 / w, 2.0 / h], device=dev, dtype=dt))
        s = F.grid_sample(x, grid.reshape(b, k * ho, wo, 2), mode="bilinear", padding_mode="zeros",
                          align_corners=False)  # B x C x K Ho x Wo
        s = s.reshape(b, c, k, ho, wo)
        if mask is not None:
            s = s * mask[:, None]
        return s

    def forward(self, x: torch.Tensor, offset: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """x B x in x H x W, offset B x 2K x Ho x Wo (px), mask B x K x Ho x Wo (None: all 1) ->
        B x out x Ho x Wo."""
        s = self.sample(x, offset, mask)
        b, c, k, ho, wo = s.shape
        if self.shared_weight:
            return F.conv2d(s.sum(dim=2), self.weight[:, :, None, None], self.bias)
        return F.conv2d(s.reshape(b, c * k, ho, wo), self.weight.reshape(self.out_channels, c * k, 1, 1), self.bias)

    @torch.no_grad()
    def folded(self, bn: nn.BatchNorm2d) -> "ModulatedDeformConv2d":
        """A copy with the eval-mode batch norm ``bn`` after it folded into its weight and bias."""
        scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
        fused = ModulatedDeformConv2d(self.in_channels, self.out_channels, self.kernel_size, self.stride, self.padding,
                                      self.dilation, bias=True, shared_weight=self.shared_weight)
        fused = fused.to(device=self.weight.device, dtype=self.weight.dtype)
        fused.weight.copy_(self.weight * scale.reshape(-1, *([1] * (self.weight.dim() - 1))))
        bias = self.bias if self.bias is not None else torch.zeros_like(bn.running_mean)
        fused.bias.copy_((bias - bn.running_mean) * scale + bn.bias)
        return fused


class OffsetMaskPredictor(nn.Module):
    """Predicts a DCN's offsets and masks from its input: 3K channels at the DCN's output size,
    2K offsets (px) and K mask logits (mask = sigmoid). ``separable``: a depthwise kh x kw
    convolution then a linear 1 x 1 projection (DCSFC-Grasp's predictor); otherwise one kh x kw
    convolution (DCNv2's). The last layer starts at zero: offsets 0 and masks 0.5, so the DCN
    starts as the ordinary convolution at half gain."""

    def __init__(self, in_channels: int, taps_shape, stride=1, padding=0, dilation=1, separable: bool = False):
        super().__init__()
        kh, kw = _pair(taps_shape)
        k = kh * kw
        self.taps = k
        if separable:
            self.depthwise = nn.Conv2d(in_channels, in_channels, (kh, kw), stride, padding, dilation, groups=in_channels)
            self.project = nn.Conv2d(in_channels, 3 * k, 1)
        else:
            self.depthwise = nn.Identity()
            self.project = nn.Conv2d(in_channels, 3 * k, (kh, kw), stride, padding, dilation)
        self.reset_last()

    def reset_last(self) -> None:
        nn.init.zeros_(self.project.weight)
        nn.init.zeros_(self.project.bias)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(offset B x 2K x Ho x Wo, mask B x K x Ho x Wo in (0, 1))."""
        o = self.project(self.depthwise(x))
        return o[:, :2 * self.taps], torch.sigmoid(o[:, 2 * self.taps:])


class DeformableConv2d(nn.Module):
    """A modulated deformable convolution with its own offset/mask predictor (same kernel,
    stride, padding and dilation), the drop-in counterpart of ``nn.Conv2d``."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size=3, stride=1, padding=0, dilation=1,
                 bias: bool = True, shared_weight: bool = False, separable_predictor: bool = False):
        super().__init__()
        self.predictor = OffsetMaskPredictor(in_channels, kernel_size, stride, padding, dilation, separable_predictor)
        self.conv = ModulatedDeformConv2d(in_channels, out_channels, kernel_size, stride, padding, dilation, bias,
                                          shared_weight)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """B x in x H x W -> B x out x Ho x Wo."""
        offset, mask = self.predictor(x)
        return self.conv(x, offset, mask)
