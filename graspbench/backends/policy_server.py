"""A policy server: one process that runs a learned policy for every physics worker, in batches.

A network is expensive per call and cheap per image in a batch (on a GPU above all). With a
server, the workers of a run do not load the policies it serves: each trial's ``predict`` goes
to one server process, which gathers the requests waiting from all workers (up to
``max_batch``, waiting at most ``wait_s`` for more after the first), runs the policy's
:meth:`~graspbench.policies.api.Policy.predict_batch` once on them, and sends each worker its
answer. A policy is served only if it implements ``predict_batch`` itself
(:func:`~graspbench.policies.api.batches`); that is its promise that a prediction depends on the
observation alone, not on the other images of a batch nor on ``reset`` (a served policy's
``reset`` is not called), so the records equal those of a run without the server (the batched
maps equal single-image ones to float rounding; tests compare the records).

The server listens on a Unix socket (an ``authkey`` guards it) in a folder of its own, so it
serves workers on this machine: the local backend's, or a Ray instance on this machine. It
lives as long as the :class:`PolicyServer` context; a worker whose server is gone records the
trial as the harness's ``error`` (not the policy's failed attempt); a prediction that raised in
the server is the policy's ``policy_error``, for that image alone (a batch that raises is re-run
image by image). The run's manifest records the server's batch sizes.
"""

from __future__ import annotations

import itertools
import math
import multiprocessing as mp
import os
import secrets
import shutil
import signal
import sys
import tempfile
import threading
import time
from collections import Counter
from multiprocessing.connection import Client, Listener, wait
from typing import ClassVar, Sequence

from graspbench.backends.base import THREAD_VARS, ServerAddress
from graspbench.errors import GraspbenchError
from graspbench.policies.api import Policy
from graspbench.policies.registry import PolicySpec

#: Seconds the server may take to start and load its policies, unless the run says otherwise.
START_TIMEOUT_S = 300.0


class PolicyServerError(GraspbenchError, RuntimeError):
    """The server could not start, load a policy, or answer a request; one line saying why."""


# ----------------------------------------------------------------------------- the server process


