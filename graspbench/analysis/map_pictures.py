"""Pictures of what a grasp-map network policy sees and predicts: its input and its quality map.

For one observation and one grasp-map policy (:class:`graspbench.policies.learned.GraspNetPolicy`)
:func:`map_tiles` gives two RGB tiles in the network's frame (the centred square crop resized to
the net's input, :mod:`graspbench.learning.net_frame`), each ``size`` px square (nearest-pixel enlarged):

- the input's depth channel (near = bright) with the quality map's ranked peaks drawn on it as
  grasps (jaw line red, pads yellow): ``policy.predict``'s grasps in the network's frame (for
  ``rgbd-fusion``, its peaks before its boxes rank them and its refinement tilts them);
- the filtered quality map (:func:`graspbench.learning.grasp_maps.post_process`, clipped to [0, 1], dark =
  0, bright = 1) with the frame inside which peaks may lie (the border of ``min_distance`` px,
  scaled to the input size, :func:`graspbench.learning.grasp_maps.post_scale`) drawn in green.

So a ``no_grasp`` shows why: a quality map without a peak above 0.2, or a peak outside the frame.
``graspbench render-maps`` puts them on a sheet, a row per trial (its first capture, the trial's own
depth noise) and two columns per policy.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from graspbench.learning.grasp_maps import PEAK_MIN_DISTANCE, post_process, scaled_px
from graspbench.observation import Observation
from graspbench.policies.api import ImageGrasp


@dataclass(frozen=True)
class MapTiles:
    """``input`` and ``quality`` (RGB uint8, size x size); ``grasps``: the ranked grasps in the
    network's frame (px of the S x S input); ``border_px``: the excluded border (px of the input);
    ``max_quality``: the filtered quality's maximum (unclipped)."""

    input: np.ndarray
    quality: np.ndarray
    grasps: list[ImageGrasp]
    border_px: int
    max_quality: float


def _enlarge(img: np.ndarray, size: int) -> np.ndarray:
    return cv2.resize(img, (size, size), interpolation=cv2.INTER_NEAREST)


def _draw_grasps(img: np.ndarray, grasps: list[ImageGrasp], f: float) -> None:
    for g in grasps:
        dx, dy = np.cos(g.angle) * g.width_px / 2 * f, np.sin(g.angle) * g.width_px / 2 * f
        c = np.array([(g.u + 0.5) * f, (g.v + 0.5) * f])
        a, b = (c - (dx, dy)).astype(int), (c + (dx, dy)).astype(int)
        cv2.line(img, tuple(a), tuple(b), (230, 30, 30), 2, cv2.LINE_AA)
        for p in (a, b):
            cv2.circle(img, tuple(p), 4, (250, 220, 30), -1, cv2.LINE_AA)


def map_tiles(policy, observation: Observation, size: int = 240) -> MapTiles:
    """The two tiles of ``policy`` (a loaded grasp-map network policy) on ``observation``, as the
    policy sees it (its view and frame) and reads its maps (its weights' convention)."""
    from graspbench.policies.learned import GraspNetPolicy, LearnedPolicyError

    if not isinstance(policy, GraspNetPolicy):
        raise LearnedPolicyError(f"{getattr(policy, 'name', policy)}: not a grasp-map network policy "
                                 f"(render-maps takes ggcnn, grconvnet, ...)")
    x = policy.net_input([policy.seen_observation(observation)])  # the view and frame the policy runs in
    maps = policy.maps.to_graspbench(policy.net.predict_maps(x)[0][:4])
    grasps = policy.net.grasps_from_maps(*maps, num_grasps=policy.num_grasps)
    q = post_process(*maps).quality
    s = q.shape[0]
    f = size / s
    d = np.asarray(x[0, 0], dtype=np.float64)  # the normalised depth, depth minus its mean (m)
    lo, hi = np.percentile(d, [1, 99])
    near = np.clip((hi - d) / max(hi - lo, 1e-6), 0, 1)
    inp = _enlarge(cv2.cvtColor((near * 255).astype(np.uint8), cv2.COLOR_GRAY2RGB), size)
    _draw_grasps(inp, grasps, f)
    heat = cv2.applyColorMap((np.clip(q, 0, 1) * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)[:, :, ::-1]
    heat = np.ascontiguousarray(_enlarge(heat, size))
    border = scaled_px(PEAK_MIN_DISTANCE, policy.net.post_scale(s))
    cv2.rectangle(heat, (int(border * f), int(border * f)), (int((s - border) * f) - 1, int((s - border) * f) - 1),
                  (40, 220, 60), 1)
    return MapTiles(inp, heat, grasps, border, float(q.max()))


__all__ = ("MapTiles", "map_tiles")
