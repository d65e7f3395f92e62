"""The RGB-D fusion paper's perception network: object detection and grasp maps from RGB-D with early fusion, late
fusion and cross-modal attention.

The RGB-D fusion paper (section 3) describes its parts and losses, not a layer table; no code is public. What
it states, and what graspbench builds from it:

- Grasp maps (its eqs. 10-13): per pixel a quality Q, (cos 2 theta, sin 2 theta) and the opening
  W; the grasp is the argmax of Q. The loss (eq. 14): lambda_Q BCE(Q, Q*) + lambda_theta times the
  mean of |a - a*|^2 over the grasp region Omega_R only + lambda_W smooth-L1(W, W*). Omega_R is
  taken as the pixels inside a (compact) positive rectangle, where the target angle is defined;
  the other networks here regress the angle over the whole image, background included. Eq. 14
  gives the width term no domain; W* is an opening only where there is a grasp, so it is also
  the mean over Omega_R. (Over the whole image, with W* = 0 off the grasps, the term was about a
  hundredth of the angle's per grasp pixel: a first training run predicted 1 px openings after
  4 epochs, validation accuracy 0.)
- Fusion (eqs. 15-18): early fusion F = phi([I || D]); late fusion F = Conv([F_rgb || F_d]) of
  separate colour and depth branches; cross-modal attention with the colour features as queries
  and the depth features as keys and values, F = F_rgb + Attn(Q, K, V), softmax(Q K^T / sqrt(d)) V.
- Detection (eqs. 5-9): boxes with a confidence, trained with a CIoU box loss and a modulated
  (focal) cross-entropy. graspbench's detector is a centre-point head on the same features (a
  heat map of object centres and each centre's box size, :mod:`graspbench.learning.object_boxes`),
  trained with eq. 9's penalty-reduced focal loss on the heat map (normalised by the number of
  objects, not eq. 9's number of pixels; :func:`focal_loss`) and 1 - CIoU (eqs. 6-8) at the
  centre pixels; one class, "object" (the paper's seven categories serve its mAP, not its grasp
  selection, and graspbench's datasets label no categories). Its targets are the regions standing
  on the image's support plane (:mod:`graspbench.learning.support_plane`), found from the depth image.
- Task weighting (eq. 20): total = sum over t in {det, grasp} of L_t / (2 sigma_t) + log sigma_t,
  sigma_t = exp(s_t) learnt (s_t starts at 0). Eq. 19's affordance and domain-adaptation terms
  are not built (the paper defines neither).

Choices where the paper is silent (one each): RGB-D 224 x 224 (GR-ConvNet's size), channels
depth first then RGB as every RGB-D net here; widths 16 / 32 / 64; early stream and the two
branches each a 5 x 5 stem then stride-2 3 x 3 convolutions (conv + batch norm + ReLU); the
branches meet at 1/8 resolution (28 x 28 tokens at 224 px), attention with one head of
dimension 32; the early stream (at 1/8) and the late-fused features are added, then two residual
blocks; the decoder upsamples (bilinear) x 2 three times, the first time joined by the early
stream's 1/4 features; 1 x 1 heads: 4 grasp maps, the heat map and the box size (softplus, / S);
all lambdas 1; focal exponents 2 and 4 (CornerNet's); the paper's colour warping and depth
masking augmentations are not used (graspbench's training augments by rotation and zoom).

Forward (the four-map contract of :class:`GraspNet`): quality = sigmoid of the Q logit (in
[0, 1], as BCE trains it), cos, sin and width as predicted. :meth:`outputs` gives every map,
the detection head's included.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from graspbench.learning.nets.base import ConvBNAct, GraspNet, InputSpec, cbr

#: The focal loss's exponents (eq. 9's gamma and beta).
FOCAL_GAMMA, FOCAL_BETA = 2.0, 4.0


def focal_loss(logit: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Eq. 9, the penalty-reduced focal loss of a heat-map logit against its Gaussian target (1 at
    centres): the sum over all pixels of -(1 - p)^gamma log p at centres and
    -(1 - y)^beta p^gamma log(1 - p) elsewhere, divided by the number of centres (at least 1), as
    CenterNet normalises it: eq. 9 writes the mean over all pixels, which at 224 x 224 leaves the
    term about 1e-4 of the others."""
    p = torch.sigmoid(logit)
    logp, log1p = F.logsigmoid(logit), F.logsigmoid(-logit)
    centre = target >= 1.0
    pos = (1 - p) ** FOCAL_GAMMA * logp
    neg = (1 - target) ** FOCAL_BETA * p ** FOCAL_GAMMA * log1p
    return -torch.where(centre, pos, neg).sum() / centre.sum().clamp_min(1)


