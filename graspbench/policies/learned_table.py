"""The learned policies, one row each: the one place a network becomes a policy.

A row names the policy, what it reads, the networks of :mod:`graspbench.learning.nets` whose
weights it runs, the weights file graspbench ships for it (``graspbench/trained/``) and how
``make weights`` makes that file (trained by graspbench, or imported from its authors' published
file into ``graspbench/trained/published/``). From these rows the policy registry builds its learned
built-ins (a plain grasp-map network needs no class of its own: :mod:`graspbench.policies.learned`
makes one per row), ``graspbench policies`` lists them, the Makefile's gates take
``graspbench policies --learned``, and the docs' policy list is generated. A policy with code
of its own (the cascade, the fusion system) names its class in ``cls``.

This module is plain data: it loads no torch, so the registry can read it anywhere.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class LearnedPolicyRow:
    """One learned policy.

    ``nets``: registry names of :mod:`graspbench.learning.nets` whose weights it runs (a weights
    file of another network is refused); ``weights_file``: the shipped weights in
    ``graspbench/trained/`` (a second file for a two-network policy is its class's own);
    ``recipe``: one line on how ``make weights`` makes the shipped file; ``cls``: the class in
    :mod:`graspbench.policies.learned` of a policy with code of its own ("": a plain
    grasp-map network policy made from this row).
    """

    name: str
    summary: str
    inputs: tuple[str, ...]
    nets: tuple[str, ...]
    weights_file: str
    recipe: str
    cls: str = ""


LEARNED_POLICIES: tuple[LearnedPolicyRow, ...] = (
    LearnedPolicyRow("ggcnn", "GG-CNN (Morrison et al. 2018): grasp maps from depth", ("depth",), ("ggcnn",),
                     "ggcnn.pt", "120 px input; the single-object sets, then the clutter set, then the packed set added"),
    LearnedPolicyRow("ggcnn2", "GG-CNN2 (Morrison et al. 2020): grasp maps from depth", ("depth",), ("ggcnn2",),
                     "ggcnn2.pt", "its best single-object epoch, then the clutter set, then the packed set added"),
    LearnedPolicyRow("grconvnet", "GR-ConvNet (Kumra et al. 2020): grasp maps from RGB-D, the 16-channel network",
                     ("rgb", "depth"), ("grconvnet16", "grconvnet"), "grconvnet16.pt",
                     "16 channels at 112 px input, in GG-CNN's three stages"),
    LearnedPolicyRow("grasp-dsc", "Grasp-DSC (Duan et al. 2025): GG-CNN2 with depthwise separable convolutions, RGB-D",
                     ("rgb", "depth"), ("grasp-dsc",), "grasp-dsc.pt",
                     "its best single-object epoch, then a fine-tune with the clutter set"),
    LearnedPolicyRow("tf-grasp", "TF-Grasp (Wang et al. 2022): a transformer grasp-map network, RGB-D",
                     ("rgb", "depth"), ("tf-grasp",), "tf-grasp.pt", "the three datasets, Adam 5e-4; its best epoch, float16"),
    LearnedPolicyRow("se-resunet", "SE-ResUNet (Yu et al. 2022): squeeze-and-excitation residual U-Net, RGB-D; "
                     "weights as int8", ("rgb", "depth"), ("se-resunet",), "se-resunet.pt",
                     "the three datasets, Adam 1e-3, batch 8; its best epoch, int8"),
    LearnedPolicyRow("dcsfc-grasp", "DCSFC-Grasp: deformable convolution and a spatial feature centre, RGB-D",
                     ("rgb", "depth"), ("dcsfc-grasp",), "dcsfc-grasp.pt",
                     "the three datasets, Adam 5e-4; its best epoch, float16"),
    LearnedPolicyRow("sgnet", "SGNet: a context path with DSFormer, a spatial path and one-way fusion, RGB-D",
                     ("rgb", "depth"), ("sgnet",), "sgnet.pt", "the three datasets, Adam 1e-3, batch 16; its best epoch, float16"),
    LearnedPolicyRow("cascaded-angle", "Cascaded R-FCN + Angle-Net: grasp regions with coarse angle classes, refined "
                     "by Angle-Net, RGB-D", ("rgb", "depth"), ("cascade-detector",), "cascade-detector.pt",
                     "the detector's last epoch and Angle-Net's best (angle-net.pt), each on the three datasets",
                     cls="CascadedAnglePolicy"),
    LearnedPolicyRow("rgbd-fusion", "RGB-D fusion system: object detector and grasp maps in one pass, then grasp "
                     "selection and pose refinement", ("rgb", "depth"), ("rgbd-fusion",), "rgbd-fusion.pt",
                     "the three datasets; its last epoch", cls="FusionPolicy"),
    # The networks' authors' own Cornell weights, imported (graspbench import-weights; make published-weights)
    LearnedPolicyRow("ggcnn-cornell", "GG-CNN with its authors' Cornell weights (imported), depth at native resolution",
                     ("depth",), ("ggcnn",), "published/ggcnn-cornell.pt",
                     "imported from the authors' ggcnn_epoch_23_cornell_statedict.pt"),
    LearnedPolicyRow("ggcnn2-cornell", "GG-CNN2 with its authors' Cornell weights (imported), depth at native resolution",
                     ("depth",), ("ggcnn2",), "published/ggcnn2-cornell.pt",
                     "imported from the authors' ggcnn2_epoch_50_cornell_statedict.pt"),
    LearnedPolicyRow("grconvnet-cornell", "GR-ConvNet (16 channels) with its authors' Cornell RGB-D weights "
                     "(imported), at native resolution", ("rgb", "depth"), ("grconvnet16", "grconvnet"),
                     "published/grconvnet-cornell.pt",
                     "imported from the authors' grconvnet3_cornell_rgbd_ch16_epoch_30_iou_0.97"),
)


def learned_row(name: str) -> LearnedPolicyRow:
    """The row of the learned policy ``name`` (KeyError if none)."""
    for row in LEARNED_POLICIES:
        if row.name == name:
            return row
    raise KeyError(name)


def class_name(row: LearnedPolicyRow) -> str:
    """The name of the row's policy class in :mod:`graspbench.policies.learned`."""
    return row.cls or "".join(part.capitalize() for part in row.name.replace("_", "-").split("-")) + "Policy"
