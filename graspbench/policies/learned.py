"""Learned grasp-map policies: GG-CNN, GG-CNN2, GR-ConvNet and Grasp-DSC with graspbench's trained weights.

Each policy runs one network of :mod:`graspbench.nets` on the observation, exactly as it was
trained and validated (:mod:`graspbench.net_frame`): the largest centred square of the image,
the network input of the reference (holes filled, mean removed; depth, or depth + RGB), a resize
to the network's size, the four maps, the reference post-processing
(:func:`graspbench.grasp_maps.maps_to_grasps`: Gaussian filters, peaks at least 20 px apart),
and the peaks (found in the network's frame) mapped back to the image's pixels: ranked
ImageGrasps, quality in [0, 1].

Weights: by default the file graspbench ships in ``graspbench/trained/`` (made by ``make weights``
from graspbench's own simulated-trial dataset; :mod:`graspbench.weights`); ``weights=PATH``
loads another weights file (``graspbench export-weights``) or a training checkpoint of the same
network family (a checkpoint's weights are those of its last epoch, not its best). ``grconvnet``
ships the 16-channel GR-ConvNet (479,156 parameters; CPU-trained), and runs 32-channel weights
given with ``weights=``.

Options (``graspbench run --policy ggcnn:device=cuda,num_grasps=5``):
  ``weights``     a weights file or a checkpoint (its last epoch) (default: the shipped file);
  ``device``      "cpu" (default), "cuda" or "cuda:N";
  ``num_grasps``  ranked grasps returned (the trial tries up to its ``max_candidates``; default 3);
  ``threads``     torch CPU threads in this process (default: torch's own choice);
  ``optimise``    fold batch norms, sub-pixel upsampling and channels-last on the CPU (default
                  true; outputs equal the plain network's to float rounding).

Needs torch (``graspbench[learned]``); without it, loading one of these policies is a one-line
error and the rest of graspbench works.
"""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

import numpy as np

from graspbench.errors import GraspbenchError
from graspbench.observation import Observation
from graspbench.policies.api import ImageGrasp, Policy


class LearnedPolicyError(GraspbenchError, ValueError):
    """A bad option of a learned policy (weights of another network, a device torch cannot use)."""


class GraspNetPolicy(Policy):
    """Base class of the grasp-map network policies; a subclass names its networks and weights."""

    nets: ClassVar[tuple[str, ...]] = ()  # registry names whose weights this policy runs
    weights_file: ClassVar[str] = ""  # the shipped weights, in graspbench/trained/

    def __init__(self, weights: str | None = None, device: str = "cpu", num_grasps: int = 3,
                 threads: int | None = None, optimise: bool = True):
        from graspbench.training import _torch
        from graspbench.weights import TRAINED_DIR, load_weights, net_from_weights

        torch = _torch()
        if not isinstance(num_grasps, int) or isinstance(num_grasps, bool) or num_grasps < 1:
            raise LearnedPolicyError(f"{self.name}: num_grasps must be an integer >= 1, got {num_grasps!r}")
        device = str(device)
        if device.startswith("cuda") and not torch.cuda.is_available():
            raise LearnedPolicyError(f"{self.name}: device {device!r} asked for, but torch sees no CUDA device")
        if not (device == "cpu" or device.startswith("cuda")):
            raise LearnedPolicyError(f"{self.name}: device must be 'cpu', 'cuda' or 'cuda:N', got {device!r}")
        if threads is not None:
            if not isinstance(threads, int) or isinstance(threads, bool) or threads < 1:
                raise LearnedPolicyError(f"{self.name}: threads must be an integer >= 1, got {threads!r}")
            torch.set_num_threads(threads)
        path = Path(weights) if weights else TRAINED_DIR / self.weights_file
        w = load_weights(path)
        if w["net"] not in self.nets:
            raise LearnedPolicyError(f"{self.name}: {path} holds {w['net']!r} weights; this policy runs "
                                     f"{', '.join(self.nets)}")
        self.weights_path = path
        self.meta = {k: v for k, v in w.items() if k not in ("state_dict", "optimizer", "best", "rng")}
        self.net = net_from_weights(w, device)
        self.device = device
        self.channels_last = bool(optimise) and device == "cpu"
        if self.channels_last:
            self.net.optimise_for_inference()
        self.size = int(w["input_spec"]["size"])
        self.num_grasps = num_grasps
        self._torch = torch

    def predict(self, observation: Observation) -> list[ImageGrasp]:
        return self.predict_batch([observation])[0]

    def predict_batch(self, observations) -> list[list[ImageGrasp]]:
        """One network pass over all ``observations`` (each its own image size allowed), then each
        image's post-processing; equal to ``predict`` one by one to float rounding."""
        from graspbench.net_frame import grasp_to_image, image_to_net

        if not observations:
            return []
        rgbd = self.net.spec.channels == "rgbd"
        x = self._torch.from_numpy(np.stack([
            image_to_net(o.depth, o.rgb if rgbd else None, self.net.spec.channels, self.size) for o in observations]))
        if self.channels_last:
            x = x.contiguous(memory_format=self._torch.channels_last)
        out = self.net.predict_grasps(x, num_grasps=self.num_grasps)
        return [[grasp_to_image(g, o.depth.shape, self.size) for g in grasps] for o, grasps in zip(observations, out)]


class GGCNNPolicy(GraspNetPolicy):
    """GG-CNN (Morrison et al. 2018) on depth, 300 x 300."""

    name: ClassVar[str] = "ggcnn"
    inputs: ClassVar[frozenset[str]] = frozenset({"depth"})
    nets = ("ggcnn",)
    weights_file = "ggcnn.pt"


class GGCNN2Policy(GraspNetPolicy):
    """GG-CNN2 (Morrison et al. 2020) on depth, 300 x 300."""

    name: ClassVar[str] = "ggcnn2"
    inputs: ClassVar[frozenset[str]] = frozenset({"depth"})
    nets = ("ggcnn2",)
    weights_file = "ggcnn2.pt"


class GRConvNetPolicy(GraspNetPolicy):
    """GR-ConvNet (Kumra et al. 2020) on RGB-D, 224 x 224; ships the 16-channel network."""

    name: ClassVar[str] = "grconvnet"
    inputs: ClassVar[frozenset[str]] = frozenset({"rgb", "depth"})
    nets = ("grconvnet16", "grconvnet")
    weights_file = "grconvnet16.pt"


class GraspDSCPolicy(GraspNetPolicy):
    """Grasp-DSC (Duan et al. 2025, seed 000) on RGB-D, 300 x 300."""

    name: ClassVar[str] = "grasp-dsc"
    inputs: ClassVar[frozenset[str]] = frozenset({"rgb", "depth"})
    nets = ("grasp-dsc",)
    weights_file = "grasp-dsc.pt"