def ciou(w: torch.Tensor, h: torch.Tensor, w_t: torch.Tensor, h_t: torch.Tensor) -> torch.Tensor:
    """Eqs. 6-8, CIoU = IoU - rho^2 / c^2 - alpha v, of boxes of sizes (w, h) against (w_t, h_t)
    sharing a centre (a centre-point detector's box sits on its centre pixel, so rho = 0);
    v = 4 / pi^2 (atan(w_t / h_t) - atan(w / h))^2, alpha = v / ((1 - IoU) + v), not differentiated."""
    inter = torch.minimum(w, w_t) * torch.minimum(h, h_t)
    iou = inter / (w * h + w_t * h_t - inter).clamp_min(1e-9)
    v = 4 / math.pi ** 2 * (torch.atan(w_t / h_t.clamp_min(1e-9)) - torch.atan(w / h.clamp_min(1e-9))) ** 2
    with torch.no_grad():
        alpha = v / ((1 - iou) + v).clamp_min(1e-9)
    return iou - alpha * v


class CrossModalAttention(nn.Module):
    """Eqs. 17-18: F = F_rgb + softmax(Q K^T / sqrt(d)) V, Q from the colour features, K and V
    from the depth features (1 x 1 projections; one head of dimension ``dim``; an output projection
    back to the colour features' channels)."""

    def __init__(self, channels: int, dim: int = 32):
        super().__init__()
        self.q = nn.Conv2d(channels, dim, 1)
        self.k = nn.Conv2d(channels, dim, 1)
        self.v = nn.Conv2d(channels, channels, 1)
        self.out = nn.Conv2d(channels, channels, 1)

    def forward(self, f_rgb: torch.Tensor, f_d: torch.Tensor) -> torch.Tensor:
        b, c, h, w = f_rgb.shape
        q = self.q(f_rgb).flatten(2).transpose(1, 2)  # B x N x d
        k = self.k(f_d).flatten(2).transpose(1, 2)
        v = self.v(f_d).flatten(2).transpose(1, 2)  # B x N x C
        a = F.scaled_dot_product_attention(q, k, v)  # softmax(Q K^T / sqrt(d)) V
        return f_rgb + self.out(a.transpose(1, 2).reshape(b, c, h, w))


class ResidualBlock(nn.Module):
    """x + BN(conv(ReLU(BN(conv(x))))), then ReLU (3 x 3 convolutions)."""

    def __init__(self, channels: int):
        super().__init__()
        self.a = cbr(channels, channels, 3)
        self.b = ConvBNAct(channels, channels, 3)

    def forward(self, x):
        return F.relu(x + self.b(self.a(x)))


def _upsample(t: torch.Tensor, size) -> torch.Tensor:
    return F.interpolate(t, size=tuple(size), mode="bilinear", align_corners=False)


def _stream(cin: int, widths: tuple[int, ...]) -> nn.Sequential:
    """A 5 x 5 stem to widths[0], then one stride-2 3 x 3 convolution per further width."""
    layers = [cbr(cin, widths[0], 5)]
    layers += [cbr(i, o, 3, 2) for i, o in zip(widths, widths[1:])]
    return nn.Sequential(*layers)


