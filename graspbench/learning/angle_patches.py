"""Rotated patches for Weng et al.'s Angle-Net, its training pairs, and the cascade's angle rule; no torch.

Weng et al. refine the coarse angle of each grasp box with an Angle-Net that sees "the local image
of the grabbing position" and outputs the grasp angle to 1 deg. graspbench cuts that local image
as a square window of ``window`` px of the network input (the detector's frame, C x S x S, see
:mod:`graspbench.learning.net_frame`) centred on the grasp point and turned by a reference angle
theta_ref, resampled to ``patch`` x ``patch`` px (bilinear; outside the frame 0, the mean of a
normalised input). The patch's +u axis is the image direction theta_ref, so a grasp axis at
theta in the image lies at theta - theta_ref in the patch, and Angle-Net regresses that residual
(:func:`wrap_angle`, in (-pi/2, pi/2]). At run time theta_ref is the detector's coarse class
angle; the refined angle is :func:`refine_angle` (Weng et al.'s Eq. 5 is not in its text; the rule
here keeps the fine angle only while it stays within one class spacing, 45 deg, of the coarse
one, and falls back to the coarse angle otherwise: the coarse stage "supervises" the fine).

Training pairs (:func:`angle_pairs`): for up to ``per_image`` positive rectangles of a sample,
theta_ref = the rectangle's angle + U(-45, 45) deg (the coarse class is within 22.5 deg of the
true angle when it is right, 67.5 deg when one class off), the target its residual.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

#: One coarse class spacing (rad): the largest residual the cascade accepts and trains on.
CLASS_SPACING = math.pi / 4
PATCH_PX = 32
WINDOW_PX = 64


def wrap_angle(a):
    """Grasp-axis angles (rad) wrapped to (-pi/2, pi/2] (an axis and its reverse are one angle)."""
    a = np.asarray(a, dtype=np.float64)
    return np.pi / 2 - np.mod(np.pi / 2 - a, np.pi)


def rotated_patch(x: np.ndarray, u: float, v: float, angle: float, window: int = WINDOW_PX,
                  patch: int = PATCH_PX) -> np.ndarray:
    """C x patch x patch float32 patch of the C x H x W input ``x``: the ``window``-px square centred
    on pixel (u, v) (column, row; centres of pixels at integers), turned so that image direction
    ``angle`` (rad from +u towards +v) is the patch's +u axis."""
    c, s = math.cos(angle), math.sin(angle)
    k = window / patch
    a = np.array([[c * k, -s * k], [s * k, c * k]])
    mid = (patch - 1) / 2.0
    b = np.array([u, v]) - a @ np.array([mid, mid])
    m = np.hstack([a, b[:, None]]).astype(np.float64)
    img = np.ascontiguousarray(np.asarray(x, np.float32).transpose(1, 2, 0))
    out = cv2.warpAffine(img, m, (patch, patch), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    if out.ndim == 2:
        out = out[:, :, None]
    return np.ascontiguousarray(out.transpose(2, 0, 1))


def angle_pairs(x: np.ndarray, rects, rng: np.random.Generator, per_image: int = 8, window: int = WINDOW_PX,
                patch: int = PATCH_PX) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K x C x patch x patch patches, K residual targets (rad), K reference angles (rad)) of up
    to ``per_image`` of the positive rectangles ``rects`` (in ``x``'s frame), drawn without
    replacement by ``rng``, which also draws each reference offset U(-45, 45) deg."""
    n = min(per_image, len(rects))
    pick = rng.choice(len(rects), size=n, replace=False) if n else np.zeros(0, int)
    offsets = rng.uniform(-CLASS_SPACING, CLASS_SPACING, size=n)
    patches, targets, refs = [], [], []
    for i, off in zip(pick, offsets):
        r = rects[int(i)]
        ref = float(wrap_angle(r.angle + off))
        patches.append(rotated_patch(x, r.u, r.v, ref, window, patch))
        targets.append(float(wrap_angle(r.angle - ref)))
        refs.append(ref)
    if not patches:
        return np.zeros((0, x.shape[0], patch, patch), np.float32), np.zeros(0, np.float32), np.zeros(0)
    return np.stack(patches).astype(np.float32), np.asarray(targets, np.float32), np.asarray(refs)


def refine_angle(coarse: float, residual: float, tolerance: float = CLASS_SPACING) -> float:
    """The cascade's grasp angle (rad, in (-pi/2, pi/2]): coarse + residual when |residual| <=
    ``tolerance``, else the coarse angle."""
    if abs(residual) <= tolerance:
        return float(wrap_angle(coarse + residual))
    return float(wrap_angle(coarse))
