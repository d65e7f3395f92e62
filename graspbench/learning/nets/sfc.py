"""DCSFC-Grasp's spatial feature centre (SFC) module (the DCSFC-Grasp paper, section 3.2.2, after CFPNet's EVC block).

  X_in = ReLU(BN(Conv 7x7 (X)))                                  stem, eq. (7)
  X_out = cat(MLP(X_in), LFC(X_in))   (2C channels)              eq. (6)

Lightweight MLP, two residual sub-blocks in series, each with channel scaling (layer scale) and
drop path on its branch, eqs. (8), (9):
  X_d = X_in + DConv(GN(X_in));   MLP = X_d + CMLP(GN(X_d))
Learnable feature centre (LFC), eqs. (10)-(13): a 1x1-3x3-1x1 convolution stack and a CBR
block (conv 3x3, BN, ReLU) encode X_in into pixel features x_i (N = H W of them, C each); a
codebook of K code words b_k with scales s_k gives
  e_k = sum_i softmax_k(-s_k |x_i - b_k|^2) (x_i - b_k),   e = mean_k ReLU(BN(e_k))
and Z = X_in * sigmoid(FC(e)) (one gate per channel), LFC = X_in + Z.

Choices where the paper is silent (one line each):
- stem: 7x7 convolution C -> C, padding 3 (size kept).
- DConv: depthwise 3x3 convolution with bias.
- GN: GroupNorm with one group (over all channels, as PoolFormer's "channel scaling [33]" setting).
- CMLP: 1x1 C -> 4C, GELU, 1x1 4C -> C (MLP ratio 4, as the EVC block's).
- channel scaling: a learnable per-channel factor, initialised to 1e-5; drop path rate 0.1.
- LFC encoder: 1x1 C -> C/4, 3x3 C/4 -> C/4, 1x1 C/4 -> C, each + BN + ReLU, no shortcut.
- codebook: K = 64 code words (the EVC block's), b_k ~ U(-1/sqrt(K C), 1/sqrt(K C)), s_k ~ U(0, 1)
  (EncNet's initialisation, with the sign of eq. (10)); phi's average is the mean over k (eq. (11)
  writes a sum: the same up to the constant K, which the gate's FC absorbs).
- "fully connected and convolutional layers" before the sigmoid: one linear C -> C layer (a 1x1
  convolution on the pooled vector is the same map).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


def drop_path(x: torch.Tensor, rate: float, training: bool) -> torch.Tensor:
    """Stochastic depth: in training, zero the whole branch of each sample with probability
    ``rate`` and scale the kept ones by 1 / (1 - rate); the identity in eval mode."""
    if not training or rate <= 0:
        return x
    keep = 1.0 - rate
    m = x.new_empty((x.shape[0],) + (1,) * (x.dim() - 1)).bernoulli_(keep)
    return x * m / keep


class LightweightMLP(nn.Module):
    """Depthwise-convolution then channel-MLP residual sub-blocks (eqs. (8), (9)); C -> C, size kept."""

    def __init__(self, channels: int, mlp_ratio: int = 4, layer_scale: float = 1e-5, drop_path: float = 0.1):
        super().__init__()
        self.norm1 = nn.GroupNorm(1, channels)
        self.dconv = nn.Conv2d(channels, channels, 3, padding=1, groups=channels)
        self.scale1 = nn.Parameter(torch.full((channels, 1, 1), layer_scale))
        self.norm2 = nn.GroupNorm(1, channels)
        self.cmlp = nn.Sequential(nn.Conv2d(channels, mlp_ratio * channels, 1), nn.GELU(),
                                  nn.Conv2d(mlp_ratio * channels, channels, 1))
        self.scale2 = nn.Parameter(torch.full((channels, 1, 1), layer_scale))
        self.drop_path = float(drop_path)

    def forward(self, x):
        x = x + drop_path(self.scale1 * self.dconv(self.norm1(x)), self.drop_path, self.training)
        return x + drop_path(self.scale2 * self.cmlp(self.norm2(x)), self.drop_path, self.training)


class Codebook(nn.Module):
    """Eqs. (10), (11): B x C x H x W features -> B x C, the residuals of the N = H W pixel
    features to K learnable code words, soft-assigned with learnable scales, normalised over the
    code words (BN over K, ReLU) and averaged over them."""

    def __init__(self, channels: int, codes: int = 64):
        super().__init__()
        std = 1.0 / math.sqrt(codes * channels)
        self.codewords = nn.Parameter(torch.empty(codes, channels).uniform_(-std, std))
        self.scales = nn.Parameter(torch.empty(codes).uniform_(0.0, 1.0))
        self.bn = nn.BatchNorm1d(codes)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """e_k of eq. (10): B x K x C."""
        b, c = x.shape[:2]
        xi = x.reshape(b, c, -1).transpose(1, 2)  # B x N x C
        # |x_i - b_k|^2 = |x_i|^2 - 2 x_i . b_k + |b_k|^2: B x N x K
        d = (xi * xi).sum(-1, keepdim=True) - 2 * xi @ self.codewords.t() + (self.codewords ** 2).sum(-1)
        a = F.softmax(-self.scales * d, dim=-1)  # soft assignment of each pixel to the code words
        return a.transpose(1, 2) @ xi - a.sum(1)[..., None] * self.codewords  # sum_i a_ik (x_i - b_k)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.bn(self.encode(x))).mean(dim=1)


def _cbr(i: int, o: int, k: int) -> list[nn.Module]:
    return [nn.Conv2d(i, o, k, padding=k // 2, bias=False), nn.BatchNorm2d(o), nn.ReLU(inplace=True)]


class LearnableFeatureCentre(nn.Module):
    """Eqs. (10)-(13): X_in + X_in * sigmoid(FC(codebook(encoder(X_in)))); C -> C, size kept."""

    def __init__(self, channels: int, codes: int = 64, reduction: int = 4):
        super().__init__()
        m = channels // reduction
        self.encoder = nn.Sequential(*_cbr(channels, m, 1), *_cbr(m, m, 3), *_cbr(m, channels, 1),
                                     *_cbr(channels, channels, 3))
        self.codebook = Codebook(channels, codes)
        self.fc = nn.Linear(channels, channels)

    def bn_pairs(self, prefix: str) -> list[tuple[str, str]]:
        return [(f"{prefix}.encoder.{i}", f"{prefix}.encoder.{i + 1}") for i in range(0, len(self.encoder), 3)]

    def forward(self, x):
        gate = torch.sigmoid(self.fc(self.codebook(self.encoder(x))))  # B x C
        return x + x * gate[:, :, None, None]


class SpatialFeatureCentre(nn.Module):
    """Stem, then the lightweight MLP and the LFC in parallel, concatenated: B x C x H x W ->
    B x 2C x H x W (MLP channels first)."""

    def __init__(self, channels: int, codes: int = 64, mlp_ratio: int = 4, layer_scale: float = 1e-5,
                 drop_path: float = 0.1):
        super().__init__()
        self.stem = nn.Conv2d(channels, channels, 7, padding=3, bias=False)
        self.stem_bn = nn.BatchNorm2d(channels)
        self.mlp = LightweightMLP(channels, mlp_ratio, layer_scale, drop_path)
        self.lfc = LearnableFeatureCentre(channels, codes)

    def bn_pairs(self, prefix: str) -> list[tuple[str, str]]:
        return [(f"{prefix}.stem", f"{prefix}.stem_bn")] + self.lfc.bn_pairs(f"{prefix}.lfc")

    def forward(self, x):
        x = F.relu(self.stem_bn(self.stem(x)))
        return torch.cat((self.mlp(x), self.lfc(x)), dim=1)
