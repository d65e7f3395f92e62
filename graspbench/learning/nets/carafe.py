"""CARAFE, content-aware reassembly of features (Wang et al. 2019): learned x sigma upsampling.

Kernel prediction: a 1 x 1 channel compressor (C -> C_m), a content encoder (k_enc x k_enc
convolution, C_m -> sigma^2 k_up^2), pixel shuffle by sigma (-> k_up^2 channels at sigma H x
sigma W) and a softmax over those k_up^2 weights. Reassembly: output pixel (i, j) is the
weighted sum of the k_up x k_up input neighbourhood centred on its source pixel
(i // sigma, j // sigma), zero outside the image. Two equal ways compute it: without gradients,
one tap at a time (a shifted slice of the nearest-upsampled input times that tap's weights; no
k_up^2-fold copy of the features: the fastest forward here); with gradients, as one batched
matrix product per input pixel (its k_up^2 unfolded neighbours, C x k_up^2, times the kernels of
its sigma^2 output pixels, k_up^2 x sigma^2), whose backward is two matrix products and a fold
instead of 2 k_up^2 full-size products (2.8x faster a training step at 32 x 112 x 112, batch 8,
2 threads). Channels are unchanged.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from graspbench.learning.nets.base import NetInputError


class CARAFE(nn.Module):
    """B x C x H x W -> B x C x (sigma H) x (sigma W). Defaults: k_up 5, k_enc 3, C_m 64, sigma 2.
    Encoder weights start as N(0, 0.001^2) (near-uniform kernels), the CARAFE authors' initialisation."""

    def __init__(self, channels: int, scale: int = 2, up_kernel: int = 5, encoder_kernel: int = 3,
                 compressed_channels: int = 64):
        super().__init__()
        if up_kernel % 2 == 0 or encoder_kernel % 2 == 0:
            raise ValueError("CARAFE kernels must be odd")
        self.channels, self.scale, self.up_kernel = channels, scale, up_kernel
        self.compressor = nn.Conv2d(channels, compressed_channels, 1)
        self.encoder = nn.Conv2d(compressed_channels, scale * scale * up_kernel * up_kernel, encoder_kernel,
                                 padding=encoder_kernel // 2)
        nn.init.xavier_uniform_(self.compressor.weight)
        nn.init.zeros_(self.compressor.bias)
        nn.init.normal_(self.encoder.weight, std=1e-3)
        nn.init.zeros_(self.encoder.bias)

    def kernels(self, x: torch.Tensor) -> torch.Tensor:
        """Reassembly kernels B x k_up^2 x sigma H x sigma W, each pixel's weights summing to 1;
        channel a k_up + b weighs the neighbour at row offset a - k_up // 2, column b - k_up // 2."""
        return F.softmax(F.pixel_shuffle(self.encoder(self.compressor(x)), self.scale), dim=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() != 4 or x.shape[1] != self.channels:
            raise NetInputError(f"CARAFE: expected a B x {self.channels} x H x W input, got shape {tuple(x.shape)}")
        return reassemble(x, self.kernels(x), self.scale)


def reassemble(x: torch.Tensor, kernels: torch.Tensor, scale: int) -> torch.Tensor:
    """CARAFE's reassembly: x B x C x H x W, kernels B x k^2 x sH x sW -> B x C x sH x sW."""
    b, c, h, w = x.shape
    kk = kernels.shape[1]
    k = int(round(kk ** 0.5))
    if k * k != kk or tuple(kernels.shape) != (b, kk, scale * h, scale * w):
        raise NetInputError(f"CARAFE: kernels must be {b} x k^2 x {scale * h} x {scale * w}, got {tuple(kernels.shape)}")
    r = k // 2
    if torch.is_grad_enabled() and (x.requires_grad or kernels.requires_grad):
        return _reassemble_matmul(x, kernels, scale, k)
    # nearest-upsampled, zero-padded input: tap (a, b) of output pixel (i, j) is xu[i + s a, j + s b]
    xu = F.interpolate(F.pad(x, (r, r, r, r)), scale_factor=scale, mode="nearest")
    sh, sw = scale * h, scale * w
    out = xu[:, :, :sh, :sw] * kernels[:, :1]
    for t in range(1, kk):
        a, bb = divmod(t, k)
        out.addcmul_(xu[:, :, scale * a:scale * a + sh, scale * bb:scale * bb + sw], kernels[:, t:t + 1])
    return out


def _reassemble_matmul(x: torch.Tensor, kernels: torch.Tensor, scale: int, k: int) -> torch.Tensor:
    """:func:`reassemble` as a batched matrix product per input pixel (the autograd-friendly form)."""
    b, c, h, w = x.shape
    kk, s = k * k, scale
    u = F.unfold(x, k, padding=k // 2).reshape(b, c, kk, h * w).permute(0, 3, 1, 2)  # B x HW x C x k^2
    kv = kernels.reshape(b, kk, h, s, w, s).permute(0, 2, 4, 1, 3, 5).reshape(b, h * w, kk, s * s)
    out = torch.matmul(u, kv)  # B x HW x C x s^2
    return out.reshape(b, h, w, c, s, s).permute(0, 3, 1, 4, 2, 5).reshape(b, c, s * h, s * w)
