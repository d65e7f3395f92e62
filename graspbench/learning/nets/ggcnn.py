"""GG-CNN (Morrison, Corke, Leitner 2018): 62,420 parameters, depth 1 x 300 x 300.

conv 9/3 p3 -> 32, conv 5/2 p2 -> 16, conv 3/2 p1 -> 8 (300 -> 100 -> 50 -> 25), transposed
conv 3/2 p1 op1 -> 8, 5/2 p2 op1 -> 16, 9/3 p3 op1 -> 32 (25 -> 50 -> 100 -> 301), ReLU after
each of the six; four linear 2 x 2 heads (301 -> 300). Xavier-uniform weights. Any input whose
sides are multiples of 12 px comes out at its own size.
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import nn

from graspbench.learning.nets.base import GraspNet, InputSpec, xavier_init


class GGCNN(GraspNet):
    name = "ggcnn"
    loss_kind = "mse"

    def __init__(self, channels: str = "depth", size: int = 300):
        super().__init__(InputSpec(channels, size, multiple=12))
        c = self.spec.in_channels
        self.conv1 = nn.Conv2d(c, 32, kernel_size=9, stride=3, padding=3)
        self.conv2 = nn.Conv2d(32, 16, kernel_size=5, stride=2, padding=2)
        self.conv3 = nn.Conv2d(16, 8, kernel_size=3, stride=2, padding=1)
        self.convt1 = nn.ConvTranspose2d(8, 8, kernel_size=3, stride=2, padding=1, output_padding=1)
        self.convt2 = nn.ConvTranspose2d(8, 16, kernel_size=5, stride=2, padding=2, output_padding=1)
        self.convt3 = nn.ConvTranspose2d(16, 32, kernel_size=9, stride=3, padding=3, output_padding=1)
        self.pos_output = nn.Conv2d(32, 1, kernel_size=2)
        self.cos_output = nn.Conv2d(32, 1, kernel_size=2)
        self.sin_output = nn.Conv2d(32, 1, kernel_size=2)
        self.width_output = nn.Conv2d(32, 1, kernel_size=2)
        xavier_init(self)

    def _forward(self, x):
        for layer in (self.conv1, self.conv2, self.conv3, self.convt1, self.convt2, self.convt3):
            x = F.relu(layer(x))
        return self._heads(x)
