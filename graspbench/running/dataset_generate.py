"""``graspbench dataset generate``: grasp labels from simulated grasps in the trials' own physics.

For each scene k of a run with base seed S (scene seed ``runner.trial_seed(S, k)``, the scene
trial k of ``graspbench run`` meets):

1. ``scene.build_world(suite.scene, seed)`` builds and settles the scene exactly as a trial
   does; ``capture.observe`` renders the suite's camera (RGB and depth) with the suite's depth
   noise drawn from the trial's own noise generator (``run.trial_seeds(seed)``), so the
   stored images are the first observation a policy gets in that trial.
2. Candidates are sampled on the true geometry (``sample_candidates``): top-down antipodal
   pad placements on each object's interior point cloud (``policies.oracle.object_points``),
   ``candidates_per_object`` per object, with closing-axis yaws stratified over [0, pi), the
   closing line through the centre of mass or offset across the object (some beside it), the
   jaw centred on the material under the pads (some shifted), and openings from 0.5 to 1.25
   times the material's extent along the closing axis, so the candidates include deliberately
   poor grasps (fingers landing on the object, off-centre, missing) that label as negatives.
3. Each candidate becomes an image-plane rectangle (``candidate_to_image``): centre (u, v) =
   the projection of the grasp centre on the object's top, angle = the image direction of the
   closing axis (from +u towards +v, as ``ImageGrasp``), opening px = the jaw opening before
   the trial's width margin projected at that point (``ImageGrasp.width_px``; the opening
   commanded is ``to_world``'s, this plus ``width_margin_m``, at most the stroke, exactly as a
   policy's prediction would be), jaw px = the pad width projected there. A candidate is kept only if its centre and the four ends of its
   rectangle's axes lie inside the image.
4. Labelling: the rectangle (angle wrapped as stored) is turned into the world target by
   ``targets.to_world`` on the noisy observation with the suite's trial parameters, i.e.
   exactly the target a trial would execute if a policy returned this rectangle. Before every
   candidate the settled scene state is restored (``mj_setState`` of the full
   ``mjSTATE_INTEGRATION`` state captured right after the observation: qpos, qvel, act,
   controls, warm start, time; then ``mj_forward``). ``grasp.plan_grasp`` plans it with the
   arm's mink IK from home (no IK solution: a negative, as the trial's ``unreachable``), and
   ``grasp.execute_grasp(..., stop_after="hold")`` drives the real arm and the same gripper
   through approach, close, lift and hold, stopping once success is decided (no place or
   return home, which cannot change the verdict). The label is ``outcome.success``, the
   trials' own decision (``success.judge_hold``). Nothing is welded or attached to an object.
   A rectangle that ``to_world`` rejects (no depth under it) is dropped.
   With ``hand="free"`` (``--hand free``) step 4 runs in ``free_hand.free_hand_world``'s copy of
   the settled scene, the gripper on a gantry and no arm: ``free_hand.plan_free_grasp`` (closed
   form), the hand placed at the pre-grasp (a hand that starts inside anything is a negative,
   ``start_contact``), then ``execute_grasp(..., start="pregrasp", stop_after="hold")``.
5. The scene is written with ``dataset.DatasetWriter``: RGB, depth, K, T_world_camera, the
   labels, the object names, the seed and its split.

Object-wise split: every object of the suite's object set is train, val or test (``--split-
objects``, or ``default_split``: a fixed, seeded choice of one test and one val object per
category of the set). A scene's split is the split of its objects; a scene mixing objects of
two splits is skipped (counted, and listed with its reason in the metadata's ``skipped``, as is
a seed with no valid scene layout). dataset.json records the suite,
the base seed, the split and how the labels were made.

Deterministic per seed: a scene's labels depend only on (suite, seed, candidates_per_object, hand,
view, camera pose),
whatever the number of workers (each scene is labelled in one process; scenes are written in
seed order). Resumable: scenes already in the dataset are skipped; a stop (Ctrl-C) completes
the open shard first.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import time
import warnings
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from graspbench.errors import GraspbenchError
from graspbench.policies.api import ImageGrasp, Policy

DEFAULT_CANDIDATES_PER_OBJECT = 32
DEFAULT_SCENES_PER_SHARD = 16
DEFAULT_SPLIT_SEED = 20240607  # fixes which objects the default split holds out
HANDS = ("arm", "free")  # what labels: the suite's arm from home, or the free-floating hand (free_hand.py)
#: What the stored images are: the suite's camera image, or its re-projection into the virtual
#: top-down training view (:func:`graspbench.learning.virtual_view.topdown_observation`), the
#: image a ``view=topdown`` policy's network sees.
VIEWS = ("camera", "topdown")
#: Where the camera is: the suite's own, or a fixed camera at a random pose per scene
#: (:func:`random_camera_offset`).
CAMERA_POSES = ("suite", "random")
#: The random camera poses: height above the table (m) and tilt from the vertical (deg) drawn
#: uniformly in these ranges, the direction from the workspace centre uniform over the circle.
#: (A camera straight above has no defined image up for a looking-at camera; 3 deg is the least.)
RANDOM_CAMERA_HEIGHT_M = (0.45, 0.75)
RANDOM_CAMERA_TILT_DEG = (3.0, 35.0)
_COMMON = ("execute_grasp stages approach, close, lift, hold (stop_after='hold'; no place/return); success = the "
           "trial's judge_hold; the settled mjSTATE_INTEGRATION state restored before every candidate; target = "
           "to_world(label) on the noisy observation")
LABELLING = {
    "arm": "arm + mink IK (plan_grasp from home) and the suite's gripper, " + _COMMON,
    "free": ("free-floating hand: the suite's gripper on a gantry (x, y, z slides, yaw hinge; free_hand.py) in a "
             "world of the settled objects, no arm, placed at the pre-grasp (start='pregrasp'; a hand starting "
             "inside anything labels a negative), " + _COMMON),
}


class GenerateError(GraspbenchError, ValueError):
    """Bad input to ``dataset generate`` (a split naming unknown objects, a dataset of another run, ...)."""


# ----------------------------------------------------------------------------- split

def default_split(library: dict, seed: int = DEFAULT_SPLIT_SEED) -> dict[str, list[str]]:
    """Object-wise split of an object set: per category (sorted names, a seeded shuffle), one
    object to test and, where the category has at least 4, one to val; the rest train."""
    rng = np.random.default_rng(seed)
    by_cat: dict[str, list[str]] = {}
    for name in sorted(library):
        by_cat.setdefault(str(library[name].category), []).append(name)
    out: dict[str, list[str]] = {"train": [], "val": [], "test": []}
    for cat in sorted(by_cat):
        names = [by_cat[cat][i] for i in rng.permutation(len(by_cat[cat]))]
        if len(names) >= 2:
            out["test"].append(names.pop(0))
        if len(names) >= 3:
            out["val"].append(names.pop(0))
        out["train"].extend(names)
    return {k: sorted(v) for k, v in out.items()}


def parse_split_objects(text: str, library: dict) -> dict[str, list[str]]:
    """``"test=a,b;val=c"`` -> a split of ``library``: the named objects to those splits, every
    other object to train. Unknown names and splits are a GenerateError."""
    import difflib

    out: dict[str, list[str]] = {"train": [], "val": [], "test": []}
    named: dict[str, str] = {}
    for part in (p.strip() for p in str(text).split(";")):
        if not part:
            continue
        key, sep, names = part.partition("=")
        key = key.strip()
        if not sep or key not in ("train", "val", "test"):
            raise GenerateError(f"--split-objects: expected 'test=NAME,...;val=NAME,...', got {part!r}")
        for n in (x.strip() for x in names.split(",")):
            if not n:
                continue
            if n not in library:
                close = difflib.get_close_matches(n, list(library), n=3, cutoff=0.6)
                hint = f" (did you mean {', '.join(close)}?)" if close else ""
                raise GenerateError(f"--split-objects: unknown object {n!r}{hint}")
            if named.get(n, key) != key:
                raise GenerateError(f"--split-objects: object {n!r} is in both the {named[n]} and the {key} split")
            named[n] = key
    for n in sorted(library):
        out[named.get(n, "train")].append(n)
    return out


def scene_split(objects: list[str], assigned: dict[str, str]) -> str | None:
    """The split of a scene whose objects are ``objects`` (None when they span two splits)."""
    splits = {assigned.get(o, "train") for o in objects}
    return splits.pop() if len(splits) == 1 else None


# ----------------------------------------------------------------------------- candidates

@dataclass(frozen=True)
class Candidate:
    """A top-down grasp on the true geometry (world frame, metres): the jaw centre on the top
    of the material under the pads, the closing axis (unit, horizontal) and the opening before
    the trial's width margin. ``object`` is the index of the object it was sampled on."""

    centre: np.ndarray
    axis: np.ndarray
    opening_m: float
    object: int


