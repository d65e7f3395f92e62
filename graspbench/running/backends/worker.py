"""What runs inside a worker process, whichever backend started it: load, then run trials.

A worker keeps one instance of each policy (built once with its options, reset before every
trial with the trial's seed) and one parsed copy of each suite, so a trial is the same pure
function of (suite, seed, policy) in any worker and any number of workers. An isolated policy's
instance is an :class:`~graspbench.running.isolation.proxy.IsolatedPolicy`: the policy itself
is built and run in its host process, and every process it started is ended after each of its
trials. A worker adopts the orphans of what its policies start (a child subreaper), and ends
every process still under it when it leaves (:func:`shutdown`).
"""

from __future__ import annotations

import os
import warnings

from graspbench.errors import GraspbenchError, describe
from graspbench.policies.registry import PolicySpec
from graspbench.record import Failure
from graspbench.running.backends.base import THREAD_VARS, Outcome, Task
from graspbench.running.isolation import tree
from graspbench.running.isolation.modes import Isolation

_CACHE: dict = {}


def setup_process() -> None:
    """One BLAS/OpenMP thread per worker and EGL rendering (in ``os.environ``; a backend that can
    also sets them before the process starts, since BLAS reads them when numpy is imported),
    freed memory kept for reuse (:func:`keep_freed_memory`), and the orphans of what its policies
    start adopted (a double fork or a new session leaves them in the worker's tree)."""
    tree.become_subreaper()
    for var in THREAD_VARS:
        os.environ.setdefault(var, "1")
    os.environ.setdefault("MUJOCO_GL", "egl")
    keep_freed_memory()
    from graspbench.trial.run import mark_trial_worker

    mark_trial_worker()  # a KeyboardInterrupt from policy code here is the policy's failure


#: glibc ``mallopt`` parameters (malloc.h) and the values :func:`keep_freed_memory` gives them (bytes).
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
MMAP_THRESHOLD_BYTES = 32 << 20  # the most glibc before 2.35 accepts
TRIM_THRESHOLD_BYTES = 128 << 20


def keep_freed_memory() -> bool:
    """Have glibc's malloc serve blocks up to 32 MiB from its heap, instead of mapping each one
    afresh and unmapping it when freed, and give the free top of its heap back to the system only
    beyond 128 MiB (freed blocks inside the heap are kept for reuse, as always).

    Each trial makes a new render context for its model (``camera.RGBDRenderer``): its
    offscreen and shadow buffers in Mesa's software OpenGL, mapped afresh, faulted in again
    every trial (4,000-7,300 page faults, 16-28 MB), which took 6-11 ms of an 80-100 ms
    ur5-wrist-single trial here. Nothing the trial computes changes; a worker's resident memory
    stays nearer its peak. Returns whether it applied: not outside glibc, nor when the user set
    ``MALLOC_MMAP_THRESHOLD_`` or ``MALLOC_TRIM_THRESHOLD_`` (their own choice stands)."""
    if any(os.environ.get(v) for v in ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")):
        return False
    try:
        import ctypes

        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # no mallopt (macOS); musl's answers 0 below
        return False
    # the trim threshold alone would fix the mmap threshold at its 128 KiB start: both or neither
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))


def warm_up() -> None:
    """Import the trial machinery (MuJoCo, the renderer), so a trial's clock measures the trial."""
    import graspbench.world.suite  # noqa: F401
    import graspbench.trial.run  # noqa: F401


def describe_load_error(spec: PolicySpec, exc: BaseException) -> str:
    """One line for a policy that cannot be loaded."""
    if isinstance(exc, GraspbenchError):
        return str(exc)
    if isinstance(exc, SystemExit):
        return f"policy {str(spec)!r}: loading it called sys.exit({exc.code})"
    return f"policy {str(spec)!r} failed to load: {type(exc).__name__}: {exc}"


class _Flag:
    """Stand-in for the shared flag when no backend watches this process."""

    value = 0


#: Set to 1 while this process runs the policy's own code (its ``reset`` or ``predict``), so a
#: backend that sees the process die can tell a policy that killed it from a harness failure.
#: A backend replaces it with a value in memory shared with the parent (``watch_policy_calls``).
IN_POLICY = _Flag()


def watch_policy_calls(flag) -> None:
    """Make ``flag.value`` (e.g. a ``multiprocessing.Value``) say when policy code is running."""
    global IN_POLICY
    IN_POLICY = flag


