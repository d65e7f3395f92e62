"""DCSFC-Grasp (improved deformable convolution and spatial feature centre), RGB-D 4 x 224 x 224.

From the paper: input n x 224 x 224 (n = 1, 3, 4; RGB-D here, section 4.1); an improved-DCN
feature extraction module that downsamples twice with a convolution behind each deformable
layer; the improved DCN is DCNv2 with one projection weight shared by all sampling points
(eq. (5)) and offsets and modulation scalars predicted by a separable convolution (3 x 3
depthwise then a linear projection); the SFC module (stem conv 7x7 + BN + ReLU, then a
lightweight MLP and a learnable feature centre in parallel, concatenated; see
:mod:`graspbench.learning.nets.sfc`); five residual blocks; CARAFE upsampling back to the input size;
quality, angle (as cos 2 theta and sin 2 theta) and width maps; smooth-L1 loss (eq. (14)).
The paper states no parameter count and no channel widths. At 224 x 224, with C = 32:

  DCN 3x3 (shared weight) 4 -> C, BN, ReLU            224
  conv 4/2 p1 C -> 2C, BN, ReLU                       112
  DCN 3x3 (shared weight) 2C -> 2C, BN, ReLU          112
  conv 4/2 p1 2C -> 4C, BN, ReLU                       56
  SFC 4C -> 8C; conv 1x1 8C -> 4C, BN, ReLU            56
  5 residual blocks at 4C (GR-ConvNet's)               56
  conv 3x3 4C -> 2C, BN, ReLU; CARAFE x2              112
  conv 3x3 2C -> C, BN, ReLU; CARAFE x2               224
  conv 3x3 C -> C, BN, ReLU; dropout 0.1; four linear 1x1 heads  224

Choices where the paper is silent (one line each; the SFC's own are in graspbench.learning.nets.sfc):
- channel widths C, 2C, 4C with C = 32, GR-ConvNet's (the paper builds on GR-ConvNet's three downsampling layers).
- "a convolutional layer behind the deformable convolutional layer to downsample twice": two (DCN, strided conv) pairs.
- the DCNs: 3x3, stride 1, padding 1, no bias (a BN follows), mask = sigmoid, offset groups 1.
- the downsampling convolutions: GR-ConvNet's 4/2 p1.
- the concatenated SFC output (8C) is brought back to 4C by a 1x1 conv + BN + ReLU before the residual blocks.
- each CARAFE (k_up 5, k_enc 3, C_m 64, x2) follows a 3x3 conv that halves the channels (cheaper than after it).
- a final 3x3 conv + BN + ReLU at full size, then dropout 0.1 and 1x1 heads (GR-ConvNet's dropout).
- initialisation: Xavier-uniform convolutions and DCN weights (as GR-ConvNet here); the offset/mask
  projections start at zero (offsets 0, masks 0.5); CARAFE encoders N(0, 0.001^2), the CARAFE authors'.
Sides must be multiples of 4 px.
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import nn

from graspbench.learning.nets.base import GraspNet, InputSpec, xavier_init
from graspbench.learning.nets.carafe import CARAFE
from graspbench.learning.nets.deform_conv import DeformableConv2d
from graspbench.learning.nets.grconvnet import ResidualBlock
from graspbench.learning.nets.sfc import SpatialFeatureCentre


def _dcn(i: int, o: int) -> DeformableConv2d:
    return DeformableConv2d(i, o, 3, padding=1, bias=False, shared_weight=True, separable_predictor=True)


class DCSFCGrasp(GraspNet):
    name = "dcsfc-grasp"
    loss_kind = "smooth_l1"

    def __init__(self, channels: str = "rgbd", size: int = 224, channel_size: int = 32, dropout: float = 0.1,
                 codes: int = 64, residual_blocks: int = 5):
        super().__init__(InputSpec(channels, size, multiple=4))
        c = channel_size
        self.dcn1 = _dcn(self.spec.in_channels, c)
        self.bn_dcn1 = nn.BatchNorm2d(c)
        self.down1 = nn.Conv2d(c, 2 * c, kernel_size=4, stride=2, padding=1)
        self.bn_down1 = nn.BatchNorm2d(2 * c)
        self.dcn2 = _dcn(2 * c, 2 * c)
        self.bn_dcn2 = nn.BatchNorm2d(2 * c)
        self.down2 = nn.Conv2d(2 * c, 4 * c, kernel_size=4, stride=2, padding=1)
        self.bn_down2 = nn.BatchNorm2d(4 * c)
        self.sfc = SpatialFeatureCentre(4 * c, codes=codes)
        self.fuse = nn.Conv2d(8 * c, 4 * c, kernel_size=1)
        self.bn_fuse = nn.BatchNorm2d(4 * c)
        self.res = nn.Sequential(*(ResidualBlock(4 * c) for _ in range(residual_blocks)))
        self.up1_conv = nn.Conv2d(4 * c, 2 * c, kernel_size=3, padding=1)
        self.bn_up1 = nn.BatchNorm2d(2 * c)
        self.up1 = CARAFE(2 * c)
        self.up2_conv = nn.Conv2d(2 * c, c, kernel_size=3, padding=1)
        self.bn_up2 = nn.BatchNorm2d(c)
        self.up2 = CARAFE(c)
        self.final = nn.Conv2d(c, c, kernel_size=3, padding=1)
        self.bn_final = nn.BatchNorm2d(c)
        self.pos_output = nn.Conv2d(c, 1, kernel_size=1)
        self.cos_output = nn.Conv2d(c, 1, kernel_size=1)
        self.sin_output = nn.Conv2d(c, 1, kernel_size=1)
        self.width_output = nn.Conv2d(c, 1, kernel_size=1)
        self.dropout = float(dropout)
        xavier_init(self)
        for dcn in (self.dcn1, self.dcn2):
            nn.init.xavier_uniform_(dcn.conv.weight)
            dcn.predictor.reset_last()
        for up in (self.up1, self.up2):
            nn.init.normal_(up.encoder.weight, std=1e-3)

    def _bn_pairs(self):
        pairs = [("down1", "bn_down1"), ("down2", "bn_down2"), ("fuse", "bn_fuse"), ("up1_conv", "bn_up1"),
                 ("up2_conv", "bn_up2"), ("final", "bn_final")]
        pairs += self.sfc.bn_pairs("sfc")
        for i in range(len(self.res)):
            pairs += [(f"res.{i}.conv1", f"res.{i}.bn1"), (f"res.{i}.conv2", f"res.{i}.bn2")]
        return pairs

    def fuse_batchnorm(self) -> "DCSFCGrasp":
        """Also folds the batch norm after each deformable convolution into its shared weight."""
        super().fuse_batchnorm()
        for dcn, bn in (("dcn1", "bn_dcn1"), ("dcn2", "bn_dcn2")):
            if isinstance(getattr(self, bn), nn.BatchNorm2d):
                block = getattr(self, dcn)
                block.conv = block.conv.folded(getattr(self, bn))
                setattr(self, bn, nn.Identity())
        return self

    def _forward(self, x):
        x = F.relu(self.bn_dcn1(self.dcn1(x)))
        x = F.relu(self.bn_down1(self.down1(x)))
        x = F.relu(self.bn_dcn2(self.dcn2(x)))
        x = F.relu(self.bn_down2(self.down2(x)))
        x = F.relu(self.bn_fuse(self.fuse(self.sfc(x))))
        x = self.res(x)
        x = self.up1(F.relu(self.bn_up1(self.up1_conv(x))))
        x = self.up2(F.relu(self.bn_up2(self.up2_conv(x))))
        x = F.relu(self.bn_final(self.final(x)))
        return self._heads(x, self.dropout)