def sample_candidates(obs, gripper, params, rng: np.random.Generator, per_object: int) -> list[Candidate]:
    """``per_object`` candidates on every object of ``obs.ground_truth`` (rules in the module
    docstring); deterministic for a given ``rng`` state."""
    from graspbench.policies.oracle import object_points
    from graspbench.transforms import quat_to_mat

    table = float(obs.table_height)
    pad_w, pad_h = gripper.pad_width_m, gripper.pad_height_m
    out: list[Candidate] = []
    for idx, ob in enumerate(obs.ground_truth or ()):
        pts = object_points(ob.parts) @ quat_to_mat(ob.quat_wxyz).T + ob.position
        com = pts.mean(0)
        xy = pts[:, :2] - com[:2]
        yaws = (np.arange(per_object) + rng.uniform(size=per_object)) * math.pi / per_object
        for yaw in yaws[rng.permutation(per_object)]:
            x = np.array([math.cos(yaw), math.sin(yaw)])
            y = np.array([-x[1], x[0]])
            px, py = xy @ x, xy @ y
            r = rng.uniform()
            if r < 0.35:
                off = 0.0
            elif r < 0.9:
                off = float(rng.uniform(py.min(), py.max()))
            else:  # beside the object: a miss
                side = 1.0 if rng.uniform() < 0.5 else -1.0
                off = float(side * (max(-py.min(), py.max()) + rng.uniform(0.2, 1.0) * pad_w))
            in_line = np.abs(py - off) < pad_w / 2
            if in_line.sum() >= 5:
                top = float(pts[in_line, 2].max())
                z = max(top - min(params.grasp_depth_m, 0.5 * (top - table)),
                        table + gripper.fingertip_below_tcp_m + 0.002)
                column = in_line & (pts[:, 2] >= z - pad_h / 2)
                sel = px[column] if column.any() else px[in_line]
                lo, hi = float(sel.min()), float(sel.max())
            else:
                top, lo, hi = table, -0.015, 0.015
            extent = hi - lo
            mid = 0.5 * (lo + hi)
            if rng.uniform() < 0.25:
                mid += float(rng.uniform(-0.35, 0.35)) * max(extent, 0.02)
            opening = max(extent * float(rng.uniform(0.5, 1.25)), 0.005)
            centre_xy = com[:2] + x * mid + y * off
            out.append(Candidate(np.array([centre_xy[0], centre_xy[1], top]), np.array([x[0], x[1], 0.0]),
                                 float(opening), idx))
    return out


