"""The backend interface: what a run hands to the machines that execute its trials.

The runner plans (which trials, in which folder, resumed from what) and is the only writer of
records; a backend only executes. It receives :class:`Task` values, each one complete in
itself (the suite, the policy and its options, the trial id and scene seed, the wall-clock
limit), and yields a :class:`Outcome` for each task as it ends, in whatever order they end.
An outcome is either the trial's own rows or the name of why there are none (``timeout``,
``error``, ``policy_error``); the runner turns the latter into a record. Every backend must:

  - load every policy once where the trials will run, before any trial (:meth:`Backend.load`),
    each as its :class:`~graspbench.running.isolation.modes.Isolation` says (in the worker, or in
    a process of its own), and raise ``PolicyLoadError`` naming the first policy that cannot be
    loaded;
  - end a trial that runs past ``task.timeout_s`` seconds and report it as ``timeout``;
  - survive a trial that kills the process running it: re-run that trial once, alone, and
    report a second death as ``error``;
  - yield every task it was given exactly once, and clean up its processes in :meth:`close`
    (also on KeyboardInterrupt).
"""

from __future__ import annotations

import abc
import contextlib
import os
import signal
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable, Iterable, Iterator, Mapping, Sequence

from graspbench.errors import GraspbenchError
from graspbench.policies.registry import PolicySpec
from graspbench.running.isolation import tree
from graspbench.running.isolation.modes import Isolation


#: Thread-count variables a worker sets to 1 (parallelism is across workers) unless the user set them.
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def worker_env() -> dict[str, str]:
    """The environment a worker process starts with: one BLAS/OpenMP thread (parallelism is
    across workers) and EGL rendering, unless the user set them (read from this process's)."""
    env = {var: os.environ.get(var, "1") for var in THREAD_VARS}
    env["MUJOCO_GL"] = os.environ.get("MUJOCO_GL", "egl")
    return env


@contextlib.contextmanager
def environment(env: dict[str, str]):
    """``os.environ`` with ``env`` set for the block (what processes started in it inherit), then
    those variables as they were. What the block set besides stays set (``ray.init`` sets
    ``RAY_AUTH_MODE`` for the processes this one starts later)."""
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class BackendError(GraspbenchError):
    """A backend that cannot run at all (no worker process starts, ...)."""


@dataclass(frozen=True)
class ServerAddress:
    """Where a worker reaches a policy server (:mod:`graspbench.running.backends.policy_server`) and the key
    it must present: a Unix socket ``path`` on this machine, or (``path`` empty) TCP ``host`` and
    ``port``, for a server on another machine of a Ray cluster."""

    path: str
    authkey: bytes
    host: str = ""
    port: int = 0

    @property
    def target(self) -> str | tuple[str, int]:
        """The address as ``multiprocessing.connection`` takes it (a str is a Unix socket)."""
        return self.path if self.path else (self.host, self.port)

    def __str__(self) -> str:
        return self.path if self.path else f"{self.host}:{self.port}"


@dataclass(frozen=True)
class Task:
    """One trial of one policy, with everything a worker needs to run it."""

    suite: str  # a suite name or path, as ``load_suite`` takes it
    policy: PolicySpec  # the policy and its constructor options
    label: str  # the policy's name in the records (options included)
    trial_id: str  # names the scene: the same for every policy
    seed: int  # the trial seed the scene is built from
    index: int  # trial index within the run
    timeout_s: float  # wall-clock limit of the trial itself, loading excluded (s)
    server: ServerAddress | None = None  # the policy server that predicts for this task's policy, if any
    isolation: Isolation = Isolation()  # where the policy's own code runs (unserved policies)


@dataclass(frozen=True)
class Outcome:
    """What became of a task: the trial's rows, or why there are none."""

    rows: tuple[dict, ...] | None = None  # the records the trial wrote (one per attempt)
    failure: str = ""  # when ``rows`` is None: a ``Failure`` value (timeout, error, policy_error)
    detail: str = ""  # one line saying what happened
    wall_s: float = 0.0  # host wall time spent on the task (s)

    @classmethod
    def done(cls, rows: Iterable[dict]) -> "Outcome":
        return cls(rows=tuple(rows))

    @classmethod
    def failed(cls, failure: str, detail: str, wall_s: float = 0.0) -> "Outcome":
        return cls(rows=None, failure=str(failure), detail=detail[:300], wall_s=float(wall_s))


class Schedule:
    """The order every backend hands out tasks in: as given, except that a task whose worker died is
    re-run once, alone (nothing else runs beside it, so a second death is surely its own).

    A backend asks :meth:`take` for tasks whenever it has free workers, tells :meth:`died` when a
    worker dies under a task, and is done when :meth:`pending` is false and no task is running.
    """

    def __init__(self, tasks: Iterable[Task]) -> None:
        self.queue: deque[Task] = deque(tasks)  # not yet handed out
        self.reruns: deque[Task] = deque()  # died once: to be re-run alone
        self._retried: dict[Task, None] = {}  # every task whose worker died under it once, in order

    def pending(self) -> bool:
        """Whether a task is still to be handed out (queued or waiting to be re-run)."""
        return bool(self.queue or self.reruns)

    def take(self, running: Sequence[Task], free: int) -> list[Task]:
        """The tasks to start now on ``free`` idle workers while ``running`` are running: a re-run
        only on an idle pool, nothing beside a re-run, else the next queued tasks."""
        if free <= 0:
            return []
        if self.reruns:
            return [] if running else [self.reruns.popleft()]
        if any(t in self._retried for t in running):
            return []
        return [self.queue.popleft() for _ in range(min(free, len(self.queue)))]

    def died(self, task: Task) -> bool:
        """``task``'s worker died under it: True when it will be re-run (its first death), False
        when it already was (the backend reports the second death)."""
        if task in self._retried:
            return False
        self._retried[task] = None
        self.reruns.append(task)
        return True

    @property
    def reran(self) -> list[Task]:
        """The tasks whose worker died under them once (each re-run, or waiting to be), in order."""
        return list(self._retried)


