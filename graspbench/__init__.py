"""graspbench: physical grasp trials in MuJoCo.

The public API, loaded on first use (``import graspbench`` itself loads no MuJoCo, torch or
pandas)::

    import graspbench as gb
    out = gb.run("ur5-wrist-single", ["oracle", "centroid-pca"], trials=20)   # a run folder
    table = gb.summarize(gb.load(out))                                        # ranked by success

Importing the package selects EGL for MuJoCo's offscreen rendering unless the user already
chose a backend (MUJOCO_GL must be set before mujoco or dm_control is first imported).
"""

import importlib as _importlib
import os as _os

_os.environ.setdefault("MUJOCO_GL", "egl")
_os.environ.setdefault("PYOPENGL_PLATFORM", _os.environ["MUJOCO_GL"])

__version__ = "0.1.0"

#: Each public name and the module that defines it.
_PUBLIC = {
    "Suite": "graspbench.world.suite",
    "load_suite": "graspbench.world.suite",
    "SceneSpec": "graspbench.world.spec",
    "World": "graspbench.world.state",
    "Policy": "graspbench.policies.api",
    "ImageGrasp": "graspbench.policies.api",
    "PoseGrasp": "graspbench.policies.api",
    "Observation": "graspbench.observation",
    "TrialRecord": "graspbench.record",
    "Failure": "graspbench.record",
    "run_trial": "graspbench.trial.run",
    "run": "graspbench.running.runner",
    "load": "graspbench.running.store",
    "summarize": "graspbench.analysis.metrics",
    "final_score": "graspbench.analysis.metrics",
    "GraspbenchError": "graspbench.errors",
}

__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str):
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'graspbench' has no attribute {name!r}")
    value = getattr(_importlib.import_module(module), name)
    globals()[name] = value  # the next access is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))
