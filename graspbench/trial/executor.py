"""Execution: joint targets every physics step, contact monitoring, the gripper's close and open.

An ``Executor`` drives one world through the motions of an attempt. Every physics step adds its
duration to the current stage (``stage_s``), so ``motion_s`` is exactly the simulated time spent,
an abort included. It raises ``TrialAbort`` with a failure name for what a real cell would stop
on: hard contact of the hand with the table (``collision``), an IK failure along a straight line
(``unreachable``), and a diverged simulation (``sim_unstable``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import mujoco
import numpy as np

from graspbench.params import PAD_CONTACT_MIN_FORCE_N, TrialParams
from graspbench.record import Failure
from graspbench.world.gripper import closed_target, finger_target_for_width
from graspbench.world.motion import Kinematics, joint_move_duration, sample_path
from graspbench.world.settle import DIVERGENCE_WARNINGS
from graspbench.world.state import World
from graspbench.world.scene import robot_geoms
from graspbench.world.arm_model import ik_solver

__all__ = ["LINE_IK_TOL_M", "PAD_CONTACT_MIN_FORCE_N", "STAGES", "Executor", "StepCallback", "TrialAbort", "wait_steps"]

#: Called with the world after every physics step an executor takes; reads the state only.
StepCallback = Callable[[World], None]


class TrialAbort(Exception):
    """A motion stopped as a real cell would stop it; ``failure`` names why (a ``Failure``)."""

    def __init__(self, failure: Failure | str, detail: str = ""):
        failure = Failure(failure)
        super().__init__(detail or failure.value)
        self.failure, self.detail = failure, detail


STAGES = ("approach", "close", "lift", "hold", "place", "return")

#: Position tolerance (m) of the IK solved every 5 mm along a straight TCP line (``move_line``):
#: where such a line ends, the TCP is commanded to within this of its goal.
LINE_IK_TOL_M = 2e-4


def wait_steps(seconds: float, dt: float) -> int:
    """Physics steps of a wait of ``seconds`` (s) at the step ``dt`` (s): the nearest whole
    number, at least one (a hold of 0 s is one step)."""
    return max(1, int(round(seconds / dt)))


class Executor:
    """Runs motions on a world: joint targets each physics step, contact monitoring.

    Every physics step adds its time to the current ``stage`` in ``stage_s``, and at the end of
    a motion, or where it aborts, ``q_now`` is the last commanded joint targets, so an abort
    part-way through a motion keeps both the simulated time spent and where the arm was sent.

    ``on_step(world)``, when given, is called after every physics step (e.g. to take video
    frames at a fixed simulated rate); it must only read the state, never change it. ``ik``: an
    IK solver on the world's arm to reuse (``scene.ik_solver(world.spec)``; a fresh one when
    None); its solutions do not depend on what it solved before. The labeller's free-hand world
    passes ``free_hand.GantryKinematics``, which answers the same calls in closed form.
    """

    def __init__(self, world: World, params: TrialParams, on_step: StepCallback | None = None,
                 ik: Kinematics | None = None):
        self.world, self.params = world, params
        self.on_step = on_step
        self.m, self.d = world.model, world.data
        self.dt = self.m.opt.timestep
        self.ik = ik if ik is not None else ik_solver(world.spec)
        self.arm = self.ik.arm  # the joint speed limits of what carries the hand
        self.gripper = world.spec.gripper
        self.pad_geoms = (self.m.geom("pad_left").id, self.m.geom("pad_right").id)
        self.table_geom = self.m.geom("table").id
        robot = robot_geoms(world)
        # per geom: 1 the table, 2 the robot, 0 the rest; a contact's two codes xor to 3 only for table + robot
        self._table_code = np.zeros(self.m.ngeom, dtype=np.int64)
        self._table_code[robot] = 2
        self._table_code[self.table_geom] = 1
        self._ctrl = self.d.ctrl  # a view of the actuator commands, kept for the stepping loop
        self._arm_ctrl = _index(world.arm_actuators)
        self._finger_ctrl = _index(world.finger_actuators)
        self._finger_dof = np.array(self._finger_dofs())
        self.q_now = self.d.qpos[world.arm_qpos_adr].copy()  # start from where the arm really is
        self.finger_now = self.d.ctrl[world.finger_actuators].copy()
        self.stage = "approach"
        self.stage_s = dict.fromkeys(STAGES, 0.0)
        self._f6 = np.zeros(6)
        # live views of the state the per-step checks read (MjData's arrays, current after each step)
        self._qpos, self._qvel = self.d.qpos, self.d.qvel
        self._warnings = self.d.warning.number
        self._divergence = [int(w) for w in DIVERGENCE_WARNINGS]

    @property
    def clock(self) -> float:
        """Simulated seconds since this executor started."""
        return float(sum(self.stage_s.values()))

    # -- primitive stepping
    def run(self, q_targets: np.ndarray, finger_targets: np.ndarray | None = None, watch_table: bool = False) -> float:
        """Track ``q_targets`` (steps x 6), one row per physics step. Returns simulated seconds.

        After step i (from 0) the hand's table contact is checked when ``watch_table`` and i is
        a multiple of 5, the state's stability when i % 100 == 99, and at the end. Rows that
        repeat (a hold) are stepped together (``mj_step``'s ``nstep``) up to the next check when
        neither ``on_step`` nor ``watch_table`` watches every step: the same steps, the same
        state after each check.
        """
        d, ctrl, dt = self.d, self._ctrl, self.dt
        arm, fingers = self._arm_ctrl, self._finger_ctrl
        n = len(q_targets)
        i = n - 1
        clock = self.stage_s[self.stage]
        try:
            # a watched motion steps one by one: after a divergence MuJoCo resets the state (and
            # zeroes ctrl) mid-batch, and the table check must see the commands rewritten each step
            held = (n > 1 and not watch_table and _repeats(q_targets)
                    and (finger_targets is None or _repeats(finger_targets)))
            if held and self.on_step is None:
                ctrl[arm] = q_targets[0]
                if finger_targets is not None:
                    ctrl[fingers] = finger_targets[0]
                i = -1
                while i < n - 1:
                    j = min(n - 1, i + 1 + (98 - i) % 100)  # the next stability check, or the last step
                    mujoco.mj_step(self.m, d, nstep=j - i)
                    for _ in range(j - i):
                        clock += dt
                    i = j
                    if i % 100 == 99:
                        self._check_stable()
            else:
                on_step, w, m, step = self.on_step, self.world, self.m, mujoco.mj_step
                for i in range(n):
                    ctrl[arm] = q_targets[i]  # only the commanded actuators, rewritten every step
                    if finger_targets is not None:
                        ctrl[fingers] = finger_targets[i]
                    step(m, d)
                    clock += dt
                    if on_step is not None:
                        on_step(w)
                    if watch_table and i % 5 == 0:
                        self._check_table_collision()
                    if i % 100 == 99:
                        self._check_stable()
        finally:  # an abort keeps the time spent and where the arm and the fingers were sent
            self.stage_s[self.stage] = clock
            if n:
                self.q_now = np.array(q_targets[i], dtype=float)
                if finger_targets is not None:
                    self.finger_now = np.array(finger_targets[i], dtype=float)
        self._check_stable()
        return n * self.dt

    def wait(self, seconds: float, fingers: np.ndarray | None = None) -> float:
        steps = wait_steps(seconds, self.dt)
        q = np.repeat(self.q_now[None], steps, axis=0)
        f = None if fingers is None else np.repeat(np.asarray(fingers)[None], steps, axis=0)
        return self.run(q, f)

    def _check_stable(self) -> None:
        """Abort as ``sim_unstable`` on divergence (MuJoCo resets a diverged state silently and
        counts a warning; a reset must never pass as an ordinary miss), a non-finite position or
        a speed over 200 (rad/s or m/s) on any degree of freedom.

        Runs after every step of the gripper's close, so it is kept cheap: the warning counters
        are read through a live view, and the squared norms decide when they are small (|v| <=
        200 for every v when sum(v^2) <= 200^2; a NaN fails that test), the exact test otherwise."""
        w = self._warnings
        for i in self._divergence:
            if w[i]:
                raise TrialAbort(Failure.SIM_UNSTABLE, "the simulation diverged (MuJoCo warning: bad qacc/qpos/qvel)")
        qpos, qvel = self._qpos, self._qvel
        if math.isfinite(qpos @ qpos) and qvel @ qvel <= 40000.0:
            return
        # a NaN or an infinity makes the largest magnitude NaN or infinite: non-finite, not <= 200
        if not (math.isfinite(np.abs(qpos).max()) and np.abs(qvel).max() <= 200):
            raise TrialAbort(Failure.SIM_UNSTABLE, "state diverged")

    def _check_table_collision(self) -> None:
        d = self.d
        if d.ncon == 0:
            return
        codes = self._table_code.take(d.contact.geom[: d.ncon])  # (ncon, 2): each contact's two geoms
        pair = codes[:, 0] ^ codes[:, 1]  # 3 only for the table (1) against the robot (2)
        if pair.max() < 3:
            return
        for i in np.flatnonzero(pair == 3):
            mujoco.mj_contactForce(self.m, d, int(i), self._f6)
            if abs(self._f6[0]) > self.params.collision_force_n:
                self._check_stable()  # a reset diverged state can throw the arm into the table
                raise TrialAbort(Failure.COLLISION, f"hand hit the table with {abs(self._f6[0]):.0f} N")

    # -- motions
    def at_home(self, tol_rad: float = 1e-3) -> bool:
        """The commanded joints are within ``tol_rad`` of the home pose."""
        return not bool(np.max(np.abs(self.q_now - self.world.home_q)) > tol_rad)

    def go_home(self) -> float:
        """Drive home (stage "return") unless already there, e.g. after an attempt that could
        not get back. Returns simulated seconds."""
        if self.at_home():
            return 0.0
        self.stage = "return"
        return self.move_joints(self.world.home_q)

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        i = self.m.site("tcp").id
        return self.d.site_xpos[i].copy(), self.d.site_xmat[i].reshape(3, 3).copy()

    def move_joints(self, q_goal: np.ndarray, cart_speed: float | None = None, accel: float | None = None,
                    fingers: np.ndarray | None = None, watch_table: bool = False) -> float:
        p0, _ = self.ik.frame_pose(self.q_now)
        p1, _ = self.ik.frame_pose(q_goal)
        T = joint_move_duration(self.q_now, q_goal, self.arm.velocity_limits, self.params.motion,
                                cart_dist=float(np.linalg.norm(p1 - p0)), cart_speed=cart_speed, accel=accel)
        path = sample_path(np.vstack([self.q_now, q_goal]), T, self.dt)
        f = None
        if fingers is not None:
            f = np.linspace(self.finger_now, fingers, len(path))
        return self.run(path, f, watch_table=watch_table)

    def move_line(self, p_goal: np.ndarray, R: np.ndarray, speed: float, accel: float | None = None,
                  watch_table: bool = False) -> float:
        """Straight TCP line (IK every 5 mm), minimum-jerk along it."""
        p0, _ = self.ik.frame_pose(self.q_now)
        dist = float(np.linalg.norm(p_goal - p0))
        n = max(2, int(math.ceil(dist / 0.005)) + 1)
        qs = [self.q_now]
        for s in np.linspace(0, 1, n)[1:]:
            q = self.ik.solve(p0 + s * (p_goal - p0), R, qs[-1], tol_m=LINE_IK_TOL_M, tol_rad=2e-3, max_iters=50)
            if q is None:
                raise TrialAbort(Failure.UNREACHABLE, "straight-line IK failed")
            qs.append(q)
        T = joint_move_duration(self.q_now, qs[-1], self.arm.velocity_limits, self.params.motion,
                                cart_dist=dist, cart_speed=speed, accel=accel)
        return self.run(sample_path(np.array(qs), T, self.dt), watch_table=watch_table)

    def close_gripper(self) -> float:
        """Ramp both finger targets past "closed" at the closing speed until the fingers stall.

        One physics step at a time, the arm held at ``q_now``, the state's stability checked
        after every step (the stall test reads the finger speeds, which a reset diverged state
        would zero)."""
        g, w, m, d = self.gripper, self.world, self.m, self.d
        start = self.finger_now.copy()
        goal = closed_target(g)
        per_finger_speed = g.closing_speed_m_s / 2
        steps_max = int(round(self.params.close_max_s / self.dt))
        # the target after step i: start + speed * (i + 1) * dt, capped at the goal (m)
        ramp = np.minimum(start + (per_finger_speed * np.arange(1, steps_max + 1) * self.dt)[:, None], goal)
        at_goal = np.all(ramp >= goal, axis=1)
        (dof_l, dof_r), (adr_l, adr_r) = (int(i) for i in self._finger_dof), (int(i) for i in w.finger_qpos_adr)
        qpos, qvel = self._qpos, self._qvel  # views of the state, current after each step
        ctrl, arm, fingers, q_arm = self._ctrl, self._arm_ctrl, self._finger_ctrl, self.q_now
        on_step, dt, step, stage = self.on_step, self.dt, mujoco.mj_step, self.stage
        still_steps = int(0.05 / dt)
        t0 = self.clock
        still = 0
        for i in range(steps_max):
            target = ramp[i]
            ctrl[arm] = q_arm
            ctrl[fingers] = target
            self.finger_now = target  # a row of ramp, never written
            step(m, d)
            self.stage_s[stage] += dt
            if on_step is not None:
                on_step(w)
            self._check_stable()
            stopped = abs(qvel[dof_l]) < 0.002 and abs(qvel[dof_r]) < 0.002
            if at_goal[i]:
                still = still + 1 if stopped else 0
                if still > still_steps:
                    break
            elif i * dt > 0.1:
                if target[0] - qpos[adr_l] > 0.004 and target[1] - qpos[adr_r] > 0.004 and stopped:
                    # both fingers stalled on an object: let the squeeze build up, then stop ramping
                    self.wait(0.15, fingers=np.full(2, goal))
                    break
        return self.clock - t0

    def _finger_dofs(self) -> list[int]:
        return [self.m.jnt_dofadr[self.m.joint(f"finger_{s}").id] for s in ("left", "right")]

    def open_gripper(self, width: float | None = None) -> float:
        target = finger_target_for_width(self.gripper.stroke_m if width is None else width, self.gripper)
        steps = max(1, int(round(self.params.open_s / self.dt)))
        f = np.linspace(self.finger_now, np.full(2, target), steps)
        return self.run(np.repeat(self.q_now[None], steps, axis=0), f)

    # -- contact queries
    def pad_contacts(self, min_force_n: float = PAD_CONTACT_MIN_FORCE_N) -> tuple[set[int], set[int]]:
        """Bodies pressed by the left and by the right pad (normal force >= ``min_force_n``)."""
        d, m = self.d, self.m
        left, right = set(), set()
        for i in range(d.ncon):
            g1, g2 = int(d.contact.geom1[i]), int(d.contact.geom2[i])
            for pad, bag in ((self.pad_geoms[0], left), (self.pad_geoms[1], right)):
                if pad not in (g1, g2):
                    continue
                mujoco.mj_contactForce(m, d, i, self._f6)
                if abs(self._f6[0]) >= min_force_n:
                    bag.add(int(m.geom_bodyid[g2 if g1 == pad else g1]))
        return left, right


def _index(ids: np.ndarray) -> slice | np.ndarray:
    """Consecutive ids as a slice (a plain view, quicker to write through), others unchanged."""
    ids = np.asarray(ids)
    if len(ids) and np.array_equal(ids, np.arange(ids[0], ids[0] + len(ids))):
        return slice(int(ids[0]), int(ids[0]) + len(ids))
    return ids


def _repeats(rows: np.ndarray) -> bool:
    """Every row of ``rows`` equals the first."""
    rows = np.asarray(rows)
    return bool(np.all(rows == rows[0]))
