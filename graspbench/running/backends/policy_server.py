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
serves workers on this machine (the local backend's), or with ``host`` on a TCP port of that
address, for workers anywhere (the Ray backend's: :mod:`graspbench.running.backends.ray_policy_server`
runs it in a Ray actor, on a GPU node for a CUDA policy). It lives as long as the
:class:`PolicyServer` context. The server process runs no policy code: a
predictor process of its own loads the policies and runs each batch, and the server replaces it
(loading the policies again) when it dies or hangs. So a prediction that misbehaves costs its
own trial what it costs without the server, and the server goes on:

  - a prediction that raises is the policy's ``policy_error``, for that image alone (a batch
    that raises is re-run image by image);
  - a prediction that ends the predictor process (``os._exit``, a segfault) ends the worker
    that asked for it the same way (the same exit code or signal, inside the policy's call), so
    the backend does what it does for a policy that kills its worker: it re-runs the trial once,
    alone, and records a second death as ``policy_error``. A batch that ends the predictor is
    re-run image by image first, so only an image that ends it alone is blamed;
  - a batch still running after ``hang_s`` seconds is taken for hung: the predictor is killed
    and replaced and the batch re-run image by image; an image that hangs alone is never
    answered, so its trial ends at its own wall-clock limit as the backend's ``timeout``, as
    without the server.

The other trials of such a batch, and those whose requests wait behind it, get the answers they
get without the server, later: by up to two ``hang_s`` and two predictor starts (a run's
``hang_s`` is a quarter of its trial limit), which their records do not show unless it takes a
trial past its own limit. One prediction alone that takes longer than ``hang_s`` counts as a
hang. A worker whose server is gone, or whose predictor cannot be started again, records the
trial as the harness's ``error``. The run's manifest records the server's batch sizes.
"""

from __future__ import annotations

import itertools
import math
import multiprocessing as mp
import os
import secrets
import shutil
import signal
import socket
import tempfile
import threading
import time
from collections import Counter, deque
from multiprocessing.connection import Client, Listener, answer_challenge, deliver_challenge, wait
from typing import ClassVar, Sequence

from graspbench.errors import GraspbenchError
from graspbench.policies.api import Policy
from graspbench.policies.registry import PolicySpec
from graspbench.running.backends.base import THREAD_VARS, ServerAddress, describe_exit, end_process_group, watch_parent

#: Seconds the server may take to start and load its policies, unless the run says otherwise.
START_TIMEOUT_S = 300.0
#: Seconds the server's processes get to leave after being asked to, before they are killed.
EXIT_GRACE_S = 2.0


class PolicyServerError(GraspbenchError, RuntimeError):
    """The server could not start, load a policy, or answer a request; one line saying why."""


class ServerUnreachable(PolicyServerError):
    """A worker cannot reach its run's policy server (gone, or its machine is): the harness's
    failure, recorded as the trial's ``error``, not the policy's."""


#: TCP keepalive of a worker's connection to a server on another machine: idle s, probe interval
#: s, probes. A server whose machine is lost is noticed within about 25 s (the trial's ``error``);
#: a new connection to a lost machine takes the system's connect timeout (about 2 min on Linux).
KEEPALIVE = (10, 5, 3)
#: Seconds a new connection has to prove the run's key before the server drops it (each
#: connection shakes hands on a thread of its own: a silent one keeps no other worker waiting).
HANDSHAKE_S = 10.0
#: Handshakes in progress at most; further connections wait in the listen backlog meanwhile.
HANDSHAKES = 64


# ----------------------------------------------------------------------------- the predictor process


def _predict_main(conn, specs: list[PolicySpec], threads: int | None, parent_pid: int,
                  load_as: dict[PolicySpec, PolicySpec] | None = None) -> None:
    """The predictor: load the batching policies among ``specs`` (each as ``load_as`` says, else
    as it is), report them, then run each ``(spec, observations)`` it is sent and send back
    ``("ok", answers)`` or ``("raised", why)``."""
    os.setpgrp()  # its own process group: killing it also ends what its policies started
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the run, which ends the server
    watch_parent(parent_pid)  # the server gone: the predictor and what its policies started end
    for var in THREAD_VARS:  # before torch is imported: it reads them then
        if threads is not None:
            os.environ[var] = str(threads)
        else:
            os.environ.setdefault(var, "1")
    os.environ.setdefault("MUJOCO_GL", "egl")
    from graspbench.policies.api import batches
    from graspbench.policies.registry import load_policy, policy_label

    policies, labels = {}, []
    try:
        for spec in specs:
            here = (load_as or {}).get(spec, spec)
            p = load_policy(here)
            if batches(p):
                policies[spec] = p
                labels.append(policy_label(here))  # a stand-in's label is the run's: class name and options
    except (Exception, SystemExit) as exc:
        conn.send(("failed", f"{type(exc).__name__}: {exc}"))
        return
    conn.send(("ready", labels, [str(s) for s in policies],
               {str(s): (p.name, sorted(p.inputs), p.needs_ground_truth) for s, p in policies.items()}))
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            msg = None
        if msg is None:  # the server is ending
            os._exit(0)
        spec, observations = msg
        try:
            answers = list(policies[spec].predict_batch(observations))
            if len(answers) != len(observations):
                raise ValueError(f"predict_batch returned {len(answers)} answers for {len(observations)} images")
            conn.send(("ok", answers))
        except (Exception, SystemExit) as exc:  # a policy that raises, or answers that cannot be sent
            conn.send(("raised", f"{type(exc).__name__}: {exc}"))


class _Predictor:
    """The server's view of its predictor process: start it, run one batch on it with a time
    limit, and replace it when it dies or hangs."""

    def __init__(self, specs: list[PolicySpec], threads: int | None, start_timeout_s: float, stop,
                 load_as: dict[PolicySpec, PolicySpec] | None = None) -> None:
        self.specs, self.threads, self.start_timeout_s, self.load_as = specs, threads, start_timeout_s, load_as
        self.stop = stop  # the server's pipe from its owner: readable when the server is to end
        self.proc = self.conn = None
        self.broken = ""  # why no predictor can be started, once one could not be

    def start(self) -> tuple:
        """Start a predictor; its ready message, or raise PolicyServerError saying why not."""
        ctx = mp.get_context("spawn")
        parent, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_predict_main, args=(child, self.specs, self.threads, os.getpid(), self.load_as),
                                daemon=False, name="graspbench-policy-predictor")  # its policies may start processes
        self.proc.start()
        child.close()
        self.conn = parent
        if not parent.poll(self.start_timeout_s):
            self.kill()
            raise PolicyServerError(f"took longer than {self.start_timeout_s:g} s to load its policies")
        try:
            msg = parent.recv()
        except (EOFError, OSError):
            self.proc.join(EXIT_GRACE_S)
            code = self.proc.exitcode
            self.kill()
            raise PolicyServerError(f"ended while loading its policies ({describe_exit(code)})") from None
        if msg[0] == "failed":
            self.kill()
            raise PolicyServerError(f"could not load its policies: {msg[1]}")
        return msg

    def _replace(self) -> None:
        self.kill()
        try:
            self.start()
        except PolicyServerError as exc:
            self.broken = f"could not start its predictor again: {exc}"

    def run(self, spec: PolicySpec, observations: list, hang_s: float | None) -> tuple:
        """One ``predict_batch`` call: ``("ok", answers)``, ``("raised", why)``, ``("died", exit code)``,
        ``("hung",)`` after ``hang_s`` seconds, ``("lost", why)`` without a predictor, or ``("stop",)``."""
        if not self.broken and (self.proc is None or self.proc.exitcode is not None):
            self._replace()  # it died between batches (a thread of the policy's): not this batch's doing
        if self.broken:
            return ("lost", self.broken)
        try:
            self.conn.send((spec, observations))
        except (OSError, EOFError):  # it died just now, before this batch reached it
            self._replace()
            if self.broken:
                return ("lost", self.broken)
            self.conn.send((spec, observations))
        ready = wait([self.conn, self.proc.sentinel, self.stop], hang_s)
        if self.stop in ready:
            return ("stop",)
        if not ready:
            self._replace()
            return ("hung",)
        try:
            if self.conn in ready:  # (its answer is in the pipe before it can end)
                return self.conn.recv()
        except (EOFError, OSError):
            pass
        self.proc.join(EXIT_GRACE_S)
        code = self.proc.exitcode
        self._replace()
        return ("died", code)

    def kill(self) -> None:
        if self.proc is not None:  # the predictor and any process its policies started (its own group)
            end_process_group(self.proc, EXIT_GRACE_S)
        if self.conn is not None:
            self.conn.close()
        self.proc = self.conn = None

    def close(self) -> None:
        """Ask the predictor to leave; kill it if it does not."""
        if self.conn is not None and self.proc is not None and self.proc.exitcode is None:
            try:
                self.conn.send(None)
            except (OSError, EOFError):
                pass
            self.proc.join(EXIT_GRACE_S)
        self.kill()


# ----------------------------------------------------------------------------- the server process


def _serve(address: str | tuple[str, int], authkey: bytes, specs: list[PolicySpec], max_batch: int, wait_s: float,
           hang_s: float | None, start_timeout_s: float, threads: int | None, conn,
           load_as: dict[PolicySpec, PolicySpec] | None = None, handshake_s: float = HANDSHAKE_S) -> None:
    """The server process: start the predictor, report which policies it serves and where it
    listens (a Unix socket path, or a TCP (host, port) with port 0 for any free one), then answer
    requests until told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the run, which ends the server
    os.setpgrp()  # its own process group: the owner can end it (its predictor leads another)
    predictor = _Predictor(specs, threads, start_timeout_s, conn, load_as)
    try:
        _, labels, served, about = predictor.start()
        listener = Listener(address, backlog=128)  # no key here: each connection's handshake runs apart
    except (Exception, SystemExit) as exc:
        predictor.kill()
        why = str(exc) if isinstance(exc, PolicyServerError) else f"could not start: {type(exc).__name__}: {exc}"
        conn.send(("failed", why))
        return
    policies = {s: about[str(s)] for s in specs if str(s) in served}
    conn.send(("ready", labels, served, listener.address))

    clients: list = []
    lock = threading.Lock()
    wake_r, wake_w = mp.Pipe(duplex=False)

    closed = threading.Event()

    wake_lock = threading.Lock()
    slots = threading.BoundedSemaphore(HANDSHAKES)

    def accept() -> None:
        while True:
            slots.acquire()
            try:
                c = listener.accept()
            except Exception:
                slots.release()
                if closed.is_set():  # the listener is closed: the server is ending
                    return
                time.sleep(0.01)  # an error that repeats (no file descriptor left) does not spin
                continue
            try:
                threading.Thread(target=handshake, args=(c,), daemon=True).start()
            except Exception:  # no thread to be had (RuntimeError): refuse this one, go on
                c.close()
                slots.release()
                time.sleep(0.01)

    def handshake(c) -> None:
        """Admit a connection that proves the run's key within ``handshake_s``; drop any other
        (a wrong key, stray bytes on a TCP port, a client that connects and says nothing)."""
        guard, settled, late = threading.Lock(), threading.Event(), threading.Event()

        def expire() -> None:  # ends a handshake still waiting: its blocked read sees the end of the stream
            with guard:
                if not settled.is_set():
                    late.set()
                    _shut(c)

        timer = threading.Timer(handshake_s, expire)
        timer.daemon = True
        try:
            timer.start()
            deliver_challenge(c, authkey)
            answer_challenge(c, authkey)
            ok = True
        except Exception:
            ok = False
        finally:
            with guard:  # settled before the timer acts: it no longer touches the connection
                settled.set()
                ok = ok and not late.is_set()
            timer.cancel()
            slots.release()
        if ok:
            with lock:
                ok = not closed.is_set()
                if ok:
                    clients.append(c)
        if not ok:
            c.close()
            return
        with wake_lock:
            wake_w.send(1)

    threading.Thread(target=accept, daemon=True).start()
    batch_sizes: Counter = Counter()
    alone: deque = deque()  # requests of a batch that failed, each to be predicted on its own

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
                about_spec = policies.get(msg[1])
                reply(c, ("hello", *about_spec) if about_spec is not None
                      else ("error", f"policy {str(msg[1])!r} is not served here"))
            elif msg[0] == "stats":
                reply(c, ("stats", dict(batch_sizes)))

    def predict(chunk: list) -> bool:
        """Run one batch and answer it (False: the server is to end)."""
        batch_sizes[len(chunk)] += 1
        result = predictor.run(chunk[0][2], [r[3] for r in chunk], hang_s)
        kind = result[0]
        if kind == "stop":
            return False
        if kind == "ok":
            for r, answer in zip(chunk, result[1]):
                reply(r[0], ("ok", r[1], answer))
        elif kind == "lost":
            for r in chunk:
                reply(r[0], ("lost", r[1], result[1]))
        elif len(chunk) > 1:  # raised, died or hung: find the image it was, each alone
            alone.extend(chunk)
        elif kind == "raised":
            reply(chunk[0][0], ("error", chunk[0][1], result[1]))
        elif kind == "died":
            reply(chunk[0][0], ("died", chunk[0][1], result[1]))
        # hung alone: never answered; the trial ends at its own wall-clock limit, as unserved
        return True

    pending: list = []  # requests not yet in a batch
    try:
        while True:
            with lock:
                watched = [conn, wake_r, *clients]
            ready = wait(watched, 0 if alone or pending else None)
            if conn in ready:
                return  # the owner asked us to stop (or is gone)
            receive(ready, pending)
            if alone:  # before new batches: these requests are the oldest
                r = alone.popleft()
                with lock:
                    here = r[0] in clients
                if here and not predict([r]):  # a worker since gone (its trial timed out) is skipped
                    return
                continue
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
            pending = []
            for reqs in by_spec.values():
                for start in range(0, len(reqs), max_batch):
                    if not predict(reqs[start:start + max_batch]):
                        return
    finally:
        closed.set()
        listener.close()
        predictor.close()


def _second_handle(conn) -> socket.socket:
    """A socket object on ``conn``'s socket through a second descriptor (its options and state
    are the connection's; closing it leaves the connection open). OSError once ``conn`` is closed."""
    return socket.socket(fileno=os.dup(conn.fileno()))


def _shut(conn) -> None:
    """Shut ``conn``'s socket down both ways (a read blocked on it in another thread returns)."""
    try:
        sock = _second_handle(conn)
    except OSError:  # already closed
        return
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass
    finally:
        sock.close()


# ----------------------------------------------------------------------------- the driver's handle


class PolicyServer:
    """Start a server for the batching policies among ``specs`` (a context manager).

    ``max_batch``: images per ``predict_batch`` call at most (>= 1); ``wait_s``: how long the
    server waits for more requests after the first of a batch (s, >= 0); ``hang_s``: how long a
    batch may run before it is taken for hung (s, > 0; None: as long as it takes; the run passes
    a quarter of its trial limit); ``threads``: the CPU threads its torch uses (default: one, as a
    worker's, unless ``OMP_NUM_THREADS`` says otherwise; the same thread count gives the workers'
    own floating-point results, and on a GPU it does not matter). ``start_timeout_s`` bounds
    each start of the predictor (s). ``host``: listen on TCP at this address of this machine (a
    free port; for workers on other machines, :mod:`graspbench.running.backends.ray_policy_server`)
    instead of a Unix socket. ``load_as``: a spec to load in place of a served one (a policy file
    unpacked on this machine); requests and labels keep the run's own spec. ``handshake_s``: how
    long a new connection has to prove the key (s, > 0) before it is dropped. After ``start``,
    ``served`` maps each served spec to its record label and ``address`` is what workers need.
    """

    def __init__(self, specs: Sequence[PolicySpec], max_batch: int = 8, wait_s: float = 0.005,
                 start_timeout_s: float = START_TIMEOUT_S, threads: int | None = None,
                 hang_s: float | None = None, host: str | None = None,
                 load_as: dict[PolicySpec, PolicySpec] | None = None, handshake_s: float = HANDSHAKE_S) -> None:
        if not isinstance(max_batch, int) or isinstance(max_batch, bool) or max_batch < 1:
            raise PolicyServerError(f"the server's max_batch must be an integer >= 1, got {max_batch!r}")
        if not (isinstance(wait_s, (int, float)) and math.isfinite(wait_s) and wait_s >= 0):
            raise PolicyServerError(f"the server's wait must be a number of seconds >= 0, got {wait_s!r}")
        if threads is not None and (not isinstance(threads, int) or isinstance(threads, bool) or threads < 1):
            raise PolicyServerError(f"the server's threads must be an integer >= 1, got {threads!r}")
        if hang_s is not None and not (isinstance(hang_s, (int, float)) and math.isfinite(hang_s) and hang_s > 0):
            raise PolicyServerError(f"the server's hang limit must be a number of seconds > 0, got {hang_s!r}")
        if not (isinstance(handshake_s, (int, float)) and math.isfinite(handshake_s) and handshake_s > 0):
            raise PolicyServerError(f"the server's handshake limit must be a number of seconds > 0, got {handshake_s!r}")
        self.threads = threads
        self.handshake_s = float(handshake_s)
        self.specs = list(specs)
        self.max_batch, self.wait_s, self.start_timeout_s = max_batch, float(wait_s), float(start_timeout_s)
        self.hang_s = None if hang_s is None else float(hang_s)
        self.host, self.load_as = host, dict(load_as or {})
        self.served: dict[PolicySpec, str] = {}
        self.address: ServerAddress | None = None
        self._proc = None
        self._conn = None
        self._dir: str | None = None

    def start(self) -> "PolicyServer":
        ctx = mp.get_context("spawn")
        if self.host is None:
            self._dir = tempfile.mkdtemp(prefix="graspbench-server-")
            where: str | tuple[str, int] = os.path.join(self._dir, "socket")
        else:
            where = (self.host, 0)  # the port the system gives; the ready message says which
        key = secrets.token_bytes(16)
        parent, child = ctx.Pipe(duplex=True)
        # not daemonic: it starts the predictor process; it ends itself when this process is gone
        self._proc = ctx.Process(target=_serve, args=(where, key, self.specs, self.max_batch, self.wait_s, self.hang_s,
                                                      self.start_timeout_s, self.threads, child, self.load_as,
                                                      self.handshake_s),
                                 daemon=False, name="graspbench-policy-server")
        self._proc.start()
        child.close()
        self._conn = parent
        try:
            return self._wait_ready(parent, key)
        except BaseException:  # the timeout, a failed load, Ctrl-C while waiting: nothing left behind
            self.close()
            raise

    def _wait_ready(self, parent, key: bytes) -> "PolicyServer":
        if not parent.poll(self.start_timeout_s + EXIT_GRACE_S):
            raise PolicyServerError(f"the policy server did not start within {self.start_timeout_s:g} s")
        try:
            msg = parent.recv()
        except (EOFError, OSError):
            self._proc.join(EXIT_GRACE_S)
            why = describe_exit(self._proc.exitcode)
            raise PolicyServerError(f"the policy server ended while starting ({why})") from None
        if msg[0] == "failed":
            raise PolicyServerError(f"the policy server {msg[1]}")
        by_str = {str(s): s for s in self.specs}
        self.served = {by_str[s]: label for label, s in zip(msg[1], msg[2])}
        where = msg[3]
        self.address = (ServerAddress(where, key) if isinstance(where, str)
                        else ServerAddress("", key, host=str(where[0]), port=int(where[1])))
        return self

    def stats(self, timeout_s: float = 10.0) -> dict[int, int]:
        """How many ``predict_batch`` calls the server made, by batch size (it answers between
        batches: within ``timeout_s`` seconds, or PolicyServerError)."""
        if self.address is None:
            raise PolicyServerError("the policy server is not running")
        try:
            with Client(self.address.target, authkey=self.address.authkey) as c:
                c.send(("stats",))
                if not c.poll(timeout_s):
                    raise PolicyServerError(f"the policy server did not answer within {timeout_s:g} s")
                return c.recv()[1]
        except (OSError, EOFError) as exc:
            raise PolicyServerError(f"cannot reach the policy server: {exc}") from None

    def close(self) -> None:
        if self._conn is not None:
            try:
                self._conn.send(None)
            except (OSError, EOFError):
                pass
        if self._proc is not None:
            self._proc.join(2 * EXIT_GRACE_S + 1.0)  # it asks its predictor to leave first
            if self._proc.exitcode is None:
                try:  # the server's group; its predictor's group ends when it sees the server gone
                    os.killpg(self._proc.pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    self._proc.kill()
                self._proc.join(EXIT_GRACE_S)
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


def _end_as(code: int | None) -> None:
    """End this process as the predictor ended: the same exit code, or the same signal (no core file)."""
    if code is not None and code < 0:
        try:
            import resource

            resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
            if -code not in (signal.SIGKILL, signal.SIGSTOP):  # those two cannot be caught or reset
                signal.signal(-code, signal.SIG_DFL)
            os.kill(os.getpid(), -code)
            time.sleep(1.0)
        except (OSError, ValueError):
            pass
        os._exit(128 - code)
    os._exit(1 if code is None else code)


def _connect(address: ServerAddress):
    """A connection to the server; on TCP with keepalive probes (:data:`KEEPALIVE`), so that a
    lost machine ends a worker's wait for its answer instead of holding it to the trial's limit."""
    conn = Client(address.target, authkey=address.authkey)
    if not address.path:
        sock = _second_handle(conn)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_KEEPALIVE, 1)
            for name, value in zip(("TCP_KEEPIDLE", "TCP_KEEPINTVL", "TCP_KEEPCNT"), KEEPALIVE):
                if hasattr(socket, name):  # Linux; elsewhere the system's keepalive timing
                    sock.setsockopt(socket.IPPROTO_TCP, getattr(socket, name), value)
        finally:
            sock.close()
    return conn


class ServedPolicy(Policy):
    """What a worker runs in place of a served policy: ``predict`` asks the server.

    ``reset`` does nothing (a served policy promises not to depend on it); see :meth:`predict`
    for what a lost server or a failed prediction does.
    """

    name: ClassVar[str] = "served"
    _ids = itertools.count()

    def __init__(self, spec: PolicySpec, address: ServerAddress) -> None:
        self.spec = spec
        try:
            self._conn = _connect(address)
            self._conn.send(("hello", spec))
            msg = self._conn.recv()
        except (OSError, EOFError, mp.AuthenticationError) as exc:
            raise ServerUnreachable(f"cannot reach the policy server at {address}: {exc}") from None
        if msg[0] != "hello":
            raise PolicyServerError(msg[1])
        self.name = msg[1]  # instance attributes shadow the class's: the served policy's own
        self.inputs = frozenset(msg[2])
        self.needs_ground_truth = bool(msg[3])

    def predict(self, observation):
        """The served policy's grasps. A prediction that raised raises PolicyServerError (the
        policy's failure); one that ended the predictor process ends this process the same way;
        one that hung never returns (the backend ends the trial at its limit). A lost server, a
        predictor that cannot start again or a garbled answer is the harness's failure (the
        trial's ``error``, raised as a TrialAbort)."""
        from graspbench.record import Failure
        from graspbench.trial.executor import TrialAbort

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
        if msg[0] == "died":  # the policy's own code ended its process: this worker's policy call ends alike
            _end_as(msg[2])
        if msg[0] == "lost":
            raise TrialAbort(Failure.ERROR, f"the policy server {msg[2]}")
        return msg[2]
