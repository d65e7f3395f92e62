"""What a worker runs in place of an isolated policy: a Policy whose calls go to its host process.

:class:`IsolatedPolicy` starts the host (:mod:`~graspbench.running.isolation.host`; under
bubblewrap for the sandbox, :mod:`~graspbench.running.isolation.sandbox`), which alone imports
and builds the policy and reports its record label, ``name``, ``inputs`` and
``needs_ground_truth``. The worker never imports the policy's module. ``reset`` and ``predict``
are one round trip each: the observation through shared memory, the answer as plain numbers
(:mod:`~graspbench.running.isolation.channel`), read and checked here; the trial times
``predict`` around the round trip.

What can go wrong is the policy's failure, that trial's ``policy_error``:
  - the policy raised (anything, SystemExit and KeyboardInterrupt included): the proxy raises an
    exception of the same type name and message (a :class:`PolicyRaised`), so the record reads
    as it does in-process;
  - the host ended inside the call (``os._exit``, a signal, the OOM killer): a
    :class:`PolicyProcessError` naming how it ended; the next trial's ``reset`` starts a new
    host (building the policy again);
  - an answer not of an answer's form: :class:`~graspbench.running.isolation.channel.InvalidAnswer`
    (the host is ended and started again for the next trial).
A host that hangs is ended with its worker by the backend's per-trial wall-clock limit (the
host dies with its parent). :meth:`IsolatedPolicy.end_trial`, called after every trial, kills
every process the policy started, whatever session or process group it moved to.
"""

from __future__ import annotations

import itertools
import os
import select
import signal
import socket
import subprocess
import sys
import weakref
from typing import ClassVar

from graspbench.errors import GraspbenchError
from graspbench.policies.api import Policy
from graspbench.policies.registry import PolicyLoadError, PolicySpec, policy_label
from graspbench.running.isolation import channel, sandbox, tree
from graspbench.running.isolation.modes import Isolation

#: Seconds a host gets to leave when asked to, and to be reaped once it is gone.
EXIT_GRACE_S = 2.0
HOST_MODULE = "graspbench.running.isolation.host"


class PolicyProcessError(GraspbenchError):
    """An isolated policy's process that ended inside a call or could not start again; one line
    (``ended``: how it ended, for one that did)."""

    ended = ""


class PolicyRaised(GraspbenchError):
    """What an isolated policy raised in its process; each is raised as a subclass of this one
    named after the policy's own exception type (:func:`raised`)."""


_RAISED: dict[str, type] = {}


def raised(type_name: str, message: str) -> PolicyRaised:
    """The exception to raise for a policy's ``type_name: message``, whose type has that name."""
    if type_name not in _RAISED:
        _RAISED[type_name] = type(type_name, (PolicyRaised,), {"__module__": "graspbench.policy_process"})
    return _RAISED[type_name](message)


def describe_end(code: int | None) -> str:
    """How a host ended: ``exit code 3``, ``killed by SIGKILL`` (the sandbox and the keeper
    report a killed host as 128 + the signal, a plain process as minus the signal)."""
    if code is None:
        return "still running"
    sig = -code if code < 0 else code - 128 if code > 128 else 0
    if sig:
        try:
            return f"killed by {signal.Signals(sig).name}"
        except ValueError:
            if code < 0:
                return f"killed by signal {sig}"
    return f"exit code {code}"


#: Set in every host's environment (and so in every process it starts that keeps its environment):
#: what tells a host's orphan among a worker's processes.
HOST_MARK = "GRASPBENCH_POLICY_HOST"
_LIVE: weakref.WeakSet = weakref.WeakSet()  # the IsolatedPolicy instances of this process


