"""Finding policies by name: built-ins, installed plugins and policy files.

A policy is named in one of three ways:
  - a built-in name: ``random``, ``centroid-pca``, ``antipodal-depth``, ``oracle``;
  - the name of an entry point in the group ``graspbench.policies`` of any installed package
    (``[project.entry-points."graspbench.policies"] my-net = "my_pkg.policy:MyNet"``);
  - ``path/to/file.py:ClassName`` to load a class straight from a file.
"""

from __future__ import annotations

from graspbench.errors import GraspbenchError

import importlib
import importlib.util
import sys
from importlib.metadata import entry_points
from pathlib import Path

from graspbench.policies.api import Policy

ENTRY_POINT_GROUP = "graspbench.policies"

BUILTINS: dict[str, str] = {
    "random": "graspbench.policies.random_policy:RandomPolicy",
    "centroid-pca": "graspbench.policies.centroid_pca:CentroidPCAPolicy",
    "antipodal-depth": "graspbench.policies.antipodal_depth:AntipodalDepthPolicy",
    "oracle": "graspbench.policies.oracle:OraclePolicy",
}


class PolicyNotFound(GraspbenchError, LookupError):
    """An unknown policy name; the message lists the known ones."""


def _plugins() -> dict[str, object]:
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def known_policies() -> list[str]:
    return sorted(set(BUILTINS) | set(_plugins()))


def _import_target(target: str):
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


def _load_file(spec: str):
    path_str, _, cls_name = spec.rpartition(":")
    path = Path(path_str)
    if not path.is_file():
        raise PolicyNotFound(f"policy file {path} does not exist")
    mod_name = f"graspbench_policy_file_{abs(hash(str(path.resolve())))}"
    if mod_name not in sys.modules:
        module_spec = importlib.util.spec_from_file_location(mod_name, path)
        module = importlib.util.module_from_spec(module_spec)
        sys.modules[mod_name] = module
        module_spec.loader.exec_module(module)
    module = sys.modules[mod_name]
    if not hasattr(module, cls_name):
        raise PolicyNotFound(f"{path} has no class {cls_name!r}")
    return getattr(module, cls_name)


def policy_class(name: str) -> type[Policy]:
    """The policy class for a built-in name, an entry-point name or ``file.py:Class``."""
    if name in BUILTINS:
        cls = _import_target(BUILTINS[name])
    elif ".py:" in name:
        cls = _load_file(name)
    else:
        plugins = _plugins()
        if name not in plugins:
            raise PolicyNotFound(f"unknown policy {name!r}; known policies: {', '.join(known_policies())} "
                                 f"(or path/to/file.py:ClassName)")
        cls = plugins[name].load()
    if not (isinstance(cls, type) and issubclass(cls, Policy)):
        raise PolicyNotFound(f"{name!r} is not a graspbench.policies.api.Policy subclass")
    return cls


def load_policy(name: str, **options) -> Policy:
    """An instance of the named policy."""
    return policy_class(name)(**options)


def policy_label(name: str) -> str:
    """The name records and tables use: the registry name, or the class's ``name`` for files."""
    if ".py:" in name:
        cls = policy_class(name)
        return cls.name if cls.name != Policy.name else cls.__name__
    return name
