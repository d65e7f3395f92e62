"""The network frame: how an H x W camera image becomes a grasp-map network's S x S input, and back.

One geometry for training, offline evaluation and the learned policies, so a network is run on
exactly the kind of input it was trained on:

1. a square crop centred on the image centre, side ``round(zoom * min(H, W))`` px (zoom 1: the
   largest centred square), top-left corner ``((W - side) // 2, (H - side) // 2)``;
2. :func:`~graspbench.learning.grasp_maps.network_input` of the crop (holes filled, mean removed), then a
   bilinear (enlarging) or area (shrinking) resize to S x S (OpenCV, pixel-centre aligned);
3. a rotation by k quarter turns (``np.rot90``, counter-clockwise on screen; training
   augmentation only).

Pixel (u, v) of the image goes to u' = (u - x0 + 0.5) S / side - 0.5 (v likewise); lengths (an
opening or a jaw, px) scale by S / side; each quarter turn maps (u', v') -> (v', S - 1 - u') and
subtracts pi/2 from the angle (angles are wrapped to [-pi/2, pi/2), the ImageGrasp convention).
:func:`grasp_to_image` is the inverse for zoom 1 and no rotation, which is what a policy needs.

A :class:`NetFrame` names which crop: ``square`` (the above, graspbench's own training frame) or
``native`` (a centred crop of S x S px at the camera's own resolution, no resize, as the networks'
authors fed their nets: the network sees the table at the camera's pixel scale; where the image is
smaller than S, the crop's outside is missing depth and black). A weights file says which frame it
expects (``frame``: :func:`frame_of`; files without one are ``square``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np

from graspbench.errors import GraspbenchError
from graspbench.learning.grasp_maps import network_input
from graspbench.learning.rectangles import GraspRectangle
from graspbench.policies.api import ImageGrasp


FRAME_KINDS = ("square", "native")


class NetFrameError(GraspbenchError, ValueError):
    """A network frame graspbench does not know (a weights file's ``frame``)."""


@dataclass(frozen=True)
class NetFrame:
    """Which square of the camera image a network sees: ``kind`` "square" (the largest centred
    square, resized to the network's side) or "native" (a centred crop of the network's side,
    no resize)."""

    kind: str = "square"

    def __post_init__(self):
        if self.kind not in FRAME_KINDS:
            raise NetFrameError(f"unknown network frame {self.kind!r}; known: {', '.join(FRAME_KINDS)}")

    def box(self, h: int, w: int, size: int, zoom: float = 1.0) -> tuple[int, int, int]:
        """(side, x0, y0) in px of the crop of an H x W image for an S x S input (``zoom``: the
        square frame's training augmentation)."""
        if self.kind == "native":
            side = max(1, int(round(zoom * size)))
        else:
            side = max(1, int(round(zoom * min(h, w))))
        return side, (w - side) // 2, (h - side) // 2

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind}


SQUARE = NetFrame("square")
NATIVE = NetFrame("native")


def frame_of(meta: dict[str, Any]) -> NetFrame:
    """The frame a weights file (:func:`graspbench.learning.weights.load_weights`) expects."""
    f = meta.get("frame") or {"kind": "square"}
    if not isinstance(f, dict):
        raise NetFrameError(f"a weights file's frame must be a table, got {f!r}")
    return NetFrame(str(f.get("kind", "square")))


def crop_box(h: int, w: int, zoom: float = 1.0, size: int | None = None,
             frame: NetFrame = SQUARE) -> tuple[int, int, int]:
    """(side, x0, y0) in px of ``frame``'s square crop of an H x W image (``size``: the network's
    side, which the native frame needs)."""
    if frame.kind != "square" and size is None:
        raise NetFrameError(f"the {frame.kind} frame needs the network's input size")
    return frame.box(h, w, size or 0, zoom)


