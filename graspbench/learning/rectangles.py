"""Image-plane grasp rectangles and the rectangle metric ("Cornell/Jacquard accuracy"); no torch.

Rectangle convention (the same as :class:`~graspbench.policies.api.ImageGrasp`)
  ``u, v``    centre in pixels (column, row), pixel centres at integers;
  ``angle``   direction of the jaw closing axis in the image, radians from +u towards +v
              (clockwise on screen, image rows point down); angle and angle + pi are the same
              rectangle. Cornell's and Jacquard's own angles are measured with the image y axis
              up (Cornell: atan2(-dy, dx) of the edge p0 -> p1; GG-CNN's Jacquard reader:
              -theta): in this convention they change sign;
  ``length``  the gripper opening in pixels, along the closing axis;
  ``jaw``     the jaw (finger) size in pixels, across the closing axis.
A predicted :class:`ImageGrasp` becomes a rectangle of length ``width_px`` and jaw
``width_px / 2`` (GG-CNN's post-processing convention), see :func:`from_image_grasp`.

Rasterisation: a pixel belongs to a rectangle when its centre (x, y) has rectangle-frame
coordinates s = (x - u) cos a + (y - v) sin a and t = -(x - u) sin a + (y - v) cos a with
-length/2 <= s < length/2 and -jaw/2 <= t < jaw/2 (half-open, so an axis-aligned L x J
rectangle covers exactly L * J pixels whatever the centre and two rectangles that share an
edge share no pixel).

The rectangle metric
  angle gate: if |((t1 - t2 + pi/2) mod pi) - pi/2| > the angle threshold (pi/6 = 30 deg) the
  match is 0; otherwise the match is the IoU of the two rectangles rasterised on one canvas
  (pixels covered by both / pixels covered by either). A prediction succeeds if its best match
  over all ground-truth rectangles is > the IoU threshold (0.25, strict); by default only the
  top-1 prediction of an image is judged. :func:`sweep` gives the accuracy over a grid of IoU
  thresholds (0.20-0.40) and angle thresholds (10-30 deg), the DCSFC-Grasp paper's Table 2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from graspbench.policies.api import ImageGrasp

IOU_THRESHOLD = 0.25  # a match must exceed this IoU (strict)
ANGLE_THRESHOLD = math.pi / 6  # 30 deg: a larger angle difference is no match
_ANGLE_EPS = 1e-9  # rad: an angle difference at the threshold up to rounding passes the gate
SWEEP_IOU_THRESHOLDS = (0.20, 0.25, 0.30, 0.35, 0.40)
SWEEP_ANGLE_THRESHOLDS_DEG = (10.0, 15.0, 20.0, 25.0, 30.0)


@dataclass(frozen=True)
class GraspRectangle:
    """An image-plane grasp rectangle (pixels, radians; see the module docstring)."""

    u: float
    v: float
    angle: float
    length: float
    jaw: float

    def corners(self) -> np.ndarray:
        """4 x 2 array of (u, v) corners, in order around the rectangle."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        ax = np.array([c, s]) * self.length / 2  # along the closing axis
        ac = np.array([-s, c]) * self.jaw / 2  # across it
        ctr = np.array([self.u, self.v])
        return np.array([ctr - ax - ac, ctr + ax - ac, ctr + ax + ac, ctr - ax + ac])

    def scaled(self, length_factor: float = 1.0, jaw_factor: float = 1.0) -> "GraspRectangle":
        """The same centre and angle with the length and jaw multiplied by the factors."""
        return GraspRectangle(self.u, self.v, self.angle, self.length * length_factor, self.jaw * jaw_factor)

    def mask(self, shape: tuple[int, int], origin: tuple[int, int] = (0, 0)) -> np.ndarray:
        """Boolean H x W mask of the pixels the rectangle covers on a canvas of ``shape``
        (rows, columns) whose top-left pixel is (u, v) = ``origin``."""
        h, w = shape
        ys = np.arange(h, dtype=np.float64)[:, None] + origin[1] - self.v
        xs = np.arange(w, dtype=np.float64)[None, :] + origin[0] - self.u
        c, s = math.cos(self.angle), math.sin(self.angle)
        along = xs * c + ys * s
        across = -xs * s + ys * c
        hl, hj = self.length / 2, self.jaw / 2
        return (along >= -hl) & (along < hl) & (across >= -hj) & (across < hj)


def from_image_grasp(grasp: ImageGrasp, jaw: float | None = None) -> GraspRectangle:
    """The rectangle of a predicted grasp: length = width_px, jaw = ``jaw`` or width_px / 2."""
    width = float(grasp.width_px)
    return GraspRectangle(float(grasp.u), float(grasp.v), float(grasp.angle), width,
                          width / 2 if jaw is None else float(jaw))


def to_image_grasp(rect: GraspRectangle, quality: float = 1.0) -> ImageGrasp:
    """The ImageGrasp at a rectangle's centre, angle and opening (its jaw size is dropped)."""
    return ImageGrasp(u=rect.u, v=rect.v, angle=rect.angle, width_px=rect.length, quality=quality)


def _as_rect(r: GraspRectangle | ImageGrasp) -> GraspRectangle:
    return from_image_grasp(r) if isinstance(r, ImageGrasp) else r


