"""Where each policy of a run runs: in the worker, in a process of its own, or sandboxed there.

``graspbench run --isolation`` takes one of :data:`MODES`:
  - ``auto`` (the default): graspbench's own policies (the built-ins, the harness's own code) run
    in the worker; every other one (an installed plugin's entry point, a ``file.py:Class``) runs
    in a process of its own under the bubblewrap sandbox, or, where bubblewrap does not work
    here, in a plain process of its own, with a one-line :class:`NoSandbox` warning saying
    what that gives up;
  - ``sandbox``: every policy, built-ins included, in the sandbox (refused in one line where
    bubblewrap does not work);
  - ``process``: every policy in a plain process of its own (no sandbox);
  - ``none``: every policy in the worker, as debugging wants it: a policy's import can then
    patch the harness that judges it, and its code can read and write the run folder.
The plan is one :class:`Isolation` per policy; the manifest records the mode and each policy's.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

from graspbench.errors import GraspbenchError
from graspbench.policies.registry import BUILTINS, PolicySpec
from graspbench.running.isolation import sandbox

MODES = ("auto", "sandbox", "process", "none")


class IsolationError(GraspbenchError):
    """An isolation mode that is unknown or that this machine cannot give; one line."""


class NoSandbox(UserWarning):
    """Bubblewrap does not work here: policies meant for the sandbox run in plain processes."""


@dataclass(frozen=True)
class Isolation:
    """Where one policy runs: ``how`` is ``"none"`` (in the worker), ``"process"`` or
    ``"sandbox"``; ``hide`` the folders an isolated policy must not see (the run folder)."""

    how: str = "none"
    hide: tuple[str, ...] = ()

    @property
    def isolated(self) -> bool:
        return self.how != "none"


def plan(mode: str | None, specs: Sequence[PolicySpec], hide: Sequence[str] = ()) -> dict[PolicySpec, Isolation]:
    """Each policy's :class:`Isolation` under ``mode`` (None: ``auto``; see the module docstring).

    Probes bubblewrap (once per process) only when some policy is to be sandboxed; warns
    :class:`NoSandbox` when ``auto`` falls back to plain processes, raises IsolationError for
    an unknown mode or ``sandbox`` without a working bubblewrap."""
    mode = mode or "auto"
    if mode not in MODES:
        raise IsolationError(f"unknown isolation {mode!r}; known: {', '.join(MODES)}")
    hide = tuple(str(h) for h in hide)
    if mode in ("none", "process"):
        return {s: Isolation(mode, hide if mode == "process" else ()) for s in specs}
    outside = [s for s in specs if mode == "sandbox" or s.name not in BUILTINS]
    why = sandbox.unusable() if outside else ""
    if mode == "sandbox" and why:
        raise IsolationError(f"--isolation sandbox: {why}; --isolation process runs each policy in a plain "
                             f"process of its own instead")
    if why:
        warnings.warn(f"{why}: {', '.join(str(s) for s in outside)} run{'s' if len(outside) == 1 else ''} in a "
                      f"plain process of its own, apart from the simulation but free to read and write files "
                      f"(the run folder too) and to use the network (install bubblewrap for the sandbox)",
                      NoSandbox, stacklevel=3)
    how = "process" if why else "sandbox"
    return {s: Isolation(how, hide) if s in outside else Isolation() for s in specs}
