"""Finding policies by name: built-ins, installed plugins and policy files, with options.

A policy is named in one of three ways:
  - a built-in name: the baselines (:data:`BASELINES`) and the learned policies, one per row of
    :data:`graspbench.policies.learned_table.LEARNED_POLICIES` (:mod:`graspbench.policies.learned`;
    need torch); ``graspbench policies`` lists them;
  - the name of an entry point in the group ``graspbench.policies`` of any installed package
    (``[project.entry-points."graspbench.policies"] my-net = "my_pkg.policy:MyNet"``);
  - ``path/to/file.py:ClassName`` to load a class straight from a file.

Options: any of these may be followed by ``:key=value,key=value`` (``ggcnn:weights=a.pt,device=cuda:0``,
``nets/mine.py:Mine:width=300``). The options are passed as keyword arguments to the policy's
constructor; a value reads as an int, a float, a bool (``true``/``false``) or else a string, and
may itself hold ``:`` or ``=`` but not ``,``. A policy with options is a distinct policy in the
records and tables: its label is the plain label followed by the options, ``ggcnn[weights=a.pt]``.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import re
import sys
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path

from graspbench.renamed import renamed_hint
from graspbench.errors import GraspbenchError
from graspbench.policies.api import Policy
from graspbench.policies.learned_table import LEARNED_POLICIES, class_name

ENTRY_POINT_GROUP = "graspbench.policies"

#: The baselines: name -> "module:Class".
BASELINES: dict[str, str] = {
    "random": "graspbench.policies.random_policy:RandomPolicy",
    "centroid-pca": "graspbench.policies.centroid_pca:CentroidPCAPolicy",
    "antipodal-depth": "graspbench.policies.antipodal_depth:AntipodalDepthPolicy",
    "oracle": "graspbench.policies.oracle:OraclePolicy",
}
#: Every built-in: the baselines, then the learned policies of
#: :data:`graspbench.policies.learned_table.LEARNED_POLICIES` (their rows are the one place a
#: network becomes a policy).
BUILTINS: dict[str, str] = {
    **BASELINES,
    **{row.name: f"graspbench.policies.learned:{class_name(row)}" for row in LEARNED_POLICIES},
}
#: The built-in learned policies (torch and shipped weights), in the order listed.
LEARNED: tuple[str, ...] = tuple(row.name for row in LEARNED_POLICIES)

_OPTIONS_START = re.compile(r":(?=[A-Za-z_][A-Za-z0-9_]*=)")  # the ':' before the first key=
_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


class PolicyNotFound(GraspbenchError, LookupError):
    """An unknown policy name; the message lists the known ones."""


class PolicyLoadError(GraspbenchError):
    """A policy that exists but cannot be loaded: a broken file, a bad option, a failing constructor."""


OptionValue = int | float | bool | str


@dataclass(frozen=True)
class PolicySpec:
    """A policy name (built-in, entry point or ``file.py:Class``) and its constructor options."""

    name: str
    options: tuple[tuple[str, OptionValue], ...] = ()

    @property
    def kwargs(self) -> dict[str, OptionValue]:
        return dict(self.options)

    def options_text(self) -> str:
        return ",".join(f"{k}={_format_value(v)}" for k, v in self.options)

    def __str__(self) -> str:
        return f"{self.name}:{self.options_text()}" if self.options else self.name


def _format_value(v: OptionValue) -> str:
    return ("true" if v else "false") if isinstance(v, bool) else str(v)


def parse_value(text: str) -> OptionValue:
    """``"3"`` -> 3, ``"0.5"`` -> 0.5, ``"true"``/``"false"`` -> bool, anything else -> the string."""
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_policy(text: str | PolicySpec) -> PolicySpec:
    """Split ``NAME[:key=value,...]`` into a :class:`PolicySpec` (see the module docstring)."""
    if isinstance(text, PolicySpec):
        return text
    text = str(text)
    m = _OPTIONS_START.search(text)
    if m is None:
        return PolicySpec(text)
    name, opts = text[: m.start()], text[m.end():]
    if not name:
        raise PolicyNotFound(f"policy {text!r}: a name must come before the options")
    options: dict[str, OptionValue] = {}
    for item in opts.split(","):
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or not _KEY.match(key):
            raise PolicyLoadError(f"policy {text!r}: option {item!r} is not key=value "
                                  f"(options are NAME:key=value,key=value)")
        if key in options:
            raise PolicyLoadError(f"policy {text!r}: option {key!r} is given twice")
        options[key] = parse_value(value)
    return PolicySpec(name, tuple(options.items()))


def _plugins() -> dict[str, object]:
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def known_policies() -> list[str]:
    return sorted(set(BUILTINS) | set(_plugins()))


def _import_target(target: str):
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


def _is_file_spec(name: str) -> bool:
    return ".py:" in name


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
        try:
            module_spec.loader.exec_module(module)
        except SyntaxError as exc:
            del sys.modules[mod_name]
            raise PolicyLoadError(f"policy file {path}: syntax error at line {exc.lineno}: {exc.msg}") from None
        except SystemExit as exc:
            del sys.modules[mod_name]
            raise PolicyLoadError(f"policy file {path}: importing it called sys.exit({exc.code})") from None
        except Exception as exc:
            del sys.modules[mod_name]
            raise PolicyLoadError(f"policy file {path}: importing it raised {type(exc).__name__}: {exc}") from exc
    module = sys.modules[mod_name]
    if not hasattr(module, cls_name):
        raise PolicyNotFound(f"{path} has no class {cls_name!r}")
    return getattr(module, cls_name)


def check_policy_name(name: str | PolicySpec) -> None:
    """Raise PolicyNotFound for a name that cannot be a policy, without importing any policy code."""
    spec = parse_policy(name)
    if spec.name in BUILTINS:
        return
    if _is_file_spec(spec.name):
        path = Path(spec.name.rpartition(":")[0])
        if not path.is_file():
            raise PolicyNotFound(f"policy file {path} does not exist")
        return
    if spec.name not in _plugins():
        hint = "; options are written NAME:key=value,..." if ":" in spec.name else ""
        raise PolicyNotFound(f"unknown policy {spec.name!r}{renamed_hint(spec.name)}; known policies: {', '.join(known_policies())} "
                             f"(or path/to/file.py:ClassName){hint}")


def policy_class(name: str | PolicySpec) -> type[Policy]:
    """The policy class for a built-in name, an entry-point name or ``file.py:Class`` (options ignored)."""
    name = parse_policy(name).name
    if name in BUILTINS:
        cls = _import_target(BUILTINS[name])
    elif _is_file_spec(name):
        cls = _load_file(name)
    else:
        check_policy_name(name)
        try:
            cls = _plugins()[name].load()
        except Exception as exc:
            raise PolicyLoadError(f"policy {name!r}: loading its entry point raised {type(exc).__name__}: {exc}") from exc
    if not (isinstance(cls, type) and issubclass(cls, Policy)):
        raise PolicyNotFound(f"{name!r} is not a graspbench.policies.api.Policy subclass")
    return cls


def policy_options(cls: type[Policy]) -> list[str] | None:
    """The keyword options a policy's constructor takes (None when it takes any ``**kwargs``)."""
    try:
        params = inspect.signature(cls).parameters.values()
    except (TypeError, ValueError):  # pragma: no cover - a constructor without a signature
        return None
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return None
    return [p.name for p in params if p.kind in (inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)]


