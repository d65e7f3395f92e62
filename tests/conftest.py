"""Test set-up: offscreen rendering through EGL, chosen before mujoco is first imported."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
