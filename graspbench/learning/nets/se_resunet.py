"""SE-ResUNet (Yu, Zhai, Xia, Wu, Liao, RA-L 2022): a U-Net with squeeze-and-excitation residual
blocks on GR-ConvNet's stem, RGB-D 4 x 224 x 224, built from the layout of its authors' released code.

Shapes at 224 x 224 (channels @ side, px), channel size c = 32:
  stem      conv 9/1 p4 -> c @224, conv 4/2 p1 -> 2c @112 (skip x0), conv 4/2 p1 -> 4c @56 (skip x1),
            each + batch norm + ReLU (convolutions with bias, as GR-ConvNet's);
  seres2    SE bottleneck, 4c @56;
  down1     max-pool 2 + double conv -> 8c @28 (skip x2), then seres3 (SE bottleneck, 8c);
  down2     max-pool 2 + double conv -> 16c @14 (skip x3), then seres4 (SE bottleneck, 16c);
  up1..up4  the running map and its skip (x3, x2, x1, x0 in turn) each bilinearly upsampled x2
            (align_corners=True), concatenated [skip, x], double conv with its middle width half its
            input's: -> 8c @28, 4c @56, 2c @112, c @224;
            after up1 the encoder's seres3 runs again, after up2 the encoder's seres2 (the released
            code reuses those two modules: their weights are shared between encoder and decoder and
            counted once), after up3 seres1 (2c, used only there);
  heads     dropout 0.1 (drawn separately for each head) and four 3 x 3 p1 convolutions with bias,
            c -> 1, linear: pos, cos 2 theta, sin 2 theta, width / 150 px, each B x 1 x H x W.
SE bottleneck (no expansion, convolutions bias-free): conv 1x1-BN-ReLU, conv 3x3-BN-ReLU,
conv 1x1-BN, squeeze-excitation (global average pool -> linear C/16 no bias -> ReLU -> linear C
no bias -> sigmoid -> channel scale), identity add, ReLU. Double conv: (conv 3x3 p1 no bias + BN
+ ReLU) x 2 (bias-free: the reference does not say, a batch norm follows each). Weights Xavier-uniform
(every Conv2d); linear layers and batch norms as PyTorch's default. Loss: four smooth-L1 terms.
Parameters: 16,318,308 with c = 32, RGB-D (16,310,532 depth only): 81,692 (0.5%) under the
reference's "about 16.4 M" counted from the released code. A figure rounded to 16.4 M means at
least 16.35 M, so some 32 K are not accounted for by the reference's table (biases in the double
convolutions would add only 2,976). The decoder's middle widths (half the input's) are not in the
table either: they follow from the count (middle width = output width would give 12,400,548).
Sides must be multiples of 16 px (the stem halves twice, the two max-pools twice more).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from graspbench.learning.nets.base import GraspNet, InputSpec, xavier_init


class SqueezeExcitation(nn.Module):
    """Channel gate of a B x C x H x W map: x * sigmoid(W2 relu(W1 mean_hw(x))), W1 C -> C / r
    (no biases as SE-ResUNet's code, or with them as SENet's)."""

    def __init__(self, channels: int, reduction: int = 16, bias: bool = False):
        super().__init__()
        self.fc1 = nn.Linear(channels, channels // reduction, bias=bias)
        self.fc2 = nn.Linear(channels // reduction, channels, bias=bias)

    def forward(self, x):
        g = torch.sigmoid(self.fc2(F.relu(self.fc1(x.mean(dim=(2, 3))))))
        return x * g[:, :, None, None]


class SEBottleneck(nn.Module):
    """Residual bottleneck without expansion, C -> C at the same size, the SE gate inside the branch."""

    def __init__(self, channels: int):
        super().__init__()
        c = channels
        self.conv1 = nn.Conv2d(c, c, kernel_size=1, bias=False)
        self.bn1 = nn.BatchNorm2d(c)
        self.conv2 = nn.Conv2d(c, c, kernel_size=3, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(c)
        self.conv3 = nn.Conv2d(c, c, kernel_size=1, bias=False)
        self.bn3 = nn.BatchNorm2d(c)
        self.se = SqueezeExcitation(c)

    def forward(self, x):
        y = F.relu(self.bn1(self.conv1(x)))
        y = F.relu(self.bn2(self.conv2(y)))
        y = self.se(self.bn3(self.conv3(y)))
        return F.relu(x + y)

    bn_pairs = (("conv1", "bn1"), ("conv2", "bn2"), ("conv3", "bn3"))


class DoubleConv(nn.Module):
    """(conv 3x3 p1 + BN + ReLU) x 2: C_in -> mid -> C_out at the same size."""

    def __init__(self, cin: int, cout: int, mid: int | None = None):
        super().__init__()
        mid = mid or cout
        self.conv1 = nn.Conv2d(cin, mid, kernel_size=3, padding=1, bias=False)
        self.bn1 = nn.BatchNorm2d(mid)
        self.conv2 = nn.Conv2d(mid, cout, kernel_size=3, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)

    def forward(self, x):
        return F.relu(self.bn2(self.conv2(F.relu(self.bn1(self.conv1(x))))))

    bn_pairs = (("conv1", "bn1"), ("conv2", "bn2"))


def upsample2(x: torch.Tensor) -> torch.Tensor:
    """Bilinear x2 with align_corners=True (the released code's upsampling)."""
    return F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=True)


