"""The package's import graph: layered, acyclic, and every module importable first in a fresh interpreter.

The layers, lowest first (``LAYERS``): a module may import modules of its own layer and of the
layers below it, never above, and that holds for every import in its source: at the top of the
module, inside a function (a lazy import), under ``if TYPE_CHECKING``. ``ALLOWED`` lists the
exceptions, each a function-level import with its reason.

- leaf: the modules directly in ``graspbench/`` (errors, params, record, transforms, ...): they
  import no subpackage.
- policy API: ``graspbench.policies.api`` (and the ``policies`` package's ``__init__``): what a
  policy receives and returns; no mujoco, torch, Ray or pandas.
- objects < world < trial < learning < policies < running < analysis < cli.
"""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "graspbench"

# lowest first; "pkg.*" is a package and everything in it, a plain name that module alone
LAYERS = [
    ("leaf", ["graspbench", "<top-level modules>"]),
    ("policy api", ["graspbench.policies", "graspbench.policies.api"]),
    ("objects", ["graspbench.objects.*"]),
    ("world", ["graspbench.world.*"]),
    ("trial", ["graspbench.trial.*"]),
    ("learning", ["graspbench.learning.*"]),
    ("policies", ["graspbench.policies.*"]),
    ("running", ["graspbench.running.*"]),
    ("analysis", ["graspbench.analysis.*"]),
    ("cli", ["graspbench.cli.*"]),
]

# (importer, imported): why a function-level import may reach up a layer
ALLOWED = {
    **{("graspbench.objects.ycb_assets", f"graspbench.world.{m}"):
       "building the YCB assets checks that every object settles validly in a scene (the build command only)"
       for m in ("spec", "scene", "settle")},
}

MAX_TOP_LEVEL_MODULES = 12  # files directly in graspbench/, __init__.py included
HEAVY = ("mujoco", "torch", "ray", "pandas")  # what the policy API must not load


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def import_edges() -> dict[tuple[str, str], set[str]]:
    """(module, graspbench module it imports) -> how: "top", "function", "type-checking".
    Importing ``a.b.c`` also imports ``a.b`` (a package's ``__init__`` runs first): an edge too,
    except to a package the importer itself is in."""
    modules = _modules()
    edges: dict[tuple[str, str], set[str]] = {}

    def visit(name: str, node: ast.AST, how: str) -> None:
        for child in ast.iter_child_nodes(node):
            kind = how
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                kind = "function" if how == "top" else how
            elif isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                kind = "type-checking"
            targets = []
            if isinstance(child, ast.ImportFrom):
                if child.level:  # relative: resolve against the importer's package
                    base = name.split(".") if modules[name].name == "__init__.py" else name.split(".")[:-1]
                    base = base[: len(base) - child.level + 1]
                    mod = ".".join(base + ([child.module] if child.module else []))
                else:
                    mod = child.module or ""
                targets.append(mod)
                targets += [f"{mod}.{a.name}" for a in child.names]  # from graspbench.world import scene
            elif isinstance(child, ast.Import):
                targets += [a.name for a in child.names]
            for t in targets:
                while t:
                    if t in modules and t != name and not name.startswith(t + "."):
                        edges.setdefault((name, t), set()).add(kind)
                    t = t.rpartition(".")[0]
            visit(name, child, kind)

    for name, path in modules.items():
        visit(name, ast.parse(path.read_text(), str(path)), "top")
    return edges


def import_graph() -> dict[str, set[str]]:
    """Module -> the graspbench modules it imports, anywhere in its source."""
    graph: dict[str, set[str]] = {m: set() for m in _modules()}
    for a, b in import_edges():
        graph[a].add(b)
    return graph


def layer_of(module: str) -> int:
    """Index in LAYERS of ``module``'s layer: an exact name first, else the longest package."""
    top_level = {_module_name(p) for p in PACKAGE.glob("*.py")}
    best, best_len = None, -1
    for i, (_, members) in enumerate(LAYERS):
        for m in members:
            if m == "<top-level modules>":
                if module in top_level:
                    return i
            elif m.endswith(".*"):
                pkg = m[:-2]
                if (module == pkg or module.startswith(pkg + ".")) and len(pkg) > best_len:
                    best, best_len = i, len(pkg)
            elif module == m:
                return i
    assert best is not None, f"{module} is in no layer: add it to LAYERS"
    return best


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    state: dict[str, int] = {}
    found: list[list[str]] = []

    def visit(u: str, stack: list[str]) -> None:
        state[u] = 1
        stack.append(u)
        for v in sorted(graph[u]):
            if state.get(v) == 1:
                found.append(stack[stack.index(v):] + [v])
            elif v not in state:
                visit(v, stack)
        stack.pop()
        state[u] = 2

    for u in sorted(graph):
        if u not in state:
            visit(u, [])
    return found


def test_the_graph_walk_sees_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c", "a"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_import_graph_is_acyclic():
    graph = import_graph()
    assert {"graspbench.world.scene", "graspbench.world.motion", "graspbench.trial.run",
            "graspbench.trial.executor"} <= set(graph)
    cycles = _cycles(graph)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_layers_below_the_scene_import_nothing_above_it():
    graph = import_graph()
    assert graph["graspbench.params"] == set()  # protocol parameters: importable from anywhere
    assert graph["graspbench.world.physics"] == set()
    assert "graspbench.world.scene" not in graph["graspbench.world.motion"]  # IK takes a model and an arm
    assert "graspbench.trial.run" not in graph["graspbench.trial.executor"]
    for low in ("graspbench.trial.grasp", "graspbench.trial.capture", "graspbench.trial.executor",
                "graspbench.world.scene"):
        assert "graspbench.trial.run" not in graph[low] and "graspbench.policies.registry" not in graph[low], low


