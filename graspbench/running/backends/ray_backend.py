"""The Ray backend: trials in Ray actors, on this machine or across a Ray cluster, one trial per actor at a time.

``RayBackend(workers)`` starts a Ray instance of its own on this machine with ``workers`` CPUs
(``ray.init(address="local", num_cpus=workers)``) and ends it in :meth:`close`;
``RayBackend(workers, address="HOST:6379")`` (or ``"auto"``) joins a running cluster
(``ray start --head`` on one machine, ``ray start --address=HOST:6379`` on the others) and
leaves it running; ``workers`` then defaults to the cluster's CPUs. A process that has already
called ``ray.init`` has its Ray used as it is. Each worker is one actor
(:class:`~graspbench.running.backends.ray_worker.TrialActor`, one CPU, never restarted by Ray, no
method re-run by Ray) that runs one trial at a time, so the backend knows which trial each
actor holds and since when, as the local backend does with its processes:

  - a trial past its wall-clock limit has its actor killed (``ray.kill``: Ray ends the actor's
    process at once, even in a hung call; ``ray.cancel(force=True)`` is refused for actor
    calls) and replaced, and is reported as ``timeout``;
  - a trial whose actor dies (``os._exit``, a segfault, the OOM killer, a lost node) is re-run
    once, alone on an otherwise idle pool; a second death is ``policy_error`` when it came inside
    the policy's own code, else ``error``. Ray says only that the process died, not its exit
    code; the backend tells where it died from a flag file the actor keeps on its machine
    (:class:`~graspbench.running.backends.ray_worker.FileFlag`), read after the death on that machine.
    When that node is gone with it, the death is reported as ``error``.

An actor goes through three phases, each with its own limit (seconds):
  starting  scheduled, importing MuJoCo and graspbench     ``STARTUP_TIMEOUT_S`` (while no actor is up)
  loading   unpacking and building the suite and policy   ``load_timeout_s``
  running   the trial itself                              ``task.timeout_s``

An actor that dies while starting (its node lost, the OOM killer) is replaced. One that cannot
start at all (its creation or its ``ready`` failed: graspbench missing or broken on its node),
or more such deaths than the run has workers, end the run in one line.

Each task travels with its suite's text, the suite's object-set folder and a policy file
(:mod:`graspbench.running.backends.portable`), so a cluster node needs graspbench installed (the same
version) and nothing else; big object folders go to Ray's object store once per run.
Processes a policy starts itself are not ended with its actor (Ray ends the actor's process only).

Actors run with one BLAS/OpenMP thread and EGL unless the user set them (``base.worker_env``). A Ray
instance of the backend's own starts with them, so its waiting worker processes host the actors,
as do a cluster's started as docs/running.md says. Each actor says what it started with before it is
given a trial; where one lacks them, it is replaced and the run's actors carry them from then on
in a runtime environment, for which Ray starts each a fresh process (the policy server's actor
asks every node with a probe first, ``actor_options``).
"""

from __future__ import annotations

import logging
import math
import os
import re
import socket
import time
from dataclasses import replace
from typing import Iterable, Iterator, Mapping, Sequence

from graspbench.errors import RayMissing
from graspbench.policies.registry import PolicyLoadError, PolicySpec
from graspbench.record import Failure
from graspbench.running.backends.base import (Backend, BackendError, Outcome, Schedule, Task, environment, hand_on,
                                              worker_env)
from graspbench.running.backends.portable import PackedPolicy, PackedSuite, pack_policy, pack_suite
from graspbench.running.isolation.modes import Isolation

#: Seconds a new actor may take to be scheduled and import MuJoCo and graspbench, while no other is up.
STARTUP_TIMEOUT_S = 120.0
#: Seconds to wait for an actor's machine to say where the actor died, or for an idle actor to stop.
ASK_TIMEOUT_S = 20.0
#: Seconds to wait for a killed Ray process (the autoscaler monitor) to be reaped.
REAP_TIMEOUT_S = 5.0