def load_policy(name: str | PolicySpec, **options) -> Policy:
    """An instance of the named policy, built with its options (those of ``name`` and ``options``).

    Raises PolicyNotFound for an unknown name, PolicyLoadError for a file that does not import,
    an option the constructor does not take, or a constructor that raises or calls sys.exit.
    """
    spec = parse_policy(name)
    cls = policy_class(spec)
    kwargs = {**spec.kwargs, **options}
    known = policy_options(cls)
    if known is not None:
        unknown = [k for k in kwargs if k not in known]
        if unknown:
            takes = f"its options are {', '.join(known)}" if known else "it takes no options"
            raise PolicyLoadError(f"policy {spec.name!r} has no option {unknown[0]!r}; {takes}")
    try:
        return cls(**kwargs)
    except SystemExit as exc:
        raise PolicyLoadError(f"policy {spec.name!r}: its constructor called sys.exit({exc.code})") from None
    except Exception as exc:
        raise PolicyLoadError(f"policy {spec.name!r} failed to load: {type(exc).__name__}: {exc}") from exc


def policy_label(name: str | PolicySpec) -> str:
    """The name records and tables use: the registry name, or the class's ``name`` for files,
    followed by the options in brackets when there are any (``ggcnn[weights=a.pt]``)."""
    spec = parse_policy(name)
    if _is_file_spec(spec.name):
        cls = policy_class(spec)
        base = cls.name if cls.name != Policy.name else cls.__name__
    else:
        base = spec.name
    return f"{base}[{spec.options_text()}]" if spec.options else base


def policies_markdown() -> str:
    """The built-in policies as a Markdown table (name, what it reads, what it is, options), in
    :data:`BUILTINS` order: the list docs/policies.md shows (``graspbench policies --markdown``)."""
    lines = ["| policy | reads | what it is | options |", "|:---|:---|:---|:---|"]
    for name in BUILTINS:
        cls = policy_class(name)
        reads = sorted(cls.inputs) + (["ground truth"] if cls.needs_ground_truth else [])
        opts = policy_options(cls)
        learned = " (torch, shipped weights)" if name in LEARNED else ""
        lines.append(f"| `{name}` | {', '.join(reads)} | {cls.summary or '-'}{learned} | "
                     f"{'any' if opts is None else ', '.join(opts) or '-'} |")
    return "\n".join(lines) + "\n"
