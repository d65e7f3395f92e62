"""Angle-Net, the fine stage of Weng et al.'s cascade: a grasp angle regressed from a local patch.

As Weng et al. state it: four convolutional layers of 16, 32, 64 and 128 kernels and two fully
connected layers, the first of 4096 neurons; an L1 loss with an L2 weight regulariser; input
the local image of the grasp position the coarse stage found; output the grasp angle. Where the
text is silent graspbench chooses, one line each:
  - the patch: a 64 px window of the detector's 300 px RGB-D input, turned by the coarse angle
    and resampled to 32 x 32 (:mod:`graspbench.learning.angle_patches`); the output is the residual
    angle from the coarse one (rad), so the regression has no wrap-around inside its range;
  - each convolution 3 x 3, padding 1, bias, ReLU, then 2 x 2 max-pooling (32 -> 2 px);
    fully connected 512 -> 4096, ReLU, 4096 -> 1, linear;
  - L1 on the residual in radians; the regulariser as Adam's weight decay 1e-4 (the paper gives
    no lambda); PyTorch's default initialisation.

2,202,929 parameters, almost all in the first fully connected layer. ``spec`` is that of the
frame the patches are cut from (RGB-D, 300 px): training and the policies make the frame as for
any network and cut the patches from it; :meth:`forward` takes B x C x 32 x 32 patches.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from graspbench.learning.angle_patches import PATCH_PX, WINDOW_PX
from graspbench.learning.nets.base import CHANNELS, InputSpec, NetInputError


class AngleNet(nn.Module):
    name = "angle-net"
    family = "patches"  # trained on patches (graspbench.learning.angle_patches), not on grasp maps
    weight_decay = 1e-4

    def __init__(self, channels: str = "rgbd", size: int = 300, patch: int = PATCH_PX, window: int = WINDOW_PX,
                 filters=(16, 32, 64, 128), hidden: int = 4096):
        super().__init__()
        self.spec = InputSpec(channels, size, multiple=4)
        if patch % 16:
            raise ValueError(f"patch must be a multiple of 16 px (four 2 x 2 poolings), got {patch}")
        self.patch, self.window = patch, window
        layers, c = [], CHANNELS[channels]
        for f in filters:
            layers += [nn.Conv2d(c, f, 3, padding=1), nn.ReLU(inplace=True), nn.MaxPool2d(2, 2)]
            c = f
        self.features = nn.Sequential(*layers)
        self.fc1 = nn.Linear(c * (patch // 16) ** 2, hidden)
        self.fc2 = nn.Linear(hidden, 1)

    def check_input(self, x: torch.Tensor) -> None:
        want = (self.spec.in_channels, self.patch, self.patch)
        if x.dim() != 4 or tuple(x.shape[1:]) != want:
            raise NetInputError(f"{self.name}: expected B x {want[0]} x {want[1]} x {want[2]} patches, "
                                f"got shape {tuple(x.shape)}")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """B residual angles (rad) of a batch of patches."""
        self.check_input(x)
        f = self.features(x).flatten(1)
        return self.fc2(F.relu(self.fc1(f)))[:, 0]

    def compute_loss(self, x: torch.Tensor, target: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """(L1 of the residuals in rad, {"angle": the same})."""
        loss = F.l1_loss(self(x), target.reshape(-1).to(x.dtype))
        return loss, {"angle": loss}

    def parameter_count(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def example_input(self, batch: int = 1, size: int | None = None, generator=None) -> torch.Tensor:
        """A random batch of patches (``size`` is ignored: the patch size is fixed)."""
        return torch.randn(batch, self.spec.in_channels, self.patch, self.patch, generator=generator)

    def optimise_for_inference(self, **_) -> "AngleNet":
        """Eval mode (there is no batch norm to fold). Returns self."""
        return self.eval()

    fuse_batchnorm = optimise_for_inference

    def subpixel_transposed(self) -> "AngleNet":
        return self