def test_every_module_is_in_a_layer():
    for name in _modules():
        layer_of(name)
    assert layer_of("graspbench.policies.api") < layer_of("graspbench.objects.model")
    assert layer_of("graspbench.policies.registry") == layer_of("graspbench.policies.learned")
    assert layer_of("graspbench.errors") == 0 and layer_of("graspbench.cli") == len(LAYERS) - 1


def test_layers_import_only_layers_below_them():
    """Every import, at the top, in a function or under TYPE_CHECKING, goes to the importer's own
    layer or one below it, ALLOWED aside (each a function-level import)."""
    bad, used = [], set()
    for (a, b), how in sorted(import_edges().items()):
        if layer_of(b) <= layer_of(a):
            continue
        allowed = [(x, t) for x, t in ALLOWED if x == a and (t == b or t.startswith(b + "."))]  # b or its package
        if allowed and how == {"function"}:
            used.update(allowed)
            continue
        bad.append(f"{a} ({LAYERS[layer_of(a)][0]}) imports {b} ({LAYERS[layer_of(b)][0]}) "
                   f"[{', '.join(sorted(how))}]")
    assert not bad, "imports that reach up a layer:\n" + "\n".join(bad)
    assert used == set(ALLOWED), f"ALLOWED lists exceptions the code no longer has: {set(ALLOWED) - used}"


def test_leaf_modules_import_no_subpackage():
    edges = import_edges()
    top = {_module_name(p) for p in PACKAGE.glob("*.py")}
    bad = sorted(f"{a} -> {b}" for a, b in edges if a in top and b not in top)
    assert not bad, bad


def test_at_most_twelve_modules_at_the_top():
    top = sorted(p.name for p in PACKAGE.glob("*.py"))
    assert len(top) <= MAX_TOP_LEVEL_MODULES, top


def test_no_module_imports_another_modules_private_names():
    """``from graspbench.x import _name`` or ``x._name`` on a graspbench module, from another
    module: a shared helper without a public home. (Private modules such as ``graspbench._io``
    or ``policies._depth_tools`` are the package's own, and fine.)"""
    modules = _modules()
    bad = []
    for name, path in modules.items():
        tree = ast.parse(path.read_text(), str(path))
        aliases = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("graspbench"):
                for a in node.names:
                    if a.name.startswith("_") and not a.name.startswith("__"):
                        bad.append(f"{name}:{node.lineno}: from {node.module} import {a.name}")
                    elif f"{node.module}.{a.name}" in modules:
                        aliases[a.asname or a.name] = f"{node.module}.{a.name}"
            elif isinstance(node, ast.Import):
                aliases.update({a.asname: a.name for a in node.names if a.asname and a.name in modules})
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                    and node.attr.startswith("_") and not node.attr.startswith("__")):
                bad.append(f"{name}:{node.lineno}: {node.value.id}.{node.attr} ({aliases[node.value.id]})")
    assert not bad, "private names imported from another module:\n" + "\n".join(bad)


def test_the_policy_api_is_a_leaf():
    """``import graspbench.policies.api`` loads no mujoco, torch, Ray or pandas, and no graspbench
    module outside the leaf layer and the API."""
    code = ("import sys, graspbench.policies.api\n"
            f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n"
            "print(sorted(m for m in sys.modules if m.startswith('graspbench')))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          cwd=PACKAGE.parent)
    assert proc.returncode == 0, proc.stderr
    heavy, loaded = (eval(line) for line in proc.stdout.splitlines())
    assert heavy == [], f"importing the policy API loads {heavy}"
    api = layer_of("graspbench.policies.api")
    assert all(layer_of(m) <= api for m in loaded), loaded


def test_every_module_imports_first_in_a_fresh_interpreter():
    """Each module imported with no graspbench module loaded before it (third-party packages
    stay loaded, so this takes seconds, not a minute)."""
    names = sorted(n for n in _modules() if not n.endswith("__main__"))
    script = (
        "import importlib, sys\n"
        "bad = []\n"
        f"for name in {names!r}:\n"
        "    for m in [m for m in sys.modules if m == 'graspbench' or m.startswith('graspbench.')]:\n"
        "        del sys.modules[m]\n"
        "    try:\n"
        "        importlib.import_module(name)\n"
        "    except Exception as exc:\n"
        "        bad.append(f'{name}: {type(exc).__name__}: {exc}')\n"
        "print('\\n'.join(bad))\n"
        "sys.exit(1 if bad else 0)\n"
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300,
                          cwd=PACKAGE.parent)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_the_public_api_is_small_lazy_and_complete():
    """``graspbench.__all__`` names the public API; each name resolves to its defining module's
    object, and ``import graspbench`` alone loads none of mujoco, torch, ray or pandas."""
    import graspbench

    assert {"Suite", "SceneSpec", "World", "Policy", "Observation", "ImageGrasp", "PoseGrasp", "run_trial", "run",
            "load", "summarize", "final_score"} <= set(graspbench.__all__)
    for name in graspbench.__all__:
        assert getattr(graspbench, name) is not None
    from graspbench.analysis.metrics import summarize
    from graspbench.running.runner import run

    assert graspbench.summarize is summarize and graspbench.run is run
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        graspbench.nope  # noqa: B018
    code = ("import sys, graspbench; heavy = [m for m in ('mujoco', 'torch', 'ray', 'pandas') if m in sys.modules]; "
            "assert not heavy, heavy")
    subprocess.run([sys.executable, "-c", code], check=True)
