"""SGNet (the SGNet paper, "A Smart Grasp Deep Network Based on One-Way Fusion Strategy"): a
context path (MobileNetV2 blocks and DSFormers) and a spatial path (FCM, MFM), RGB-D 4 x 224 x 224.

Shapes at 224 x 224 (channels @ side, px):
  stem       C1 = conv module 4 -> 32, stride 2 @112; C2 = conv module 32 -> 64 @112
  context    MobileNetV2 block 64 -> 128, stride 2 @56; DSFormer 128 (F1..F3 160) = D1 @56;
             MobileNetV2 block 128 -> 160 @56; DSFormer 160 (F1..F3 190) = D2 @56
  spatial    FCM: S1 = conv1x1(C2) * Cbs(Up(D1)), S2 = conv1x1(S1) * Cbs(Up(D2)), 64 @112 (eqs. 1, 2);
             MFM: S3 = SE(conv3x3(cat(C2, S1, S2))), 192 -> 64 @112 (eq. 3)
  TConv      transposed conv 64 -> 32 @224
  heads      four parallel convolutions 32 -> 1: pos, cos 2 theta, sin 2 theta, width / 150 px
DSFormer (section 3.2): F2 = DSC(SRM(F_in)) + Cbr(F_in) (eq. 4), F3 = transformer(F2) (eq. 5;
depth 1, 4 heads of width 8, 2 x 2 patches), F_out = DSC(Cbr(F3)) + Cbr(F_in) (eq. 6). Loss:
four smooth-L1 terms (section 3.4). From the paper: the 224 input, the channel sizes and 56 x 56
sides of both DSFormers, the transformer settings, eqs. 1-6, the half-size spatial path, the
loss; it states "1M" parameters and 1,072,180 in its Table 3. Built: 1,118,144 (+45,964, +4.3%:
the unstated widths and expansions below).

Where the paper (whose Figures 1 and 2 are not in the text) is silent, chosen (one line each):
- conv module = conv 3x3 (no bias) + batch norm + ReLU; C1 stride 2, C2 stride 1.
- C1 32 and C2 64 channels; the spatial path (S1, S2, S3) keeps C2's 64.
- MobileNetV2 block: expansion 6 (MobileNetV2's), ReLU6, residual at stride 1 and equal widths.
- one MobileNetV2 block before each DSFormer; the second of stride 1 (both DSFormers are 56 x 56).
- DSC = depthwise 3x3 + BN + ReLU, then pointwise 1x1 + BN + ReLU.
- SRM = mean and std per channel, 2 weights per channel (starting at 0), BN, sigmoid (Lee et al. 2019).
- SRM's batch norm normalises a training batch of one image with its running statistics.
- Cbr = conv 1x1 (no bias) + BN + ReLU; eqs. 4 and 6 each have their own Cbr(F_in) (widths differ).
- transformer unfolding as MobileViT's: the pixels at one place of every 2 x 2 patch attend to each other.
- transformer pre-norm; its residuals add F2, its input (eq. 5's F_in has another width).
- attention qkv one linear without bias, output linear with bias; FFN hidden 2 x width, SiLU.
- Up = bilinear x2 (align_corners=False); Cbs = conv 1x1 (no bias) + BN + sigmoid.
- FCM's conv1x1 = conv 1x1 with bias, C2's width in and out.
- MFM's conv3x3 = conv 3x3 (no bias) + BN + ReLU, 192 -> 64.
- SE-ResNet module = basic block conv3x3-BN-ReLU-conv3x3-BN, SE (reduction 16, biases), + identity, ReLU.
- TConv = transposed conv 4/2 p1 (no bias) + BN + ReLU, 64 -> 32.
- heads = conv 3x3 p1 with bias, linear (the outputs are signed).
- initialisation: PyTorch's defaults.
Sides must be multiples of 8 px (halved twice, then 2 x 2 patches).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from graspbench.learning.nets.base import ConvBNAct, GraspNet, InputSpec, cbr, vector_batch_norm
from graspbench.learning.nets.se_resunet import SqueezeExcitation


class DSC(nn.Module):
    """Depthwise-separable convolution: depthwise 3x3 + BN + ReLU, pointwise C_in -> C_out + BN + ReLU."""

    def __init__(self, cin: int, cout: int):
        super().__init__()
        self.depthwise = ConvBNAct(cin, cin, 3, groups=cin, act=nn.ReLU())
        self.pointwise = cbr(cin, cout)

    def forward(self, x):
        return self.pointwise(self.depthwise(x))


class SRM(nn.Module):
    """Style-based recalibration: gate = sigmoid(BN(w0 mean_hw(x) + w1 std_hw(x))) per channel, x * gate."""

    def __init__(self, channels: int):
        super().__init__()
        self.cfc = nn.Parameter(torch.zeros(channels, 2))
        self.bn = nn.BatchNorm1d(channels)

    def forward(self, x):
        flat = x.flatten(2)
        mean, std = flat.mean(-1), torch.sqrt(flat.var(-1, unbiased=False) + 1e-5)
        z = self.cfc[:, 0] * mean + self.cfc[:, 1] * std  # B x C
        return x * torch.sigmoid(vector_batch_norm(self.bn, z))[:, :, None, None]


class InvertedResidual(nn.Module):
    """MobileNetV2 block: 1x1 expand (x ``expansion``) + BN + ReLU6, depthwise 3x3 (stride) + BN +
    ReLU6, 1x1 project + BN; plus the input when the stride is 1 and the widths are equal."""

    def __init__(self, cin: int, cout: int, stride: int = 1, expansion: int = 6):
        super().__init__()
        hidden = cin * expansion
        self.expand = ConvBNAct(cin, hidden, 1, act=nn.ReLU6())
        self.depthwise = ConvBNAct(hidden, hidden, 3, stride, groups=hidden, act=nn.ReLU6())
        self.project = ConvBNAct(hidden, cout, 1)
        self.residual = stride == 1 and cin == cout

    def forward(self, x):
        y = self.project(self.depthwise(self.expand(x)))
        return x + y if self.residual else y


class PatchTransformer(nn.Module):
    """One pre-norm transformer layer on a B x C x H x W map split into p x p patches: the pixels
    at one place of every patch form a sequence of HW / p^2 tokens (MobileViT's unfolding).
    x + MHA(LN x), then x + FFN(LN x); attention ``heads`` x ``head_dim`` wide."""

    def __init__(self, dim: int, heads: int = 4, head_dim: int = 8, patch: int = 2, mlp_ratio: float = 2.0):
        super().__init__()
        self.heads, self.head_dim, self.patch = heads, head_dim, patch
        inner = heads * head_dim
        self.norm1 = nn.LayerNorm(dim)
        self.qkv = nn.Linear(dim, 3 * inner, bias=False)
        self.proj = nn.Linear(inner, dim)
        self.norm2 = nn.LayerNorm(dim)
        hidden = int(dim * mlp_ratio)
        self.ffn = nn.Sequential(nn.Linear(dim, hidden), nn.SiLU(), nn.Linear(hidden, dim))

    def forward(self, x):
        b, c, h, w = x.shape
        p = self.patch
        t = x.reshape(b, c, h // p, p, w // p, p).permute(0, 3, 5, 2, 4, 1).reshape(b * p * p, -1, c)
        n = t.shape[1]
        q, k, v = self.qkv(self.norm1(t)).reshape(b * p * p, n, 3, self.heads, self.head_dim).permute(2, 0, 3, 1, 4)
        a = F.scaled_dot_product_attention(q, k, v).transpose(1, 2).reshape(b * p * p, n, -1)
        t = t + self.proj(a)
        t = t + self.ffn(self.norm2(t))
        return t.reshape(b, p, p, h // p, w // p, c).permute(0, 5, 3, 1, 4, 2).reshape(b, c, h, w)


class DSFormer(nn.Module):
    """C_in -> C_in at the same size through a C_mid-wide local representation and transformer (eqs. 4-6)."""

    def __init__(self, cin: int, cmid: int, heads: int = 4, head_dim: int = 8, patch: int = 2):
        super().__init__()
        self.srm = SRM(cin)
        self.local_dsc = DSC(cin, cmid)
        self.local_cbr = cbr(cin, cmid)
        self.transformer = PatchTransformer(cmid, heads, head_dim, patch)
        self.reduce = cbr(cmid, cin)
        self.fuse_dsc = DSC(cin, cin)
        self.fuse_cbr = cbr(cin, cin)

    def forward(self, x):
        f2 = self.local_dsc(self.srm(x)) + self.local_cbr(x)
        f3 = self.transformer(f2)
        return self.fuse_dsc(self.reduce(f3)) + self.fuse_cbr(x)


class FCM(nn.Module):
    """Feature complement: conv1x1(s) * Cbs(Up x2 (d)), s C_s @ 2n, d C_d @ n -> C_s @ 2n."""

    def __init__(self, cs: int, cd: int):
        super().__init__()
        self.conv = nn.Conv2d(cs, cs, 1)
        self.cbs = ConvBNAct(cd, cs, 1, act=nn.Sigmoid())

    def forward(self, s, d):
        up = F.interpolate(d, size=s.shape[-2:], mode="bilinear", align_corners=False)
        return self.conv(s) * self.cbs(up)


class SEBasicBlock(nn.Module):
    """SE-ResNet basic block, C -> C: relu(x + SE(BN conv3x3 relu(BN conv3x3 x)))."""

    def __init__(self, channels: int):
        super().__init__()
        self.conv1 = cbr(channels, channels, 3)
        self.conv2 = ConvBNAct(channels, channels, 3)
        self.se = SqueezeExcitation(channels, bias=True)

    def forward(self, x):
        return F.relu(x + self.se(self.conv2(self.conv1(x))))


class SGNet(GraspNet):
    name = "sgnet"
    loss_kind = "smooth_l1"

    def __init__(self, channels: str = "rgbd", size: int = 224, c1: int = 32, c2: int = 64,
                 d1: tuple[int, int] = (128, 160), d2: tuple[int, int] = (160, 190), head_channels: int = 32):
        super().__init__(InputSpec(channels, size, multiple=8))
        self.c1 = cbr(self.spec.in_channels, c1, 3, stride=2)
        self.c2 = cbr(c1, c2, 3)
        self.mv1 = InvertedResidual(c2, d1[0], stride=2)
        self.dsformer1 = DSFormer(*d1)
        self.mv2 = InvertedResidual(d1[0], d2[0], stride=1)
        self.dsformer2 = DSFormer(*d2)
        self.fcm1 = FCM(c2, d1[0])
        self.fcm2 = FCM(c2, d2[0])
        self.mfm_conv = cbr(3 * c2, c2, 3)
        self.mfm_se = SEBasicBlock(c2)
        self.tconv = nn.ConvTranspose2d(c2, head_channels, kernel_size=4, stride=2, padding=1, bias=False)
        self.tconv_bn = nn.BatchNorm2d(head_channels)
        self.pos_output = nn.Conv2d(head_channels, 1, kernel_size=3, padding=1)
        self.cos_output = nn.Conv2d(head_channels, 1, kernel_size=3, padding=1)
        self.sin_output = nn.Conv2d(head_channels, 1, kernel_size=3, padding=1)
        self.width_output = nn.Conv2d(head_channels, 1, kernel_size=3, padding=1)

    def _bn_pairs(self):
        pairs = [(f"{n}.conv", f"{n}.bn") for n, m in self.named_modules() if isinstance(m, ConvBNAct)]
        return pairs + [("tconv", "tconv_bn")]

    def _forward(self, x):
        c2 = self.c2(self.c1(x))  # 64 @ H/2
        d1 = self.dsformer1(self.mv1(c2))  # 128 @ H/4
        d2 = self.dsformer2(self.mv2(d1))  # 160 @ H/4
        s1 = self.fcm1(c2, d1)
        s2 = self.fcm2(s1, d2)
        s3 = self.mfm_se(self.mfm_conv(torch.cat([c2, s1, s2], dim=1)))
        t1 = F.relu(self.tconv_bn(self.tconv(s3)))  # 32 @ H
        return self._heads(t1)
