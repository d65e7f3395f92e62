"""Grasp-DSC (Duan, Ye, Wang, Zhang, Actuators 2025; Duan et al. 2025): GG-CNN2 with residual shrinkage
units built from parallel depthwise-separable convolutions, RGB-D 4 x 300 x 300.

The paper gives the parts, not a layer table; this is GG-CNN2's layout (same filter sizes,
pools, dilations and decoder) with its two middle convolution pairs replaced by residual
shrinkage building units (RSBU-CW, Zhao et al. 2019) whose convolutions are the paper's
parallel depthwise-separable blocks:
  conv 11 p5 -> 16, conv 5 p2 -> 16 (+ ReLU), max-pool 2 (300 -> 150),
  RSBU-CW 16 -> 16 (parallel DSC, dilation 1), max-pool 2 (-> 75),
  RSBU-CW 16 -> 32 (parallel DSC, dilations 2 then 4, GG-CNN2's dilated stage), BN + ReLU,
  bilinear x2 (align_corners=True), conv 3 p1 -> 16 + ReLU, twice (-> 300),
  four linear 1 x 1 heads (pos, cos 2t, sin 2t, width / 150 px).
Parallel DSC (the paper's Fig. 7): a depthwise 3 x 3 and a depthwise 5 x 5 convolution of the
input side by side, each followed by its own pointwise 1 x 1 convolution to the output width,
then one 1 x 1 convolution of the two concatenated results.
RSBU-CW: pre-activation branch BN-ReLU-DSC-BN-ReLU-DSC giving x; threshold per channel
tau = alpha * A with A the global average of |x| and alpha = sigmoid(FC-BN-ReLU-FC(A));
output soft-threshold(x, tau) + identity (zero-padded channels when the width grows).
Choices where the paper is silent, one line each:
- the threshold pools by global average (Zhao et al.'s RSBU-CW and the paper's "GAP"; its text
  also says "global max-pooling");
- the loss is smooth-L1 over the four maps with weights (1, 1, 1, 1): the paper weights its
  terms but gives no values;
- the parallel block has no ReLU of its own after its pointwise convolutions (the paper's DSC
  has one): inside the pre-activation unit the next BN + ReLU follows; its 1 x 1 convolutions
  carry biases (the paper's parameter count leaves them out);
- the first two convolutions and the decoder are GG-CNN2's unchanged; no dropout;
- Xavier-uniform weights as GG-CNN's; batch norm and linear layers as PyTorch's default.
The paper states no parameter count (its Table 1: 14.4 ms per image on its GPU).
Sides must be multiples of 4 px.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from graspbench.learning.nets.base import GraspNet, InputSpec, vector_batch_norm, xavier_init


class ParallelDSC(nn.Module):
    """Depthwise 3 x 3 and 5 x 5 branches (each + pointwise to ``c_out``), fused by a 1 x 1
    convolution of their concatenation. ``dilation`` applies to both depthwise kernels; the
    output has the input's size."""

    def __init__(self, c_in: int, c_out: int, dilation: int = 1):
        super().__init__()
        self.dw3 = nn.Conv2d(c_in, c_in, 3, padding=dilation, dilation=dilation, groups=c_in, bias=False)
        self.pw3 = nn.Conv2d(c_in, c_out, 1)
        self.dw5 = nn.Conv2d(c_in, c_in, 5, padding=2 * dilation, dilation=dilation, groups=c_in, bias=False)
        self.pw5 = nn.Conv2d(c_in, c_out, 1)
        self.fuse = nn.Conv2d(2 * c_out, c_out, 1)

    def forward(self, x):
        return self.fuse(torch.cat([self.pw3(self.dw3(x)), self.pw5(self.dw5(x))], dim=1))


class ShrinkageUnit(nn.Module):
    """RSBU-CW with channel-wise thresholds; ``dilations`` of its two parallel-DSC convolutions.
    Keeps the spatial size; ``c_out >= c_in`` (the identity is zero-padded to ``c_out``)."""

    def __init__(self, c_in: int, c_out: int, dilations: tuple[int, int] = (1, 1)):
        super().__init__()
        if c_out < c_in:
            raise ValueError(f"a shrinkage unit widens or keeps its channels, got {c_in} -> {c_out}")
        self.bn1 = nn.BatchNorm2d(c_in)
        self.conv1 = ParallelDSC(c_in, c_out, dilations[0])
        self.bn2 = nn.BatchNorm2d(c_out)
        self.conv2 = ParallelDSC(c_out, c_out, dilations[1])
        self.fc1 = nn.Linear(c_out, c_out)
        self.bn_fc = nn.BatchNorm1d(c_out)
        self.fc2 = nn.Linear(c_out, c_out)
        self.pad = c_out - c_in

    def threshold(self, x: torch.Tensor) -> torch.Tensor:
        """B x C x 1 x 1 thresholds (>= 0, at most the channel's mean |x|)."""
        a = x.abs().mean(dim=(2, 3))
        h = self.fc1(a)
        h = vector_batch_norm(self.bn_fc, h)  # a batch of one image: the running statistics
        alpha = torch.sigmoid(self.fc2(F.relu(h)))
        return (alpha * a)[..., None, None]

    def forward(self, x):
        y = self.conv1(F.relu(self.bn1(x)))
        y = self.conv2(F.relu(self.bn2(y)))
        tau = self.threshold(y)
        y = torch.sign(y) * F.relu(y.abs() - tau)
        identity = F.pad(x, (0, 0, 0, 0, 0, self.pad)) if self.pad else x
        return y + identity


class GraspDSC(GraspNet):
    name = "grasp-dsc"
    loss_kind = "smooth_l1"
    loss_weights = (1.0, 1.0, 1.0, 1.0)

    def __init__(self, channels: str = "rgbd", size: int = 300, filter_sizes=(16, 16, 32, 16), dilations=(2, 4)):
        super().__init__(InputSpec(channels, size, multiple=4))
        f0, f1, f2, f3 = filter_sizes
        self.conv1 = nn.Conv2d(self.spec.in_channels, f0, 11, padding=5)
        self.conv2 = nn.Conv2d(f0, f0, 5, padding=2)
        self.unit1 = ShrinkageUnit(f0, f1)
        self.unit2 = ShrinkageUnit(f1, f2, tuple(dilations))
        self.bn3 = nn.BatchNorm2d(f2)
        self.conv3 = nn.Conv2d(f2, f3, 3, padding=1)
        self.conv4 = nn.Conv2d(f3, f3, 3, padding=1)
        self.pos_output = nn.Conv2d(f3, 1, kernel_size=1)
        self.cos_output = nn.Conv2d(f3, 1, kernel_size=1)
        self.sin_output = nn.Conv2d(f3, 1, kernel_size=1)
        self.width_output = nn.Conv2d(f3, 1, kernel_size=1)
        xavier_init(self)

    def _forward(self, x):
        x = F.relu(self.conv1(x))
        x = F.max_pool2d(F.relu(self.conv2(x)), 2)
        x = F.max_pool2d(self.unit1(x), 2)
        x = F.relu(self.bn3(self.unit2(x)))
        x = F.relu(self.conv3(F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=True)))
        x = F.relu(self.conv4(F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=True)))
        return self._heads(x)
