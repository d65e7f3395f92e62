"""Optional, seeded depth-noise models for simulated depth images (off by default).

Simulated depth is perfect; real depth is not (``reference/robots-and-sensors.md``). Every
model takes a depth image (H x W, metres along the optical axis, 0 = hole) and a
``numpy.random.Generator``; the same generator state gives the same output. Holes stay holes
(0) and a pixel that noise would push to depth <= 0 becomes a hole.

Models
  ``"none"``    an unchanged copy.
  ``"dex"``     the Dex-Net / VGN model: depth x Gamma(shape ``gamma_shape`` = 1000, scale
                ``gamma_scale`` = 0.001) (one multiplicative draw per image, mean 1, std about
                3 %), plus, with probability ``gp_prob`` = 0.5, a spatially correlated Gaussian
                field (std ``gp_sigma`` = 0.005 m) drawn at 1 / ``gp_downsample`` (= 4) of the
                resolution and upsampled bilinearly to the image.
  ``"kinect"``  per-pixel Gaussian noise whose std grows with distance squared,
                sigma(d) = ``kinect_sigma0`` + ``kinect_sigma2`` (d - ``kinect_d0``)^2
                (defaults 1.2 mm + 1.9 mm/m^2 (d - 0.4 m)^2, the axial-noise fit of Nguyen et al.
                2012), then quantisation to ``quant_m`` (1 mm, the step of a uint16-millimetre
                stream such as the Azure Kinect's).

Edge holes (any model): with ``edge_holes`` = p > 0, each pixel at a depth discontinuity of the
*input* image (a 4-neighbour whose valid depth differs by more than ``edge_threshold_m``,
default 0.01 m; both sides of the step, widened by ``edge_width_px`` - 1 pixels) is set to 0
with probability p, as real sensors lose returns at object silhouettes.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

import cv2
import numpy as np

MODELS = ("none", "dex", "kinect")

_DEFAULTS: dict[str, float] = {
    "gamma_shape": 1000.0,
    "gamma_scale": 0.001,
    "gp_sigma": 0.005,
    "gp_prob": 0.5,
    "gp_downsample": 4.0,
    "kinect_sigma0": 0.0012,
    "kinect_sigma2": 0.0019,
    "kinect_d0": 0.4,
    "quant_m": 0.001,
    "edge_holes": 0.0,
    "edge_threshold_m": 0.01,
    "edge_width_px": 1.0,
}


def depth_edges(depth: np.ndarray, threshold_m: float = 0.01, width_px: int = 1) -> np.ndarray:
    """Boolean H x W mask of pixels at depth discontinuities (both sides of the step).

    A pixel is an edge pixel when it and a 4-neighbour are both valid (finite, > 0) and their
    depths differ by more than ``threshold_m`` (m); the mask is dilated to ``width_px`` pixels.
    """
    d = np.where(np.isfinite(depth), depth, 0.0).astype(np.float64)
    valid = d > 0
    edges = np.zeros(d.shape, dtype=bool)
    for axis in (0, 1):
        a = np.moveaxis(d, axis, 0)
        va = np.moveaxis(valid, axis, 0)
        step = (np.abs(a[1:] - a[:-1]) > threshold_m) & va[1:] & va[:-1]
        e = np.moveaxis(edges, axis, 0)
        e[1:] |= step
        e[:-1] |= step
    if width_px > 1:
        k = np.ones((2 * (width_px - 1) + 1,) * 2, np.uint8)
        edges = cv2.dilate(edges.astype(np.uint8), k).astype(bool) & valid
    return edges


def _params(params: dict[str, Any]) -> dict[str, float]:
    unknown = sorted(set(params) - set(_DEFAULTS))
    if unknown:
        raise ValueError(f"unknown depth-noise parameter(s): {', '.join(unknown)}; known: {', '.join(_DEFAULTS)}")
    p = {**_DEFAULTS, **{k: float(v) for k, v in params.items()}}
    if not 0.0 <= p["edge_holes"] <= 1.0:
        raise ValueError(f"edge_holes must be a probability in [0, 1], got {p['edge_holes']}")
    if not 0.0 <= p["gp_prob"] <= 1.0:
        raise ValueError(f"gp_prob must be a probability in [0, 1], got {p['gp_prob']}")
    for k in ("gamma_shape", "gamma_scale", "gp_downsample", "edge_width_px"):
        if p[k] <= 0:
            raise ValueError(f"{k} must be > 0, got {p[k]}")
    for k in ("gp_sigma", "kinect_sigma0", "kinect_sigma2", "quant_m", "edge_threshold_m"):
        if p[k] < 0:
            raise ValueError(f"{k} must be >= 0, got {p[k]}")
    return p


def apply_depth_noise(depth: np.ndarray, rng: np.random.Generator, model: str = "dex", **params: float) -> np.ndarray:
    """Noisy copy of ``depth`` (H x W, m, 0 = hole) under ``model``; parameters as the module doc.

    Draws only from ``rng``. Returns an array of the input's dtype; holes stay 0.
    """
    if model not in MODELS:
        raise ValueError(f"unknown depth-noise model {model!r}; known: {', '.join(MODELS)}")
    p = _params(params)
    src = np.asarray(depth)
    if model == "none" and p["edge_holes"] == 0.0:
        return src.copy()
    d = np.where(np.isfinite(src), src, 0.0).astype(np.float64)
    valid = d > 0
    h, w = d.shape
    out = d.copy()

    if model == "dex":
        out *= rng.gamma(p["gamma_shape"], p["gamma_scale"])
        if rng.random() < p["gp_prob"]:
            f = p["gp_downsample"]
            gh, gw = max(int(np.ceil(h / f)), 1), max(int(np.ceil(w / f)), 1)
            field = rng.normal(0.0, p["gp_sigma"], size=(gh, gw))
            out += cv2.resize(field, (w, h), interpolation=cv2.INTER_LINEAR)
    elif model == "kinect":
        sigma = p["kinect_sigma0"] + p["kinect_sigma2"] * (d - p["kinect_d0"]) ** 2
        out += rng.normal(0.0, 1.0, size=d.shape) * sigma
        if p["quant_m"] > 0:
            out = np.round(out / p["quant_m"]) * p["quant_m"]

    if p["edge_holes"] > 0:
        edges = depth_edges(d, p["edge_threshold_m"], int(round(p["edge_width_px"])))
        drop = edges & (rng.random(size=d.shape) < p["edge_holes"])
        out[drop] = 0.0
    out[~valid | ~(out > 0)] = 0.0
    return out.astype(src.dtype if np.issubdtype(src.dtype, np.floating) else np.float32)


@dataclass(frozen=True)
class DepthNoise:
    """A depth-noise configuration (a suite file's ``[depth_noise]`` table); off by default.

    Fields as the module docstring (m, probabilities, px). ``apply(depth, rng)`` returns the
    noisy copy; ``from_dict`` builds one and rejects unknown keys and models.
    """

    model: str = "none"
    edge_holes: float = 0.0
    edge_threshold_m: float = 0.01
    edge_width_px: float = 1.0
    gamma_shape: float = 1000.0
    gamma_scale: float = 0.001
    gp_sigma: float = 0.005
    gp_prob: float = 0.5
    gp_downsample: float = 4.0
    kinect_sigma0: float = 0.0012
    kinect_sigma2: float = 0.0019
    kinect_d0: float = 0.4
    quant_m: float = 0.001

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"unknown depth-noise model {self.model!r}; known: {', '.join(MODELS)}")
        _params(self._numeric())

    def _numeric(self) -> dict[str, float]:
        d = asdict(self)
        d.pop("model")
        return d

    @property
    def enabled(self) -> bool:
        """True when applying it can change a depth image."""
        return self.model != "none" or self.edge_holes > 0

    def apply(self, depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Noisy copy of ``depth`` (m, 0 = hole), drawing only from ``rng``."""
        return apply_depth_noise(depth, rng, self.model, **self._numeric())

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> DepthNoise:
        """Build from a mapping (e.g. a TOML table); ValueError names an unknown key or model."""
        d = dict(d or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown depth_noise key(s): {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        if "model" in d and not isinstance(d["model"], str):
            raise ValueError(f"depth_noise model must be a string, got {d['model']!r}")
        try:
            numeric = {k: float(v) for k, v in d.items() if k != "model"}
        except (TypeError, ValueError) as exc:
            raise ValueError(f"depth_noise values must be numbers: {exc}") from None
        return cls(**({"model": d["model"]} if "model" in d else {}), **numeric)
