"""Backends: where a run's trials execute. One base class (``Backend``), one module per backend.

``local`` runs trials in spawned worker processes on this machine; a cluster backend (Ray) can
sit beside it, implementing the same ``Backend`` interface.
"""

from graspbench.backends.base import Backend, BackendError, Outcome, Task
from graspbench.backends.local import LocalBackend

__all__ = ["Backend", "BackendError", "LocalBackend", "Outcome", "Task"]