class FusionGrasp(GraspNet):
    name = "rgbd-fusion"
    loss_kind = "bce"
    object_targets = True  # training adds the detection targets (graspbench.learning.training.make_sample)

    def __init__(self, channels: str = "rgbd", size: int = 224, widths=(16, 32, 64)):
        super().__init__(InputSpec(channels, size, multiple=8))
        if channels != "rgbd":
            raise ValueError("rgbd-fusion fuses colour and depth: channels must be 'rgbd'")
        c1, c2, c3 = widths
        self.early = _stream(4, (c1, c2, c3))  # phi([I || D]) at 1/4
        self.early_down = cbr(c3, c3, 3, 2)  # to 1/8
        self.rgb = _stream(3, (c1, c2, c3, c3))  # 1/8
        self.depth = _stream(1, (c1, c2, c3, c3))
        self.attention = CrossModalAttention(c3)
        self.late = cbr(2 * c3, c3, 1)  # Conv([F_rgb || F_d])
        self.trunk = nn.Sequential(ResidualBlock(c3), ResidualBlock(c3))
        self.up1 = cbr(2 * c3, c2, 3)  # with the early stream's 1/4 features
        self.up2 = cbr(c2, c1, 3)
        self.up3 = cbr(c1, c1, 3)
        self.grasp_head = nn.Conv2d(c1, 4, 1)  # Q logit, cos, sin, width
        self.box_head = nn.Conv2d(c1, 3, 1)  # heat logit, box w, h (softplus, / S)
        self.log_sigma = nn.Parameter(torch.zeros(2))  # s_det, s_grasp of eq. 20
        with torch.no_grad():  # a heat map that starts near 0.01, as centre-point detectors start theirs
            self.box_head.bias[0] = -4.6

    def _bn_pairs(self):
        return [(f"{n}.conv", f"{n}.bn") for n, m in self.named_modules() if isinstance(m, ConvBNAct)]

    def outputs(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        """Every map of the batch (B x 1 x H x W each; ``box`` B x 2 x H x W): ``q_logit``, ``cos``,
        ``sin``, ``width``, ``heat_logit``, ``box`` (w, h / S)."""
        self.check_input(x)
        e4 = self.early(x)  # 1/4
        f_d = self.depth(x[:, :1])
        f_rgb = self.attention(self.rgb(x[:, 1:]), f_d)
        f = self.trunk(self.early_down(e4) + self.late(torch.cat([f_rgb, f_d], dim=1)))
        f = self.up1(torch.cat([_upsample(f, e4.shape[-2:]), e4], dim=1))
        f = self.up2(_upsample(f, (2 * e4.shape[-2], 2 * e4.shape[-1])))
        f = self.up3(_upsample(f, x.shape[-2:]))
        q, cos, sin, width = self.grasp_head(f).split(1, dim=1)
        heat, box = self.box_head(f).split([1, 2], dim=1)
        return {"q_logit": q, "cos": cos, "sin": sin, "width": width, "heat_logit": heat, "box": F.softplus(box)}

    def _forward(self, x):
        o = self.outputs(x)
        return torch.sigmoid(o["q_logit"]), o["cos"], o["sin"], o["width"]

    def compute_loss(self, x, target):
        """(total, terms) of the batch against the 7-map targets (pos, cos, sin, width, heat, box w,
        box h) of :func:`graspbench.learning.training.make_sample` with ``objects=True`` (module docstring).
        Terms: ``quality``, ``angle``, ``width``, ``grasp`` (eq. 14), ``heat``, ``box``, ``det``."""
        if not isinstance(target, torch.Tensor):
            target = torch.cat(list(target), dim=1)
        pos, cos, sin, width, heat, bw, bh = target.split(1, dim=1)
        o = self.outputs(x)
        region = pos > 0
        n_region = region.sum()
        sq = (o["cos"] - cos) ** 2 + (o["sin"] - sin) ** 2
        angle = (sq * region).sum() / n_region.clamp_min(1)
        width_term = (F.smooth_l1_loss(o["width"], width, reduction="none") * region).sum() / n_region.clamp_min(1)
        terms = {"quality": F.binary_cross_entropy_with_logits(o["q_logit"], pos), "angle": angle,
                 "width": width_term}
        terms["grasp"] = terms["quality"] + terms["angle"] + terms["width"]
        centres = heat >= 1.0
        terms["heat"] = focal_loss(o["heat_logit"], heat)
        if centres.any():
            pw, ph = o["box"][:, :1][centres], o["box"][:, 1:][centres]
            terms["box"] = (1 - ciou(pw, ph, bw[centres], bh[centres])).mean()
        else:
            terms["box"] = terms["heat"] * 0
        terms["det"] = terms["heat"] + terms["box"]
        s = self.log_sigma
        total = (terms["det"] / (2 * torch.exp(s[0])) + s[0]) + (terms["grasp"] / (2 * torch.exp(s[1])) + s[1])
        return total, terms

    @torch.inference_mode()
    def predict_all(self, x: torch.Tensor) -> dict[str, "torch.Tensor"]:
        """B x 1 x H x W ``pos`` (sigmoid), ``cos``, ``sin``, ``width``, ``heat`` (sigmoid) and
        B x 2 x H x W ``box`` maps as numpy arrays (eval mode expected)."""
        p = next(self.parameters())
        o = self.outputs(x.to(device=p.device, dtype=p.dtype))
        out = {"pos": torch.sigmoid(o["q_logit"]), "cos": o["cos"], "sin": o["sin"], "width": o["width"],
               "heat": torch.sigmoid(o["heat_logit"]), "box": o["box"]}
        return {k: v.float().cpu().numpy() for k, v in out.items()}
