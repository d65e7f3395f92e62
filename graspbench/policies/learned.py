"""Learned grasp policies: GG-CNN, GG-CNN2, GR-ConvNet, Grasp-DSC, TF-Grasp, Weng et al.'s cascade and the RGB-D fusion paper's system, with graspbench's trained weights.

Each policy runs one network of :mod:`graspbench.learning.nets` on the observation, exactly as it was
trained and validated (:mod:`graspbench.learning.net_frame`): the crop its weights file names (the
largest centred square resized to the network's size, graspbench's own; or a centred crop at the
camera's resolution, the networks' authors'), the network input of the reference (holes filled,
mean removed; depth, or depth + RGB), the four maps read in the weights' convention (angle
direction, width scale: :class:`graspbench.learning.grasp_maps.MapConvention`), the reference post-processing
(:func:`graspbench.learning.grasp_maps.maps_to_grasps`: Gaussian filters, peaks at least 20 px apart
and 20 px from the border, lengths stated at the network's design size and scaled to the input's,
e.g. 10 px for GR-ConvNet at 112 px), and the peaks (found in the network's frame) mapped back to
the image's pixels: ranked ImageGrasps, quality in [0, 1].

Weights: by default the file graspbench ships in ``graspbench/trained/`` (made by ``make weights``
from graspbench's own simulated-trial dataset; :mod:`graspbench.learning.weights`); ``weights=PATH``
loads another weights file (``graspbench export-weights``) or a training checkpoint of the same
network family (a checkpoint's weights are those of its last epoch, not its best). ``grconvnet``
ships the 16-channel GR-ConvNet (479,156 parameters; CPU-trained), and runs 32-channel weights
given with ``weights=``.

Options (``graspbench run --policy ggcnn:device=cuda,num_grasps=5``):
  ``weights``     a weights file or a checkpoint (its last epoch) (default: the shipped file);
  ``device``      "cpu" (default), "cuda" or "cuda:N";
  ``num_grasps``  ranked grasps returned (the trial tries up to its ``max_candidates``; default 3);
  ``frame``       "square" or "native": crop the image otherwise than the weights file says
                  (default: as it says; for measuring what the frame does);
  ``view``        "topdown": a camera that is not the training view (the wrist D435i looking
                  straight down from home) is re-projected into a virtual camera at that
                  geometry above the workspace (:mod:`graspbench.learning.virtual_view`), its
                  grasps returned as world poses (PoseGrasp) through that camera; "camera": the
                  network sees the camera's own image (default: as the weights file says
                  (``export-weights --view``); graspbench's shipped files "topdown", any other
                  file that names no view "camera");
  ``threads``     torch CPU threads in this process (default: torch's own choice);
  ``optimise``    fold batch norms, sub-pixel upsampling and channels-last on the CPU (default
                  true; outputs equal the plain network's to float rounding);
  ``bfloat16``    run the network's weights and input in bfloat16 (default false; not
                  cascaded-angle): faster on CPUs with AVX512-BF16 or AMX (``make bench`` times
                  it); the maps differ from float32's by under 1% of their range for GG-CNN,
                  GG-CNN2 and GR-ConvNet (up to 6% for DCSFC-Grasp), so a grasp can move by a
                  few pixels (2.5 at most on ur5-wrist-single) and the records are not float32's.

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
from graspbench.policies.learned_table import LEARNED_POLICIES, LearnedPolicyRow, class_name, learned_row


class LearnedPolicyError(GraspbenchError, ValueError):
    """A bad option of a learned policy (weights of another network, a device torch cannot use)."""


def _common_options(name: str, device, num_grasps, threads):
    """(torch, device) after checking the options every learned policy takes (one-line errors)."""
    from graspbench.errors import require_torch

    torch = require_torch()
    if not isinstance(num_grasps, int) or isinstance(num_grasps, bool) or num_grasps < 1:
        raise LearnedPolicyError(f"{name}: num_grasps must be an integer >= 1, got {num_grasps!r}")
    device = str(device)
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise LearnedPolicyError(f"{name}: device {device!r} asked for, but torch sees no CUDA device")
    if not (device == "cpu" or device.startswith("cuda")):
        raise LearnedPolicyError(f"{name}: device must be 'cpu', 'cuda' or 'cuda:N', got {device!r}")
    if threads is not None:
        if not isinstance(threads, int) or isinstance(threads, bool) or threads < 1:
            raise LearnedPolicyError(f"{name}: threads must be an integer >= 1, got {threads!r}")
        torch.set_num_threads(threads)
    return torch, device


def _load_net(name: str, weights: str | None, default_file: str, nets: tuple[str, ...], device: str, optimise: bool):
    """(network, path, metadata) of a weights file (default: ``default_file`` in graspbench/trained/)
    holding one of ``nets``; optimised for the CPU when ``optimise``."""
    from graspbench.learning.weights import TRAINED_DIR, load_weights, net_from_weights

    path = Path(weights) if weights else TRAINED_DIR / default_file
    w = load_weights(path)
    if w["net"] not in nets:
        raise LearnedPolicyError(f"{name}: {path} holds {w['net']!r} weights; this policy runs {', '.join(nets)}")
    meta = {k: v for k, v in w.items() if k not in ("state_dict", "optimizer", "best", "rng")}
    net = net_from_weights(w, device)
    if optimise:
        net.optimise_for_inference()
    return net, path, meta


def _pose_grasp(target, quality: float):
    """A TCP target (:class:`graspbench.trial.targets.GraspTarget`) as the PoseGrasp that the
    trial turns back into it: to_world adds the width margin to a PoseGrasp's opening again, so
    the opening is handed over without it."""
    from graspbench.params import TrialParams
    from graspbench.policies.api import PoseGrasp

    return PoseGrasp(T_world_tcp=target.T_world_tcp, width_m=max(1e-4, target.width_m - TrialParams.width_margin_m),
                     quality=quality)


def _as_poses(grasps: list, seen: Observation) -> list:
    """ImageGrasps found in the (virtual) observation ``seen`` as world poses: the TCP target
    :func:`graspbench.trial.targets.to_world` gives through that camera (default trial
    parameters); a grasp it cannot place (no depth there) is dropped, a PoseGrasp is kept."""
    from graspbench.policies.api import PoseGrasp
    from graspbench.trial.targets import InvalidPrediction, to_world

    out = []
    for g in grasps:
        if isinstance(g, PoseGrasp):
            out.append(g)
            continue
        try:
            out.append(_pose_grasp(to_world(g, seen), g.quality))
        except InvalidPrediction:
            continue
    return out


def _seen(view: str, observation: Observation) -> Observation:
    """What a network of ``view`` sees of ``observation``: the observation itself, or in the
    ``topdown`` view of a camera that is not the training view, its re-projection
    (:func:`graspbench.learning.virtual_view.in_training_view`)."""
    if view != "topdown":
        return observation
    from graspbench.learning.virtual_view import in_training_view

    return in_training_view(observation)


def _default_view(weights_path, weights_file: str) -> str:
    """The view of a weights file that names none: "topdown" for the file graspbench ships as
    ``weights_file`` (trained on the wrist camera's view before files recorded it), else "camera"."""
    from graspbench.learning.weights import TRAINED_DIR

    return "topdown" if Path(weights_path).resolve() == (TRAINED_DIR / weights_file).resolve() else "camera"


def _conventions(name: str, meta: dict, default_view: str = "camera"):
    """(network frame, map convention, view) a weights file records: how to crop the image, read
    the maps and which view it expects (:mod:`graspbench.learning.net_frame`,
    :class:`graspbench.learning.grasp_maps.MapConvention`, :mod:`graspbench.learning.virtual_view`)."""
    from graspbench.learning.grasp_maps import MapConvention
    from graspbench.learning.net_frame import frame_of
    from graspbench.learning.virtual_view import view_of

    try:
        return frame_of(meta), MapConvention.of(meta), view_of(meta, default_view)
    except ValueError as exc:
        raise LearnedPolicyError(f"{name}: {exc}") from None


class GraspNetPolicy(Policy):
    """Base class of the grasp-map network policies; a subclass names its networks and weights."""

    nets: ClassVar[tuple[str, ...]] = ()  # registry names whose weights this policy runs
    weights_file: ClassVar[str] = ""  # the shipped weights, in graspbench/trained/

    def __init__(self, weights: str | None = None, device: str = "cpu", num_grasps: int = 3,
                 threads: int | None = None, optimise: bool = True, bfloat16: bool = False, frame: str | None = None,
                 view: str | None = None):
        torch, device = _common_options(self.name, device, num_grasps, threads)
        if not isinstance(bfloat16, bool):
            raise LearnedPolicyError(f"{self.name}: bfloat16 must be true or false, got {bfloat16!r}")
        self.channels_last = bool(optimise) and device == "cpu"
        self.net, self.weights_path, self.meta = _load_net(self.name, weights, self.weights_file, self.nets, device,
                                                           self.channels_last)
        if bfloat16:  # the nets cast their input to their weights' dtype and return float32 maps
            self.net.to(torch.bfloat16)
        self.bfloat16 = bfloat16
        self.device = device
        self.size = int(self.meta["input_spec"]["size"])
        self.frame, self.maps, self.view = _conventions(self.name, {
            **self.meta, **({} if frame is None else {"frame": {"kind": frame}}),
            **({} if view is None else {"view": view})},
            default_view=_default_view(self.weights_path, self.weights_file))
        self.num_grasps = num_grasps
        self._torch = torch

    def predict(self, observation: Observation) -> list[ImageGrasp]:
        return self.predict_batch([observation])[0]

    def seen_observation(self, observation: Observation) -> Observation:
        """The observation the network sees: ``observation`` itself, or in the ``topdown`` view of
        a camera that is not the training view, its re-projection
        (:func:`graspbench.learning.virtual_view.topdown_observation`)."""
        return _seen(self.view, observation)

    def net_input(self, observations):
        """The B x C x S x S network input of ``observations`` (channels-last when optimised)."""
        from graspbench.learning.net_frame import image_to_net

        rgbd = self.net.spec.channels == "rgbd"
        x = self._torch.from_numpy(np.stack([
            image_to_net(o.depth, o.rgb if rgbd else None, self.net.spec.channels, self.size, frame=self.frame)
            for o in observations]))
        return x.contiguous(memory_format=self._torch.channels_last) if self.channels_last else x

    def predict_batch(self, observations) -> list[list[ImageGrasp]]:
        """One network pass over all ``observations`` (each its own image size allowed), then each
        image's post-processing; equal to ``predict`` one by one to float rounding."""
        from graspbench.learning.net_frame import grasp_to_image

        if not observations:
            return []
        seen = [self.seen_observation(o) for o in observations]
        virtual = [s is not o for s, o in zip(seen, observations)]
        maps = self.net.predict_maps(self.net_input(seen))
        out = [self.net.grasps_from_maps(*self.maps.to_graspbench(m), num_grasps=self.num_grasps) for m in maps]
        found = [[grasp_to_image(g, o.depth.shape, self.size, self.frame) for g in grasps]
                 for o, grasps in zip(seen, out)]
        return [_as_poses(grasps, o) if v else grasps for o, grasps, v in zip(seen, found, virtual)]


def from_row(name: str):
    """A class decorator: the policy's name, summary, inputs, networks and shipped weights file
    from its row of :data:`graspbench.policies.learned_table.LEARNED_POLICIES`."""
    row = learned_row(name)

    def apply(cls):
        cls.name, cls.summary, cls.inputs = row.name, row.summary, frozenset(row.inputs)
        cls.nets, cls.weights_file = row.nets, row.weights_file
        return cls

    return apply


def _grasp_map_policy(row: LearnedPolicyRow) -> type[GraspNetPolicy]:
    """The plain grasp-map network policy of a row without a class of its own."""
    cls = type(class_name(row), (GraspNetPolicy,), {"__module__": __name__, "__doc__": f"{row.summary}."})
    return from_row(row.name)(cls)


for _row in LEARNED_POLICIES:  # graspbench.policies.learned:<ClassName>, as the registry names them
    if not _row.cls:
        globals()[class_name(_row)] = _grasp_map_policy(_row)
del _row


@from_row("rgbd-fusion")
class FusionPolicy(GraspNetPolicy):
    """The RGB-D fusion paper's system on RGB-D, 224 x 224 (:mod:`graspbench.learning.nets.fusion_grasp`): the network's
    object detector and grasp maps in one pass, then the grasp selection and pose refinement of
    its sections 3.1 and 3.5.

    Selection: the grasp map's peaks (the reference post-processing, up to ``CANDIDATES``), those
    inside a detected object box (:func:`graspbench.learning.object_boxes.decode_boxes`, heat above
    ``detect_threshold``, default 0.3) first, each group by quality: the best grasp in the
    detected regions is tried first, the others are fall-backs.
    Refinement (``refine``, default true): each grasp's top-down target
    (:func:`graspbench.trial.targets.to_world` with the default trial parameters) turned to
    approach against the surface normal at its centre
    (:func:`graspbench.trial.surface_normal.surface_normal`, eq. 21), the tilt capped at
    ``max_tilt_deg`` (default 30), backed off where a pad would reach into the table, returned as
    a PoseGrasp; a grasp whose target or normal cannot be found, or whose normal is within 5 deg
    of the vertical, stays the ImageGrasp. The top-down target is the one the default trial
    parameters give (``TrialParams.grasp_depth_m`` and ``width_margin_m``; a policy does not see
    its suite's): in a suite that sets others, a refined grasp keeps the defaults.

    In the ``topdown`` view (the shipped weights') the refinement reads the surface normal of the
    virtual camera's depth, and the grasps it leaves as ImageGrasps become world poses through that
    camera as the other policies' do.

    Options as the other grasp-map policies', plus ``refine``, ``max_tilt_deg`` and
    ``detect_threshold``; ``refine=false`` is the RGB-D fusion paper's ablation without pose optimisation.
    """

    CANDIDATES: ClassVar[int] = 10

    def __init__(self, weights: str | None = None, refine: bool = True, max_tilt_deg: float = 30.0,
                 detect_threshold: float = 0.3, device: str = "cpu", num_grasps: int = 3, threads: int | None = None,
                 optimise: bool = True, bfloat16: bool = False, frame: str | None = None, view: str | None = None):
        if not isinstance(refine, bool):
            raise LearnedPolicyError(f"{self.name}: refine must be true or false, got {refine!r}")
        if isinstance(max_tilt_deg, bool) or not isinstance(max_tilt_deg, (int, float)) or not 0 <= max_tilt_deg <= 90:
            raise LearnedPolicyError(f"{self.name}: max_tilt_deg must be a number in [0, 90], got {max_tilt_deg!r}")
        if (isinstance(detect_threshold, bool) or not isinstance(detect_threshold, (int, float))
                or not 0 < detect_threshold < 1):
            raise LearnedPolicyError(f"{self.name}: detect_threshold must be a number in (0, 1), got {detect_threshold!r}")
        super().__init__(weights, device, num_grasps, threads, optimise, bfloat16, frame, view)
        self.refine, self.max_tilt_deg, self.detect_threshold = refine, float(max_tilt_deg), float(detect_threshold)

    def predict_batch(self, observations) -> list[list]:
        """One network pass over all ``observations``, then each image's selection and refinement."""
        from graspbench.learning.net_frame import grasp_to_image
        from graspbench.learning.object_boxes import decode_boxes

        if not observations:
            return []
        from graspbench.learning.grasp_maps import GRASPBENCH_MAPS

        if self.maps != GRASPBENCH_MAPS:
            raise LearnedPolicyError(f"{self.name}: weights whose maps are not graspbench's ({self.maps}) "
                                     f"are not supported by this policy")
        seen = [self.seen_observation(o) for o in observations]
        maps = self.net.predict_all(self.net_input(seen))
        out = []
        for i, (o, s) in enumerate(zip(observations, seen)):
            peaks = self.net.grasps_from_maps(maps["pos"][i, 0], maps["cos"][i, 0], maps["sin"][i, 0],
                                              maps["width"][i, 0], num_grasps=max(self.CANDIDATES, self.num_grasps))
            boxes = decode_boxes(maps["heat"][i, 0], maps["box"][i], threshold=self.detect_threshold)
            inside = [g for g in peaks if any(b.contains(g.u, g.v) for b in boxes)]
            ranked = inside + [g for g in peaks if g not in inside]
            grasps = [grasp_to_image(g, s.depth.shape, self.size, self.frame) for g in ranked[:self.num_grasps]]
            picked = [self._refined(g, s) for g in grasps] if self.refine else grasps
            out.append(picked if s is o else _as_poses(picked, s))  # a virtual view's grasps as world poses
        return out

    def _refined(self, g: ImageGrasp, obs: Observation):
        """``g`` as a PoseGrasp approaching against the surface normal (or ``g`` itself)."""
        import math

        from graspbench.trial.surface_normal import surface_normal, tilt_to_normal
        from graspbench.trial.targets import InvalidPrediction, to_world

        try:
            target = to_world(g, obs)
        except InvalidPrediction:
            return g
        n = surface_normal(obs, g.u, g.v)
        if n is None:
            return g
        t = tilt_to_normal(target, n, math.radians(self.max_tilt_deg), obs.table_height)
        if t is target:  # a normal near the vertical: the top-down grasp as predicted
            return g
        return _pose_grasp(t, g.quality)


@from_row("cascaded-angle")
class CascadedAnglePolicy(Policy):
    """Weng et al.'s coarse-to-fine cascade on RGB-D, 300 x 300: the grasp-region detector
    (:mod:`graspbench.learning.nets.cascade_detector`) finds grasp points, widths and a coarse angle class
    (0, 45, 90, 135 deg); Angle-Net (:mod:`graspbench.learning.nets.angle_net`) refines each angle from a
    patch turned by the coarse angle; :func:`graspbench.learning.angle_patches.refine_angle` gives the
    angle tried (the fine one while within 45 deg of the coarse, else the coarse).

    The detector's peaks are its four-map output's (quality = the sum of the class maps, the
    reference post-processing); a peak's coarse class is the class nearest its smoothed angle
    (a vote of the classes around it). Options as the other learned policies' (``device``,
    ``num_grasps``, ``threads``, ``optimise``, ``view``: the detector's file says which, the
    shipped one "topdown"; Angle-Net cuts its patches from the same view), plus ``detector`` and
    ``angle_net`` (weights files; default the shipped ``cascade-detector.pt`` and
    ``angle-net.pt``) and ``refine`` (default true; false tries the coarse angle: Weng et al.'s
    coarse-only ablation).
    """


    def __init__(self, detector: str | None = None, angle_net: str | None = None, refine: bool = True,
                 device: str = "cpu", num_grasps: int = 3, threads: int | None = None, optimise: bool = True,
                 view: str | None = None):
        torch, device = _common_options(self.name, device, num_grasps, threads)
        if not isinstance(refine, bool):
            raise LearnedPolicyError(f"{self.name}: refine must be true or false, got {refine!r}")
        self.channels_last = bool(optimise) and device == "cpu"
        self.net, self.weights_path, self.meta = _load_net(self.name, detector, self.weights_file, self.nets, device,
                                                           self.channels_last)
        self.size = int(self.meta["input_spec"]["size"])
        self.angle_net = self.angle_path = self.angle_meta = None  # the coarse stage alone needs none
        if refine:
            self.angle_net, self.angle_path, self.angle_meta = _load_net(self.name, angle_net, "angle-net.pt",
                                                                         ("angle-net",), device, bool(optimise))
        self._graspbench_conventions_only(self.meta, self.angle_meta)
        self.view = _conventions(self.name, {**self.meta, **({} if view is None else {"view": view})},
                                 default_view=_default_view(self.weights_path, self.weights_file))[2]
        if refine:
            if int(self.angle_meta["input_spec"]["size"]) != self.size:
                raise LearnedPolicyError(f"{self.name}: Angle-Net cuts its patches from a "
                                         f"{self.angle_meta['input_spec']['size']} px frame, the detector's is {self.size} px")
        self.refine, self.device, self.num_grasps, self._torch = refine, device, num_grasps, torch

    def _graspbench_conventions_only(self, *metas) -> None:
        """A one-line error for weights that expect another frame or other maps than graspbench's."""
        from graspbench.learning.grasp_maps import GRASPBENCH_MAPS
        from graspbench.learning.net_frame import SQUARE

        for meta in metas:
            if meta is not None and _conventions(self.name, meta)[:2] != (SQUARE, GRASPBENCH_MAPS):
                raise LearnedPolicyError(f"{self.name}: runs graspbench's own frame and maps only; "
                                         f"{meta.get('provenance', {}).get('source', 'these weights')} expect others")

    def predict(self, observation: Observation) -> list[ImageGrasp]:
        return self.predict_batch([observation])[0]

    def predict_batch(self, observations) -> list[list[ImageGrasp]]:
        """One detector pass over all ``observations``, one Angle-Net pass over all their peaks."""
        from graspbench.learning.net_frame import grasp_to_image, image_to_net

        if not observations:
            return []
        seen = [_seen(self.view, o) for o in observations]
        xs = np.stack([image_to_net(s.depth, s.rgb, "rgbd", self.size) for s in seen])
        x = self._torch.from_numpy(xs)
        if self.channels_last:
            x = x.contiguous(memory_format=self._torch.channels_last)
        found = cascade_angles(self.angle_net, xs,
                               self.net.predict_grasps(x, num_grasps=self.num_grasps))
        out = [[grasp_to_image(g, s.depth.shape, self.size) for g in gs] for s, gs in zip(seen, found)]
        return [gs if s is o else _as_poses(gs, s) for o, s, gs in zip(observations, seen, out)]


def cascade_angles(angle_net, xs: np.ndarray, found: list[list[ImageGrasp]]) -> list[list[ImageGrasp]]:
    """The detector's grasps ``found`` on the B x C x S x S inputs ``xs`` (network frame) with
    the cascade's angles: each grasp's coarse class (the class nearest its angle), refined by
    ``angle_net`` (:func:`graspbench.learning.angle_patches.refine_angle`; one pass over all the
    patches), or the coarse class itself when ``angle_net`` is None."""
    from dataclasses import replace

    import torch

    from graspbench.learning.angle_patches import refine_angle, rotated_patch, wrap_angle
    from graspbench.learning.nets.cascade_detector import CLASS_ANGLES, angle_class

    def classes(gs):  # the coarse class angle of each grasp (the detector's own rule)
        ks = angle_class(torch.tensor([g.angle for g in gs], dtype=torch.float64)).tolist()
        return [float(wrap_angle(CLASS_ANGLES[k])) for k in ks]

    coarse = [classes(gs) for gs in found]
    if angle_net is not None and any(found):
        patches = np.stack([rotated_patch(xs[i], g.u, g.v, c, angle_net.window, angle_net.patch)
                            for i, gs in enumerate(found) for g, c in zip(gs, coarse[i])])
        with torch.inference_mode():
            p = next(angle_net.parameters())
            res = iter(angle_net(torch.from_numpy(patches).to(p.device)).float().cpu().numpy().tolist())
        coarse = [[refine_angle(c, next(res)) for c in cs] for cs in coarse]
    return [[replace(g, angle=a) for g, a in zip(gs, az)] for gs, az in zip(found, coarse)]
