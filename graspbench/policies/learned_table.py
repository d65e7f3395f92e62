"""The learned policies, one row each: the one place a network becomes a policy.

A row names the policy, what it reads, the networks of :mod:`graspbench.learning.nets` whose
weights it runs, the weights file graspbench ships for it (``graspbench/trained/``) and the
commands that make that file (trained by graspbench, or imported from its authors' published
file into ``graspbench/trained/published/``). From these rows the policy registry builds its learned
built-ins (a plain grasp-map network needs no class of its own: :mod:`graspbench.policies.learned`
makes one per row), ``graspbench policies`` lists them, ``graspbench weights`` (``make weights``)
runs their commands, the Makefile's gates take ``graspbench policies --learned``, and the docs'
policy list is generated. A policy with code of its own (the cascade, the fusion system) names
its class in ``cls``.

A row's ``steps`` are ``graspbench`` command lines (without the ``graspbench``), in order; in
them ``{single}``, ``{clutter}`` and ``{packed}`` are the training sets' ``--data`` options
(:data:`DATA_OPTIONS`; ``{single_views}`` and the others ending ``_views`` add the two view sets to
them), ``{published}`` the folder of the published weights, and ``{NAME}`` an epoch
count of the row's ``epochs`` (``graspbench weights --epochs NAME=N`` overrides it).

This module is plain data: it loads no torch, so the registry can read it anywhere.
"""

from __future__ import annotations

import shlex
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
    steps: tuple[str, ...] = ()
    epochs: tuple[tuple[str, int], ...] = ()

    @property
    def needs_data(self) -> bool:
        """Whether its steps train on graspbench's datasets (:data:`DATASETS`)."""
        return any(f"{{{k}}}" in step for step in self.steps for k in DATA_OPTIONS)


#: The training sets ``graspbench weights`` labels first, by simulated grasps: the built-in
#: objects' ur5-wrist-single scenes and 200 seeded random shapes (base seeds 1000 and 2000; the
#: gates run seed 0), two clutter sets of random shapes (scattered, 3000; packed as clutter-high,
#: 4000), and two view sets seen in the top-down frame: the RM65's Kinect scenes (5000) and
#: ur5-wrist-single from random camera poses (6000). The held-out objects (heldout-single) are in none.
DATASETS: tuple[str, ...] = (
    "dataset generate --suite ur5-wrist-single --scenes 640 --seed 1000 --workers 2 --out runs/data/single-s1000 "
    "--resume",
    "dataset generate --suite procedural-single --scenes 400 --seed 2000 --workers 2 --out runs/data/procedural-s2000 "
    "--resume",
    "dataset generate --suite procedural-clutter --scenes 250 --seed 3000 --workers 2 --candidates-per-object 6 "
    "--out runs/data/procedural-clutter-s3000 --resume",
    "dataset generate --suite procedural-packed --scenes 250 --seed 4000 --workers 2 --candidates-per-object 6 "
    "--out runs/data/procedural-packed-s4000 --resume",
    "dataset generate --suite rm65-kinect-single --scenes 200 --seed 5000 --workers 2 --view topdown "
    "--out runs/data/kinect-topdown-s5000 --resume",
    "dataset generate --suite ur5-wrist-single --scenes 300 --seed 6000 --workers 2 --view topdown --camera-pose random "
    "--out runs/data/random-topdown-s6000 --resume",
)

# the datasets' folders, and the --data options of the rows' steps built from them (the view sets after the
# single-object sets, as GR-ConvNet-16's shipped file trained)
_SINGLE = ("runs/data/single-s1000", "runs/data/procedural-s2000")
_CLUTTER, _PACKED = "runs/data/procedural-clutter-s3000", "runs/data/procedural-packed-s4000"
_VIEWS = ("runs/data/kinect-topdown-s5000", "runs/data/random-topdown-s6000")


def _data(*folders: str) -> str:
    return " ".join(f"--data {f}" for f in folders)


DATA_OPTIONS = {
    "single": _data(*_SINGLE),
    "clutter": _data(*_SINGLE, _CLUTTER),
    "packed": _data(*_SINGLE, _CLUTTER, _PACKED),
    "single_views": _data(*_SINGLE, *_VIEWS),
    "clutter_views": _data(*_SINGLE, *_VIEWS, _CLUTTER),
    "packed_views": _data(*_SINGLE, *_VIEWS, _CLUTTER, _PACKED),
}


#: train options of the recipes that train in bfloat16 ("Faster training on the CPU", docs/networks.md)
_BF16 = "--precision bfloat16 --channels-last --loader-workers 1"


