"""The coarse stage of Weng et al.'s cascade: a dense grasp-region detector with four angle classes.

Weng et al. propose grasp boxes with an R-FCN (ResNet-101 trunk, region proposals, position-
sensitive score maps) whose classes are four coarse grasp angles, 0, 45, 90 and 135 deg (c = 4
plus background); the box centre is the grasp point and the highest-scoring box in the working
area is taken. graspbench keeps that role (grasp points, a score, a box size, one of the four
angle classes) with a lighter, dense detector that trains on two CPU cores: every pixel scores
each angle class, so a peak of the class maps is a box centre, its class the coarse angle and
the width map the box's opening. An R-FCN's ResNet-101 trunk alone has about 40 M parameters
and trains for days on a CPU; this detector has 72,501.

Layout: GG-CNN2's (:mod:`graspbench.learning.nets.ggcnn2`: filter sizes 16, 16, 32, 16, dilations 2 and 4,
bilinear upsampling), RGB-D input 300 x 300 (Weng et al.'s R-FCN takes the scene image; depth is
added because graspbench's scenes have it and every other network here uses it), and two 1 x 1
heads: four angle-class maps and the width map (opening / 150 px), linear.

Loss (where Weng et al. is silent, GG-CNN's): the squared error of each class map against its
target, summed over the four classes, plus the squared error of the width map. The class target
of a pixel inside a (compact) positive rectangle is 1 for the class nearest the rectangle's
angle and 0 for the others; 0 everywhere outside. A pixel where grasps of several angles are
good (a round object) is drawn by its last rectangle only, as in the other networks' targets;
averaged over many scenes the class maps learn how often each class is good there, which a
cos / sin regression averages away.

Forward (the four-map contract of :class:`GraspNet`, so training validation and the offline
metric run it unchanged): quality = the sum of the class maps; angle = the class of the largest
map, as (cos 2 theta, sin 2 theta); width as predicted. :meth:`class_maps` gives the raw maps.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from graspbench.learning.nets.base import GraspNet, InputSpec, xavier_init

#: The four coarse grasp angles of Weng et al., radians (closing axis from +u towards +v; 135 deg is
#: the same axis as -45 deg).
CLASS_ANGLES = tuple(k * math.pi / 4 for k in range(4))


def angle_class(angle: torch.Tensor) -> torch.Tensor:
    """The index (0-3) of the coarse class nearest each angle (radians, any range; period pi)."""
    return torch.remainder(torch.round(angle / (math.pi / 4)), 4).long()


class CascadeDetector(GraspNet):
    name = "cascade-detector"
    loss_kind = "mse"

    def __init__(self, channels: str = "rgbd", size: int = 300, filter_sizes=(16, 16, 32, 16), dilations=(2, 4)):
        super().__init__(InputSpec(channels, size, multiple=4))
        f0, f1, f2, f3 = filter_sizes

        def conv(i, o, ks, dil=1):
            return [nn.Conv2d(i, o, kernel_size=ks, padding=ks // 2 * dil, dilation=dil, bias=True), nn.ReLU(inplace=True)]

        self.features = nn.Sequential(
            *conv(self.spec.in_channels, f0, 11), *conv(f0, f0, 5), nn.MaxPool2d(2, 2),
            *conv(f0, f1, 5), *conv(f1, f1, 5), nn.MaxPool2d(2, 2),
            *conv(f1, f2, 5, dilations[0]), *conv(f2, f2, 5, dilations[1]),
            nn.UpsamplingBilinear2d(scale_factor=2), *conv(f2, f3, 3),
            nn.UpsamplingBilinear2d(scale_factor=2), *conv(f3, f3, 3),
        )
        self.class_output = nn.Conv2d(f3, len(CLASS_ANGLES), kernel_size=1)
        self.width_output = nn.Conv2d(f3, 1, kernel_size=1)
        xavier_init(self)
        self.register_buffer("_cos", torch.tensor([math.cos(2 * a) for a in CLASS_ANGLES]), persistent=False)
        self.register_buffer("_sin", torch.tensor([math.sin(2 * a) for a in CLASS_ANGLES]), persistent=False)

    def class_maps(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B x 4 x H x W angle-class maps, B x 1 x H x W width map) of the input batch."""
        self.check_input(x)
        f = self.features(x)
        return self.class_output(f), self.width_output(f)

    def _forward(self, x):
        classes, width = self.class_maps(x)
        k = classes.argmax(dim=1, keepdim=True)
        return classes.sum(dim=1, keepdim=True), self._cos[k], self._sin[k], width

    def compute_loss(self, x, target):
        """(total, {"classes", "width"}) of the batch against the four-map targets (pos, cos, sin,
        width), from which the class targets are made (see the module docstring)."""
        if not isinstance(target, torch.Tensor):
            target = torch.cat(list(target), dim=1)
        pos, cos, sin, width = target.split(1, dim=1)
        k = angle_class(torch.atan2(sin, cos) / 2)
        onehot = F.one_hot(k[:, 0], len(CLASS_ANGLES)).permute(0, 3, 1, 2).to(pos.dtype) * pos
        classes, pred_width = self.class_maps(x)
        terms = {"classes": F.mse_loss(classes, onehot, reduction="none").mean(dim=(0, 2, 3)).sum(),
                 "width": F.mse_loss(pred_width, width)}
        return terms["classes"] + terms["width"], terms
