"""The networks by name, with their declared parameter counts, input channels and input sizes."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from graspbench.renamed import renamed_hint
from graspbench.errors import GraspbenchError
from graspbench.learning.nets.angle_net import AngleNet
from graspbench.learning.nets.base import GraspNet, receptive_field_px
from graspbench.learning.nets.cascade_detector import CascadeDetector
from graspbench.learning.nets.dcsfc import DCSFCGrasp
from graspbench.learning.nets.fusion_grasp import FusionGrasp
from graspbench.learning.nets.ggcnn import GGCNN
from graspbench.learning.nets.ggcnn2 import GGCNN2
from graspbench.learning.nets.grasp_dsc import GraspDSC
from graspbench.learning.nets.grconvnet import GRConvNet
from graspbench.learning.nets.se_resunet import SEResUNet
from graspbench.learning.nets.sgnet import SGNet
from graspbench.learning.nets.tf_grasp import TFGrasp


class UnknownNet(GraspbenchError, KeyError):
    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


@dataclass(frozen=True)
class NetInfo:
    """``parameters``: the built network's count (tests assert it exactly); ``paper_parameters``:
    the count its paper or the reference states (None where none is stated), shown beside it."""

    name: str
    cls: type[GraspNet] | type[AngleNet]
    parameters: int
    channels: str
    input_size: int
    description: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    paper_parameters: int | None = None

    def build(self, **overrides) -> GraspNet:
        net = self.cls(**{"channels": self.channels, "size": self.input_size, **self.kwargs, **overrides})
        if isinstance(net, GraspNet):
            net.design_size = self.input_size  # built at another size, its peaks keep this size's spacing
        return net


_NETS = {n.name: n for n in (
    NetInfo("ggcnn", GGCNN, 62_420, "depth", 300, "GG-CNN (Morrison et al. 2018)", paper_parameters=62_420),
    NetInfo("ggcnn2", GGCNN2, 66_676, "depth", 300, "GG-CNN2 (Morrison et al. 2020)", paper_parameters=66_676),
    NetInfo("grconvnet", GRConvNet, 1_900_900, "rgbd", 224, "GR-ConvNet, 32 channels (Kumra et al. 2020)",
            {"channel_size": 32}, paper_parameters=1_900_900),
    NetInfo("grconvnet16", GRConvNet, 479_156, "rgbd", 224, "GR-ConvNet, 16 channels (Kumra et al. 2020)",
            {"channel_size": 16}, paper_parameters=479_156),
    NetInfo("grasp-dsc", GraspDSC, 36_388, "rgbd", 300,
            "Grasp-DSC (Duan et al. 2025)"),
    NetInfo("dcsfc-grasp", DCSFCGrasp, 3_033_750, "rgbd", 224,
            "DCSFC-Grasp (Biomimetics 2023)", {"channel_size": 32}),
    NetInfo("se-resunet", SEResUNet, 16_318_308, "rgbd", 224, "SE-ResUNet, 32 channels (Yu et al. 2022)",
            {"channel_size": 32}, paper_parameters=16_400_000),  # about 16.4 M, counted from the released code
    NetInfo("tf-grasp", TFGrasp, 6_812_108, "rgbd", 224, "TF-Grasp, Swin-UNet C 48 (Wang et al. 2022)",
            paper_parameters=6_810_000),  # about 6.81 M, counted from the released configuration
    NetInfo("sgnet", SGNet, 1_118_144, "rgbd", 224, "SGNet, context + spatial paths (the SGNet paper)",
            paper_parameters=1_072_180),  # the seed's Table 3
    NetInfo("cascade-detector", CascadeDetector, 72_501, "rgbd", 300,
            "Weng et al.'s coarse stage: dense grasp-region detector, 4 angle classes (GG-CNN2 layout)"),
    NetInfo("angle-net", AngleNet, 2_202_929, "rgbd", 300,
            "Weng et al.'s Angle-Net: the grasp angle from a 32 x 32 patch of the 300 px frame"),
    NetInfo("rgbd-fusion", FusionGrasp, 396_761, "rgbd", 224,
            "the RGB-D fusion paper's network: object centres + grasp maps, early/late fusion, cross-modal attention"),
)}


def available_nets() -> list[str]:
    return list(_NETS)


def net_info(name: str) -> NetInfo:
    try:
        return _NETS[name]
    except KeyError:
        raise UnknownNet(f"unknown network {name!r}{renamed_hint(name)}; known: {', '.join(_NETS)}") from None


def build_net(name: str, **overrides) -> GraspNet:
    """A freshly initialised network (train mode); ``overrides`` go to its constructor (channels, size, ...)."""
    return net_info(name).build(**overrides)


def nets_table(receptive_field: bool = False) -> list[dict[str, Any]]:
    """One row per network: name, parameters (counted on a built network), paper_parameters (the
    stated count or None), channels, in_channels, input_size, description; with
    ``receptive_field`` also receptive_field_px (:func:`graspbench.learning.nets.base.receptive_field_px`
    at the design size; None for a network that predicts no grasp maps)."""
    rows = []
    for info in _NETS.values():
        net = info.build()
        rows.append({"name": info.name, "parameters": net.parameter_count(),
                     "paper_parameters": info.paper_parameters, "channels": info.channels,
                     "in_channels": net.spec.in_channels, "input_size": info.input_size,
                     "description": info.description})
        if receptive_field:
            maps = getattr(net, "family", "maps") == "maps"
            rows[-1]["receptive_field_px"] = receptive_field_px(net) if maps else None
    return rows