def candidate_to_image(c: Candidate, obs, pad_width_m: float) -> tuple[float, float, float, float, float] | None:
    """(u, v, angle, opening px, jaw px) of a candidate in ``obs``'s image (angle wrapped to
    [-pi/2, pi/2) as the dataset stores it), or None when it is not wholly in view."""
    from graspbench.learning.dataset import wrap_angle
    from graspbench.observation import project

    y = np.array([-c.axis[1], c.axis[0], 0.0])
    pts = np.stack([c.centre, c.centre - 0.5 * c.opening_m * c.axis, c.centre + 0.5 * c.opening_m * c.axis,
                    c.centre - 0.5 * pad_width_m * y, c.centre + 0.5 * pad_width_m * y])
    uvd = project(obs.K, obs.T_world_camera, pts)
    if np.any(uvd[:, 2] <= 0) or not np.all(np.isfinite(uvd)):
        return None
    h, w = obs.depth.shape[:2]
    uv = uvd[:, :2]
    if np.any(uv < -0.5) or np.any(uv[:, 0] >= w - 0.5) or np.any(uv[:, 1] >= h - 0.5):
        return None
    du, dv = uv[2] - uv[1]
    angle = wrap_angle(math.atan2(dv, du))
    opening_px = float(np.linalg.norm(uv[2] - uv[1]))
    jaw_px = float(np.linalg.norm(uv[4] - uv[3]))
    return float(uv[0, 0]), float(uv[0, 1]), angle, opening_px, jaw_px


