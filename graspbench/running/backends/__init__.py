"""Backends: where a run's trials execute. One base class (``Backend``), one module per backend.

``local`` runs trials in spawned worker processes on this machine; ``ray`` runs them in Ray
actors, on a Ray instance of its own or across a running Ray cluster (``graspbench[ray]``).
Both implement the same ``Backend`` interface; :func:`make_backend` picks one by name.
:mod:`~graspbench.running.backends.policy_server` runs the learned policies of a run in one process
that batches the workers' predictions.
"""

from graspbench.running.backends.base import Backend, BackendError, Outcome, Task
from graspbench.running.backends.local import LocalBackend

#: The backends ``graspbench run --backend`` takes.
BACKENDS = ("local", "ray")


def make_backend(kind: str = "local", workers: int | None = None, *, load_timeout_s: float = 300.0,
                 address: str | None = None) -> Backend:
    """The backend named ``kind`` with ``workers`` workers; ``address`` (a Ray cluster's) is for ``ray`` only.

    ``load_timeout_s``: seconds a worker may take to build a suite and a policy. Raises
    ``RayMissing`` for ``ray`` without Ray installed, ``BackendError`` for anything else it refuses.
    """
    if kind == "local":
        if address is not None:
            raise BackendError("--address is the address of a Ray cluster: it needs --backend ray")
        return LocalBackend(workers, load_timeout_s=load_timeout_s)
    if kind == "ray":
        from graspbench.running.backends.ray_backend import RayBackend

        return RayBackend(workers, address=address, load_timeout_s=load_timeout_s)
    raise BackendError(f"unknown backend {kind!r}; known backends: {', '.join(BACKENDS)}")


__all__ = ["BACKENDS", "Backend", "BackendError", "LocalBackend", "Outcome", "Task", "make_backend"]
