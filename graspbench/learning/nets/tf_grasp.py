"""TF-Grasp (Wang, Zhou, Kan, RA-L 2022): a Swin-UNet-style transformer grasp network, 224 x 224
RGB-D (or depth), built from the configuration of its authors' released code; embedding width C = 48.

Token maps at 224 x 224 (side x side x channels):
  patch embed   conv 4/4 -> C, LayerNorm                                   56 x 56 x C   (skip 0)
  encoder 1-3   2 Swin blocks each (window 7, the second shifted by 3; heads 1, 2, 4), then patch
                merging (2 x 2 tokens -> LN -> linear 4C' -> 2C', no bias) 28 x 28 x 2C (skip 1),
                14 x 14 x 4C (skip 2), 7 x 7 x 8C
  bottleneck    2 blocks, heads 8 (a 7 x 7 map is one window: no shift), LayerNorm     7 x 7 x 8C
  decoder 0     patch expand (linear 8C -> 16C no bias, 2 x 2 pixel shuffle, LN)       14 x 14 x 4C
  decoder 1-3   concat skip 2, 1, 0 -> linear back to C' (with bias) -> 2 blocks (heads 4, 2, 1),
                then (decoders 1, 2) patch expand                           28 x 28 x 2C, 56 x 56 x C
  final         LayerNorm, x4 expand (linear C -> 16C no bias, 4 x 4 pixel shuffle, LN) 224 x 224 x C
  heads         four 1 x 1 convolutions C -> 1, no bias, linear: pos, cos 2 theta, sin 2 theta,
                width / 150 px, each B x 1 x H x W.
Every block: pre-norm window attention (qkv bias, relative position bias) and MLP (ratio 4, ReLU,
as the released code, not Swin's GELU); no absolute position embedding; drop-path rising linearly
from 0 to 0.1 over the 8 encoder blocks, the decoder blocks taking the rates of the encoder
blocks at their scale (as Swin-UNet). Linear weights truncated-normal (std 0.02) with zero bias,
LayerNorms ones and zeros (Swin's initialisation); convolutions PyTorch's default. Loss: four MSE terms.

Differs from the released code: its upsampling (patch expand) reshapes the token tensor with a
`view` and a `reshape` that do not move each expanded channel group to its own sub-pixel; here a
proper pixel shuffle does (:func:`graspbench.learning.nets.swin.pixel_shuffle_tokens`); the parameter
count is the same. Sides must be multiples of 32 px; sides whose token maps are not multiples of
the 7-token window are padded inside each block and the padding masked out of the attention, so
at 224 the network is the released one and at other sizes no real token attends to padding.
Parameters: 6,812,108 at C = 48, RGB-D (6,809,804 depth only; the reference: about 6.81 M; the
paper states none).
"""

from __future__ import annotations

import torch
from torch import nn

from graspbench.learning.nets.base import GraspNet, InputSpec
from graspbench.learning.nets.swin import PatchExpand, PatchMerging, SwinBlock


class SwinStage(nn.Module):
    """``depth`` Swin blocks on a B x H x W x C map, every second one shifted by ws // 2."""

    def __init__(self, dim: int, depth: int, heads: int, ws: int, drop_path: list[float]):
        super().__init__()
        self.blocks = nn.Sequential(*(SwinBlock(dim, heads, ws, shift=0 if i % 2 == 0 else ws // 2,
                                                drop_path=drop_path[i], act=nn.ReLU) for i in range(depth)))

    def forward(self, x):
        return self.blocks(x)


class TFGrasp(GraspNet):
    name = "tf-grasp"
    loss_kind = "mse"

    def __init__(self, channels: str = "rgbd", size: int = 224, embed_dim: int = 48,
                 depths: tuple[int, ...] = (2, 2, 2, 2), heads: tuple[int, ...] = (1, 2, 4, 8),
                 window: int = 7, drop_path: float = 0.1):
        super().__init__(InputSpec(channels, size, multiple=4 * 2 ** (len(depths) - 1)))
        c, n = embed_dim, len(depths)
        self.patch_embed = nn.Conv2d(self.spec.in_channels, c, kernel_size=4, stride=4)
        self.patch_norm = nn.LayerNorm(c)
        rates = torch.linspace(0, drop_path, sum(depths)).tolist()
        start = [sum(depths[:i]) for i in range(n)]
        self.encoder = nn.ModuleList(SwinStage(c * 2 ** i, depths[i], heads[i], window,
                                               rates[start[i]:start[i] + depths[i]]) for i in range(n))
        self.merge = nn.ModuleList(PatchMerging(c * 2 ** i) for i in range(n - 1))
        self.norm = nn.LayerNorm(c * 2 ** (n - 1))
        # decoder stage j works at scale i = n - 1 - j; stage 0 is the first expand alone
        self.expand = nn.ModuleList(PatchExpand(c * 2 ** i, 2, c * 2 ** (i - 1)) for i in range(n - 1, 0, -1))
        self.concat_back = nn.ModuleList(nn.Linear(2 * c * 2 ** i, c * 2 ** i) for i in range(n - 2, -1, -1))
        self.decoder = nn.ModuleList(SwinStage(c * 2 ** i, depths[i], heads[i], window,
                                               rates[start[i]:start[i] + depths[i]]) for i in range(n - 2, -1, -1))
        self.norm_up = nn.LayerNorm(c)
        self.final_expand = PatchExpand(c, 4, c)
        self.pos_output = nn.Conv2d(c, 1, kernel_size=1, bias=False)
        self.cos_output = nn.Conv2d(c, 1, kernel_size=1, bias=False)
        self.sin_output = nn.Conv2d(c, 1, kernel_size=1, bias=False)
        self.width_output = nn.Conv2d(c, 1, kernel_size=1, bias=False)
        self.apply(self._init)

    @staticmethod
    def _init(m: nn.Module) -> None:
        if isinstance(m, nn.Linear):
            nn.init.trunc_normal_(m.weight, std=0.02)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.LayerNorm):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)

    def _forward(self, x):
        x = self.patch_norm(self.patch_embed(x).permute(0, 2, 3, 1))  # B x H/4 x W/4 x C
        skips = []
        for i, stage in enumerate(self.encoder):
            skips.append(x)
            x = stage(x)
            if i < len(self.merge):
                x = self.merge[i](x)
        x = self.expand[0](self.norm(x))
        for j, (back, stage) in enumerate(zip(self.concat_back, self.decoder)):
            x = stage(back(torch.cat([x, skips[-2 - j]], dim=-1)))
            if j + 1 < len(self.expand):
                x = self.expand[j + 1](x)
        x = self.final_expand(self.norm_up(x)).permute(0, 3, 1, 2)  # B x C x H x W
        return self._heads(x)
