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