class _Watched:
    """A policy whose ``reset`` and ``predict`` raise ``IN_POLICY`` while they run."""

    def __init__(self, policy) -> None:
        self._policy = policy

    def __getattr__(self, name):
        return getattr(self._policy, name)

    def reset(self, seed: int) -> None:
        IN_POLICY.value = 1
        try:
            return self._policy.reset(seed)
        finally:
            IN_POLICY.value = 0

    def predict(self, obs):
        IN_POLICY.value = 1
        try:
            return self._policy.predict(obs)
        finally:
            IN_POLICY.value = 0


def load_policy(spec: PolicySpec, isolation: Isolation = Isolation()):
    """The cached instance of ``spec`` run as ``isolation`` says (built on first use: here, or
    in its host process); raises what loading raises."""
    key = ("policy", spec, isolation)
    if key not in _CACHE:
        if isolation.isolated:  # the policy's module is imported in its host process only
            from graspbench.running.isolation.proxy import IsolatedPolicy

            _CACHE[key] = _Watched(IsolatedPolicy(spec, isolation))
            return _CACHE[key]
        from graspbench.policies.registry import load_policy as build

        IN_POLICY.value = 1  # the constructor is the policy's own code too
        try:
            _CACHE[key] = _Watched(build(spec))
        finally:
            IN_POLICY.value = 0
    return _CACHE[key]


def policy_for(task: Task):
    """The policy a task's trial runs: the cached instance, or, when the task names a policy
    server, the cached :class:`~graspbench.running.backends.policy_server.ServedPolicy` that asks it."""
    if task.server is None:
        return load_policy(task.policy, task.isolation)
    from graspbench.running.backends.policy_server import ServedPolicy

    key = ("served", task.policy, task.server)
    if key not in _CACHE:
        _CACHE[key] = _Watched(ServedPolicy(task.policy, task.server))
    return _CACHE[key]


def policy_label(spec: PolicySpec, isolation: Isolation = Isolation()) -> str:
    """The record label of a loaded policy (an isolated one's as its host process reported it)."""
    if isolation.isolated:
        return load_policy(spec, isolation).label
    from graspbench.policies.registry import policy_label as label

    return label(spec)


def prepare(task: Task, build_suite=None) -> Outcome | None:
    """Load the task's suite and policy; None when ready, else the outcome that ends the task.

    ``build_suite``: a function of no arguments that returns the suite ``task.suite`` names, for
    a backend whose workers build it from what travelled with the task (default: ``load_suite``).
    """
    from graspbench.world.suite import load_suite

    key = ("suite", task.suite)
    try:
        if key not in _CACHE:
            # the run loaded this suite before any worker and showed its warnings (bad mesh
            # files, hard-to-grasp objects) once; a worker would only repeat them
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                _CACHE[key] = build_suite() if build_suite is not None else load_suite(task.suite)
    except (Exception, SystemExit) as exc:
        return Outcome.failed(Failure.ERROR, f"suite failed to load: {describe(exc)}")
    try:
        policy_for(task)
    except (Exception, SystemExit) as exc:
        if task.server is not None:
            from graspbench.running.backends.policy_server import ServerUnreachable

            if isinstance(exc, ServerUnreachable):  # the run's server is gone: the harness's failure
                return Outcome.failed(Failure.ERROR, str(exc))
        return Outcome.failed(Failure.POLICY_ERROR, describe_load_error(task.policy, exc))
    return None


def run(task: Task) -> Outcome:
    """Run one prepared trial in this process."""
    from graspbench.trial.run import run_trial

    suite = _CACHE[("suite", task.suite)]
    policy = policy_for(task)
    try:
        records = run_trial(suite.scene, suite.name, task.seed, policy, task.label, task.trial_id, suite.trial)
    except (Exception, SystemExit) as exc:  # run_trial records its own failures; this is a harness bug
        return Outcome.failed(Failure.ERROR, describe(exc))
    finally:
        if task.server is None and task.isolation.isolated:
            policy.end_trial()  # what the policy started ends with its trial, whatever session it moved to
    return Outcome.done(r.to_row() for r in records)


def shutdown() -> None:
    """End every isolated policy's host process and every process still under this worker (what
    its policies started and left running), before the worker leaves."""
    for key, value in list(_CACHE.items()):
        if key[0] == "policy" and key[2].isolated:
            value.close()
            del _CACHE[key]
    tree.end_descendants(os.getpid())
