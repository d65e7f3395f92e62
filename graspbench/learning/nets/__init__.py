"""Learned grasp-map networks (GG-CNN, GG-CNN2, GR-ConvNet and the source papers' networks: Grasp-DSC,
DCSFC-Grasp, SE-ResUNet, TF-Grasp, SGNet, Weng et al.'s cascade, the RGB-D fusion paper's fusion network).

Needs torch (``pip install 'graspbench[learned]'``).

One module per network, each a :class:`GraspNet` with a declared :class:`InputSpec`; the
registry (:func:`available_nets`, :func:`net_info`, :func:`build_net`) names them. The torch-free
parts live outside this package so evaluation code can use them without torch:
:mod:`graspbench.learning.grasp_maps` (inputs, targets, post-processing) and :mod:`graspbench.learning.rectangles`
(rectangle geometry and the rectangle metric). Importing this package without torch raises
:class:`~graspbench.errors.TorchMissing` (a GraspbenchError and an ImportError) in one line.
"""

from __future__ import annotations

from graspbench.errors import require_torch

require_torch("the learned networks need torch")

from graspbench.learning.nets.base import GraspNet, InputSpec, NetInputError, fold_batchnorm, grasp_loss  # noqa: E402
from graspbench.learning.nets.dcsfc import DCSFCGrasp  # noqa: E402
from graspbench.learning.nets.fusion_grasp import FusionGrasp  # noqa: E402
from graspbench.learning.nets.ggcnn import GGCNN  # noqa: E402
from graspbench.learning.nets.ggcnn2 import GGCNN2  # noqa: E402
from graspbench.learning.nets.grasp_dsc import GraspDSC  # noqa: E402
from graspbench.learning.nets.grconvnet import GRConvNet  # noqa: E402
from graspbench.learning.nets.registry import (NetInfo, UnknownNet, available_nets, build_net, net_info,  # noqa: E402
                                               nets_table)
from graspbench.learning.nets.se_resunet import SEResUNet  # noqa: E402
from graspbench.learning.nets.sgnet import SGNet  # noqa: E402
from graspbench.learning.nets.tf_grasp import TFGrasp  # noqa: E402
from graspbench.learning.nets.timing import time_inference, time_training_step  # noqa: E402

__all__ = ["DCSFCGrasp", "FusionGrasp", "GGCNN", "GGCNN2", "GRConvNet", "GraspDSC", "GraspNet", "InputSpec", "NetInfo",
           "NetInputError", "SEResUNet", "SGNet", "TFGrasp", "UnknownNet", "available_nets", "build_net",
           "fold_batchnorm", "grasp_loss", "net_info", "nets_table", "time_inference", "time_training_step"]
