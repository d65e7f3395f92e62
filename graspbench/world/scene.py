"""Scenes: an arm with the gripper, a table, a camera and objects, laid out from a seed and settled.

``build_world(spec, seed)`` turns a :class:`~graspbench.world.spec.SceneSpec` into a settled
MuJoCo ``World``. Every random choice comes from ``numpy.random.SeedSequence(seed)``, so the
same (spec, seed) gives a bit-identical settled state on every run. The model is composed by
:mod:`graspbench.world.compose`, laid out by :mod:`graspbench.world.layout` and settled and
checked by :mod:`graspbench.world.settle`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np

from graspbench.world.gripper import finger_target_for_width
from graspbench.world.arm_model import home_configuration
from graspbench.world.compose import compile_world
from graspbench.world.layout import choose_objects, sample_layout
from graspbench.world.settle import check_graspable, check_valid, settle
from graspbench.world.state import PlacedObject, World
from graspbench.world.spec import SceneError, SceneSpec, validate_spec

if TYPE_CHECKING:
    from graspbench.objects.library import ObjectModel


def bind_world(spec: SceneSpec, model: mujoco.MjModel, data: mujoco.MjData, objects: list[ObjectModel], seed: int,
               joints: tuple[str, ...] | None = None, home_q: np.ndarray | None = None) -> World:
    """The ``World`` of a compiled scene: objects ``obj0``.., the joints that carry the hand and
    their servos (named ``joints``, each actuator named as its joint; None: the suite's arm) and
    their home pose (rad or m; None: the arm's ``home_configuration``)."""
    joint_names = spec.arm_spec().joint_names if joints is None else tuple(joints)
    placed = []
    for i, ob in enumerate(objects):
        b = model.body(f"obj{i}")
        jnt = model.jnt_qposadr[model.body_jntadr[b.id]]
        geoms = tuple(g for g in range(model.ngeom) if model.geom_bodyid[g] == b.id)
        placed.append(PlacedObject(ob, f"obj{i}", b.id, int(jnt), geoms))
    jids = [model.joint(n).id for n in joint_names]
    return World(
        spec=spec, seed=seed, model=model, data=data, objects=placed,
        home_q=home_configuration(spec) if home_q is None else np.asarray(home_q, dtype=float),
        arm_qpos_adr=np.array([model.jnt_qposadr[j] for j in jids]),
        arm_dof_adr=np.array([model.jnt_dofadr[j] for j in jids]),
        arm_actuators=np.array([model.actuator(n).id for n in joint_names]),
        finger_actuators=np.array([model.actuator(f"finger_{s}").id for s in ("left", "right")]),
        finger_qpos_adr=np.array([model.jnt_qposadr[model.joint(f"finger_{s}").id] for s in ("left", "right")]),
    )


def robot_geoms(world: World) -> np.ndarray:
    """Per geom of the world's model, whether it belongs to the robot: a body that is neither
    the world body (table, floor) nor an object."""
    body = world.model.geom_bodyid
    return (body != 0) & ~np.isin(body, [ob.body_id for ob in world.objects])


def set_arm_home(world: World, opening_m: float | None = None) -> None:
    d = world.data
    d.qpos[world.arm_qpos_adr] = world.home_q
    d.ctrl[world.arm_actuators] = world.home_q
    width = world.spec.gripper.stroke_m if opening_m is None else opening_m
    d.ctrl[world.finger_actuators] = finger_target_for_width(width, world.spec.gripper)
    d.qpos[world.finger_qpos_adr] = d.ctrl[world.finger_actuators]


def build_world(spec: SceneSpec, seed: int) -> World:
    """Lay out, compile and settle a scene; resample (deterministically) until it is valid."""
    validate_spec(spec)
    root = np.random.SeedSequence(seed)
    choice_ss, *layout_ss = root.spawn(1 + spec.max_layout_tries)
    choice_rng = np.random.default_rng(choice_ss)
    objects = choose_objects(spec, choice_rng)
    last_reason = ""
    redraw = False
    for attempt, ss in enumerate(layout_ss, start=1):
        if redraw or (attempt > 1 and (attempt - 1) % 5 == 0):
            objects = choose_objects(spec, choice_rng)  # these objects would not fit, or lie too wide: draw others
            redraw = False
        rng = np.random.default_rng(ss)
        try:
            placements = sample_layout(spec, objects, rng)
        except SceneError as exc:
            last_reason = str(exc)
            continue
        world = world_from_placements(spec, placements, seed)
        ok, reason = check_valid(world)
        if ok:
            ok, reason = check_graspable(world)  # a suite that keeps only graspable (or too wide) scenes
            redraw = not ok
        if ok:
            world.layout_tries = attempt
            return world
        last_reason = reason
    raise SceneError(f"no valid layout for seed {seed} in {spec.max_layout_tries} tries: {last_reason}")


def world_from_placements(spec: SceneSpec, placements, seed: int = 0) -> World:
    """Compile a scene from explicit (object, position, quat wxyz) placements and settle it.

    ``build_world`` samples the placements from a seed; tests and controlled experiments
    (a 3 kg object, a grasp beside an object) place objects by hand with this.
    """
    walls = spec.workspace_edge * 0.8 if spec.layout == "pile" else None
    model = compile_world(spec, placements, walls)
    data = mujoco.MjData(model)
    world = bind_world(spec, model, data, [p[0] for p in placements], seed)
    set_arm_home(world)
    mujoco.mj_forward(model, data)
    world.settle_time_s = settle(world, walls=walls is not None)
    return world
