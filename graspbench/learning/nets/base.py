"""The common base of the grasp-map networks: input spec, forward contract, losses, inference.

A :class:`GraspNet` takes a B x C x H x W float32 batch (C = 1 for "depth", 4 for "rgbd" in the
order depth, R, G, B; normalised as :func:`graspbench.learning.grasp_maps.network_input` does) and returns
the four B x 1 x H x W maps (pos, cos 2 theta, sin 2 theta, width / 150 px), linear (no output
activation). H and W must be multiples of ``spec.multiple``; ``spec.size`` is the size the
network was designed and timed at.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from graspbench.errors import GraspbenchError
from graspbench.learning.grasp_maps import maps_to_grasps, post_scale
from graspbench.policies.api import ImageGrasp

CHANNELS = {"depth": 1, "rgbd": 4}


class NetInputError(GraspbenchError, ValueError):
    """A batch a network cannot take (wrong rank, channel count or size)."""


@dataclass(frozen=True)
class InputSpec:
    """``channels`` "depth" or "rgbd"; ``size`` the input size the net is built for (px, square;
    the registry's design size unless built at another); ``multiple``: any H, W that are positive
    multiples of it give outputs of the input's size."""

    channels: str
    size: int
    multiple: int

    def __post_init__(self):
        if self.channels not in CHANNELS:
            raise ValueError(f"channels must be one of {sorted(CHANNELS)}, got {self.channels!r}")

    @property
    def in_channels(self) -> int:
        return CHANNELS[self.channels]


LOSS_TERMS = ("pos", "cos", "sin", "width")
#: How the angle and width maps are fitted: "full", every pixel against the drawn targets (the
#: reference's GG-CNN and GR-ConvNet losses); "region", only the pixels of the grasp region
#: (target pos > 0); "nearest", every pixel as "full", but inside the grasp region against the
#: label nearest the prediction (:func:`nearest_label_targets`); "nearest-region", those targets
#: on the grasp region only; "agree", every pixel as "full", but the angle terms leave out the
#: grasp-region pixels whose labels disagree on the angle (:func:`ambiguous_angle_mask`); "bins",
#: every pixel as "full", but on the grasp region the angle is an angle-bin cross-entropy in which
#: every label covering the pixel is a right answer (:func:`angle_bin_nll`).
MAP_LOSSES = ("full", "region", "nearest", "nearest-region", "agree", "bins")
SLOT_LOSSES = ("nearest", "nearest-region", "agree", "bins")  # the map losses whose targets carry label slots
#: "agree": a pixel's labels agree when the mean of their unit (cos 2 theta, sin 2 theta) vectors
#: is at least this long (0.9: their doubled angles within about +-26 deg, the angles +-13 deg).
AGREE_MIN_RESULTANT = 0.9
#: Label slots a "nearest" target carries per pixel (:func:`graspbench.learning.grasp_maps.label_slots`):
#: the first 8 labels covering it (in 39 training images of the shipped datasets, 4.8% of the label
#: pixels had more).
NEAREST_SLOTS = 8
#: "bins": the doubled angle 2 theta in this many bins (20 deg each: 10 deg of gripper yaw).
ANGLE_BINS = 18
#: "bins": a bin's logit is this times the predicted (cos 2 theta, sin 2 theta) projected on the
#: bin's direction, so a unit vector (the length the drawn targets ask) is a von Mises of
#: concentration 4 over the bins (about 30 deg of spread in 2 theta, 15 in the yaw).
ANGLE_BIN_SCALE = 4.0


def label_slot_maps(target: torch.Tensor, what: str) -> tuple[torch.Tensor, ...]:
    """(cos, sin, width, valid), each B x K x H x W, of a slot target: B x (4 + 4 K) x H x W, the
    four drawn maps, then the K label slots of :func:`graspbench.learning.grasp_maps.label_slots`.
    Any other shape is a one-line error naming ``what`` needs them."""
    if target.dim() != 4 or target.shape[1] < 8 or (target.shape[1] - 4) % 4:
        raise ValueError(f"{what} needs label slots, B x (4 + 4 K) x H x W; got shape {tuple(target.shape)}")
    return target[:, 4:].split((target.shape[1] - 4) // 4, dim=1)


def nearest_label_targets(pred, target: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """(pos, cos, sin, width) targets where each grasp-region pixel takes the angle and width of
    the label, among those in its slots, whose (cos 2 theta, sin 2 theta) is nearest the predicted
    one (squared distance; the first on a tie); outside the region 0, as the drawn targets.
    ``target`` is B x (4 + 4 K) x H x W: the four drawn maps, then the K label slots of
    :func:`graspbench.learning.grasp_maps.label_slots`. The choice is not differentiated.

    Why: where labels of several angles cover a pixel (a box held across either pair of faces,
    90 deg apart: opposite (cos 2 theta, sin 2 theta)), the drawn targets keep whichever was
    drawn last, and over many images least squares fits their mean, which is near 0: a network
    whose angle heads say nothing. Fitting the nearest label fits one of the grasps there. (What
    it does to the shipped networks' trials is measured in docs/networks.md's gates section.)"""
    cs, ss, ws, valid = label_slot_maps(target, "a nearest-label target")
    pos = target[:, :1]
    with torch.no_grad():
        d = (pred[1] - cs) ** 2 + (pred[2] - ss) ** 2
        j = d.masked_fill(valid <= 0, float("inf")).argmin(dim=1, keepdim=True)
    inside = pos > 0
    zero = torch.zeros_like(pos)
    return (pos, *(torch.where(inside, m.gather(1, j), zero) for m in (cs, ss, ws)))


def ambiguous_angle_mask(target: torch.Tensor, min_resultant: float = AGREE_MIN_RESULTANT) -> torch.Tensor:
    """B x 1 x H x W bool: the grasp-region pixels whose label slots disagree on the angle, i.e.
    the mean of their labels' unit (cos 2 theta, sin 2 theta) vectors is shorter than
    ``min_resultant`` (1 when all agree, near 0 for a box labelled across both pairs of faces).
    ``target`` is a slot target as :func:`nearest_label_targets` takes."""
    cs, ss, _, valid = label_slot_maps(target, "an agreement mask")
    v = (valid > 0).to(cs.dtype)
    n = v.sum(dim=1, keepdim=True)
    c = (cs * v).sum(dim=1, keepdim=True) / n.clamp_min(1)
    s = (ss * v).sum(dim=1, keepdim=True) / n.clamp_min(1)
    return (target[:, :1] > 0) & (n > 0) & (torch.hypot(c, s) < min_resultant)


def angle_bin_nll(cos: torch.Tensor, sin: torch.Tensor, target: torch.Tensor, bins: int = ANGLE_BINS,
                  scale: float = ANGLE_BIN_SCALE) -> tuple[torch.Tensor, torch.Tensor]:
    """(B x 1 x H x W negative log-likelihood, B x 1 x H x W bool mask of the pixels it applies to).

    The predicted B x 1 x H x W maps ``cos`` and ``sin`` (of 2 theta) are read as a distribution
    over ``bins`` equal bins of 2 theta: bin k's logit is ``scale`` (cos, sin) . (cos phi_k,
    sin phi_k), phi_k its centre. A pixel's loss is -log of the probability of the bins that hold
    any of its labels (the slots of ``target``, as :func:`nearest_label_targets` takes it), so a
    prediction pointing at any one of them is as right as one pointing at another, and none is
    pulled to their mean. The mask: grasp-region pixels (target pos > 0) with at least one label.

    Why: where labels of several angles share pixels, least squares fits their mean, near 0
    (:func:`nearest_label_targets`); here a net that commits to one of them scores. Its angle is
    read from the maps as before: atan2(sin, cos) / 2."""
    cs, ss, _, valid = label_slot_maps(target, "an angle-bin loss")
    k = cs.shape[1]
    centres = torch.arange(bins, dtype=cos.dtype, device=cos.device) * (2 * math.pi / bins)
    cc, sc = torch.cos(centres).view(1, bins, 1, 1), torch.sin(centres).view(1, bins, 1, 1)
    logp = torch.log_softmax(scale * (cos * cc + sin * sc), dim=1)  # B x bins x H x W
    with torch.no_grad():
        b = torch.remainder(torch.round(torch.atan2(ss, cs) / (2 * math.pi / bins)), bins).long()  # B x K x H x W
        idx = torch.arange(bins, device=cos.device).view(1, bins, 1, 1)
        hit = torch.zeros_like(logp, dtype=torch.bool)
        for j in range(k):
            hit |= (b[:, j:j + 1] == idx) & (valid[:, j:j + 1] > 0)
        mask = (target[:, :1] > 0) & (valid > 0).any(dim=1, keepdim=True)
        hit |= ~mask  # elsewhere every bin: a loss of 0 with finite gradients (masked out below)
    nll = -torch.logsumexp(logp.masked_fill(~hit, float("-inf")), dim=1, keepdim=True)
    return nll * mask, mask


def grasp_loss(pred, target, kind: str = "mse", weights=(1.0, 1.0, 1.0, 1.0),
               map_loss: str = "full") -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Weighted sum of four per-map losses, "mse" (GG-CNN, GG-CNN2) or "smooth_l1" (GR-ConvNet,
    Grasp-DSC). ``pred`` the forward's 4-tuple; ``target`` a 4-tuple or a B x 4 x H x W tensor in
    the order (pos, cos, sin, width); ``weights`` one per term in that order. Each term is the
    mean over its map, but with ``map_loss="region"`` the cos, sin and width terms are the mean
    over the batch's grasp-region pixels only (0 for a batch without any): the background's
    zeros no longer pull the angle and width maps towards 0; ``map_loss="nearest"`` and
    ``"nearest-region"`` take a B x (4 + 4 K) x H x W target with label slots and are "full" and
    "region" on the targets of :func:`nearest_label_targets`; ``map_loss="agree"`` takes the same
    target and is "full" on the drawn targets, except that the cos and sin terms leave out the
    pixels of :func:`ambiguous_angle_mask` (still a mean over the whole map); ``map_loss="bins"``
    takes the same target and is "full" on the drawn targets, except that the cos and sin terms
    leave out the pixels of :func:`angle_bin_nll` and a fifth term, "bins", is that function's
    loss there (a mean over the whole map, weighted as the cos term). Returns (total, {name:
    unweighted term})."""
    fn = {"mse": F.mse_loss, "smooth_l1": F.smooth_l1_loss}[kind]
    if map_loss not in MAP_LOSSES:
        raise ValueError(f"map_loss must be one of {', '.join(MAP_LOSSES)}, got {map_loss!r}")
    keep = None
    if map_loss in SLOT_LOSSES and not isinstance(target, torch.Tensor):
        raise ValueError(f"the {map_loss} map loss takes a target tensor with label slots")
    bins = None
    if map_loss == "bins":
        bins, inside = angle_bin_nll(pred[1], pred[2], target)
        keep = ~inside
    elif map_loss == "agree":
        keep = ~ambiguous_angle_mask(target)
    if keep is not None:  # the drawn targets, the angle terms masked
        target = target[:, :4].split(1, dim=1)
    elif map_loss in SLOT_LOSSES:
        target = nearest_label_targets(pred, target)
    elif isinstance(target, torch.Tensor):
        target = target.split(1, dim=1)
    if keep is not None:
        terms = {name: fn(p, t) for name, p, t in zip(LOSS_TERMS, pred, target)}
        for i, name in ((1, "cos"), (2, "sin")):
            terms[name] = (fn(pred[i], target[i], reduction="none") * keep).mean()
        if bins is not None:
            terms["bins"] = bins.mean()
            weights = (*weights[:4], weights[1])
    elif map_loss in ("full", "nearest"):
        terms = {name: fn(p, t) for name, p, t in zip(LOSS_TERMS, pred, target)}
    else:
        region = target[0] > 0
        n = region.sum().clamp_min(1)
        terms = {"pos": fn(pred[0], target[0])}
        for name, p, t in zip(LOSS_TERMS[1:], pred[1:], target[1:]):
            terms[name] = (fn(p, t, reduction="none") * region).sum() / n
    return sum(w * t for w, t in zip(weights, terms.values())), terms


def receptive_field_px(net: "GraspNet", size: int | None = None) -> int:
    """Side in px of the input square that the centre output pixel of a grasp-map network's four
    maps depends on: the extent of the nonzero gradient of their sum there with respect to two
    random inputs of side ``size`` (default the design size), in eval mode (the network's mode
    is restored). A property of the architecture (trained weights change it only where they
    are exactly zero); an input side larger than the result shows it exactly."""
    s = int(size or net.spec.size)
    was_training = net.training
    net.eval()
    try:
        x = torch.randn(2, net.spec.in_channels, s, s, generator=torch.Generator().manual_seed(0), requires_grad=True)
        with torch.enable_grad():
            sum(m[:, 0, s // 2, s // 2].sum() for m in net(x)).backward()
    finally:
        net.train(was_training)
    rows, cols = torch.nonzero(x.grad.abs().sum(dim=(0, 1)), as_tuple=True)
    return int(max(rows.max() - rows.min(), cols.max() - cols.min()) + 1)


def vector_batch_norm(bn: nn.BatchNorm1d, h: torch.Tensor) -> torch.Tensor:
    """``bn(h)`` of a B x C batch of vectors; a training batch of one vector, which has no batch
    statistics (PyTorch raises), is normalised with the running ones and leaves them unchanged."""
    if bn.training and h.shape[0] == 1:
        return F.batch_norm(h, bn.running_mean, bn.running_var, bn.weight, bn.bias, False, 0.0, bn.eps)
    return bn(h)


def xavier_init(module: nn.Module) -> None:
    """Xavier-uniform weights (gain 1) for every Conv2d and ConvTranspose2d; biases as PyTorch's default."""
    for m in module.modules():
        if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
            nn.init.xavier_uniform_(m.weight, gain=1.0)


@torch.no_grad()
def fold_batchnorm(conv: nn.Conv2d | nn.ConvTranspose2d, bn: nn.BatchNorm2d) -> nn.Conv2d | nn.ConvTranspose2d:
    """A copy of ``conv`` (groups 1; any groups for a Conv2d, depthwise included) with the
    eval-mode ``bn`` after it folded into its weight and bias."""
    if conv.groups != 1 and isinstance(conv, nn.ConvTranspose2d):
        raise ValueError("only groups=1 transposed convolutions are folded")
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    fused = type(conv)(conv.in_channels, conv.out_channels, conv.kernel_size, stride=conv.stride,
                       padding=conv.padding, dilation=conv.dilation, groups=conv.groups, bias=True,
                       **({"output_padding": conv.output_padding} if isinstance(conv, nn.ConvTranspose2d) else {}))
    shape = (1, -1, 1, 1) if isinstance(conv, nn.ConvTranspose2d) else (-1, 1, 1, 1)
    fused.weight.copy_(conv.weight * scale.reshape(shape))
    bias = conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean)
    fused.bias.copy_((bias - bn.running_mean) * scale + bn.bias)
    return fused


class SubPixelConvTranspose2d(nn.Module):
    """A stride-s ConvTranspose2d computed as one ordinary convolution with s^2 x the output
    channels, a pixel shuffle and a crop (the same result to float rounding, and faster on CPU).

    With K = ceil(k / s) and the kernel zero-padded to K s taps, output pixel o of phase
    r = (o + p) mod s is sum_m x[(o + p) // s - (K - 1) + m] w[r + s (K - 1 - m)], m = 0..K-1:
    a K x K correlation of the input padded by K - 1, one output channel per (channel, phase).
    """

    def __init__(self, ct: nn.ConvTranspose2d):
        super().__init__()
        if ct.groups != 1 or ct.dilation != (1, 1) or ct.stride[0] != ct.stride[1] or ct.padding_mode != "zeros":
            raise ValueError("only square-stride, undilated, ungrouped transposed convolutions are converted")
        s, (kh, kw), (ph, pw), (oh, ow) = ct.stride[0], ct.kernel_size, ct.padding, ct.output_padding
        kk = -(-max(kh, kw) // s)
        if max(kh + oh - ph, kw + ow - pw) > s * kk:
            raise ValueError("the output reaches past the shuffled convolution")
        with torch.no_grad():
            w = F.pad(ct.weight, (0, s * kk - kw, 0, s * kk - kh))  # in, out, s K, s K
            cin, cout = w.shape[:2]
            w = w.reshape(cin, cout, kk, s, kk, s).flip(2, 4)  # tap m s + r -> m reversed
            w = w.permute(1, 3, 5, 0, 2, 4).reshape(cout * s * s, cin, kk, kk)
            self.conv = nn.Conv2d(cin, cout * s * s, kk, padding=kk - 1, bias=True)
            self.conv.weight.copy_(w)
            bias = ct.bias if ct.bias is not None else torch.zeros(cout)
            self.conv.bias.copy_(bias.repeat_interleave(s * s))
        self.s, self.k, self.p, self.op = s, (kh, kw), (ph, pw), (oh, ow)

    def forward(self, x):
        h, w = x.shape[-2:]
        ho = (h - 1) * self.s - 2 * self.p[0] + self.k[0] + self.op[0]
        wo = (w - 1) * self.s - 2 * self.p[1] + self.k[1] + self.op[1]
        y = F.pixel_shuffle(self.conv(x), self.s)
        return y[..., self.p[0]:self.p[0] + ho, self.p[1]:self.p[1] + wo]


class ConvBNAct(nn.Module):
    """conv (no bias) + batch norm + activation (``act`` a module, or None for none)."""

    def __init__(self, cin: int, cout: int, k: int = 3, stride: int = 1, groups: int = 1,
                 act: nn.Module | None = None):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, k, stride=stride, padding=k // 2, groups=groups, bias=False)
        self.bn = nn.BatchNorm2d(cout)
        self.act = act if act is not None else nn.Identity()

    def forward(self, x):
        return self.act(self.bn(self.conv(x)))


def cbr(cin: int, cout: int, k: int = 1, stride: int = 1) -> ConvBNAct:
    """conv + batch norm + ReLU."""
    return ConvBNAct(cin, cout, k, stride, act=nn.ReLU())


class GraspNet(nn.Module):
    """Base of the grasp-map networks. Subclasses set ``name``, ``loss_kind`` (and, if not all 1,
    ``loss_weights``) and ``self.spec``, and implement ``_forward``."""

    name: str = "graspnet"
    family: str = "maps"  # trained on grasp-map targets (graspbench.learning.training.make_sample)
    loss_kind: str = "mse"
    loss_weights: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)  # pos, cos, sin, width
    object_targets: bool = False  # True: trained with the object-box targets too (make_sample's objects)

    def __init__(self, spec: InputSpec):
        super().__init__()
        self.spec = spec
        # the reference's input size (px), in which the post-processing's peak spacing and border are
        # stated (graspbench.learning.grasp_maps.post_scale); the registry sets it, whatever size the net is built
        # for; a net built directly, not through the registry, takes the size it is built for
        self.design_size = spec.size

    def check_input(self, x: torch.Tensor) -> None:
        if x.dim() != 4:
            raise NetInputError(f"{self.name}: expected a B x C x H x W batch, got shape {tuple(x.shape)}")
        b, c, h, w = x.shape
        if c != self.spec.in_channels:
            raise NetInputError(f"{self.name}: expected {self.spec.in_channels} input channel(s) "
                                f"({self.spec.channels}), got {c}")
        m = self.spec.multiple
        if h < m or w < m or h % m or w % m:
            raise NetInputError(f"{self.name}: input {h} x {w} px; height and width must be positive multiples of {m}")

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        self.check_input(x)
        return self._forward(x)

    def _forward(self, x: torch.Tensor):  # pragma: no cover - abstract
        raise NotImplementedError

    def compute_loss(self, x: torch.Tensor, target, map_loss: str = "full") -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """(total loss, per-map terms) of the batch ``x`` against ``target`` (see :func:`grasp_loss`)."""
        return grasp_loss(self(x), target, self.loss_kind, self.loss_weights, map_loss)

    def parameter_count(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def example_input(self, batch: int = 1, size: int | None = None, generator=None) -> torch.Tensor:
        """A random B x C x size x size input (``size`` defaults to the size the net is built for)."""
        s = size or self.spec.size
        return torch.randn(batch, self.spec.in_channels, s, s, generator=generator)

    def fuse_batchnorm(self) -> "GraspNet":
        """Fold every (conv, batch norm) pair into the conv, in place, for inference (eval mode);
        networks without batch norm are unchanged. Returns self."""
        for conv_name, bn_name in self._bn_pairs():
            conv, bn = self.get_submodule(conv_name), self.get_submodule(bn_name)
            if isinstance(bn, nn.BatchNorm2d):
                parent, _, leaf = conv_name.rpartition(".")
                setattr(self.get_submodule(parent) if parent else self, leaf, fold_batchnorm(conv, bn))
                parent, _, leaf = bn_name.rpartition(".")
                setattr(self.get_submodule(parent) if parent else self, leaf, nn.Identity())
        return self

    def _bn_pairs(self) -> list[tuple[str, str]]:
        return []

    def subpixel_transposed(self) -> "GraspNet":
        """Replace every transposed convolution of stride > 1 by :class:`SubPixelConvTranspose2d`,
        in place (inference only: the parameters are copied, not shared). Returns self."""
        for name, m in list(self.named_modules()):
            if isinstance(m, nn.ConvTranspose2d) and m.stride[0] > 1:
                parent, _, leaf = name.rpartition(".")
                setattr(self.get_submodule(parent) if parent else self, leaf, SubPixelConvTranspose2d(m))
        return self

    def optimise_for_inference(self, fuse_bn: bool = True, subpixel: bool = True,
                               channels_last: bool = True) -> "GraspNet":
        """Eval mode, batch norms folded, sub-pixel transposed convolutions, channels-last weights
        (feed it channels-last inputs: ``x.contiguous(memory_format=torch.channels_last)``).
        Outputs equal the plain network's to float rounding. In place; returns self."""
        self.eval()
        if fuse_bn:
            self.fuse_batchnorm()
        if subpixel:
            self.subpixel_transposed()
        if channels_last:
            self.to(memory_format=torch.channels_last)
        return self

    def _heads(self, x: torch.Tensor, dropout: float = 0.0):
        """The four linear heads (pos, cos, sin, width; convolutions of one kernel size and padding,
        all with or all without bias); without dropout they run as one convolution of the
        stacked head weights (the same result, one pass over x)."""
        heads = (self.pos_output, self.cos_output, self.sin_output, self.width_output)
        if self.training and dropout > 0:  # a dropout mask of its own for each head
            return tuple(h(F.dropout(x, dropout, True)) for h in heads)
        w = torch.cat([h.weight for h in heads])
        b = None if heads[0].bias is None else torch.cat([h.bias for h in heads])
        return tuple(F.conv2d(x, w, b, padding=heads[0].padding).split(1, dim=1))

    @torch.inference_mode()
    def predict_maps(self, x: np.ndarray | torch.Tensor) -> np.ndarray:
        """B x 4 x H x W numpy maps of a C x H x W or B x C x H x W input (eval mode expected)."""
        t = torch.as_tensor(np.asarray(x, dtype=np.float32) if not isinstance(x, torch.Tensor) else x)
        if t.dim() == 3:
            t = t[None]
        p = next(self.parameters())
        out = self(t.to(device=p.device, dtype=p.dtype))
        return torch.cat(out, dim=1).float().cpu().numpy()

    def post_scale(self, size: int) -> float:
        """The post-processing's length scale for a square input of side ``size`` px
        (:func:`graspbench.learning.grasp_maps.post_scale` against ``design_size``)."""
        return post_scale(size, self.design_size)

    def grasps_from_maps(self, pos, cos, sin, width, num_grasps: int = 1, **kw) -> list[ImageGrasp]:
        """Ranked ImageGrasps of one image's four H x W output maps
        (:func:`graspbench.learning.grasp_maps.maps_to_grasps`, its peak spacing and border scaled to the
        maps' side: :meth:`post_scale`). The input is taken to be a square resize of the design
        frame (as :mod:`graspbench.learning.net_frame` makes it), not a crop of it."""
        kw.setdefault("scale", self.post_scale(np.shape(pos)[-1]))
        return maps_to_grasps(pos, cos, sin, width, num_grasps=num_grasps, **kw)

    def predict_grasps(self, x: np.ndarray | torch.Tensor, num_grasps: int = 1, **kw) -> list[list[ImageGrasp]]:
        """Ranked ImageGrasps per image of the batch (:meth:`grasps_from_maps`)."""
        return [self.grasps_from_maps(*m, num_grasps=num_grasps, **kw) for m in self.predict_maps(x)]