def hand_on(ended: Iterable[tuple[Task, Outcome]], refill: Callable[[], None]) -> Iterator[tuple[Task, Outcome]]:
    """Yield the (task, outcome) pairs of ``ended`` (what one look at a worker found) after
    ``refill()`` has given the idle workers their next tasks, so that none waits while the
    runner records them. The pairs found are yielded even if the look or ``refill`` raises
    (Ctrl-C included), so no finished trial goes unrecorded."""
    found: list[tuple[Task, Outcome]] = []
    try:
        found.extend(ended)  # appended one by one: what was found before an exception stays
        if found:
            refill()
    finally:
        yield from found


class Backend(abc.ABC):
    """Executes tasks and yields ``(task, outcome)`` pairs as each ends (see the module docstring)."""

    @abc.abstractmethod
    def load(self, policies: Sequence[PolicySpec],
             isolation: Mapping[PolicySpec, Isolation] | None = None) -> dict[PolicySpec, str]:
        """Load each policy once, before any trial, as ``isolation`` says (default: each in the
        worker); returns each one's record label.

        Raises ``PolicyLoadError`` (one line naming the policy) for one that cannot be loaded,
        whether its constructor raises, calls ``sys.exit``, kills its process or hangs.
        """

    @abc.abstractmethod
    def map(self, tasks: Iterable[Task]) -> Iterator[tuple[Task, Outcome]]:
        """Run ``tasks``, yielding each with its outcome as it ends (order not guaranteed)."""

    def schedule(self, tasks: Iterable[Task]) -> Schedule:
        """The :class:`Schedule` of ``tasks`` for a ``map``, kept for :attr:`reran`."""
        self._schedule = Schedule(tasks)
        return self._schedule

    @property
    def reran(self) -> tuple[Task, ...]:
        """The tasks of the last ``map`` (made with :meth:`schedule`) whose worker died under them
        once (a crash, out of memory, a lost node), each to be re-run alone: a re-run that ends
        gives its record, a second death is recorded as such, and a run interrupted before the
        re-run leaves the trial unrecorded."""
        schedule = getattr(self, "_schedule", None)
        return tuple(schedule.reran) if schedule is not None else ()

    def start_workers(self, tasks: int) -> None:  # noqa: B027 - a backend that starts nothing ahead
        """Begin starting as many workers as ``tasks`` tasks will use, without waiting for them,
        so that they start while the first one loads the policies (``load`` uses a started one;
        ``map`` starts what is still missing). Raises ``BackendError`` where the backend cannot
        start at all (Ray unreachable); a worker that fails to start is reported by ``load`` or
        ``map``."""

    def close(self, *, abort: bool = False) -> None:  # noqa: B027 - a backend without resources
        """Release the backend's processes; ``abort`` ends running trials at once."""

    def __enter__(self) -> "Backend":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(abort=exc_type is not None)


def describe_exit(code: int | None) -> str:
    """``exit code 3`` or ``killed by SIGKILL`` for a process's ``exitcode``."""
    if code is None:
        return "still running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def end_process_group(proc, grace_s: float) -> None:
    """SIGKILL every descendant of ``proc`` (a started multiprocessing process that leads its own
    group; a worker adopts its descendants' orphans, so what its policy started in a session of
    its own is among them), then the process group it leads, so whatever it started ends with it;
    then ``proc`` itself if it is still there, and wait up to ``grace_s`` s for it."""
    if proc.pid is not None and proc.exitcode is None:
        try:
            os.kill(proc.pid, signal.SIGSTOP)  # it starts nothing more while its tree is ended
        except (ProcessLookupError, PermissionError):
            pass
        tree.end_descendants(proc.pid)
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    if proc.exitcode is None:
        proc.kill()
    proc.join(grace_s)


def watch_parent(parent_pid: int) -> None:
    """In a child process that leads its own process group: a daemon thread that, once the
    parent ``parent_pid`` is gone (SIGKILL, ...), ends the group (the child and whatever it
    started) within about a second, so nothing outlives the run."""

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent_pid:
                try:
                    tree.end_descendants(os.getpid())  # what it adopted too, in whatever group
                    if os.getpgrp() == os.getpid():  # only a group of its own (never the run's)
                        os.killpg(os.getpgrp(), signal.SIGKILL)
                finally:
                    os._exit(1)

    threading.Thread(target=watch, daemon=True, name="graspbench-watch-parent").start()
