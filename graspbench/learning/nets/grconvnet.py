"""GR-ConvNet (Kumra, Joshi, Sahin 2020), generative residual network, RGB-D 4 x 224 x 224.

With channel size c (32; 16 for the small variant):
  conv 9/1 p4 -> c, conv 4/2 p1 -> 2c, conv 4/2 p1 -> 4c, each + batch norm + ReLU (224 -> 112 -> 56);
  five residual blocks at 4c: conv 3 p1, BN, ReLU, conv 3 p1, BN, plus the identity (no ReLU after the add);
  transposed conv 4/2 p1 op1 -> 2c (-> 113), 4/2 p2 op1 -> c (-> 225), each + BN + ReLU;
  transposed conv 9/1 p4 -> c (-> 225), linear;
  dropout (p 0.1, drawn separately for each head) and four linear 2 x 2 heads (-> 224).
Parameters: 1,900,900 (RGB-D, c 32), 1,893,124 (depth only), 479,156 (RGB-D, c 16). Weights
Xavier-uniform as GG-CNN's (the reference does not state GR-ConvNet's initialisation); batch
norm as PyTorch's default. Sides must be multiples of 4 px.
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import nn

from graspbench.learning.nets.base import GraspNet, InputSpec, xavier_init


class ResidualBlock(nn.Module):
    def __init__(self, channels: int):
        super().__init__()
        self.conv1 = nn.Conv2d(channels, channels, kernel_size=3, padding=1)
        self.bn1 = nn.BatchNorm2d(channels)
        self.conv2 = nn.Conv2d(channels, channels, kernel_size=3, padding=1)
        self.bn2 = nn.BatchNorm2d(channels)

    def forward(self, x):
        y = F.relu(self.bn1(self.conv1(x)))
        return x + self.bn2(self.conv2(y))


class GRConvNet(GraspNet):
    name = "grconvnet"
    loss_kind = "smooth_l1"

    def __init__(self, channels: str = "rgbd", size: int = 224, channel_size: int = 32, dropout: float = 0.1):
        super().__init__(InputSpec(channels, size, multiple=4))
        c = channel_size
        self.conv1 = nn.Conv2d(self.spec.in_channels, c, kernel_size=9, stride=1, padding=4)
        self.bn1 = nn.BatchNorm2d(c)
        self.conv2 = nn.Conv2d(c, 2 * c, kernel_size=4, stride=2, padding=1)
        self.bn2 = nn.BatchNorm2d(2 * c)
        self.conv3 = nn.Conv2d(2 * c, 4 * c, kernel_size=4, stride=2, padding=1)
        self.bn3 = nn.BatchNorm2d(4 * c)
        self.res = nn.Sequential(*(ResidualBlock(4 * c) for _ in range(5)))
        self.conv4 = nn.ConvTranspose2d(4 * c, 2 * c, kernel_size=4, stride=2, padding=1, output_padding=1)
        self.bn4 = nn.BatchNorm2d(2 * c)
        self.conv5 = nn.ConvTranspose2d(2 * c, c, kernel_size=4, stride=2, padding=2, output_padding=1)
        self.bn5 = nn.BatchNorm2d(c)
        self.conv6 = nn.ConvTranspose2d(c, c, kernel_size=9, stride=1, padding=4)
        self.pos_output = nn.Conv2d(c, 1, kernel_size=2)
        self.cos_output = nn.Conv2d(c, 1, kernel_size=2)
        self.sin_output = nn.Conv2d(c, 1, kernel_size=2)
        self.width_output = nn.Conv2d(c, 1, kernel_size=2)
        self.dropout = float(dropout)
        xavier_init(self)

    def _bn_pairs(self):
        pairs = [(f"conv{i}", f"bn{i}") for i in (1, 2, 3, 4, 5)]
        for i in range(len(self.res)):
            pairs += [(f"res.{i}.conv1", f"res.{i}.bn1"), (f"res.{i}.conv2", f"res.{i}.bn2")]
        return pairs

    def _forward(self, x):
        x = F.relu(self.bn1(self.conv1(x)))
        x = F.relu(self.bn2(self.conv2(x)))
        x = F.relu(self.bn3(self.conv3(x)))
        x = self.res(x)
        x = F.relu(self.bn4(self.conv4(x)))
        x = F.relu(self.bn5(self.conv5(x)))
        x = self.conv6(x)
        return self._heads(x, self.dropout)
