"""The local backend: trials in spawned worker processes on this machine, one trial per worker at a time.

Each worker is a ``multiprocessing`` 'spawn' process (its own MuJoCo and EGL state) joined to
the parent by a pipe. The parent knows which task each worker holds and until when, so it can
end exactly one trial: a trial past its wall-clock limit has its worker killed (SIGKILL) and
replaced, and is reported as ``timeout``; a worker that dies during a trial (``os._exit``, a
segfault, the OOM killer) has that trial re-run alone, on an otherwise idle pool, and a second
death is reported naming the exit code: as ``policy_error`` when it came inside the policy's own
``reset`` or ``predict`` (a flag in memory shared with the parent says so), else as ``error``. ``workers=1`` runs the same way, in one
worker process, so a serial run is isolated exactly as a parallel one.

A worker goes through three phases, each with its own limit (seconds):
  starting  spawned, importing MuJoCo and graspbench        ``STARTUP_TIMEOUT_S``
  loading   building the task's suite and policy (cached)   ``load_timeout_s``
  running   the trial itself                                ``task.timeout_s``
Workers ignore SIGINT (Ctrl-C reaches the parent, which ends them) and exit on their own when
the parent process is gone.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import signal
import time
from multiprocessing.connection import wait
from typing import Iterable, Iterator, Mapping, Sequence

from graspbench.policies.registry import PolicyLoadError, PolicySpec
from graspbench.record import Failure
from graspbench.running.backends.base import (Backend, BackendError, Outcome, Schedule, Task, describe_exit,
                                              end_process_group, environment, hand_on, watch_parent, worker_env)
from graspbench.running.isolation.modes import Isolation

#: Seconds a fresh worker may take to import MuJoCo and graspbench before it is given up on.
STARTUP_TIMEOUT_S = 120.0
#: Seconds a worker gets to leave after being asked to, before it is killed.
EXIT_GRACE_S = 2.0


# ----------------------------------------------------------------------------- the worker process


def _worker_main(conn, parent_pid: int, in_policy) -> None:
    os.setpgrp()  # its own process group: killing the worker also ends what its policy started
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    watch_parent(parent_pid)  # the run gone: the worker and what its policy started end
    from graspbench.running.backends import worker

    worker.watch_policy_calls(in_policy)
    worker.setup_process()
    worker.warm_up()
    conn.send(("ready",))
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            msg = None
        if msg is None:  # nothing to flush or save: skip the interpreter's (slow) teardown
            worker.shutdown()
            os._exit(0)
        kind = msg[0]
        if kind == "load":
            specs, isolation = msg[1], msg[2]
            for i, spec in enumerate(specs):
                conn.send(("loading", i))
                try:
                    worker.load_policy(spec, isolation[i])
                    label = worker.policy_label(spec, isolation[i])
                except (Exception, SystemExit) as exc:
                    conn.send(("load_failed", i, worker.describe_load_error(spec, exc)))
                    break
                conn.send(("loaded", i, label))
        elif kind == "task":
            task = msg[1]
            outcome = worker.prepare(task)
            if outcome is None:
                conn.send(("started",))
                outcome = worker.run(task)
            conn.send(("done", outcome))


# ----------------------------------------------------------------------------- the parent's view of a worker


class _Worker:
    """One worker process as the parent sees it: its pipe, its task, its phase and deadline."""

    def __init__(self, ctx, index: int) -> None:
        parent_conn, child_conn = ctx.Pipe(duplex=True)
        # not daemonic, so a policy may start processes of its own (data loaders, ...); the backend
        # ends its workers in close(), and a worker whose parent is gone ends itself
        self.in_policy = ctx.Value("b", 0, lock=False)  # 1 while the worker runs policy code
        self.proc = ctx.Process(target=_worker_main, args=(child_conn, os.getpid(), self.in_policy), daemon=False,
                                name=f"graspbench-worker-{index}")
        with environment(worker_env()):  # BLAS/OpenMP read their thread counts when numpy is first imported
            self.proc.start()
        child_conn.close()
        self.conn = parent_conn
        self.ready = False
        self.task: Task | None = None
        self.phase = "starting"
        self.t_phase = time.monotonic()
        self.t_task = 0.0
        self.limit_s = STARTUP_TIMEOUT_S
        self.gone = False

    @property
    def deadline(self) -> float:
        return self.t_phase + self.limit_s

    def enter(self, phase: str, limit_s: float) -> None:
        self.phase, self.t_phase, self.limit_s = phase, time.monotonic(), float(limit_s)

    def send(self, msg) -> bool:
        try:
            self.conn.send(msg)
            return True
        except (BrokenPipeError, EOFError, OSError):
            return False

    def messages(self) -> Iterator[tuple]:
        """Every message already in the pipe (stops at a broken pipe: the process is gone)."""
        while True:
            try:
                if not self.conn.poll():
                    return
                yield self.conn.recv()
            except (EOFError, OSError):
                self.gone = True
                return
            except Exception:  # a message torn by the process dying mid-send
                self.gone = True
                return

    def dead(self) -> bool:
        return self.gone or self.proc.exitcode is not None

    def kill(self) -> None:
        end_process_group(self.proc, EXIT_GRACE_S)  # the worker and any process its policy started
        self.conn.close()
        self.gone = True

    def stop(self) -> None:
        """Ask the worker to leave (it finishes nothing: call only when idle)."""
        self.send(None)


class LocalBackend(Backend):
    """Trials on this machine, in up to ``workers`` spawned processes (see the module docstring).

    ``load_timeout_s``: seconds a worker may take to build a suite and a policy (the policy's
    constructor included); by default the runner passes the trial limit.
    """

    name = "local"

    def __init__(self, workers: int | None = None, load_timeout_s: float = 300.0) -> None:
        workers = (os.cpu_count() or 1) if workers is None else int(workers)
        if workers < 1:
            raise BackendError(f"workers must be >= 1, got {workers}")
        if not load_timeout_s > 0:
            raise BackendError(f"load_timeout_s must be > 0, got {load_timeout_s}")
        self.workers = workers
        self.load_timeout_s = float(load_timeout_s)
        self._ctx = mp.get_context("spawn")
        self._pool: list[_Worker] = []
        self._spawned = 0

    # ------------------------------------------------------------------ pool management

    def _spawn(self) -> _Worker:
        w = _Worker(self._ctx, self._spawned)
        self._spawned += 1
        self._pool.append(w)
        return w

    def start_workers(self, tasks: int) -> None:
        want = min(self.workers, max(0, int(tasks)))
        while sum(1 for w in self._pool if not w.dead()) < want:
            self._spawn()

    def _drop(self, w: _Worker) -> None:
        w.kill()
        if w in self._pool:
            self._pool.remove(w)

    def _assign(self, w: _Worker, task: Task) -> None:
        w.task, w.t_task = task, time.monotonic()
        if w.ready:
            w.enter("loading", self.load_timeout_s)
        w.send(("task", task))

    def _on_ready(self, w: _Worker) -> None:
        w.ready = True
        w.enter("loading" if w.task is not None else "idle", self.load_timeout_s if w.task is not None else math.inf)

    def _wait(self, workers: list[_Worker]) -> None:
        """Block until a worker has a message, dies, or its deadline passes."""
        if not workers:
            return
        timeout = max(0.0, min(w.deadline for w in workers) - time.monotonic())
        objs = [w.conn for w in workers] + [w.proc.sentinel for w in workers]
        wait(objs, None if math.isinf(timeout) else timeout)

    # ------------------------------------------------------------------ loading

    def load(self, policies: Sequence[PolicySpec],
             isolation: Mapping[PolicySpec, Isolation] | None = None) -> dict[PolicySpec, str]:
        specs = list(policies)
        if not specs:
            return {}
        w = next((w for w in self._pool if w.task is None and not w.dead()), None) or self._spawn()
        w.task = None
        w.send(("load", specs, [(isolation or {}).get(s, Isolation()) for s in specs]))
        if w.ready:
            w.enter("loading", self.load_timeout_s)
        labels: dict[PolicySpec, str] = {}
        current = 0
        while len(labels) < len(specs):
            self._wait([w])
            for msg in w.messages():
                if msg[0] == "ready":
                    w.ready = True
                    w.enter("loading", self.load_timeout_s)
                elif msg[0] == "loading":
                    current = msg[1]
                    w.enter("loading", self.load_timeout_s)
                elif msg[0] == "loaded":
                    labels[specs[msg[1]]] = msg[2]
                elif msg[0] == "load_failed":
                    self._drop(w)
                    raise PolicyLoadError(msg[2])
            if len(labels) == len(specs):
                break
            spec = str(specs[current])
            if w.dead():
                w.proc.join(EXIT_GRACE_S)
                code = w.proc.exitcode
                self._drop(w)
                if not w.ready:
                    raise BackendError(f"a worker process could not start ({describe_exit(code)})")
                raise PolicyLoadError(f"policy {spec!r} ended its process while loading ({describe_exit(code)})")
            if time.monotonic() >= w.deadline:
                self._drop(w)
                if not w.ready:
                    raise BackendError(f"a worker process did not start within {STARTUP_TIMEOUT_S:g} s")
                raise PolicyLoadError(f"policy {spec!r} did not load within {self.load_timeout_s:g} s "
                                      f"(the limit is --trial-timeout)")
        w.enter("idle", math.inf)
        return labels

    # ------------------------------------------------------------------ running

    def map(self, tasks: Iterable[Task]) -> Iterator[tuple[Task, Outcome]]:
        sched = self.schedule(tasks)
        if not sched.pending():
            return
        capacity = min(self.workers, len(sched.queue))
        while sched.pending() or any(w.task is not None for w in self._pool):
            self._fill(sched, capacity)
            self._wait(list(self._pool))
            for w in list(self._pool):
                yield from hand_on(self._service(w, sched), lambda: self._fill(sched, capacity))

    def _fill(self, sched: Schedule, capacity: int) -> None:
        """Hand tasks to the idle workers, starting workers up to ``capacity``."""
        running = [w.task for w in self._pool if w.task is not None]
        live = [w for w in self._pool if not w.dead()]
        free = sum(1 for w in live if w.task is None) + max(0, capacity - len(live))
        for task in sched.take(running, free):
            self._assign(self._idle_worker(), task)

    def _idle_worker(self) -> _Worker:
        for w in self._pool:
            if w.task is None and not w.dead():
                return w
        return self._spawn()

    def _service(self, w: _Worker, sched: Schedule) -> Iterator[tuple[Task, Outcome]]:
        """Handle what one worker has said or suffered since the last look."""
        for msg in w.messages():
            kind = msg[0]
            if kind == "ready":
                self._on_ready(w)
            elif kind == "started" and w.task is not None:
                w.enter("running", w.task.timeout_s)
            elif kind == "done" and w.task is not None:
                task, w.task = w.task, None
                w.enter("idle", math.inf)
                yield task, msg[1]
        task = w.task
        now = time.monotonic()
        if w.dead():
            w.proc.join(EXIT_GRACE_S)
            code = w.proc.exitcode
            in_policy = bool(w.in_policy.value)
            self._drop(w)
            if task is None:
                return
            if sched.died(task):  # re-run once, alone
                return
            if in_policy:  # the policy's own reset or predict ended its process: its failed attempt
                yield task, Outcome.failed(
                    Failure.POLICY_ERROR, f"the policy ended its worker process ({describe_exit(code)}) inside "
                                          f"its own code, again when re-run alone", now - w.t_task)
                return
            yield task, Outcome.failed(
                Failure.ERROR, f"the worker process died during this trial ({describe_exit(code)}: a crash "
                               f"or out of memory outside the policy's code), again when re-run alone", now - w.t_task)
        elif task is not None and now >= w.deadline:
            phase, limit = w.phase, w.limit_s
            self._drop(w)
            if phase == "running":
                yield task, Outcome.failed(
                    Failure.TIMEOUT, f"the trial ran past its {limit:g} s wall-clock limit; its worker was "
                                     f"killed and replaced", now - w.t_task)
            elif phase == "loading":
                yield task, Outcome.failed(
                    Failure.TIMEOUT, f"loading the suite and policy took longer than {limit:g} s; the worker "
                                     f"was killed and replaced", now - w.t_task)
            else:
                yield task, Outcome.failed(Failure.ERROR, f"the worker process did not start within {limit:g} s",
                                           now - w.t_task)

    # ------------------------------------------------------------------ shutdown

    def close(self, *, abort: bool = False) -> None:
        pool, self._pool = self._pool, []
        if not abort:
            for w in pool:
                if w.task is None:
                    w.stop()
            t_end = time.monotonic() + EXIT_GRACE_S
            for w in pool:
                if w.task is None:
                    w.proc.join(max(0.0, t_end - time.monotonic()))
        for w in pool:
            w.kill()
