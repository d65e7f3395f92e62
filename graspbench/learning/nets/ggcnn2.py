"""GG-CNN2 (Morrison, Corke, Leitner 2019/2020): 66,676 parameters, depth 1 x 300 x 300.

filter sizes (16, 16, 32, 16), third-stage kernel 5, dilations (2, 4); every conv has a bias
and a ReLU:
  conv 11 p5 -> 16, conv 5 p2 -> 16, max-pool 2 (300 -> 150),
  conv 5 p2 -> 16 twice, max-pool 2 (-> 75),
  conv 5 dilation 2 p4 -> 32, conv 5 dilation 4 p8 -> 32,
  bilinear x2 (align_corners=True, -> 150), conv 3 p1 -> 16,
  bilinear x2 (align_corners=True, -> 300), conv 3 p1 -> 16,
  four linear 1 x 1 heads. Weights Xavier-uniform, as GG-CNN's (the reference does not state
GG-CNN2's initialisation). Sides must be multiples of 4 px.
"""

from __future__ import annotations

from torch import nn

from graspbench.learning.nets.base import GraspNet, InputSpec, xavier_init


class GGCNN2(GraspNet):
    name = "ggcnn2"
    loss_kind = "mse"

    def __init__(self, channels: str = "depth", size: int = 300, filter_sizes=(16, 16, 32, 16), l3_k_size: int = 5,
                 dilations=(2, 4)):
        super().__init__(InputSpec(channels, size, multiple=4))
        f0, f1, f2, f3 = filter_sizes
        k = l3_k_size

        def conv(i, o, ks, dil=1):
            return [nn.Conv2d(i, o, kernel_size=ks, padding=ks // 2 * dil, dilation=dil, bias=True), nn.ReLU(inplace=True)]

        self.features = nn.Sequential(
            *conv(self.spec.in_channels, f0, 11), *conv(f0, f0, 5), nn.MaxPool2d(2, 2),
            *conv(f0, f1, 5), *conv(f1, f1, 5), nn.MaxPool2d(2, 2),
            *conv(f1, f2, k, dilations[0]), *conv(f2, f2, k, dilations[1]),
            nn.UpsamplingBilinear2d(scale_factor=2), *conv(f2, f3, 3),
            nn.UpsamplingBilinear2d(scale_factor=2), *conv(f3, f3, 3),
        )
        self.pos_output = nn.Conv2d(f3, 1, kernel_size=1)
        self.cos_output = nn.Conv2d(f3, 1, kernel_size=1)
        self.sin_output = nn.Conv2d(f3, 1, kernel_size=1)
        self.width_output = nn.Conv2d(f3, 1, kernel_size=1)
        xavier_init(self)

    def _forward(self, x):
        x = self.features(x)
        return self._heads(x)
