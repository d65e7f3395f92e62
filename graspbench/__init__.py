"""graspbench: physical grasp trials in MuJoCo.

Importing the package selects EGL for MuJoCo's offscreen rendering unless the user already
chose a backend (MUJOCO_GL must be set before mujoco or dm_control is first imported).
"""

import os as _os

_os.environ.setdefault("MUJOCO_GL", "egl")
_os.environ.setdefault("PYOPENGL_PLATFORM", _os.environ["MUJOCO_GL"])

__version__ = "0.1.0"
