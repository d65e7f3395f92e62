"""The Ray backend's worker: one actor process that loads policies and runs trials, one at a time.

:class:`TrialActor` is a plain class (this module imports no Ray at its top, so it imports
anywhere); :class:`~graspbench.running.backends.ray_backend.RayBackend` makes it an actor with
``ray.remote``, one CPU each. It unpacks what travelled with a task (:mod:`graspbench.running.backends.portable`)
and then does exactly what a local worker does (:mod:`graspbench.running.backends.worker`): the same
cached suite and policy instances, the same trial function, so the records match a local run's.

While the policy's own code runs (its constructor, ``reset`` and ``predict``) the actor keeps a
one-byte file on its machine set to 1 (:class:`FileFlag`). The page cache keeps a written byte
after its process is gone, so when an actor dies the backend reads the file (:func:`read_flag`,
on the actor's own node) to tell a policy that ended its process from a harness failure, as the
local backend does with memory shared between parent and worker.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import replace
from pathlib import Path

from graspbench.errors import describe
from graspbench.record import Failure
from graspbench.running.backends import worker
from graspbench.running.backends.base import Outcome, Task
from graspbench.running.backends.portable import PackedPolicy, PackedSuite, unpack_policy, unpack_suite
from graspbench.running.isolation.modes import Isolation


def flag_dir() -> Path:
    """Where actors on this machine keep their policy flags."""
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return Path(tempfile.gettempdir()) / f"graspbench-ray-flags-{uid}"


class FileFlag:
    """An integer 0/1 ``value`` kept in a one-byte file, readable after its process has died.

    The file is made on the first ``value = ...``: an actor that never ran policy code leaves none."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fd: int | None = None

    @property
    def value(self) -> int:
        return 1 if self._fd is not None and os.pread(self._fd, 1, 0) == b"1" else 0

    @value.setter
    def value(self, v: int) -> None:
        if self._fd is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o600)
        os.pwrite(self._fd, b"1" if v else b"0", 0)

    def remove(self) -> None:
        if self._fd is None:
            return
        try:
            os.close(self._fd)
            os.unlink(self.path)
        except OSError:
            pass
        self._fd = None


def worker_environment(names: list[str]) -> dict[str, str | None]:
    """This process's values of the environment variables ``names`` (None where unset): what a
    Ray worker of its node starts with (``TrialActor.ready``, the probe of ``RayBackend.actor_options``)."""
    return {name: os.environ.get(name) for name in names}


def read_flag(path: str) -> int:
    """A dead actor's flag, 1 when it died inside policy code, else 0 (no file: it never ran any);
    the file is removed. Runs on the actor's node."""
    try:
        with open(path, "rb") as f:
            value = f.read(1)
        os.unlink(path)
    except OSError:
        return 0
    return 1 if value == b"1" else 0


class TrialActor:
    """One Ray worker process: ``ready`` once, ``load`` per policy, then ``prepare`` + ``run`` per trial."""

    def __init__(self) -> None:
        self._task: Task | None = None  # the prepared trial, with the unpacked suite and policy
        self._flag: FileFlag | None = None
        self._paths: dict[str, str] = {}  # an unpacked policy file -> the path the run named

    def ready(self, names: list[str]) -> dict:
        """Set the process up (threads, EGL, the policy flag) and import the trial machinery.

        Returns ``{"node": Ray node id, "pid": process id, "flag": the flag file's path, "env": the
        values the process started with of the environment variables ``names``}`` (before the
        set-up: BLAS read its thread count as Ray imported numpy)."""
        import ray

        started_with = worker_environment(names)
        worker.setup_process()
        ctx = ray.get_runtime_context()
        self._flag = FileFlag(flag_dir() / f"{ctx.get_actor_id()}")
        worker.watch_policy_calls(self._flag)
        worker.warm_up()
        return {"node": ctx.get_node_id(), "pid": os.getpid(), "flag": str(self._flag.path), "env": started_with}

    def _spec(self, packed: PackedPolicy):
        spec = unpack_policy(packed)
        if spec.name != packed.spec.name:
            self._paths[spec.name.rpartition(":")[0]] = packed.spec.name.rpartition(":")[0]
        return spec

    def _words(self, text: str) -> str:
        """``text`` naming the files as the run named them, not their unpacked copies."""
        for local, original in self._paths.items():
            text = text.replace(local, original)
        return text

    def load(self, packed: PackedPolicy, isolation: Isolation = Isolation()) -> tuple[str, str]:
        """Load one policy as ``isolation`` says: ``("loaded", its record label)`` or ``("failed",
        one line saying why)``."""
        try:
            spec = self._spec(packed)
            worker.load_policy(spec, isolation)
            return "loaded", worker.policy_label(spec, isolation)
        except (Exception, SystemExit) as exc:
            return "failed", self._words(worker.describe_load_error(packed.spec, exc))

    def prepare(self, task: Task, suite: PackedSuite, policy: PackedPolicy) -> Outcome | None:
        """Build the task's suite and policy (cached); None when ready to ``run``, else the outcome."""
        self._task = None
        try:
            spec = self._spec(policy)
        except (Exception, SystemExit) as exc:
            return Outcome.failed(Failure.ERROR, f"the policy file could not be unpacked: {describe(exc)}")
        # a served policy runs in the policy server, which knows it by the run's own spec
        local = replace(task, suite=suite.key, policy=spec if task.server is None else task.policy)
        outcome = worker.prepare(local, build_suite=lambda: unpack_suite(suite, self._objects(suite)))
        if outcome is not None:
            return replace(outcome, detail=self._words(outcome.detail))
        self._task = local
        return None

    @staticmethod
    def _objects(suite: PackedSuite):
        import ray

        return ray.get(suite.objects) if isinstance(suite.objects, ray.ObjectRef) else suite.objects

    def run(self) -> Outcome | None:
        """Run the prepared trial (None when ``prepare`` ended the task)."""
        task, self._task = self._task, None
        return None if task is None else worker.run(task)

    def stop(self) -> None:
        """End the isolated policies' processes and what the policies left running, and remove
        the flag file (before the backend ends this actor)."""
        worker.shutdown()
        if self._flag is not None:
            self._flag.remove()
            self._flag = None