class Up(nn.Module):
    """Both inputs (the running map and its skip, each at side n) upsampled x2 (:func:`upsample2`),
    concatenated [skip, x], then a double conv of middle width C_in / 2: -> side 2n."""

    def __init__(self, cin: int, cout: int):
        super().__init__()
        self.conv = DoubleConv(cin, cout, cin // 2)

    def forward(self, x, skip):
        return self.conv(torch.cat([upsample2(skip), upsample2(x)], dim=1))


class SEResUNet(GraspNet):
    name = "se-resunet"
    loss_kind = "smooth_l1"

    def __init__(self, channels: str = "rgbd", size: int = 224, channel_size: int = 32, dropout: float = 0.1):
        super().__init__(InputSpec(channels, size, multiple=16))
        c = channel_size
        self.conv1 = nn.Conv2d(self.spec.in_channels, c, kernel_size=9, stride=1, padding=4)
        self.bn1 = nn.BatchNorm2d(c)
        self.conv2 = nn.Conv2d(c, 2 * c, kernel_size=4, stride=2, padding=1)
        self.bn2 = nn.BatchNorm2d(2 * c)
        self.conv3 = nn.Conv2d(2 * c, 4 * c, kernel_size=4, stride=2, padding=1)
        self.bn3 = nn.BatchNorm2d(4 * c)
        self.seres2 = SEBottleneck(4 * c)
        self.down1 = DoubleConv(4 * c, 8 * c)
        self.seres3 = SEBottleneck(8 * c)
        self.down2 = DoubleConv(8 * c, 16 * c)
        self.seres4 = SEBottleneck(16 * c)
        self.up1 = Up(32 * c, 8 * c)
        self.up2 = Up(16 * c, 4 * c)
        self.up3 = Up(8 * c, 2 * c)
        self.seres1 = SEBottleneck(2 * c)
        self.up4 = Up(4 * c, c)
        self.pos_output = nn.Conv2d(c, 1, kernel_size=3, padding=1)
        self.cos_output = nn.Conv2d(c, 1, kernel_size=3, padding=1)
        self.sin_output = nn.Conv2d(c, 1, kernel_size=3, padding=1)
        self.width_output = nn.Conv2d(c, 1, kernel_size=3, padding=1)
        self.dropout = float(dropout)
        xavier_init(self)

    def _bn_pairs(self):
        pairs = [(f"conv{i}", f"bn{i}") for i in (1, 2, 3)]
        for block in ("seres1", "seres2", "seres3", "seres4", "down1", "down2",
                      "up1.conv", "up2.conv", "up3.conv", "up4.conv"):
            pairs += [(f"{block}.{a}", f"{block}.{b}") for a, b in self.get_submodule(block).bn_pairs]
        return pairs

    def _forward(self, x):
        x = F.relu(self.bn1(self.conv1(x)))
        x0 = F.relu(self.bn2(self.conv2(x)))  # 2c @ H/2
        x1 = F.relu(self.bn3(self.conv3(x0)))  # 4c @ H/4
        x = self.seres2(x1)
        x2 = self.down1(F.max_pool2d(x, 2))  # 8c @ H/8
        x = self.seres3(x2)
        x3 = self.down2(F.max_pool2d(x, 2))  # 16c @ H/16
        x = self.seres4(x3)
        x = self.seres3(self.up1(x, x3))  # 8c @ H/8, the encoder's seres3 again
        x = self.seres2(self.up2(x, x2))  # 4c @ H/4, the encoder's seres2 again
        x = self.seres1(self.up3(x, x1))  # 2c @ H/2
        x = self.up4(x, x0)  # c @ H
        return self._heads(x, self.dropout)