def import_ray():
    """The ``ray`` module, or :class:`RayMissing` in one line saying how to install it."""
    try:
        import ray
    except ImportError:
        raise RayMissing("--backend ray needs Ray: pip install 'graspbench[ray]'") from None
    return ray


#: ``ray.init``'s options for every start or join here: no dashboard, Ray's own log at warnings only.
_QUIET = {"include_dashboard": False, "logging_level": logging.WARNING}


def start_local_ray(num_cpus: int) -> None:
    """Start a local Ray instance of ``num_cpus`` CPUs, quiet and without a dashboard, its processes
    carrying the actors' environment (:func:`~graspbench.running.backends.base.worker_env`) as a cluster
    started by docs/running.md's commands does, so that its actors need no runtime environment. Raises
    what ``ray.init`` raises (:class:`RayMissing` without Ray)."""
    ray = import_ray()
    with environment(worker_env()):
        ray.init(address="local", num_cpus=num_cpus, **_QUIET)


def shutdown_own_ray(ray) -> None:
    """``ray.shutdown()``, less the wait on Ray's autoscaler monitor where this process started
    the instance: that process, which has nothing to scale on an instance of one machine, ends on
    the SIGTERM of ``ray.shutdown`` only after its one-second grace, so it is killed first (about
    1 s of the 1.3 s a shutdown took here). A joined cluster's processes are not this process's:
    there it is the plain shutdown (the cluster stays up), as where Ray's internals differ from 2.60's."""
    try:
        from ray._private import ray_constants
        from ray._private import worker as ray_worker

        node = ray_worker._global_node
        for info in node.all_processes.get(ray_constants.PROCESS_TYPE_MONITOR, []) if node is not None else []:
            if info.process.poll() is None:
                info.process.kill()
                info.process.wait(timeout=REAP_TIMEOUT_S)
    except Exception:  # another Ray: its own shutdown does it all
        pass
    ray.shutdown()


#: Seconds :func:`_no_answer` waits for a cluster's head to accept a connection.
ANSWER_TIMEOUT_S = 5.0


def _no_answer(address: str, timeout_s: float = ANSWER_TIMEOUT_S) -> str:
    """Why nothing accepts a TCP connection at ``address`` (``HOST:PORT``), in a few words; ""
    where something does, or for an address of another form (``auto``, ``ray://...``), left to Ray."""
    host, sep, port = address.rpartition(":")
    if "://" in address or not sep or not host or not port.isdigit():
        return ""
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as exc:
        return exc.strerror or str(exc) or type(exc).__name__
    return ""


#: Where Ray looks for its token, for the one line that says how to give it.
_TOKEN_PLACES = "~/.ray/auth_token, RAY_AUTH_TOKEN or RAY_AUTH_TOKEN_PATH"


def _why_not_up(exc: BaseException) -> str:
    """Why ``ray.init`` failed, in one line. Where the cluster refused this process for want of
    Ray's token, the line says how to give it: Ray 2.60's ``ray start --head`` uses token
    authentication where a token exists (its local ``ray.init`` always), and a driver given an
    explicit address sends the token only under ``RAY_AUTH_MODE=token``. Ray's own exception
    names the refusal only in its cause's traceback."""
    chain, e = [], exc
    while e is not None and len(chain) < 8:
        chain.append(e)
        e = e.__cause__ or e.__context__
    if any(type(e).__name__ == "AuthenticationError" or "InvalidAuthToken" in str(e) for e in chain):
        if os.environ.get("RAY_AUTH_MODE", "").lower() != "token":
            return (f"the cluster asks for Ray's token: run with RAY_AUTH_MODE=token and the cluster's token "
                    f"({_TOKEN_PLACES}), or with --address auto on a machine of the cluster")
        return f"the cluster refused the token given ({_TOKEN_PLACES}): give the cluster's own"
    first = next((s for s in str(exc).splitlines() if s.strip()), type(exc).__name__)
    return first[:200]


