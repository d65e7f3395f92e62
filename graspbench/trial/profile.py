"""Where a trial's wall time goes: its physics steps counted, its parts timed, raw stepping beside it.

``profile_trial`` runs one trial (``run.run_trial``) in this process with ``time.perf_counter``
timers wrapped around the real calls (scene build, ``mujoco.mj_step``, renderer set-up,
capture, predict, IK, trajectory sampling, state checks, the per-step control loop), patched in
for the duration of the call and restored afterwards. Each part is timed exclusively: a part
called inside another (``mj_step`` inside the settle of the scene build, IK inside the grasp
plan) counts in its own row only, so the parts add up to the trial's wall time. The wrappers
cost a few microseconds a call, some 10 ms a trial, mostly around the ``mj_step`` calls and
counted in the part that makes them (the control loop), so the instrumented ``wall_s`` is longer
than that of a clean run (``clean_trial_wall``), which is the one to set against raw stepping.
Neither changes the physics or the records.

``raw_step_time`` times plain ``mujoco.mj_step`` for a given number of steps on the trial's own
model, freshly built and settled from the same seed, the arm holding home: the floor a harness
that did nothing but step would reach. Steps of a grasp cost more than steps at rest (the arm
moves, the pads press an object), so ``replay_step_time`` replays a trial's own actuator
commands (``trial_controls``) on a fresh copy of its world, one ``ctrl`` write and one
``mj_step`` a step: the floor of any harness that sets new targets every step.
``rollout_step_time`` steps the same commands in C with ``mujoco.rollout``, in one call or in
chunks of a given length (the executor's check cadence), to measure what stepping from Python
costs beside the physics.
"""

from __future__ import annotations

import contextlib
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import mujoco
import numpy as np

from graspbench.policies.api import Policy
from graspbench.record import TrialRecord
from graspbench.world.suite import Suite

# the parts a trial's wall time is split into, in the order tables list them
SCENE = "scene build (layout, compile, checks)"
SETTLE_STEPS = "settle: mj_step"
RENDERER = "renderer set-up and close"
CAPTURE = "capture (render, depth noise)"
PREDICT = "predict"
PLAN = "grasp plan (IK of pre-grasp and grasp)"
MOTION_IK = "motion IK (straight lines, place, recovery)"
TRAJECTORY = "trajectories (FK, durations, sampling)"
EXECUTOR = "executor set-up"
MOTION_STEPS = "motion: mj_step"
CHECKS = "state checks (stability, table contact, pads)"
CONTROL = "control loop (ctrl writes, close ramp)"
REST = "the rest of run_trial"
PARTS = (SCENE, SETTLE_STEPS, RENDERER, CAPTURE, PREDICT, PLAN, MOTION_IK, TRAJECTORY, EXECUTOR,
         MOTION_STEPS, CHECKS, CONTROL, REST)


@dataclass
class TrialProfile:
    """One instrumented trial: ``records`` as ``run_trial`` returned them, ``wall_s`` the whole
    call as its outermost timer measured it (s), ``parts_s`` exclusive seconds per part
    (``PARTS``; they sum to ``wall_s``), ``calls`` the number of calls per part, ``steps``
    every physics step taken (settle and motion, ``nstep`` counted), ``motion_steps`` those of
    the motions alone."""

    records: list[TrialRecord]
    wall_s: float
    parts_s: dict[str, float] = field(default_factory=dict)
    calls: dict[str, int] = field(default_factory=dict)
    steps: int = 0
    motion_steps: int = 0


class _Timers:
    """Exclusive wall time per label across nested, wrapped calls."""

    def __init__(self) -> None:
        self.own: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self.stack: list[list] = []  # [label, seconds spent in wrapped calls below it]
        self.outer_s = 0.0  # the seconds the outermost wrapped calls took, as their own timers measured

    def inside(self, label: str) -> bool:
        return any(frame[0] == label for frame in self.stack)

    def wrap(self, fn: Callable, label: str | Callable[[], str]) -> Callable:
        pick = label if callable(label) else (lambda: label)

        def timed(*args, **kwargs):
            name = pick()
            frame = [name, 0.0]
            self.stack.append(frame)
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                dt = time.perf_counter() - t0
                self.stack.pop()
                self.own[name] += dt - frame[1]
                self.calls[name] += 1
                if self.stack:
                    self.stack[-1][1] += dt
                else:
                    self.outer_s += dt

        return timed


