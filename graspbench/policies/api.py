"""The policy API: what a grasp policy receives and what it returns.

A policy is a class with ``predict(observation) -> list[Grasp]`` (best first). graspbench
executes the first candidate it can reach; the rest are fall-backs. ``predict_batch`` (optional)
predicts several observations in one call; the learned networks implement it.

Grasp conventions
-----------------
ImageGrasp (planar, top-down, as GG-CNN / GR-ConvNet / Grasp-DSC predict them):
  ``u, v``      grasp centre in pixels (column, row) of the observation's image;
  ``angle``     rotation of the jaw closing axis in the image plane, radians, measured from the
                image +u axis towards +v (clockwise on screen); angle and angle + pi are the same grasp;
  ``width_px``  jaw opening in pixels along the closing axis;
  ``quality``   confidence in [0, 1].
PoseGrasp (6-DoF):
  ``T_world_tcp`` 4x4 pose of the gripper's TCP frame in the world: z is the approach direction
                (pointing from the gripper into the object), x is the closing axis, y = z cross x;
  ``width_m``   jaw opening in metres; ``quality`` in [0, 1].
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import ClassVar, Sequence, Union

import numpy as np

from graspbench.observation import Observation


@dataclass(frozen=True)
class ImageGrasp:
    u: float
    v: float
    angle: float
    width_px: float
    quality: float = 1.0


@dataclass(frozen=True)
class PoseGrasp:
    T_world_tcp: np.ndarray
    width_m: float
    quality: float = 1.0


Grasp = Union[ImageGrasp, PoseGrasp]


class Policy(abc.ABC):
    """Base class for grasp policies.

    Class attributes a policy may override:
      ``name``               the name used in records and tables;
      ``inputs``             which image channels it reads ({"depth"}, {"rgb"}, or both);
      ``needs_ground_truth`` True only for privileged policies (the oracle); graspbench fills
                             ``Observation.ground_truth`` only for them;
      ``summary``            one line on what it is (``graspbench policies --markdown`` lists it).
    """

    name: ClassVar[str] = "policy"
    summary: ClassVar[str] = ""
    inputs: ClassVar[frozenset[str]] = frozenset({"depth"})
    needs_ground_truth: ClassVar[bool] = False

    def reset(self, seed: int) -> None:  # noqa: B027 - optional hook
        """Called before every trial with a seed derived from the trial seed."""

    @abc.abstractmethod
    def predict(self, observation: Observation) -> list[Grasp]:
        """Ranked grasp candidates, best first; an empty list means "nothing to grasp"."""

    def predict_batch(self, observations: Sequence[Observation]) -> list[list[Grasp]]:
        """``predict`` of each observation, in order. A policy that is cheaper per image in a batch
        (a network) overrides this with one batched call whose results equal ``predict``'s (to
        float rounding); :func:`batches` tells whether a policy does."""
        return [self.predict(o) for o in observations]


def batches(policy: Policy) -> bool:
    """Whether ``policy`` implements its own :meth:`Policy.predict_batch` (not the one-by-one default)."""
    return type(policy).predict_batch is not Policy.predict_batch
