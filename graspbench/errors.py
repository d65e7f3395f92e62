"""The one exception root of graspbench.

Everything graspbench raises on purpose for bad input or an unusable run derives from
``GraspbenchError``; the command line catches only these (one line, no traceback), so a real bug
still shows its traceback.
"""

from __future__ import annotations

class GraspbenchError(Exception):
    """Root of every error graspbench raises on purpose (bad input, an unusable run)."""


class TorchMissing(GraspbenchError, ImportError):
    """The learned-network parts need torch, which is an optional extra (graspbench[learned])."""


class RayMissing(GraspbenchError, ImportError):
    """``--backend ray`` needs Ray, which is an optional extra (graspbench[ray])."""


DETAIL_MAX_CHARS = 300  # a record's failure detail is cut to this length


def describe(exc: BaseException) -> str:
    """An exception in one line for a record's detail: ``TypeName: message``, at most
    :data:`DETAIL_MAX_CHARS` characters."""
    return f"{type(exc).__name__}: {exc}"[:DETAIL_MAX_CHARS]


TORCH_HINT = "pip install 'graspbench[learned]' (torch==2.13.0)"


def require_torch(need: str = "training needs torch"):
    """The ``torch`` module, imported on first use; :class:`TorchMissing` (one line: ``need``
    and how to install it) when torch is not installed."""
    try:
        import torch
    except ImportError:
        raise TorchMissing(f"{need}: {TORCH_HINT}") from None
    return torch