def angle_difference(t1, t2):
    """|((t1 - t2 + pi/2) mod pi) - pi/2|: the angle between two closing axes, in [0, pi/2]
    (radians; floats, or numpy arrays element-wise)."""
    return abs(((t1 - t2 + math.pi / 2) % math.pi) - math.pi / 2)


def rectangle_iou(a: GraspRectangle | ImageGrasp, b: GraspRectangle | ImageGrasp) -> float:
    """IoU of two rectangles rasterised on one canvas that holds both (no angle gate)."""
    a, b = _as_rect(a), _as_rect(b)
    ca, cb = a.corners(), b.corners()
    if (ca.max(axis=0) < cb.min(axis=0)).any() or (cb.max(axis=0) < ca.min(axis=0)).any():
        return 0.0  # bounding boxes apart: no common pixel (and no canvas the size of the gap)
    pts = np.vstack([ca, cb])
    lo = np.floor(pts.min(axis=0)).astype(int) - 1
    hi = np.ceil(pts.max(axis=0)).astype(int) + 1
    shape = (int(hi[1] - lo[1] + 1), int(hi[0] - lo[0] + 1))
    origin = (int(lo[0]), int(lo[1]))
    ma, mb = a.mask(shape, origin), b.mask(shape, origin)
    union = int(np.count_nonzero(ma | mb))
    return 0.0 if union == 0 else int(np.count_nonzero(ma & mb)) / union


def match(pred: GraspRectangle | ImageGrasp, truth: GraspRectangle | ImageGrasp,
          angle_threshold: float = ANGLE_THRESHOLD) -> float:
    """The rectangle metric's match of one prediction and one ground truth: 0 when their angles
    differ by more than ``angle_threshold`` (rad), else their IoU."""
    pred, truth = _as_rect(pred), _as_rect(truth)
    if angle_difference(pred.angle, truth.angle) > angle_threshold + _ANGLE_EPS:
        return 0.0
    return rectangle_iou(pred, truth)


def max_match(pred: GraspRectangle | ImageGrasp, truths: Iterable[GraspRectangle | ImageGrasp],
              angle_threshold: float = ANGLE_THRESHOLD) -> float:
    """The best match of ``pred`` over the ground-truth rectangles (0 when there are none)."""
    return max((match(pred, t, angle_threshold) for t in truths), default=0.0)


def is_success(preds: Sequence[GraspRectangle | ImageGrasp], truths: Sequence[GraspRectangle | ImageGrasp],
               iou_threshold: float = IOU_THRESHOLD, angle_threshold: float = ANGLE_THRESHOLD,
               top_k: int = 1) -> bool:
    """Whether any of the ``top_k`` first (best) predictions has a max match > ``iou_threshold``.
    An image with no prediction is a failure."""
    return any(max_match(p, truths, angle_threshold) > iou_threshold for p in list(preds)[:top_k])


def accuracy(predictions: Sequence[Sequence[GraspRectangle | ImageGrasp]],
             truths: Sequence[Sequence[GraspRectangle | ImageGrasp]], iou_threshold: float = IOU_THRESHOLD,
             angle_threshold: float = ANGLE_THRESHOLD, top_k: int = 1) -> float:
    """Fraction of images (one ranked prediction list and one ground-truth list each) that succeed."""
    if len(predictions) != len(truths):
        raise ValueError(f"{len(predictions)} prediction lists for {len(truths)} ground-truth lists")
    if not predictions:
        return float("nan")
    return sum(is_success(p, t, iou_threshold, angle_threshold, top_k) for p, t in zip(predictions, truths)) / len(truths)


def sweep(predictions: Sequence[Sequence[GraspRectangle | ImageGrasp]],
          truths: Sequence[Sequence[GraspRectangle | ImageGrasp]],
          iou_thresholds: Sequence[float] = SWEEP_IOU_THRESHOLDS,
          angle_thresholds_deg: Sequence[float] = SWEEP_ANGLE_THRESHOLDS_DEG, top_k: int = 1) -> dict:
    """Accuracy over a grid of thresholds: {"iou_thresholds": [...], "angle_thresholds_deg": [...],
    "accuracy": rows per angle threshold, columns per IoU threshold}. Each IoU and angle
    difference is computed once."""
    if len(predictions) != len(truths):
        raise ValueError(f"{len(predictions)} prediction lists for {len(truths)} ground-truth lists")
    # per image: list over the top-k predictions of a list over truths of (angle diff, iou)
    pairs = []
    for preds, gts in zip(predictions, truths):
        pairs.append([[(angle_difference(_as_rect(p).angle, _as_rect(g).angle), rectangle_iou(p, g)) for g in gts]
                      for p in list(preds)[:top_k]])
    table = []
    for ang_deg in angle_thresholds_deg:
        gate = math.radians(ang_deg)
        row = []
        for iou_t in iou_thresholds:
            ok = sum(any(max((iou if d <= gate + _ANGLE_EPS else 0.0 for d, iou in per_gt), default=0.0) > iou_t
                         for per_gt in img) for img in pairs)
            row.append(ok / len(pairs) if pairs else float("nan"))
        table.append(row)
    return {"iou_thresholds": list(iou_thresholds), "angle_thresholds_deg": list(angle_thresholds_deg),
            "accuracy": table}