@contextlib.contextmanager
def _patched(targets: list[tuple[object, str, Callable]]) -> Iterator[None]:
    """Set each (owner, attribute, replacement) for the duration; restore the originals."""
    saved = []
    try:
        for owner, name, new in targets:
            had = name in vars(owner)  # a policy's predict is its class's: deleted again afterwards
            saved.append((owner, name, had, getattr(owner, name)))
            setattr(owner, name, new)
        yield
    finally:
        for owner, name, had, old in reversed(saved):
            if had:
                setattr(owner, name, old)
            else:
                delattr(owner, name)


def _trial_args(suite: Suite, seed: int, policy: Policy, label: str) -> tuple:
    return suite.scene, suite.name, seed, policy, label, f"{suite.name}-profile-{seed}", suite.trial


def clean_trial_wall(suite: Suite, seed: int, policy: Policy, label: str = "profile") -> tuple[float, list[TrialRecord]]:
    """(wall s, records) of one trial run as the workers run it, nothing patched."""
    from graspbench.trial.run import run_trial

    t0 = time.perf_counter()
    records = run_trial(*_trial_args(suite, seed, policy, label))
    return time.perf_counter() - t0, records


def profile_trial(suite: Suite, seed: int, policy: Policy, label: str = "profile") -> TrialProfile:
    """Run trial ``seed`` of ``suite`` for ``policy`` with every part timed (module docstring)."""
    from graspbench.trial import executor, run
    from graspbench.world import camera, motion

    timers = _Timers()
    steps = {"all": 0, "motion": 0}
    raw_step = mujoco.mj_step

    def step_label() -> str:
        return SETTLE_STEPS if timers.inside(SCENE) else MOTION_STEPS

    def counted_step(m, d, nstep=1):
        steps["all"] += nstep
        if not timers.inside(SCENE):
            steps["motion"] += nstep
        raw_step(m, d, nstep=nstep)

    def in_plan(other: str) -> Callable[[], str]:
        return lambda: PLAN if timers.inside(PLAN) else other

    w = timers.wrap
    Ex, IK, R = executor.Executor, motion.IKSolver, camera.RGBDRenderer
    targets = [
        (mujoco, "mj_step", w(counted_step, step_label)),
        (run, "build_world", w(run.build_world, SCENE)),
        (R, "__init__", w(R.__init__, RENDERER)),
        (R, "close", w(R.close, RENDERER)),
        (run, "observe", w(run.observe, CAPTURE)),
        (policy, "predict", w(policy.predict, PREDICT)),
        (run, "plan_grasp", w(run.plan_grasp, PLAN)),
        (IK, "solve", w(IK.solve, in_plan(MOTION_IK))),
        (IK, "frame_pose", w(IK.frame_pose, in_plan(TRAJECTORY))),
        (executor, "sample_path", w(executor.sample_path, TRAJECTORY)),
        (executor, "joint_move_duration", w(executor.joint_move_duration, TRAJECTORY)),
        (Ex, "__init__", w(Ex.__init__, EXECUTOR)),
        (Ex, "_check_stable", w(Ex._check_stable, CHECKS)),
        (Ex, "_check_table_collision", w(Ex._check_table_collision, CHECKS)),
        (Ex, "pad_contacts", w(Ex.pad_contacts, CHECKS)),
        (Ex, "run", w(Ex.run, CONTROL)),
        (Ex, "close_gripper", w(Ex.close_gripper, CONTROL)),
    ]
    with _patched(targets):  # wall: run_trial's own timer (a garbage collection after it stops is in no part)
        records = w(run.run_trial, REST)(*_trial_args(suite, seed, policy, label))
    parts = {p: timers.own.get(p, 0.0) for p in PARTS}
    calls = {p: timers.calls.get(p, 0) for p in PARTS}
    return TrialProfile(records, timers.outer_s, parts, calls, steps["all"], steps["motion"])


def trial_controls(suite: Suite, seed: int, policy: Policy, label: str = "profile") -> tuple[np.ndarray, np.ndarray]:
    """(the actuator commands of every motion step of the trial, steps x nu; the final qpos)."""
    from graspbench.trial.run import run_trial

    ctrls, last = [], {}

    def record(world) -> None:
        ctrls.append(world.data.ctrl.copy())
        last["world"] = world

    run_trial(*_trial_args(suite, seed, policy, label), on_step=record)
    final = last["world"].data.qpos.copy() if last else np.zeros(0)
    return np.array(ctrls), final