def _crop(img: np.ndarray, x0: int, y0: int, side: int) -> np.ndarray:
    """img[y0:y0+side, x0:x0+side], zeros (missing depth, black) where that leaves the image."""
    h, w = img.shape[:2]
    if x0 >= 0 and y0 >= 0 and x0 + side <= w and y0 + side <= h:
        return img[y0:y0 + side, x0:x0 + side]
    out = np.zeros((side, side) + img.shape[2:], dtype=img.dtype)
    ys, xs = max(0, y0), max(0, x0)
    ye, xe = min(h, y0 + side), min(w, x0 + side)
    if ye > ys and xe > xs:
        out[ys - y0:ye - y0, xs - x0:xe - x0] = img[ys:ye, xs:xe]
    return out


def image_to_net(depth: np.ndarray, rgb: np.ndarray | None, channels: str, size: int, zoom: float = 1.0,
                 rot: int = 0, frame: NetFrame = SQUARE) -> np.ndarray:
    """C x S x S float32 input of an H x W depth image (m) and, for ``channels="rgbd"``, its RGB."""
    import cv2

    h, w = depth.shape
    side, x0, y0 = crop_box(h, w, zoom, size, frame)
    d = _crop(depth, x0, y0, side)
    c = _crop(rgb, x0, y0, side) if (rgb is not None and channels == "rgbd") else None
    x = network_input(d, c, channels)
    if side != size:
        interp = cv2.INTER_AREA if side > size else cv2.INTER_LINEAR
        x = np.stack([cv2.resize(ch, (size, size), interpolation=interp) for ch in x])
    if rot % 4:
        x = np.rot90(x, rot % 4, axes=(1, 2))
    return np.ascontiguousarray(x, dtype=np.float32)


def mask_to_net(mask: np.ndarray, size: int, zoom: float = 1.0, rot: int = 0, frame: NetFrame = SQUARE) -> np.ndarray:
    """S x S bool: an H x W mask of the image (e.g. :func:`graspbench.learning.support_plane.object_mask`)
    through the same crop, resize (nearest pixel) and quarter turns as :func:`image_to_net`."""
    import cv2

    h, w = mask.shape
    side, x0, y0 = crop_box(h, w, zoom, size, frame)
    m = np.ascontiguousarray(_crop(mask, x0, y0, side), dtype=np.uint8)
    if side != size:
        m = cv2.resize(m, (size, size), interpolation=cv2.INTER_NEAREST_EXACT)  # pixel-centre aligned
    if rot % 4:
        m = np.rot90(m, rot % 4)
    return np.ascontiguousarray(m > 0)


def rects_to_net(rects: Iterable[GraspRectangle], image_shape: tuple[int, int], size: int, zoom: float = 1.0,
                 rot: int = 0, frame: NetFrame = SQUARE) -> list[GraspRectangle]:
    """The rectangles of an H x W image in the S x S network frame; those whose centre leaves the
    crop are dropped."""
    h, w = image_shape
    side, x0, y0 = crop_box(h, w, zoom, size, frame)
    s = size / side
    out = []
    for r in rects:
        u = (r.u - x0 + 0.5) * s - 0.5
        v = (r.v - y0 + 0.5) * s - 0.5
        if not (-0.5 <= u < size - 0.5 and -0.5 <= v < size - 0.5):
            continue
        a = r.angle
        for _ in range(rot % 4):
            u, v, a = v, size - 1 - u, a - math.pi / 2
        a = (a + math.pi / 2) % math.pi - math.pi / 2
        out.append(GraspRectangle(u, v, a, r.length * s, r.jaw * s))
    return out


def grasp_to_image(g: ImageGrasp, image_shape: tuple[int, int], size: int, frame: NetFrame = SQUARE) -> ImageGrasp:
    """An ImageGrasp predicted in the S x S network frame (zoom 1, no rotation) in the pixels of
    the H x W image it came from: centre and opening scale by side / S, angle and quality kept."""
    h, w = image_shape
    side, x0, y0 = crop_box(h, w, 1.0, size, frame)
    s = side / size
    return ImageGrasp(u=(g.u + 0.5) * s - 0.5 + x0, v=(g.v + 0.5) * s - 0.5 + y0, angle=g.angle,
                      width_px=g.width_px * s, quality=g.quality)