def _packed_stage(net: str, options: str, init: str, export: str, views: bool = False) -> tuple[str, ...]:
    """``net`` fine-tuned from ``init`` with the packed set added to the three (GG-CNN2's third
    stage), its last epoch exported with ``export`` as its shipped file; ``views``: the two view
    sets added too."""
    o = f" {options}" if options else ""
    key = net.replace("-", "_")
    v = "_views" if views else ""
    return (f"train --net {net} {{packed{v}}}{o} --init {init} --out runs/train/{net}-packed.ckpt "
            f"--epochs {{{key}_packed}} --resume",
            f"export-weights --ckpt runs/train/{net}-packed.ckpt --out graspbench/trained/{net}.pt --pick last{export}")


def _three_stages(net: str, options: str, single_pick: str, views: bool = False) -> tuple[str, ...]:
    """GG-CNN2's three stages for network ``net``: the single-object sets (its ``single_pick``
    epoch exported), then a fine-tune with the clutter set added, then one with the packed set
    added too, the last epoch of each; the third ships as ``graspbench/trained/NET.pt``.
    ``options``: train options of the net's (an input size); ``views``: the two view sets added
    to every stage."""
    o = f" {options}" if options else ""
    key = net.replace("-", "_")
    pick = " --pick last" if single_pick == "last" else ""
    v = "_views" if views else ""
    return (f"train --net {net} {{single{v}}}{o} --out runs/train/{net}.ckpt --epochs {{{key}}} --resume",
            f"export-weights --ckpt runs/train/{net}.ckpt --out runs/train/{net}-single.pt{pick}",
            f"train --net {net} {{clutter{v}}}{o} --init runs/train/{net}-single.pt --out runs/train/{net}-ft.ckpt "
            f"--epochs {{{key}_ft}} --resume",
            f"export-weights --ckpt runs/train/{net}-ft.ckpt --out runs/train/{net}-ft.pt --pick last",
            *_packed_stage(net, options, f"runs/train/{net}-ft.pt", " --view topdown", views))


def _one_stage(net: str, options: str, export: str, out: str | None = None) -> tuple[str, ...]:
    """``net`` trained on the three datasets with ``options``, exported with ``export`` (a
    grasp-map policy's shipped file with ``--view topdown``: trained on the wrist camera's view)
    to ``out`` (default its shipped file)."""
    o = f" {options}" if options else ""
    key = net.replace("-", "_")
    return (f"train --net {net} {{clutter}}{o} --out runs/train/{net}.ckpt --epochs {{{key}}} --resume",
            f"export-weights --ckpt runs/train/{net}.ckpt --out {out or f'graspbench/trained/{net}.pt'}{export}")


def _imported(net: str, source: str, out: str, licence: str) -> tuple[str, ...]:
    return (f"import-weights {{published}}/{source} --net {net} --out graspbench/trained/published/{out} "
            f"--licence {{published}}/{licence}",)


