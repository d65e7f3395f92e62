"""A built world: the compiled MuJoCo model, its state, and where the arm, hand and objects are in it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from graspbench.world.spec import TABLE_HEIGHT, SceneSpec

if TYPE_CHECKING:
    from graspbench.objects.library import ObjectModel


@dataclass
class PlacedObject:
    model: ObjectModel
    body: str
    body_id: int = -1
    qpos_adr: int = -1
    geom_ids: tuple[int, ...] = ()
    removed: bool = False  # taken off the table in a clutter-removal round


@dataclass
class World:
    """A compiled, settled scene: the model, its state and where the arm, hand and objects are in it.

    It holds nothing about any one grasp attempt: observations, targets and outcomes are passed
    and returned explicitly (``capture.observe``, ``grasp.execute_grasp``). ``home_q`` and the
    ``arm_*`` indices are those of the joints that carry the hand: the arm's, or the gantry's
    in the labeller's free-hand world (``free_hand.free_hand_world``).
    """

    spec: SceneSpec
    seed: int
    model: mujoco.MjModel
    data: mujoco.MjData
    objects: list[PlacedObject]
    home_q: np.ndarray
    arm_qpos_adr: np.ndarray
    arm_dof_adr: np.ndarray
    arm_actuators: np.ndarray
    finger_actuators: np.ndarray
    finger_qpos_adr: np.ndarray
    layout_tries: int = 1
    settle_time_s: float = 0.0

    @property
    def table_height(self) -> float:
        return TABLE_HEIGHT

    def object_poses(self) -> list[dict]:
        out = []
        for ob in self.objects:
            q = self.data.qpos[ob.qpos_adr: ob.qpos_adr + 7]
            out.append({"name": ob.model.name, "category": ob.model.category,
                        "position": [round(float(x), 6) for x in q[:3]],
                        "quat_wxyz": [round(float(x), 6) for x in q[3:]]})
        return out