def _from_a_host(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/environ", "rb") as f:
            return (HOST_MARK + "=").encode() in f.read()
    except OSError:
        return False


class IsolatedPolicy(Policy):
    """``spec`` run in a host process of its own, sandboxed when ``isolation.how`` is
    ``"sandbox"``, the folders of ``isolation.hide`` out of its sight (see the module docstring).
    Raises PolicyLoadError (one line) when the policy cannot be built."""

    name: ClassVar[str] = "isolated"

    def __init__(self, spec: PolicySpec, isolation: Isolation) -> None:
        if not isolation.isolated:
            raise ValueError("IsolatedPolicy needs an isolation of 'process' or 'sandbox'")
        self.spec, self.isolation = spec, isolation
        self._shm = channel.SharedObservations()
        self._proc: subprocess.Popen | None = None
        self._sock: socket.socket | None = None
        self._pidfd: int | None = None
        self._host = 0  # the host's pid (outside the sandbox: the keeper's child)
        self._ids = itertools.count()
        _LIVE.add(self)
        try:
            about = self._start()
        except BaseException:
            self.close()
            raise
        if ".py:" in spec.name:  # a file's policy is recorded by its class's name
            self.label = channel.text(about.get("label"), 200) or str(spec)
        else:
            self.label = policy_label(spec)  # a registry name: known without importing anything
        self.name = channel.text(about.get("name"), 100)  # instance attributes shadow the class's
        inputs = about.get("inputs")
        if not (isinstance(inputs, list) and len(inputs) <= 8 and all(isinstance(i, str) for i in inputs)):
            self.close()
            raise PolicyLoadError(f"policy {str(spec)!r}: its process described its inputs in a form they do not have")
        self.inputs = frozenset(channel.text(i, 32) for i in inputs)
        self.needs_ground_truth = about.get("needs_ground_truth") is True

    # ------------------------------------------------------------------ the host process

    def _argv(self, sock_fd: int, obs_fd: int) -> list[str]:
        argv = [sys.executable, "-m", HOST_MODULE, "--socket", str(sock_fd), "--observations", str(obs_fd)]
        if self.isolation.how != "sandbox":
            return [*argv, "--keeper"]  # the keeper does what the sandbox's PID namespace does
        show = [p for p in sys.path if p] + [os.getcwd(), *sandbox.interpreter_paths()]
        if ".py:" in self.spec.name:  # the file's folder (it may import its neighbours)
            show.append(os.path.dirname(os.path.abspath(self.spec.name.rpartition(":")[0])))
        return sandbox.command(argv, hide=self.isolation.hide, show=show)

    def _start(self) -> dict:
        """Start a host and build the policy in it: its self-description, or PolicyLoadError."""
        where = f"policy {str(self.spec)!r}"
        if self.isolation.how == "sandbox" and (why := sandbox.unusable()):
            raise PolicyLoadError(f"{where} is to run in the sandbox, but {why} (--isolation process runs "
                                  f"it in a plain process of its own)")
        here, there = socket.socketpair()
        obs_fd = self._shm.reader_fd()
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p), **{HOST_MARK: "1"})
        try:
            self._proc = subprocess.Popen(self._argv(there.fileno(), obs_fd), pass_fds=(there.fileno(), obs_fd),
                                          env=env, stdin=subprocess.DEVNULL, start_new_session=True)
        except OSError as exc:
            here.close()
            raise PolicyLoadError(f"{where}: its process could not start ({exc.strerror or exc})") from None
        finally:
            there.close()
            os.close(obs_fd)
        self._sock = here
        try:
            self._pidfd = os.pidfd_open(self._proc.pid)
        except (AttributeError, OSError):  # before Linux 5.3: the process is polled instead
            self._pidfd = None
        try:
            channel.send(here, {"spec": [self.spec.name, [list(kv) for kv in self.spec.options]]})
            msg = self._answer("loading")
        except PolicyProcessError as exc:  # as the backends say it of a worker
            raise PolicyLoadError(f"{where} ended its process while loading ({exc.ended})") from None
        except (channel.ChannelError, OSError) as exc:
            self._stop()
            raise PolicyLoadError(f"{where}: its process answered the load in a form it does not have "
                                  f"({exc})") from None
        if isinstance(msg, dict) and set(msg) == {"failed"}:
            self._stop()
            raise PolicyLoadError(channel.text(msg["failed"]) or f"{where} failed to load")
        if not (isinstance(msg, dict) and set(msg) == {"hello"} and isinstance(msg["hello"], dict)):
            self._stop()
            raise PolicyLoadError(f"{where}: its process answered the load in a form it does not have")
        self._host = self._find_host()
        return msg["hello"]

    def _find_host(self) -> int:
        """The host's pid outside the sandbox: the keeper's first child (its only one, unless the
        host died: orphans go to the host, a subreaper, not to the keeper)."""
        if self.isolation.how == "sandbox":
            return 0
        table = tree.processes()
        kids = [p for p, (_, ppid, _) in table.items() if ppid == self._proc.pid]
        return min(kids, key=lambda p: (table[p][2], p)) if kids else 0

    def _answer(self, what: str):
        """The host's next message; PolicyProcessError when it ends first."""
        sock, either = select.poll(), select.poll()
        sock.register(self._sock.fileno(), select.POLLIN)
        for fd in (self._sock.fileno(), self._pidfd):
            if fd is not None:
                either.register(fd, select.POLLIN)
        while True:
            either.poll(None if self._pidfd is not None else 200)
            if sock.poll(0):
                try:
                    return channel.receive(self._sock)
                except (EOFError, OSError):
                    break
            if self._proc.poll() is not None:  # gone, and no answer it sent before it went is left
                break
        code = self._ended()
        exc = PolicyProcessError(f"its process ended inside {what} ({describe_end(code)})")
        exc.ended = describe_end(code)
        raise exc

    def _ended(self) -> int | None:
        """The host's exit status once its channel is closed (killed if it lingers), the rest of
        its tree ended."""
        proc = self._proc
        try:
            proc.wait(EXIT_GRACE_S)
        except subprocess.TimeoutExpired:
            pass
        code = proc.returncode
        self._stop()
        return code

    def _stop(self) -> None:
        """End the host and everything it started, at once."""
        proc, self._proc = self._proc, None
        if proc is not None:
            tree.end_descendants(proc.pid)
            if proc.poll() is None:
                proc.kill()
            try:
                proc.wait(EXIT_GRACE_S)
            except subprocess.TimeoutExpired:
                pass
        if self._sock is not None:
            self._sock.close()
        if self._pidfd is not None:
            os.close(self._pidfd)
        self._sock = self._pidfd = None
        self._host = 0

    def _call(self, request: dict, what: str) -> dict:
        rid = next(self._ids)
        try:
            channel.send(self._sock, {"id": rid, **request})
        except OSError:
            code = self._ended()
            raise PolicyProcessError(f"its process ended before {what} ({describe_end(code)})") from None
        try:
            msg = self._answer(what)
            if not isinstance(msg, dict) or msg.get("id") != rid:
                raise channel.InvalidAnswer(f"its process answered another request than this {what}")
            body = {k: v for k, v in msg.items() if k != "id"}
            if set(body) == {"raised"}:
                err = body["raised"]
                if not (isinstance(err, list) and len(err) == 2):
                    raise channel.InvalidAnswer(f"its process named what {what} raised in a form it does not have")
                named = isinstance(err[0], str) and err[0].isidentifier() and len(err[0]) <= 64
                name = err[0] if named else "Exception"
                raise raised(name, channel.text(err[1]))
            return body
        except (channel.ChannelError, channel.InvalidAnswer):
            self._stop()  # a host that breaks the wire's rules is not asked again
            raise

    # ------------------------------------------------------------------ the Policy

    def reset(self, seed: int) -> None:
        if self._proc is not None and self._proc.poll() is not None:
            self._stop()  # it ended after its last answer (a thread of the policy's): not this trial's doing
        if self._proc is None:  # it ended in an earlier trial: build the policy again
            try:
                self._start()
            except PolicyLoadError as exc:
                raise PolicyProcessError(f"its process could not start again: {exc}") from None
        if self._call({"op": "reset", "seed": int(seed)}, "reset") != {"done": True}:
            self._stop()
            raise channel.InvalidAnswer("its process answered reset in a form it does not have")

    def predict(self, observation):
        if self._proc is None:
            raise PolicyProcessError("its process is not running (it ended earlier in this trial)")
        answer = self._call({"op": "predict", "observation": self._shm.write(observation)}, "predict")
        try:
            return channel.decode_grasps(answer)
        except channel.InvalidAnswer:
            self._stop()
            raise

    def end_trial(self) -> None:
        """Kill every process the policy started: its host's whole tree but the host itself, and
        any process of a host's that left every live host's tree (outside the sandbox, the orphans
        of a host whose keeper was killed, which this worker adopts)."""
        if self._proc is not None:
            if self.isolation.how == "sandbox":  # inside its PID namespace: bubblewrap's init is 1, the host 2
                def spare(pid: int) -> bool:
                    return tree.inner_pid(pid) in (1, 2)
            else:
                def spare(pid: int) -> bool:
                    return pid == self._host
            if not tree.end_descendants(self._proc.pid, spare=spare):
                self._stop()  # a tree that forks faster than it dies: the host goes too, a new one next trial
        live = {p._proc.pid for p in list(_LIVE) if p._proc is not None}
        tree.end_descendants(os.getpid(), spare=lambda pid: not _from_a_host(pid), prune=live.__contains__)

    def close(self) -> None:
        """End the host (asked first, then killed) and free the shared memory."""
        if self._proc is not None and self._sock is not None:
            try:
                channel.send(self._sock, {"id": -1, "op": "exit"})
                self._proc.wait(EXIT_GRACE_S)
            except (OSError, subprocess.TimeoutExpired):
                pass
        self._stop()
        if self._shm is not None:
            self._shm.close()
            self._shm = None