LEARNED_POLICIES: tuple[LearnedPolicyRow, ...] = (
    LearnedPolicyRow("ggcnn", "GG-CNN (Morrison et al. 2018): grasp maps from depth", ("depth",), ("ggcnn",),
                     "ggcnn.pt", "120 px input; the single-object sets, then the clutter set, then the packed set added",
                     # 120 px: its 45 px receptive field then spans a single object; the third stage's 12 epochs
                     # were chosen on seed 1's trials (results/learned/ggcnn-packed-epochs-check.txt)
                     steps=_three_stages("ggcnn", "--input-size 120", "last"),
                     epochs=(("ggcnn", 40), ("ggcnn_ft", 8), ("ggcnn_packed", 12))),
    LearnedPolicyRow("ggcnn2", "GG-CNN2 (Morrison et al. 2020): grasp maps from depth", ("depth",), ("ggcnn2",),
                     "ggcnn2.pt", "its best single-object epoch, then the clutter set, then the packed set added",
                     steps=_three_stages("ggcnn2", "", "best"),
                     epochs=(("ggcnn2", 10), ("ggcnn2_ft", 8), ("ggcnn2_packed", 6))),
    LearnedPolicyRow("grconvnet", "GR-ConvNet (Kumra et al. 2020): grasp maps from RGB-D, the 16-channel network",
                     ("rgb", "depth"), ("grconvnet16", "grconvnet"), "grconvnet16.pt",
                     "16 channels at 112 px input, in GG-CNN's three stages, the two view sets added to each",
                     # 112 px: its angle heads learn nothing at 224 px. The view sets: trial seed 1's check
                     # (results/learned/grconvnet-views-retrain-check.txt)
                     steps=_three_stages("grconvnet16", "--input-size 112", "last", views=True),
                     epochs=(("grconvnet16", 24), ("grconvnet16_ft", 8), ("grconvnet16_packed", 6))),
    LearnedPolicyRow("grasp-dsc", "Grasp-DSC (Duan et al. 2025): GG-CNN2 with depthwise separable convolutions, RGB-D",
                     ("rgb", "depth"), ("grasp-dsc",), "grasp-dsc.pt",
                     "120 px input, the three datasets, bfloat16; its best epoch, float16",
                     # 120 px, as GG-CNN: its angle heads learn nothing at 300 px. Trained 18 epochs (the loss
                     # was not finite from epoch 16); the best validation epoch (9) ships. bfloat16 with
                     # channels-last is not bitwise repeatable: a rebuild gives other weights of this recipe
                     steps=_one_stage("grasp-dsc", f"--input-size 120 {_BF16}", " --half --view topdown"),
                     epochs=(("grasp_dsc", 15),)),
    LearnedPolicyRow("tf-grasp", "TF-Grasp (Wang et al. 2022): a transformer grasp-map network, RGB-D",
                     ("rgb", "depth"), ("tf-grasp",), "tf-grasp.pt",
                     "128 px input, the three datasets, AdamW 5e-4, batch 32, bfloat16; its best epoch, float16",
                     # AdamW at 5e-4 with batches of 32, as its authors' Cornell script; 128 px (a multiple of 32) as
                     # the others' smaller inputs. The best validation epoch (48 of 60) ships, chosen on trial seed 1
                     # (results/learned/tf-grasp-60-epochs-check.txt); bfloat16 with channels-last is not bitwise
                     # repeatable: a rebuild gives other weights of this recipe
                     steps=_one_stage("tf-grasp", f"--lr 5e-4 --input-size 128 --batch-size 32 --optimizer adamw {_BF16}",
                                      " --half --view topdown"),
                     epochs=(("tf_grasp", 60),)),
    LearnedPolicyRow("se-resunet", "SE-ResUNet (Yu et al. 2022): squeeze-and-excitation residual U-Net, RGB-D; "
                     "weights as int8", ("rgb", "depth"), ("se-resunet",), "se-resunet.pt",
                     "112 px input, the three datasets, Adam 1e-3, batch 8, bfloat16; its best epoch fine-tuned "
                     "with the packed set added; its last epoch, int8",
                     # 112 px: at 224 px an epoch took about 1,900 s in float32. The first stage's best validation
                     # epoch (13 of 20), then 6 epochs with the packed set (it had lost on clutter); bfloat16 with
                     # channels-last is not bitwise repeatable: a rebuild gives other weights of this recipe
                     steps=_one_stage("se-resunet", f"--input-size 112 {_BF16}", "", out="runs/train/se-resunet-first.pt")
                     + _packed_stage("se-resunet", f"--input-size 112 {_BF16}", "runs/train/se-resunet-first.pt",
                                     " --int8 --view topdown"),
                     epochs=(("se_resunet", 20), ("se_resunet_packed", 6))),
    LearnedPolicyRow("dcsfc-grasp", "DCSFC-Grasp: deformable convolution and a spatial feature centre, RGB-D",
                     ("rgb", "depth"), ("dcsfc-grasp",), "dcsfc-grasp.pt",
                     "112 px input, the three datasets, Adam 5e-4, bfloat16; its best epoch, float16",
                     # Adam at the paper's initial 5e-4; 112 px: at 224 px its angle heads stayed near chance.
                     # The best validation epoch (15 of 15) ships; bfloat16 with channels-last is not bitwise
                     # repeatable: a rebuild gives other weights of this recipe
                     steps=_one_stage("dcsfc-grasp", f"--lr 5e-4 --input-size 112 {_BF16}", " --half --view topdown"),
                     epochs=(("dcsfc_grasp", 15),)),
    LearnedPolicyRow("sgnet", "SGNet: a context path with DSFormer, a spatial path and one-way fusion, RGB-D",
                     ("rgb", "depth"), ("sgnet",), "sgnet.pt",
                     "112 px input, the three datasets, Adam 1e-3, batch 16, bfloat16; its best epoch, float16",
                     # Adam at the paper's 1e-3 with its batch of 16; 112 px, as GR-ConvNet: at 224 px its angle
                     # heads stayed near chance. The best validation epoch (37 of 40; trial seed 1's check,
                     # results/learned/sgnet-40-epochs-check.txt) ships; bfloat16 with channels-last is not
                     # bitwise repeatable: a rebuild gives other weights of this recipe
                     steps=_one_stage("sgnet", f"--batch-size 16 --input-size 112 {_BF16}", " --half --view topdown"),
                     epochs=(("sgnet", 40),)),
    LearnedPolicyRow("cascaded-angle", "Cascaded R-FCN + Angle-Net: grasp regions with coarse angle classes, refined "
                     "by Angle-Net, RGB-D", ("rgb", "depth"), ("cascade-detector",), "cascade-detector.pt",
                     "the detector's last epoch and Angle-Net's best (angle-net.pt), each on the three datasets",
                     cls="CascadedAnglePolicy",
                     # the detector's last epoch ships (its validation sees no clutter), Angle-Net's best one
                     steps=_one_stage("cascade-detector", "", " --pick last --view topdown") + _one_stage("angle-net", "", ""),
                     epochs=(("cascade_detector", 10), ("angle_net", 40))),
    LearnedPolicyRow("rgbd-fusion", "RGB-D fusion system: object detector and grasp maps in one pass, then grasp "
                     "selection and pose refinement", ("rgb", "depth"), ("rgbd-fusion",), "rgbd-fusion.pt",
                     "the three datasets; its last epoch", cls="FusionPolicy",
                     # its last epoch ships (its validation has no clutter)
                     steps=_one_stage("rgbd-fusion", "", " --pick last --view topdown"), epochs=(("rgbd_fusion", 10),)),
    # The networks' authors' own Cornell weights, imported (graspbench import-weights; make published-weights)
    LearnedPolicyRow("ggcnn-cornell", "GG-CNN with its authors' Cornell weights (imported), depth at native resolution",
                     ("depth",), ("ggcnn",), "published/ggcnn-cornell.pt",
                     "imported from the authors' ggcnn_epoch_23_cornell_statedict.pt",
                     steps=_imported("ggcnn", "ggcnn_epoch_23_cornell_statedict.pt", "ggcnn-cornell.pt",
                                     "LICENSE-ggcnn.txt")),
    LearnedPolicyRow("ggcnn2-cornell", "GG-CNN2 with its authors' Cornell weights (imported), depth at native resolution",
                     ("depth",), ("ggcnn2",), "published/ggcnn2-cornell.pt",
                     "imported from the authors' ggcnn2_epoch_50_cornell_statedict.pt",
                     steps=_imported("ggcnn2", "ggcnn2_epoch_50_cornell_statedict.pt", "ggcnn2-cornell.pt",
                                     "LICENSE-ggcnn.txt")),
    LearnedPolicyRow("grconvnet-cornell", "GR-ConvNet (16 channels) with its authors' Cornell RGB-D weights "
                     "(imported), at native resolution", ("rgb", "depth"), ("grconvnet16", "grconvnet"),
                     "published/grconvnet-cornell.pt",
                     "imported from the authors' grconvnet3_cornell_rgbd_ch16_epoch_30_iou_0.97",
                     steps=_imported("grconvnet", "grconvnet3_cornell_rgbd_ch16_epoch_30_iou_0.97", "grconvnet-cornell.pt",
                                     "LICENSE-grconvnet.txt")),
)