# ----------------------------------------------------------------------------- one scene

@dataclass
class SceneLabels:
    """What labelling one scene gave (``skipped`` names why it was not labelled, else "")."""

    index: int
    seed: int
    objects: list[str]
    split: str | None
    skipped: str = ""
    rgb: np.ndarray | None = None
    depth: np.ndarray | None = None
    K: np.ndarray | None = None
    T_world_camera: np.ndarray | None = None
    grasps: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    failures: dict[str, int] = field(default_factory=dict)
    sampled: int = 0
    dropped: int = 0  # out of view, or no depth under the rectangle
    times: dict[str, float] = field(default_factory=dict)


@functools.lru_cache(maxsize=8)
def _suite(name: str):
    import multiprocessing

    from graspbench.world.suite import load_suite

    if multiprocessing.parent_process() is None:
        return load_suite(name)
    with warnings.catch_warnings():  # a labelling worker: the parent loaded it first and showed its warnings
        warnings.simplefilter("ignore")
        return load_suite(name)


def _candidate_rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), 0x6E17]))


def random_camera_offset(seed: int) -> tuple[float, float, float]:
    """Scene ``seed``'s random camera (``camera_pose="random"``): its position relative to the
    workspace centre on the table (m; ``SceneSpec.fixed_camera_offset``, the camera looking at
    that centre), drawn from its own stream of the scene seed within :data:`RANDOM_CAMERA_HEIGHT_M`
    and :data:`RANDOM_CAMERA_TILT_DEG`."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xCA3E]))
    h = float(rng.uniform(*RANDOM_CAMERA_HEIGHT_M))
    tilt = math.radians(float(rng.uniform(*RANDOM_CAMERA_TILT_DEG)))
    az = float(rng.uniform(0.0, 2.0 * math.pi))
    r = h * math.tan(tilt)
    return (round(r * math.cos(az), 6), round(r * math.sin(az), 6), round(h, 6))


def scene_spec(spec, seed: int, camera_pose: str = "suite"):
    """The scene spec scene ``seed`` is labelled in: the suite's, or with ``camera_pose="random"``
    the same scene, arm, hand and home pose, its image captured by a camera of the suite's model
    at :func:`random_camera_offset` (``SceneSpec.capture_camera_offset``)."""
    if camera_pose == "suite":
        return spec
    from dataclasses import replace

    return replace(spec, capture_camera_offset=random_camera_offset(seed))


def scene_observation(spec, seed: int, world=None):
    """(world, observation) of scene ``seed`` of ``spec`` (a SceneSpec) as its trial's first
    capture, true geometry attached."""
    from graspbench.trial.run import first_observation

    return first_observation(spec, seed, world, with_truth=True)


def label_scene(suite_name: str, index: int, seed: int, per_object: int, assigned: dict[str, str],
                hand: str = "arm", view: str = "camera", camera_pose: str = "suite") -> SceneLabels:
    """Build, render, sample and label one scene (the module docstring's steps 1-4) with the
    arm (``hand="arm"``) or the free-floating hand (``"free"``, ``free_hand.py``); ``view`` and
    ``camera_pose``: :data:`VIEWS` and :data:`CAMERA_POSES`."""
    import mujoco

    from graspbench.trial.executor import Executor
    from graspbench.trial.grasp import execute_grasp, plan_grasp
    from graspbench.trial.targets import InvalidPrediction, to_world
    from graspbench.world.spec import SceneError
    from graspbench.world.scene import build_world
    from graspbench.world.arm_model import ik_solver

    if hand not in HANDS:
        raise GenerateError(f"hand must be one of {', '.join(HANDS)}, got {hand!r}")
    free = hand == "free"
    suite = _suite(suite_name)
    spec, params = scene_spec(suite.scene, seed, camera_pose), suite.trial
    t = {"build_s": 0.0, "render_s": 0.0, "sample_s": 0.0, "plan_s": 0.0, "execute_s": 0.0}
    t0 = time.perf_counter()
    try:
        world = build_world(spec, seed)
    except SceneError as exc:  # a trial records this seed as a harness error; a dataset skips it
        return SceneLabels(index, seed, [], None, skipped=f"no valid scene: {exc}"[:200], times=t)
    objects = list(dict.fromkeys(ob.model.name for ob in world.objects))
    split = scene_split(objects, assigned)
    t["build_s"] = time.perf_counter() - t0
    if split is None:
        return SceneLabels(index, seed, objects, None, skipped="mixed split", times=t)
    t0 = time.perf_counter()
    world, obs = scene_observation(spec, seed, world)
    if view == "topdown":
        from graspbench.learning.virtual_view import in_training_view

        obs = in_training_view(obs)  # as a view=topdown policy sees it; the labels are rectangles of that view
    t["render_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    cands = sample_candidates(obs, spec.gripper, params, _candidate_rng(seed), per_object)
    rects = []
    dropped = 0
    for c in cands:
        r = candidate_to_image(c, obs, spec.gripper.pad_width_m)
        if r is None:
            dropped += 1
            continue
        try:
            target = to_world(ImageGrasp(r[0], r[1], r[2], r[3]), obs, grasp_depth_m=params.grasp_depth_m,
                              fingertip_below_tcp_m=spec.gripper.fingertip_below_tcp_m,
                              width_margin_m=params.width_margin_m)
        except InvalidPrediction:
            dropped += 1
            continue
        rects.append((r, target))
    t["sample_s"] = time.perf_counter() - t0
    if free:
        from graspbench.trial.free_hand import (GantryKinematics, free_hand_world, place_at_pregrasp, plan_free_grasp,
                                                start_contacts)

        t0 = time.perf_counter()
        ik = GantryKinematics(spec)
        world = free_hand_world(world, ik)  # the settled objects, the gripper on the gantry
        t["build_s"] += time.perf_counter() - t0
    else:
        ik = ik_solver(spec)
    m, d = world.model, world.data
    kind = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(m, kind))
    mujoco.mj_getState(m, d, state, kind)
    rows, failures = [], Counter()
    for r, target in rects:
        mujoco.mj_setState(m, d, state, kind)
        mujoco.mj_forward(m, d)
        t0 = time.perf_counter()
        plan = plan_free_grasp(target, params, ik) if free else plan_grasp(world, target, params, ik=ik)
        t1 = time.perf_counter()
        t["plan_s"] += t1 - t0
        if plan is None:
            ok, why = False, "unreachable"
        else:
            if free:
                place_at_pregrasp(world, plan, target.width_m)
            if free and start_contacts(world):
                ok, why = False, "start_contact"  # the hand would start inside something: no grasp starts there
            else:
                out = execute_grasp(world, target, params, plan=plan, stop_after="hold",
                                    executor=Executor(world, params, ik=ik), start="pregrasp" if free else "home")
                ok, why = bool(out.success), ("success" if out.success else out.failure.value)
            t["execute_s"] += time.perf_counter() - t1
        failures[why] += 1
        rows.append([*r, 1.0 if ok else 0.0])
    return SceneLabels(index, seed, objects, split, rgb=obs.rgb, depth=obs.depth, K=obs.K,
                       T_world_camera=obs.T_world_camera, grasps=np.array(rows, dtype=float).reshape(-1, 6),
                       failures=dict(failures), sampled=len(cands), dropped=dropped, times=t)


def _label_task(args) -> SceneLabels:
    return label_scene(*args)


# ----------------------------------------------------------------------------- a dataset

def _dataset_meta(suite, base_seed: int, scenes: int, per_object: int, split: dict[str, list[str]], split_rule: str,
                  hand: str = "arm", view: str = "camera", camera_pose: str = "suite"):
    from graspbench.learning.dataset import DatasetMeta

    return DatasetMeta(
        name=f"{suite.name}-s{base_seed}", split={k: list(v) for k, v in split.items()}, suite=suite.name,
        seeds={"base": int(base_seed), "count": int(scenes), "rule": "graspbench.running.runner.trial_seed(base, k)"},
        metadata={"generator": "graspbench dataset generate", "base_seed": int(base_seed),
                  "candidates_per_object": int(per_object), "split_rule": split_rule,
                  # "hand" only for the free hand: an arm dataset's dataset.json (and so its hash,
                  # which training checkpoints record) is as before the option existed
                  **({} if hand == "arm" else {"hand": hand}),
                  **({} if view == "camera" else {"view": view}),  # the same for these two options
                  **({} if camera_pose == "suite" else {
                      "camera_pose": {"rule": "random_camera_offset(scene seed)", "height_m": list(RANDOM_CAMERA_HEIGHT_M),
                                      "tilt_deg": list(RANDOM_CAMERA_TILT_DEG)}}),
                  "labelling": LABELLING[hand], "suite_path": suite.path})


def _pose_name(metadata: dict) -> str:
    return "random" if metadata.get("camera_pose") else "suite"


def _check_existing(out: Path, resume: bool, meta) -> None:
    import json

    path = out / "dataset.json"
    if not path.exists():
        return
    if not resume:
        raise GenerateError(f"{out} already holds a dataset: pass --resume to continue it, or choose another --out")
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise GenerateError(f"--resume: {path} is not readable ({exc})") from None
    om = old.get("metadata") or {}
    for key, new in (("suite", meta.suite), ("base seed", meta.metadata["base_seed"]),
                     ("candidates per object", meta.metadata["candidates_per_object"]),
                     ("hand", meta.metadata.get("hand", "arm")), ("view", meta.metadata.get("view", "camera")),
                     ("camera pose", _pose_name(meta.metadata))):
        was = {"suite": old.get("suite"), "base seed": om.get("base_seed"),
               "candidates per object": om.get("candidates_per_object"),
               "hand": om.get("hand", "arm"), "view": om.get("view", "camera"),  # absent: the defaults
               "camera pose": _pose_name(om)}[key]
        if was != new:
            raise GenerateError(f"--resume: {out} was generated with {key} {was!r}, not {new!r}; use another --out")
    old_split = {s: sorted(v) for s, v in (old.get("split") or {}).items()}
    for s, names in meta.split.items():
        if old_split.get(s) is not None and set(names) != set(old_split[s]):
            raise GenerateError(f"--resume: {out} holds another object split ({s} differs); use another --out")


def generate(suite: str, scenes: int, out: str | os.PathLike, seed: int = 0, workers: int = 1, resume: bool = False,
             candidates_per_object: int | None = DEFAULT_CANDIDATES_PER_OBJECT, split_objects: str | None = None,
             progress: bool = True, scenes_per_shard: int = DEFAULT_SCENES_PER_SHARD,
             max_scenes: int | None = None, hand: str = "arm", view: str = "camera",
             camera_pose: str = "suite") -> dict[str, Any]:
    """Generate (or, with ``resume``, complete) a dataset of scenes 0..``scenes``-1 of ``suite``
    with base ``seed`` into ``out``; returns a summary (counts, rates, where the time went).

    ``hand``: what executes the candidates, ``"arm"`` (the suite's arm from home, as a trial) or
    ``"free"`` (the free-floating hand, ``free_hand.py``; faster, see docs/benchmarks.md).

    ``view``: the images stored, the suite camera's (``"camera"``) or their re-projection into the
    virtual top-down training view (``"topdown"``, labels and targets in that view, as a
    ``view=topdown`` policy sees and acts); ``camera_pose``: the suite's camera (``"suite"``) or
    a fixed camera of the same model at a random pose per scene (``"random"``,
    :func:`random_camera_offset`).

    ``max_scenes``: stop after labelling this many new scenes (the rest is left to a resume).
    """
    from graspbench.learning.dataset import DatasetWriter
    from graspbench.objects.library import get_object_set
    from graspbench.running.runner import is_int, trial_seed

    if candidates_per_object is None:
        candidates_per_object = DEFAULT_CANDIDATES_PER_OBJECT
    for name, v, lo in (("scenes", scenes, 1), ("seed", seed, 0), ("workers", workers, 1),
                        ("candidates per object", candidates_per_object, 1)):
        if not is_int(v) or v < lo:
            raise GenerateError(f"{name} must be an integer >= {lo}, got {v!r}")
    for name, v, allowed in (("hand", hand, HANDS), ("view", view, VIEWS), ("camera pose", camera_pose, CAMERA_POSES)):
        if v not in allowed:
            raise GenerateError(f"{name} must be one of {', '.join(allowed)}, got {v!r}")
    suite_obj = _suite(str(suite))
    sc = suite_obj.scene
    library = get_object_set(sc.object_set, **sc.object_set_options())
    if split_objects:
        split, rule = parse_split_objects(split_objects, library), f"given: {split_objects}"
    else:
        split, rule = default_split(library), f"default_split(seed={DEFAULT_SPLIT_SEED})"
    assigned = {o: s for s, names in split.items() for o in names}
    meta = _dataset_meta(suite_obj, seed, scenes, candidates_per_object, split, rule, hand, view, camera_pose)
    out = Path(out)
    _check_existing(out, resume, meta)
    summary: dict[str, Any] = {"out": str(out), "suite": suite_obj.name, "seed": seed, "scenes_asked": scenes,
                               "written": 0, "already": 0, "skipped": {}, "candidates": 0, "positives": 0,
                               "negatives": 0, "dropped": 0, "failures": Counter(), "times": Counter()}
    wall0 = time.perf_counter()
    writer = DatasetWriter(out, meta, scenes_per_shard=scenes_per_shard)
    results = None
    try:
        skipped_meta = dict(writer.meta.metadata.get("skipped") or {})
        todo, planned = [], set()
        for k in range(scenes):
            s = trial_seed(seed, k)
            if s in writer or str(s) in skipped_meta:
                summary["already"] += 1
            elif s in planned:  # two scene indices drew the same 32-bit seed: the scene exists once
                summary["skipped"]["duplicate seed"] = summary["skipped"].get("duplicate seed", 0) + 1
            else:
                planned.add(s)
                todo.append((suite_obj.path, k, s, candidates_per_object, assigned, hand, view, camera_pose))
        if max_scenes is not None:
            todo = todo[:max_scenes]
        results = _map(todo, workers, progress, suite_obj.name, summary)
        for res in results:
            if res.skipped:
                why = res.skipped.split(":")[0]
                summary["skipped"][why] = summary["skipped"].get(why, 0) + 1
                skipped_meta[str(res.seed)] = res.skipped
                writer.update_metadata({"skipped": skipped_meta})
                continue
            writer.add_scene(res.rgb, res.depth, res.K, res.T_world_camera, res.grasps, res.objects,
                             seed=res.seed, split=res.split)
            summary["written"] += 1
    finally:
        if results is not None:
            results.close()  # stops the workers now, wherever the loop was left
        writer.close()  # completes the open shard (also on Ctrl-C: every scene added is whole)
    wall = time.perf_counter() - wall0
    summary["wall_s"] = round(wall, 3)
    summary["candidates_per_s"] = round(summary["candidates"] / wall, 2) if wall > 0 else 0.0
    summary["failures"] = dict(summary["failures"])
    summary["times"] = {k: round(v, 3) for k, v in summary["times"].items()}
    return summary


def _ignore_sigint() -> None:
    """Pool workers leave Ctrl-C to the parent, which stops the pool and completes the shard."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _sigint_ignored():
    """SIGINT ignored in this process while worker processes are started, so that they are born
    ignoring it (an ignored signal stays ignored across exec, and Python then installs no
    handler): a Ctrl-C while a worker is still importing cannot kill it before
    :func:`_ignore_sigint` runs. A no-op off the main thread."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _map(todo: list, workers: int, progress: bool, desc: str, summary: dict):
    """Label the scenes of ``todo`` (in order), in ``workers`` spawned processes (1: here)."""
    from tqdm import tqdm

    bar = tqdm(total=len(todo), desc=desc, unit="scene", disable=not progress, dynamic_ncols=True)
    t0 = time.perf_counter()

    def account(res: SceneLabels) -> SceneLabels:
        n = len(res.grasps)
        pos = int(np.sum(res.grasps[:, 5] == 1)) if n else 0
        summary["candidates"] += n
        summary["positives"] += pos
        summary["negatives"] += n - pos
        summary["dropped"] += res.dropped
        summary["failures"].update(res.failures)
        summary["times"].update(res.times)
        dt = max(time.perf_counter() - t0, 1e-9)
        bar.set_postfix(cand_s=f"{summary['candidates'] / dt:.1f}", pos=summary["positives"],
                        neg=summary["negatives"], refresh=False)
        bar.update(1)
        return res

    try:
        if workers <= 1 or len(todo) <= 1:
            for task in todo:
                yield account(_label_task(task))
        else:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor
            from concurrent.futures.process import BrokenProcessPool

            pool = ProcessPoolExecutor(min(workers, len(todo)), mp_context=mp.get_context("spawn"),
                                       initializer=_ignore_sigint)
            finished = False
            try:
                with _sigint_ignored():  # the workers start (in submit) already deaf to Ctrl-C
                    results = pool.map(_label_task, todo)
                for res in results:
                    yield account(res)
                finished = True
            except BrokenProcessPool:  # a worker died (a crash, out of memory): stop, keep what is written
                raise GenerateError("a labelling worker process died (a crash or out of memory); the scenes "
                                    "written so far are kept: run again with --resume") from None
            finally:
                if finished:
                    pool.shutdown(wait=True)
                else:  # stopped early (Ctrl-C, an error): end the scenes in flight now, wait for no queue
                    global _POOL_ABANDONED
                    _POOL_ABANDONED = True
                    procs = list((getattr(pool, "_processes", None) or {}).values())
                    for proc in procs:
                        proc.terminate()
                    pool.shutdown(wait=False, cancel_futures=True)
                    for proc in procs:
                        proc.join(5.0)
                        if proc.is_alive():
                            proc.kill()
                            proc.join(5.0)
    finally:
        bar.close()


#: Set once a labelling pool was ended with scenes in flight (see :func:`pool_abandoned`).
_POOL_ABANDONED = False


def pool_abandoned() -> bool:
    """Whether this process ended a labelling pool's workers mid-scene. A worker ended while it
    sends a result leaves a torn message that Python's exit then waits on forever (the
    ``concurrent.futures`` manager thread's read); a command that sees this leaves with
    ``os._exit`` once everything is written."""
    return _POOL_ABANDONED


# ----------------------------------------------------------------------------- label precision

class LabelReplayPolicy(Policy):
    """A policy that returns one given image-plane grasp (to re-execute a label as a trial)."""

    name = "label-replay"
    inputs = frozenset({"rgb", "depth"})

    def __init__(self, grasp: ImageGrasp):
        self.grasp = grasp

    def predict(self, observation) -> list[ImageGrasp]:
        return [self.grasp]


def replay_labels(data: str | os.PathLike, n: int = 200, seed: int = 0, outcome: int = 1,
                  progress: bool = True) -> dict[str, Any]:
    """Re-execute a random sample of ``n`` labels with ``outcome`` (1: positives) of a generated
    dataset as full trials through the normal trial path (``run.run_trial`` on the scene's
    seed with a policy returning the labelled ``ImageGrasp``); returns the fraction that
    succeeded and the records."""
    from tqdm import tqdm

    from graspbench.learning.dataset import Dataset
    from graspbench.trial.run import run_trial

    ds = Dataset(data)
    other = [f"--{k.replace('_', '-')}" for k in ("view", "camera_pose") if (ds.meta.metadata or {}).get(k)]
    if other:  # its rectangles are of another image than the trial's own capture
        raise GenerateError(f"{data} was generated with {' and '.join(other)}: its labels are not in the image a "
                            f"trial's policy sees, and replay re-runs them only for datasets of the suite's own camera")
    suite = _suite(str(ds.meta.suite))
    pool = [(sc.seed, g) for sc in ds.scenes(images=False) for g in sc.grasps if int(g[5]) == outcome]
    if not pool:
        raise GenerateError(f"{data} holds no label with outcome {outcome}")
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(pool), size=min(n, len(pool)), replace=False)
    rows = []
    for i in tqdm(pick, desc="replay", unit="trial", disable=not progress):
        s, g = pool[int(i)]
        pol = LabelReplayPolicy(ImageGrasp(float(g[0]), float(g[1]), float(g[2]), float(g[3])))
        rec = run_trial(suite.scene, suite.name, int(s), pol, "label-replay", f"replay-{s}-{i}", suite.trial)[0]
        rows.append({"seed": int(s), "success": bool(rec.success), "failure": rec.failure})
    ok = sum(r["success"] for r in rows)
    return {"n": len(rows), "succeeded": ok, "fraction": ok / len(rows), "outcome": outcome, "records": rows}