def _serve(path: str, authkey: bytes, specs: list[PolicySpec], max_batch: int, wait_s: float, threads: int | None,
           conn) -> None:
    """The server process: load ``specs``, report which batch, then answer requests until told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the run, which ends the server
    for var in THREAD_VARS:  # before torch is imported: it reads them then
        if threads is not None:
            os.environ[var] = str(threads)
        else:
            os.environ.setdefault(var, "1")
    from graspbench.policies.api import batches
    from graspbench.policies.registry import load_policy, policy_label

    os.environ.setdefault("MUJOCO_GL", "egl")
    policies: dict[PolicySpec, Policy] = {}
    try:
        for spec in specs:
            p = load_policy(spec)
            if batches(p):
                policies[spec] = p
        listener = Listener(path, family="AF_UNIX", authkey=authkey)
    except (Exception, SystemExit) as exc:
        conn.send(("failed", f"{type(exc).__name__}: {exc}"))
        return
    conn.send(("ready", [policy_label(s) for s in policies], [str(s) for s in policies]))

    clients: list = []
    lock = threading.Lock()
    wake_r, wake_w = mp.Pipe(duplex=False)

    def accept() -> None:
        while True:
            try:
                c = listener.accept()
            except (EOFError, ConnectionError, mp.AuthenticationError):  # one client's handshake failed
                continue
            except OSError:  # the listener is closed: the server is ending
                return
            with lock:
                clients.append(c)
            wake_w.send(1)

    threading.Thread(target=accept, daemon=True).start()
    batch_sizes: Counter = Counter()

    def drop(c) -> None:
        with lock:
            if c in clients:
                clients.remove(c)
        c.close()

    def reply(c, msg) -> None:
        try:
            c.send(msg)
        except (OSError, EOFError):  # the worker left before its answer: nothing to tell it
            drop(c)

    def receive(ready, pending) -> None:
        for c in ready:
            if c is wake_r:
                wake_r.recv()
                continue
            if c is conn:
                continue
            try:
                msg = c.recv()
            except Exception:  # a worker gone (killed, replaced) or a torn message: forget it
                drop(c)
                continue
            if msg[0] == "predict" and msg[2] in policies:
                pending.append((c, msg[1], msg[2], msg[3]))
            elif msg[0] == "predict":
                reply(c, ("error", msg[1], f"policy {str(msg[2])!r} is not served here"))
            elif msg[0] == "hello":
                spec = msg[1]
                p = policies.get(spec)
                reply(c, ("hello", p.name, sorted(p.inputs), p.needs_ground_truth) if p is not None
                      else ("error", f"policy {str(spec)!r} is not served here"))
            elif msg[0] == "stats":
                reply(c, ("stats", dict(batch_sizes)))

    while True:
        with lock:
            watched = [conn, wake_r, *clients]
        ready = wait(watched)
        if conn in ready:
            return  # the parent asked us to stop (or is gone)
        pending: list = []
        receive(ready, pending)
        t_end = time.monotonic() + wait_s
        while pending and len(pending) < max_batch:  # a little longer for the other workers' requests
            left = t_end - time.monotonic()
            if left <= 0:
                break
            with lock:
                watched = [wake_r, *clients]
            more = wait(watched, left)
            if not more:
                break
            receive(more, pending)
        by_spec: dict[PolicySpec, list] = {}
        for req in pending:
            by_spec.setdefault(req[2], []).append(req)
        for spec, reqs in by_spec.items():
            for start in range(0, len(reqs), max_batch):
                chunk = reqs[start:start + max_batch]
                batch_sizes[len(chunk)] += 1
                for r, a in zip(chunk, _answers(policies[spec], chunk)):
                    reply(r[0], a)


def _answers(policy: Policy, chunk: list) -> list[tuple]:
    """``("ok", id, grasps)`` or ``("error", id, why)`` for each request of ``chunk``: one batch;
    if it raises, each request alone, so one bad image fails only its own trial, as unserved."""
    try:
        return [("ok", r[1], g) for r, g in zip(chunk, policy.predict_batch([r[3] for r in chunk]))]
    except Exception:
        if len(chunk) == 1:
            exc = sys.exc_info()[1]
            return [("error", chunk[0][1], f"{type(exc).__name__}: {exc}")]
    return [a for r in chunk for a in _answers(policy, [r])]


# ----------------------------------------------------------------------------- the driver's handle


class PolicyServer:
    """Start a server for the batching policies among ``specs`` (a context manager).

    ``max_batch``: images per ``predict_batch`` call at most (>= 1); ``wait_s``: how long the
    server waits for more requests after the first of a batch (s, >= 0); ``threads``: the CPU
    threads its torch uses (default: one, as a worker's, unless ``OMP_NUM_THREADS`` says
    otherwise; the same thread count gives the workers' own floating-point results, and on a
    GPU it does not matter). After ``start``, ``served`` maps each served spec to its record
    label and ``address`` is what workers need.
    """

    def __init__(self, specs: Sequence[PolicySpec], max_batch: int = 8, wait_s: float = 0.005,
                 start_timeout_s: float = START_TIMEOUT_S, threads: int | None = None) -> None:
        if not isinstance(max_batch, int) or isinstance(max_batch, bool) or max_batch < 1:
            raise PolicyServerError(f"the server's max_batch must be an integer >= 1, got {max_batch!r}")
        if not (isinstance(wait_s, (int, float)) and math.isfinite(wait_s) and wait_s >= 0):
            raise PolicyServerError(f"the server's wait must be a number of seconds >= 0, got {wait_s!r}")
        if threads is not None and (not isinstance(threads, int) or isinstance(threads, bool) or threads < 1):
            raise PolicyServerError(f"the server's threads must be an integer >= 1, got {threads!r}")
        self.threads = threads
        self.specs = list(specs)
        self.max_batch, self.wait_s, self.start_timeout_s = max_batch, float(wait_s), float(start_timeout_s)
        self.served: dict[PolicySpec, str] = {}
        self.address: ServerAddress | None = None
        self._proc = None
        self._conn = None
        self._dir: str | None = None

    def start(self) -> "PolicyServer":
        ctx = mp.get_context("spawn")
        self._dir = tempfile.mkdtemp(prefix="graspbench-server-")
        path = os.path.join(self._dir, "socket")
        key = secrets.token_bytes(16)
        parent, child = ctx.Pipe(duplex=True)
        self._proc = ctx.Process(target=_serve, args=(path, key, self.specs, self.max_batch, self.wait_s, self.threads, child),
                                 daemon=True, name="graspbench-policy-server")
        self._proc.start()
        child.close()
        self._conn = parent
        try:
            return self._wait_ready(parent, ServerAddress(path, key))
        except BaseException:  # the timeout, a failed load, Ctrl-C while waiting: nothing left behind
            self.close()
            raise

    def _wait_ready(self, parent, address: ServerAddress) -> "PolicyServer":
        if not parent.poll(self.start_timeout_s):
            raise PolicyServerError(f"the policy server did not start within {self.start_timeout_s:g} s")
        try:
            msg = parent.recv()
        except (EOFError, OSError):
            self._proc.join(2.0)
            raise PolicyServerError(f"the policy server ended while starting (exit code {self._proc.exitcode})") from None
        if msg[0] == "failed":
            raise PolicyServerError(f"the policy server could not load its policies: {msg[1]}")
        by_str = {str(s): s for s in self.specs}
        self.served = {by_str[s]: label for label, s in zip(msg[1], msg[2])}
        self.address = address
        return self

    def stats(self) -> dict[int, int]:
        """How many ``predict_batch`` calls the server made, by batch size."""
        if self.address is None:
            raise PolicyServerError("the policy server is not running")
        with Client(self.address.path, family="AF_UNIX", authkey=self.address.authkey) as c:
            c.send(("stats",))
            return c.recv()[1]

    def close(self) -> None:
        if self._conn is not None:
            try:
                self._conn.send(None)
            except (OSError, EOFError):
                pass
        if self._proc is not None:
            self._proc.join(2.0)
            if self._proc.exitcode is None:
                self._proc.kill()
                self._proc.join(2.0)
        if self._conn is not None:
            self._conn.close()
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
        self._proc = self._conn = self._dir = None
        self.address = None

    def __enter__(self) -> "PolicyServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()


# ----------------------------------------------------------------------------- the workers' side


class ServedPolicy(Policy):
    """What a worker runs in place of a served policy: ``predict`` asks the server.

    ``reset`` does nothing (a served policy promises not to depend on it); see :meth:`predict`
    for what a lost server or a failed prediction raises.
    """

    name: ClassVar[str] = "served"
    _ids = itertools.count()

    def __init__(self, spec: PolicySpec, address: ServerAddress) -> None:
        self.spec = spec
        try:
            self._conn = Client(address.path, family="AF_UNIX", authkey=address.authkey)
            self._conn.send(("hello", spec))
            msg = self._conn.recv()
        except (OSError, EOFError) as exc:
            raise PolicyServerError(f"cannot reach the policy server at {address.path}: {exc}") from None
        if msg[0] != "hello":
            raise PolicyServerError(msg[1])
        self.name = msg[1]  # instance attributes shadow the class's: the served policy's own
        self.inputs = frozenset(msg[2])
        self.needs_ground_truth = bool(msg[3])

    def predict(self, observation):
        """The served policy's grasps; a lost server or a garbled answer is the harness's failure
        (the trial's ``error``, raised as a TrialAbort), a prediction that raised is the policy's."""
        from graspbench.executor import TrialAbort
        from graspbench.record import Failure

        rid = next(self._ids)
        try:
            self._conn.send(("predict", rid, self.spec, observation))
            msg = self._conn.recv()
        except (OSError, EOFError):
            raise TrialAbort(Failure.ERROR, "the policy server is gone") from None
        if msg[1] != rid:
            raise TrialAbort(Failure.ERROR, f"the policy server answered request {msg[1]}, not {rid}")
        if msg[0] == "error":
            raise PolicyServerError(f"the policy server's {self.name}: {msg[2]}")
        return msg[2]