class RecipeError(ValueError):
    """A bad epoch override or an unknown policy given to :func:`weights_steps`."""


def weights_steps(policies: tuple[str, ...] | list[str] | None = None, epochs: dict[str, int] | None = None,
                  published: str = "../shared/published-weights") -> list[str]:
    """The ``graspbench`` command lines that make the weights of ``policies`` (default: every
    row), in order: the imported ones, then the datasets the chosen rows train on, then each
    trained row's steps. ``epochs`` overrides the rows' epoch counts by name."""
    rows = list(LEARNED_POLICIES) if not policies else [learned_row(p) for p in dict.fromkeys(policies)]
    counts = {k: v for r in LEARNED_POLICIES for k, v in r.epochs}
    for k, v in (epochs or {}).items():
        if k not in counts:
            raise RecipeError(f"unknown epoch count {k!r}; known: {', '.join(counts)}")
        if not isinstance(v, int) or v < 1:
            raise RecipeError(f"epochs {k} must be an integer >= 1, got {v!r}")
        counts[k] = v
    fill = {**DATA_OPTIONS, **counts, "published": shlex.quote(published)}  # a folder name with spaces
    out = [step.format(**fill) for r in rows if not r.needs_data for step in r.steps]
    trains = [step.format(**fill) for r in rows if r.needs_data for step in r.steps]
    used = set().union(*(_option(step, "--data") for step in trains))
    out += [d for d in DATASETS if _option(d, "--out") <= used]  # the ones the chosen rows train on, in order
    return out + trains


def _option(step: str, flag: str) -> set[str]:
    """The values of ``flag`` in the command line ``step``."""
    argv = shlex.split(step)
    return {v for f, v in zip(argv, argv[1:]) if f == flag}


def learned_row(name: str) -> LearnedPolicyRow:
    """The row of the learned policy ``name`` (KeyError if none)."""
    for row in LEARNED_POLICIES:
        if row.name == name:
            return row
    raise KeyError(name)


def class_name(row: LearnedPolicyRow) -> str:
    """The name of the row's policy class in :mod:`graspbench.policies.learned`."""
    return row.cls or "".join(part.capitalize() for part in row.name.replace("_", "-").split("-")) + "Policy"
