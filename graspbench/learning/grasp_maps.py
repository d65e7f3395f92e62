"""Grasp maps (GG-CNN / GR-ConvNet style): network inputs, training targets and post-processing; no torch.

A grasp-map network predicts, per pixel, four maps of the input's size: quality ``pos`` in
[0, 1], ``cos`` = cos(2 theta), ``sin`` = sin(2 theta) and ``width`` = opening / 150 px. theta is
the closing-axis angle of :class:`~graspbench.policies.api.ImageGrasp` (radians from +u towards
+v); doubling it makes theta and theta + pi one value.

Width: one convention end to end, ``WIDTH_SCALE_PX`` = 150 px for every network and input size:
target = clip(w, 0, 150) / 150 (:func:`encode_width`), prediction = 150 x output
(:func:`decode_width`). (GR-ConvNet's original code encodes with size/2 = 112 px at 224 px and
decodes with 150 px, so its widths come out 150/112 too wide; that is not reproduced here.)

Targets (:func:`grasp_targets`, positive rectangles only): every rectangle is rasterised
"compact" (same centre, angle and jaw, length / 3, see :mod:`graspbench.learning.rectangles` for the
pixel rule), in order, a later rectangle overwriting an earlier one where they overlap; inside
it quality = 1, angle = its angle, width = its opening in px; outside quality 0, angle 0,
width 0. The network targets are (pos, cos 2 theta, sin 2 theta, encode_width(width)).

Label slots (:func:`label_slots`, for the "nearest" map loss of
:func:`graspbench.learning.nets.base.grasp_loss`): where several positive rectangles cover a pixel, the
targets above keep the last one drawn; the slots keep the first ``K`` of them (in order): K maps
of cos 2 theta, then K of sin 2 theta, K of the encoded width and K of validity (1 where the
slot holds a label), so that a loss can fit the angle of whichever label is nearest the
prediction instead of one picked by drawing order. A pixel under more than K labels keeps the
first K only, which need not include the one drawn last.

Inputs (:func:`network_input`), channels first, float32:
  depth: holes (0, NaN, inf) are filled by OpenCV's Navier-Stokes inpainting (radius 1 px, on a
  1 px replicated border, as GG-CNN's own camera code does); an image with no valid pixel gives
  zeros. Then clip(depth - mean(depth), -1, 1), depth in metres, the mean over the filled image.
  rgb: uint8 H x W x 3 -> float in [0, 1], minus its mean over all pixels and channels (the
  GG-CNN / GR-ConvNet image normalisation).
  "rgbd" stacks depth first, then R, G, B (GR-ConvNet's channel order).

Post-processing (:func:`maps_to_grasps`): quality = Gaussian(pos, sigma 2); angle = atan2(sin, cos)/2
after a Gaussian (sigma 2) of the cos and sin maps; width = Gaussian(150 x width, sigma 1)
(Gaussians truncated at 4 sigma, borders extended with the nearest pixel, as scikit-image's). The
reference filters the angle map itself; on the wrap at +-pi/2 (a closing axis along v) that
averages +pi/2 and -pi/2 into 0, the perpendicular grasp, so the smoothing here is done in the
doubled-angle space (``angle_smoothing="circular"``; ``"raw"`` is the reference's). Peaks of the
quality map as scikit-image's ``peak_local_max(q, min_distance=20, threshold_abs=0.2,
num_peaks=n)``: pixels equal to the maximum of their (2 md + 1)^2 window and > threshold_abs, not
within md px of the border, taken highest first (ties in row-major order) and kept only when
more than md px (Chebyshev) from every peak already kept. Peaks are found on the filtered
quality before clipping (so outputs above 1 make no artificial plateau); the returned quality is
clipped to [0, 1] and the width to [``min_width_px``, 150].

Input size: ``min_distance`` and the border it excludes (20 px) are lengths in the scene, the
reference's at the network's design input size (GG-CNN's 300 px, GR-ConvNet's 224 px). A network
run on a resized input of side S (the same square crop, fewer pixels) finds its peaks with both
scaled by ``scale`` = S / design size (:func:`post_scale`), rounded to whole pixels (at least
1), so that peaks are as far apart in the scene, and as far from the crop's edge, at any input
size: 10 px at 112 px (unscaled, a 20 px border would leave only the input's central 72 px for
peaks). The Gaussians' sigmas are not scaled: they smooth the network's output pixel by pixel
(outliers of one output pixel), whatever part of the scene a pixel spans. At the design size
scale is 1 and the post-processing is the reference's exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import cv2
import numpy as np
from scipy import ndimage

from graspbench.learning.rectangles import GraspRectangle
from graspbench.policies.api import ImageGrasp

WIDTH_SCALE_PX = 150.0  # width target = clip(w, 0, WIDTH_SCALE_PX) / WIDTH_SCALE_PX
COMPACT_LENGTH_FACTOR = 1.0 / 3.0  # targets rasterise length / 3 ("compact" rectangles)
QUALITY_SIGMA = 2.0
ANGLE_SIGMA = 2.0
WIDTH_SIGMA = 1.0
PEAK_MIN_DISTANCE = 20
PEAK_THRESHOLD = 0.2
MIN_WIDTH_PX = 1.0  # a predicted opening is never below this (ImageGrasp needs width_px > 0)


ANGLE_DIRECTIONS = ("cw", "ccw")


@dataclass(frozen=True)
class MapConvention:
    """What a network's output maps mean, where weights were trained otherwise than graspbench's:
    ``angle`` "cw" (graspbench's: theta turns from +u towards +v, clockwise on screen) or "ccw"
    (counter-clockwise on screen: the sin map has the opposite sign); ``width_scale_px``: the
    opening (px) that a width output of 1 means (graspbench's: 150)."""

    angle: str = "cw"
    width_scale_px: float = WIDTH_SCALE_PX

    def __post_init__(self):
        if self.angle not in ANGLE_DIRECTIONS:
            raise ValueError(f"angle must be one of {', '.join(ANGLE_DIRECTIONS)}, got {self.angle!r}")
        if not (isinstance(self.width_scale_px, (int, float)) and not isinstance(self.width_scale_px, bool)
                and math.isfinite(self.width_scale_px) and self.width_scale_px > 0):
            raise ValueError(f"width_scale_px must be a positive number, got {self.width_scale_px!r}")

    @classmethod
    def of(cls, meta: dict) -> "MapConvention":
        """The convention a weights file records (``maps``; graspbench's where it records none)."""
        m = meta.get("maps") or {}
        if not isinstance(m, dict):
            raise ValueError(f"a weights file's maps must be a table, got {type(m).__name__}")
        return cls(str(m.get("angle", "cw")), m.get("width_scale_px", WIDTH_SCALE_PX))

    def to_graspbench(self, maps: np.ndarray) -> np.ndarray:
        """4 x H x W (pos, cos, sin, width) maps of this convention in graspbench's (a copy where
        they differ, else the same array)."""
        if self.angle == "cw" and self.width_scale_px == WIDTH_SCALE_PX:
            return maps
        out = np.array(maps, dtype=np.float32, copy=True)
        if self.angle == "ccw":
            out[2] = -out[2]
        out[3] *= self.width_scale_px / WIDTH_SCALE_PX
        return out


GRASPBENCH_MAPS = MapConvention()


@dataclass(frozen=True)
class GraspMaps:
    """Four H x W float32 maps: quality, cos 2 theta, sin 2 theta, width (encoded, in [0, 1])."""

    pos: np.ndarray
    cos: np.ndarray
    sin: np.ndarray
    width: np.ndarray

    def stack(self) -> np.ndarray:
        """4 x H x W float32 array, in the order (pos, cos, sin, width)."""
        return np.stack([self.pos, self.cos, self.sin, self.width]).astype(np.float32)


def encode_width(width_px):
    """Opening in px -> width target clip(w, 0, 150) / 150."""
    return np.clip(np.asarray(width_px, dtype=np.float64), 0.0, WIDTH_SCALE_PX) / WIDTH_SCALE_PX


def decode_width(output):
    """Width output -> opening in px (150 x output); the inverse of :func:`encode_width` on [0, 150]."""
    return np.asarray(output, dtype=np.float64) * WIDTH_SCALE_PX


def rasterise(rects: Iterable[GraspRectangle], shape: tuple[int, int],
              length_factor: float = COMPACT_LENGTH_FACTOR) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(quality, angle rad, opening px) H x W float32 maps of the rectangles drawn with their
    length multiplied by ``length_factor``; a later rectangle overwrites an earlier one."""
    pos = np.zeros(shape, np.float32)
    ang = np.zeros(shape, np.float32)
    width = np.zeros(shape, np.float32)
    for r in rects:
        m = r.scaled(length_factor=length_factor).mask(shape)
        pos[m] = 1.0
        ang[m] = r.angle
        width[m] = r.length
    return pos, ang, width


def grasp_targets(rects: Iterable[GraspRectangle], shape: tuple[int, int],
                  length_factor: float = COMPACT_LENGTH_FACTOR) -> GraspMaps:
    """The training targets of positive rectangles on an image of ``shape`` (rows, columns)."""
    pos, ang, width = rasterise(rects, shape, length_factor)
    inside = pos > 0
    cos = np.where(inside, np.cos(2 * ang), 0.0).astype(np.float32)
    sin = np.where(inside, np.sin(2 * ang), 0.0).astype(np.float32)
    return GraspMaps(pos, cos, sin, encode_width(width).astype(np.float32))


def label_slots(rects: Iterable[GraspRectangle], shape: tuple[int, int], slots: int,
                length_factor: float = COMPACT_LENGTH_FACTOR) -> np.ndarray:
    """4 K x H x W float32 (K = ``slots`` >= 1): K maps each of cos 2 theta, sin 2 theta, encoded
    width and validity (1 where slot k holds a label, else 0, and 0 in the other three), slot k of
    a pixel holding the (k+1)-th of the rectangles covering it (compact, as :func:`rasterise`
    draws them, in order); rectangles past the K-th at a pixel are not kept there."""
    if slots < 1:
        raise ValueError(f"slots must be >= 1, got {slots}")
    out = np.zeros((4, slots) + tuple(shape), np.float32)
    count = np.zeros(shape, np.int64)
    for r in rects:
        rows, cols = np.nonzero(r.scaled(length_factor=length_factor).mask(shape))
        k = count[rows, cols]
        count[rows, cols] += 1
        keep = k < slots
        rows, cols, k = rows[keep], cols[keep], k[keep]
        out[0, k, rows, cols] = math.cos(2 * r.angle)
        out[1, k, rows, cols] = math.sin(2 * r.angle)
        out[2, k, rows, cols] = float(encode_width(r.length))
        out[3, k, rows, cols] = 1.0
    return out.reshape((4 * slots,) + tuple(shape))


def fill_depth_holes(depth: np.ndarray) -> np.ndarray:
    """Depth (m) with holes (<= 0 or not finite) inpainted (OpenCV Navier-Stokes, radius 1);
    all-hole images come back as zeros."""
    d = np.asarray(depth, dtype=np.float32)
    holes = ~np.isfinite(d) | (d <= 0)
    if not holes.any():
        return d.copy()
    if holes.all():
        return np.zeros_like(d)
    d = np.where(holes, 0.0, d).astype(np.float32)
    scale = float(np.abs(d).max())
    pad = cv2.copyMakeBorder(d / scale, 1, 1, 1, 1, cv2.BORDER_REPLICATE)
    mask = cv2.copyMakeBorder(holes.astype(np.uint8), 1, 1, 1, 1, cv2.BORDER_REPLICATE)
    out = cv2.inpaint(pad, mask, 1, cv2.INPAINT_NS)[1:-1, 1:-1] * scale
    out = np.where(holes, out, d)  # valid pixels stay exactly as measured
    return out.astype(np.float32)


def normalise_depth(depth: np.ndarray) -> np.ndarray:
    """clip(depth - mean, -1, 1) of the hole-filled depth (m), float32 H x W."""
    d = fill_depth_holes(depth)
    return np.clip(d - d.mean(), -1.0, 1.0).astype(np.float32)


def normalise_rgb(rgb: np.ndarray) -> np.ndarray:
    """uint8 H x W x 3 -> float32 3 x H x W in [0, 1] minus the image's mean."""
    x = np.asarray(rgb, dtype=np.float32) / 255.0
    x = x - x.mean()
    return np.ascontiguousarray(x.transpose(2, 0, 1))


def network_input(depth: np.ndarray, rgb: np.ndarray | None = None, channels: str = "depth") -> np.ndarray:
    """C x H x W float32 network input: "depth" (1 channel) or "rgbd" (depth, R, G, B)."""
    d = normalise_depth(depth)[None]
    if channels == "depth":
        return d
    if channels != "rgbd":
        raise ValueError(f"channels must be 'depth' or 'rgbd', got {channels!r}")
    if rgb is None:
        raise ValueError("an rgbd network needs the RGB image")
    if np.asarray(rgb).shape[:2] != d.shape[1:]:
        raise ValueError(f"RGB {np.asarray(rgb).shape[:2]} and depth {d.shape[1:]} differ in size")
    return np.concatenate([d, normalise_rgb(rgb)]).astype(np.float32)


def find_peaks(image: np.ndarray, min_distance: int = PEAK_MIN_DISTANCE, threshold_abs: float = PEAK_THRESHOLD,
               num_peaks: int | None = None, exclude_border: int | bool = True) -> np.ndarray:
    """K x 2 array of (row, column) local maxima, highest first (see the module docstring);
    ``exclude_border`` True means ``min_distance``, False or 0 none."""
    img = np.asarray(image, dtype=np.float64)
    md = max(int(min_distance), 0)
    size = 2 * md + 1
    peak = (img == ndimage.maximum_filter(img, size=size, mode="nearest")) & (img > threshold_abs)
    border = md if exclude_border is True else int(exclude_border)
    if border:
        peak[:border] = False
        peak[-border:] = False
        peak[:, :border] = False
        peak[:, -border:] = False
    rc = np.argwhere(peak)  # row-major
    if len(rc) == 0:
        return rc.reshape(0, 2)
    order = np.argsort(-img[rc[:, 0], rc[:, 1]], kind="stable")
    rc = rc[order]
    alive = np.ones(len(rc), bool)
    kept = []
    limit = len(rc) if num_peaks is None else int(num_peaks)
    for i in range(len(rc)):
        if len(kept) >= limit:
            break
        if not alive[i]:
            continue
        kept.append(i)
        near = np.abs(rc - rc[i]).max(axis=1) <= md
        alive &= ~near
    return rc[kept]


def post_scale(size: int | float, design_size: int | float) -> float:
    """The post-processing's length scale for an input of side ``size`` px of a network designed
    for ``design_size`` px (see the module docstring)."""
    if not size > 0 or not design_size > 0:
        raise ValueError(f"sizes must be positive, got {size!r} and {design_size!r}")
    return float(size) / float(design_size)


def scaled_px(length: int, scale: float) -> int:
    """A whole-pixel length (``min_distance``, border) scaled by ``scale``: 0 stays 0, else at least 1."""
    return max(int(round(length * scale)), 1) if length > 0 else 0


@dataclass(frozen=True)
class PostProcessed:
    """Filtered maps: quality (unclipped), angle (rad, ImageGrasp convention), opening (px)."""

    quality: np.ndarray
    angle: np.ndarray
    width_px: np.ndarray


def post_process(pos: np.ndarray, cos: np.ndarray, sin: np.ndarray, width: np.ndarray,
                 angle_smoothing: str = "circular") -> PostProcessed:
    """The network's four maps (H x W each) -> filtered quality, angle and width maps."""
    pos, cos, sin, width = (np.asarray(m, dtype=np.float64).squeeze() for m in (pos, cos, sin, width))
    q = ndimage.gaussian_filter(pos, QUALITY_SIGMA, mode="nearest")
    if angle_smoothing == "circular":
        ang = np.arctan2(ndimage.gaussian_filter(sin, ANGLE_SIGMA, mode="nearest"),
                         ndimage.gaussian_filter(cos, ANGLE_SIGMA, mode="nearest")) / 2
    elif angle_smoothing == "raw":
        ang = ndimage.gaussian_filter(np.arctan2(sin, cos) / 2, ANGLE_SIGMA, mode="nearest")
    else:
        raise ValueError(f"angle_smoothing must be 'circular' or 'raw', got {angle_smoothing!r}")
    w = ndimage.gaussian_filter(decode_width(width), WIDTH_SIGMA, mode="nearest")
    return PostProcessed(q, ang, w)


def maps_to_grasps(pos: np.ndarray, cos: np.ndarray, sin: np.ndarray, width: np.ndarray, num_grasps: int = 1,
                   min_distance: int = PEAK_MIN_DISTANCE, threshold_abs: float = PEAK_THRESHOLD,
                   angle_smoothing: str = "circular", min_width_px: float = MIN_WIDTH_PX,
                   scale: float = 1.0) -> list[ImageGrasp]:
    """Ranked ImageGrasps (best first, at most ``num_grasps``) from one image's four maps;
    ``scale`` (:func:`post_scale`) scales ``min_distance`` and the border it excludes."""
    if not scale > 0:
        raise ValueError(f"scale must be positive, got {scale!r}")
    pp = post_process(pos, cos, sin, width, angle_smoothing)
    peaks = find_peaks(pp.quality, scaled_px(min_distance, scale), threshold_abs, num_grasps)
    out = []
    for r, c in peaks:
        out.append(ImageGrasp(
            u=float(c), v=float(r), angle=float(pp.angle[r, c]),
            width_px=float(np.clip(pp.width_px[r, c], min_width_px, WIDTH_SCALE_PX)),
            quality=float(np.clip(pp.quality[r, c], 0.0, 1.0))))
    return out


def targets_to_grasps(maps: GraspMaps, num_grasps: int = 1, **kw) -> list[ImageGrasp]:
    """:func:`maps_to_grasps` of target maps (as if a network had output them exactly)."""
    return maps_to_grasps(maps.pos, maps.cos, maps.sin, maps.width, num_grasps, **kw)


def angle_mod_pi(a: float) -> float:
    """An angle wrapped to [-pi/2, pi/2)."""
    return (a + math.pi / 2) % math.pi - math.pi / 2


__all__: Sequence[str] = (
    "WIDTH_SCALE_PX", "MapConvention", "GRASPBENCH_MAPS", "GraspMaps", "encode_width", "decode_width", "rasterise", "grasp_targets", "fill_depth_holes",
    "normalise_depth", "normalise_rgb", "network_input", "find_peaks", "post_scale", "scaled_px", "PostProcessed",
    "post_process", "maps_to_grasps", "targets_to_grasps", "angle_mod_pi")