def replay_step_time(suite: Suite, seed: int, ctrls: np.ndarray) -> tuple[float, np.ndarray]:
    """(s for replaying ``ctrls`` on trial ``seed``'s world, freshly built and settled: one
    ``ctrl`` write and one ``mj_step`` a row; the final qpos)."""
    from graspbench.world.scene import build_world

    w = build_world(suite.scene, seed)
    m, d, step = w.model, w.data, mujoco.mj_step
    rows = list(ctrls)
    t0 = time.perf_counter()
    for c in rows:
        d.ctrl[:] = c
        step(m, d)
    return time.perf_counter() - t0, d.qpos.copy()


def raw_step_time(suite: Suite, seed: int, steps: int) -> float:
    """Seconds ``mj_step(nstep=steps)`` takes in one call on trial ``seed``'s model, built and
    settled afresh, the arm holding home."""
    from graspbench.world.scene import build_world

    w = build_world(suite.scene, seed)
    t0 = time.perf_counter()
    mujoco.mj_step(w.model, w.data, nstep=steps)
    return time.perf_counter() - t0


def rollout_step_time(suite: Suite, seed: int, ctrls: np.ndarray, chunk: int | None = None) -> tuple[float, np.ndarray]:
    """(s for stepping ``ctrls`` with ``mujoco.rollout`` (``rollout_steps``) on trial ``seed``'s
    world, freshly built and settled; the final qpos). Where no step raises a MuJoCo warning, it
    ends in ``replay_step_time``'s state bit for bit; where one does, ``RolloutWarning``."""
    from graspbench.world.scene import build_world

    w = build_world(suite.scene, seed)
    return rollout_steps(w.model, w.data, ctrls, chunk), w.data.qpos.copy()


class RolloutWarning(RuntimeError):
    """A MuJoCo warning (a divergence, a full contact buffer, ...) during a rollout: MuJoCo's
    rollout clears the warning counters at each call and stops a rollout at a warning, so from
    there its states are not those of ``mj_step`` called in turn."""


def rollout_steps(m: mujoco.MjModel, d: mujoco.MjData, ctrls: np.ndarray, chunk: int | None = None) -> float:
    """Step ``d`` through ``ctrls`` (steps x nu) with ``mujoco.rollout``; returns seconds (s).

    One call for all the rows when ``chunk`` is None, else one call per ``chunk`` rows (>= 1),
    each starting from the state the last one left: its full physics state
    (``mjSTATE_FULLPHYSICS``: time, qpos, qvel, act, history, plugin state) and its
    ``qacc_warmstart``, which a rollout otherwise resets. A rollout resets the rest of the data
    too (applied forces, mocap poses, active equality constraints, the warning counters), none of
    which a trial's world uses. ``d`` then ends as after the same rows stepped one ``mj_step`` at
    a time, unless a step raises a MuJoCo warning: then ``RolloutWarning`` (the counters are
    read after each call). What executing a trial's motions in C between checks would cost."""
    from mujoco import rollout

    if chunk is not None and int(chunk) < 1:
        raise ValueError(f"chunk must be at least 1 step, got {chunk}")
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    control = np.ascontiguousarray(np.asarray(ctrls, dtype=np.float64).reshape(-1, m.nu)[None])
    n = control.shape[1]
    if n == 0:
        return 0.0
    size = n if chunk is None else int(chunk)
    state = np.zeros((1, mujoco.mj_stateSize(m, spec)))
    warm = np.zeros((1, m.nv))
    out_state = np.zeros((1, size, state.shape[1]))
    out_sensor = np.zeros((1, size, m.nsensordata))
    models, datas, counters = [m], [d], d.warning.number
    elapsed = 0.0
    for a in range(0, n, size):
        k = min(size, n - a)
        t0 = time.perf_counter()
        mujoco.mj_getState(m, d, state[0], spec)
        warm[0] = d.qacc_warmstart
        rollout.rollout(models, datas, state, control[:, a:a + k], skip_checks=True, nstep=k,
                        initial_warmstart=warm, state=out_state[:, :k], sensordata=out_sensor[:, :k])
        elapsed += time.perf_counter() - t0
        if counters.any():
            raise RolloutWarning(f"a MuJoCo warning in the steps {a}-{a + k - 1} (counters {counters.tolist()})")
    return elapsed