def _is_death(ray, exc: BaseException) -> bool:
    """Whether ``exc``, raised by an actor call, says the actor's process is gone."""
    e = ray.exceptions
    return isinstance(exc, (e.RayActorError, e.WorkerCrashedError, e.NodeDiedError, e.OutOfMemoryError))


def ray_says(exc: BaseException) -> str:
    """The short reason Ray gives for a dead actor (its 'worker exit type'), else its first line."""
    text = str(exc)
    m = re.search(r"Worker exit type: (\w+)", text)
    if m:
        return f"Ray: worker exit type {m[1]}"
    if "ray.kill" in text:
        return "Ray: killed by ray.kill"
    first = next((line.strip() for line in text.splitlines() if line.strip()), type(exc).__name__)
    return f"Ray: {first[:120]}"


class _Actor:
    """One actor as the backend sees it: its handle, its task, the call it waits on, phase and deadline."""

    def __init__(self, handle, env: dict[str, str], with_env: bool) -> None:
        self.handle = handle
        self.env, self.with_env = env, with_env  # the environment it must start with; given in a runtime env
        self.ref = handle.ready.remote(list(env))  # the call whose answer is awaited
        self.run_ref = None  # a trial's ``run`` call, queued behind its ``prepare``
        self.info: dict | None = None  # what ``ready`` said: node, pid, flag, env
        self.task: Task | None = None
        self.t_task = 0.0
        self.phase, self.t_phase, self.limit_s = "starting", time.monotonic(), STARTUP_TIMEOUT_S

    @property
    def deadline(self) -> float:
        return self.t_phase + self.limit_s

    def enter(self, phase: str, limit_s: float) -> None:
        self.phase, self.t_phase, self.limit_s = phase, time.monotonic(), float(limit_s)

    @property
    def idle(self) -> bool:
        return self.info is not None and self.task is None


class RayBackend(Backend):
    """Trials in up to ``workers`` Ray actors (see the module docstring).

    ``workers``: actors at once (default: ``os.cpu_count()`` for a Ray instance of its own, the
    cluster's CPUs with ``address``). ``address``: a running cluster's address (``HOST:PORT`` or
    ``auto``); None starts a local instance. ``load_timeout_s``: seconds an actor may take to
    build a suite and a policy; by default the runner passes the trial limit.
    """

    name = "ray"

    def __init__(self, workers: int | None = None, *, address: str | None = None, load_timeout_s: float = 300.0) -> None:
        self._ray = import_ray()
        if workers is not None and int(workers) < 1:
            raise BackendError(f"workers must be >= 1, got {workers}")
        if not load_timeout_s > 0:
            raise BackendError(f"load_timeout_s must be > 0, got {load_timeout_s}")
        self.workers = None if workers is None else int(workers)
        self.address = address
        self.load_timeout_s = float(load_timeout_s)
        self._started_ray = False
        self._start_deaths = 0  # actors that died while starting (more than ``workers``: the run ends)
        self._runtime_env: dict | None = None  # the actors' runtime environment, once one lacked worker_env
        self._probed = False  # whether actor_options asked every node
        self._env: dict[str, str] = {}
        self._actor_base = self._actor_cls = None
        self._node = ""
        self._pool: list[_Actor] = []
        self._suites: dict[str, PackedSuite] = {}
        self._policies: dict[PolicySpec, PackedPolicy] = {}

    # ------------------------------------------------------------------ Ray, actors, packing

    def _connect(self) -> None:
        if self._actor_cls is not None:
            return
        ray = self._ray
        if not ray.is_initialized():
            silent = _no_answer(self.address) if self.address is not None else ""
            if silent:  # Ray itself would retry for minutes (20 tries of about 40 s each)
                raise BackendError(f"cannot connect to Ray at {self.address}: nothing answers there ({silent}); "
                                   f"is the cluster's head up (ray start --head), and is the port its --port "
                                   f"(6379 unless given)?")
            try:
                if self.address is None:
                    start_local_ray(self.workers or os.cpu_count() or 1)
                else:
                    ray.init(address=self.address, **_QUIET)
            except Exception as exc:  # ConnectionError, a bad address, ...: one line
                where = "start a local Ray instance" if self.address is None else f"connect to Ray at {self.address}"
                raise BackendError(f"cannot {where}: {_why_not_up(exc)}") from None
            self._started_ray = True
        if self.workers is None:
            self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        from graspbench.running.backends.ray_worker import TrialActor

        self._env = worker_env()
        self._actor_base = ray.remote(TrialActor)
        self._make_actor_cls()
        self._node = ray.get_runtime_context().get_node_id()

    def _make_actor_cls(self) -> None:
        self._actor_cls = self._actor_base.options(num_cpus=1, max_restarts=0, max_task_retries=0,
                                                   **self._env_options())

    def _carry_env(self) -> None:
        """From now on, start actors with ``worker_env`` in a runtime environment."""
        if self._runtime_env is None:
            self._runtime_env = {"env_vars": dict(self._env)}
            self._make_actor_cls()

    # the policy server's actor (graspbench.running.backends.ray_policy_server) starts beside the workers with these

    @property
    def ray(self):
        """The ``ray`` module this backend uses."""
        return self._ray

    def connect(self) -> None:
        """Start or join Ray now (it is otherwise done on the first ``load`` or ``map``)."""
        self._connect()

    def actor_options(self) -> dict:
        """Ray options that give an actor ``worker_env`` (the policy server's): none where the
        workers of every node already start with it (a Ray instance this backend started, or a
        cluster started with it: docs/running.md's ``ray start``), else a runtime environment of those
        variables, for which Ray starts each actor a fresh process (about 2 s more on this
        machine). Asks every node with a probe (once) unless an actor already needed the runtime
        environment; from then on the run's own actors carry it too."""
        self._connect()
        if self._runtime_env is None and not self._started_ray and not self._probed:
            self._probed = True
            if self._some_node_lacks_env():
                self._carry_env()
        return self._env_options()

    def _env_options(self) -> dict:
        return {} if self._runtime_env is None else {"runtime_env": self._runtime_env}

    def _some_node_lacks_env(self) -> bool:
        """Whether a probe on some alive node with CPUs finds its workers without ``worker_env``
        (also when a node does not answer)."""
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        from graspbench.running.backends.ray_worker import worker_environment

        ray, want = self._ray, self._env
        nodes = [n["NodeID"] for n in ray.nodes() if n.get("Alive") and n.get("Resources", {}).get("CPU", 0) > 0]
        probe = ray.remote(worker_environment)
        try:
            seen = ray.get([probe.options(num_cpus=0, max_retries=0, scheduling_strategy=NodeAffinitySchedulingStrategy(
                node_id=n, soft=False)).remote(list(want)) for n in nodes], timeout=ASK_TIMEOUT_S)
        except Exception:  # a node too busy or gone: give every actor the variables
            seen = []
        return not (seen and all(env == want for env in seen))

    def packed_policy(self, spec: PolicySpec) -> PackedPolicy:
        """``spec`` as it travels to another node (a policy file's text with it), packed once per run."""
        return self._packed_policy(spec)

    def start_workers(self, tasks: int) -> None:
        self._connect()
        want = min(self.workers, max(0, int(tasks)))
        while len(self._pool) < want:
            self._spawn()

    def _spawn(self) -> _Actor:
        a = _Actor(self._actor_cls.remote(), self._env, self._runtime_env is not None)
        self._pool.append(a)
        return a

    def _up(self, a: _Actor, info: dict) -> bool:
        """Take ``a`` as up with what its ``ready`` said; False (and ``a`` dropped) where it started
        without ``worker_env`` and was not given it: its node's workers lack it, so this and every
        later actor carries it in a runtime environment (a replacement then starts). Checked
        here, on the actors themselves, so that where every node has it no probe takes one of the
        workers Ray keeps waiting, which an actor would start in at once."""
        if info.get("env") != a.env:
            if not a.with_env:
                self._drop(a)
                self._carry_env()
                return False
            logging.getLogger(__name__).warning(
                "a Ray worker given the environment %s in a runtime environment started with %s", a.env, info.get("env"))
        a.info, a.ref = info, None
        a.enter("idle", math.inf)
        return True

    def _forget_flag(self, a: _Actor) -> int | None:
        """Read and remove a gone actor's flag file on its own machine (None: its machine does not answer)."""
        if not a.info:
            return None
        from graspbench.running.backends.ray_worker import read_flag

        if a.info["node"] == self._node:
            return read_flag(a.info["flag"])
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        ray = self._ray
        try:
            ref = ray.remote(read_flag).options(
                num_cpus=0, max_retries=0,
                scheduling_strategy=NodeAffinitySchedulingStrategy(node_id=a.info["node"], soft=False)).remote(a.info["flag"])
            return ray.get(ref, timeout=ASK_TIMEOUT_S)
        except Exception:  # the node is gone, or too busy to answer
            return None

    def _drop(self, a: _Actor, *, kill: bool = True) -> None:
        if kill:
            try:
                self._ray.kill(a.handle, no_restart=True)
            except Exception:
                pass
        if a in self._pool:
            self._pool.remove(a)

    def _packed_suite(self, source: str) -> PackedSuite:
        if source not in self._suites:
            packed = pack_suite(source)
            if packed.objects is not None:  # the files go to the object store once; tasks carry a reference
                packed = replace(packed, objects=self._ray.put(packed.objects))
            self._suites[source] = packed
        return self._suites[source]

    def _packed_policy(self, spec: PolicySpec) -> PackedPolicy:
        if spec not in self._policies:
            self._policies[spec] = pack_policy(spec)
        return self._policies[spec]

    def _await_start(self, starting: list[_Actor]) -> _Actor:
        """Wait for the first of ``starting`` to be up and return it. One that started without the
        actors' environment (``_up``) or died while starting (``_start_died``) is replaced and the
        wait goes on; a BackendError if none starts within ``STARTUP_TIMEOUT_S`` of the last answer."""
        starting = list(starting)
        while True:
            ready, _ = self._ray.wait([a.ref for a in starting], num_returns=1, timeout=STARTUP_TIMEOUT_S)
            if not ready:
                for a in starting:
                    self._drop(a)
                raise BackendError(f"no Ray worker started within {STARTUP_TIMEOUT_S:g} s: does the cluster have a "
                                   f"free CPU (ray status)?")
            a = next(a for a in starting if a.ref in ready)
            starting.remove(a)
            try:
                info = self._ray.get(a.ref)
            except Exception as exc:
                self._drop(a)
                self._start_died(exc)
            else:
                if self._up(a, info):
                    return a
            starting.append(self._spawn())

    def _start_died(self, exc: BaseException) -> None:
        """An actor died, or its ``ready`` failed, while it started. A BackendError in one line
        where it cannot start at all (its creation failed: graspbench missing or broken on its
        node) or after more such deaths than the run has workers; else (its node lost, the OOM
        killer) the caller goes on, and a replacement starts."""
        lost = _is_death(self._ray, exc) and not getattr(exc, "actor_init_failed", False)
        self._start_deaths += lost
        if not lost or self._start_deaths > (self.workers or 1):
            raise BackendError(self._start_failure(exc)) from None

    @staticmethod
    def _start_failure(exc: BaseException) -> str:
        return f"a Ray worker could not start ({ray_says(exc)}); is this graspbench installed on every node?"

    # ------------------------------------------------------------------ loading

    def load(self, policies: Sequence[PolicySpec],
             isolation: Mapping[PolicySpec, Isolation] | None = None) -> dict[PolicySpec, str]:
        specs = list(policies)
        if not specs:
            return {}
        self._connect()
        packed = [self._packed_policy(s) for s in specs]
        a = next((a for a in self._pool if a.idle), None) \
            or self._await_start([a for a in self._pool if a.info is None and a.task is None] or [self._spawn()])
        labels: dict[PolicySpec, str] = {}
        for spec, p in zip(specs, packed):
            ref = a.handle.load.remote(p, (isolation or {}).get(spec, Isolation()))
            ready, _ = self._ray.wait([ref], timeout=self.load_timeout_s)
            if not ready:
                self._drop(a)
                self._forget_flag(a)
                raise PolicyLoadError(f"policy {str(spec)!r} did not load within {self.load_timeout_s:g} s "
                                      f"(the limit is --trial-timeout)")
            try:
                kind, value = self._ray.get(ref)
            except Exception as exc:  # the actor died while loading
                self._drop(a)
                self._forget_flag(a)
                raise PolicyLoadError(f"policy {str(spec)!r} ended its process while loading ({ray_says(exc)})") from None
            if kind == "failed":
                self._drop(a)
                self._forget_flag(a)
                raise PolicyLoadError(value)
            labels[spec] = value
        return labels

    # ------------------------------------------------------------------ running

    def map(self, tasks: Iterable[Task]) -> Iterator[tuple[Task, Outcome]]:
        sched = self.schedule(tasks)
        if not sched.pending():
            return
        self._connect()
        capacity = min(self.workers, len(sched.queue))
        while sched.pending() or any(a.task is not None for a in self._pool):
            self._fill(sched, capacity)
            done = self._wait()
            for a in list(self._pool):
                yield from hand_on(self._service(a, done, sched), lambda: self._fill(sched, capacity))

    def _fill(self, sched: Schedule, capacity: int) -> None:
        """Start actors up to ``capacity`` (one for a re-run alone) and hand tasks to the idle ones."""
        while len(self._pool) < (capacity if sched.queue else 1 if sched.reruns else 0):
            self._spawn()
        idle = [a for a in self._pool if a.idle]
        running = [a.task for a in self._pool if a.task is not None]
        for a, task in zip(idle, sched.take(running, len(idle))):
            self._assign(a, task)

    def _assign(self, a: _Actor, task: Task) -> None:
        suite, policy = self._packed_suite(task.suite), self._packed_policy(task.policy)
        a.task, a.t_task = task, time.monotonic()
        a.ref = a.handle.prepare.remote(task, suite, policy)
        a.run_ref = a.handle.run.remote()  # queued behind prepare: no round trip between them
        a.enter("loading", self.load_timeout_s)

    def _wait(self) -> set:
        """Block until an awaited call answers or a deadline passes; returns the answered refs."""
        ray = self._ray
        refs = [a.ref for a in self._pool if a.ref is not None]
        if not refs:
            return set()
        deadlines = [a.deadline for a in self._pool if a.ref is not None]
        timeout = max(0.0, min(deadlines) - time.monotonic())
        ray.wait(refs, num_returns=1, timeout=None if math.isinf(timeout) else timeout)
        ready, _ = ray.wait(refs, num_returns=len(refs), timeout=0)
        return set(ready)

    def _service(self, a: _Actor, done: set, sched: Schedule) -> Iterator[tuple[Task, Outcome]]:
        """Handle what one actor answered or failed to answer in time since the last look."""
        ray = self._ray
        task, now = a.task, time.monotonic()
        if a.ref is not None and a.ref in done:
            ref, a.ref = a.ref, None
            try:
                value = ray.get(ref)
            except Exception as exc:
                if _is_death(ray, exc):
                    yield from self._died(a, exc, sched)
                    return
                self._drop(a)  # a call that raised (nothing graspbench does): end the task, replace the actor
                if a.phase == "starting":
                    raise BackendError(self._start_failure(exc)) from None
                if task is not None:
                    yield task, Outcome.failed(Failure.ERROR, f"the Ray worker failed: {ray_says(exc)}", now - a.t_task)
                return
            if a.phase == "starting":
                self._up(a, value)  # else dropped: ``_fill`` starts one that carries the environment
            elif a.phase == "loading" and value is None:  # prepared: the trial's own clock starts
                a.ref, a.run_ref = a.run_ref, None
                a.enter("running", task.timeout_s)
            else:  # the trial's outcome, or prepare's when it ended the task
                a.task, a.run_ref = None, None
                a.enter("idle", math.inf)
                if value is None:
                    value = Outcome.failed(Failure.ERROR, "the Ray worker held no prepared trial", now - a.t_task)
                yield task, value
        elif now >= a.deadline:
            if a.phase == "starting":
                if not any(b.info is not None for b in self._pool):
                    self._drop(a)
                    raise BackendError(f"no Ray worker started within {STARTUP_TIMEOUT_S:g} s: does the cluster have "
                                       f"a free CPU (ray status)?")
                a.enter("starting", STARTUP_TIMEOUT_S)  # others are up: let it join when it can
                return
            if task is None:
                return
            phase, limit = a.phase, a.limit_s
            self._drop(a)
            self._forget_flag(a)
            if phase == "running":
                yield task, Outcome.failed(
                    Failure.TIMEOUT, f"the trial ran past its {limit:g} s wall-clock limit; its Ray worker was "
                                     f"killed and replaced", now - a.t_task)
            else:
                yield task, Outcome.failed(
                    Failure.TIMEOUT, f"loading the suite and policy took longer than {limit:g} s; the Ray worker "
                                     f"was killed and replaced", now - a.t_task)

    def _died(self, a: _Actor, exc: BaseException, sched: Schedule) -> Iterator[tuple[Task, Outcome]]:
        task, phase = a.task, a.phase
        self._drop(a)
        if phase == "starting":
            self._start_died(exc)
            return  # ``_fill`` starts a replacement, on a node that is there
        in_policy = self._forget_flag(a)
        if task is None:
            return
        if sched.died(task):  # re-run once, alone
            return
        wall = time.monotonic() - a.t_task
        why = ray_says(exc)
        if in_policy == 1:  # the policy's own constructor, reset or predict ended its process
            yield task, Outcome.failed(
                Failure.POLICY_ERROR, f"the policy ended its Ray worker process ({why}) inside its own code, again "
                                      f"when re-run alone", wall)
            return
        where = ("outside the policy's code" if in_policy == 0
                 else "its node could not say whether inside the policy's code")
        yield task, Outcome.failed(
            Failure.ERROR, f"the Ray worker process died during this trial ({why}; {where}: a crash, out of memory "
                           f"or a lost node), again when re-run alone", wall)

    # ------------------------------------------------------------------ shutdown

    def close(self, *, abort: bool = False) -> None:
        pool, self._pool = self._pool, []
        if self._actor_cls is not None:
            ray = self._ray
            if not abort:  # idle actors remove their flag files themselves
                stops = [a.handle.stop.remote() for a in pool if a.idle]
                if stops:
                    try:
                        ray.wait(stops, num_returns=len(stops), timeout=ASK_TIMEOUT_S)
                    except Exception:
                        pass
            for a in pool:
                self._drop(a)
                if not abort and not a.idle:
                    self._forget_flag(a)
                elif abort and a.info and a.info["node"] == self._node:
                    self._forget_flag(a)
        if self._started_ray:
            self._started_ray = False
            self._actor_cls = None
            self._runtime_env, self._probed, self._start_deaths = None, False, 0  # a next instance is asked afresh
            shutdown_own_ray(self._ray)
