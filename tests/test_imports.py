"""The package's import graph: acyclic, and every module importable first in a fresh interpreter."""

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "graspbench"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def import_graph() -> dict[str, set[str]]:
    """Module -> the graspbench modules it imports, anywhere in its source (top level, inside
    functions and under ``if TYPE_CHECKING``); importing ``a.b.c`` also imports ``a.b``."""
    modules = _modules()
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets = []
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                targets.append(node.module)
                targets += [f"{node.module}.{a.name}" for a in node.names]  # from graspbench.world import scene
            elif isinstance(node, ast.Import):
                targets += [a.name for a in node.names]
            for t in targets:
                while t:
                    if t in modules:
                        deps.add(t)
                    t = t.rpartition(".")[0]
        deps.discard(name)
        # a package's own __init__ runs before any of its submodules: not an edge back
        graph[name] = {d for d in deps if not name.startswith(d + ".")}
    return graph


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
    assert {"graspbench.world.scene", "graspbench.world.motion", "graspbench.trial.run", "graspbench.trial.executor"} <= set(graph)
    cycles = _cycles(graph)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_layers_below_the_scene_import_nothing_above_it():
    graph = import_graph()
    assert graph["graspbench.params"] == set()  # protocol parameters: importable from anywhere
    assert graph["graspbench.world.physics"] == set()
    assert "graspbench.world.scene" not in graph["graspbench.world.motion"]  # IK takes a model and an arm
    assert "graspbench.trial.run" not in graph["graspbench.trial.executor"]
    for low in ("graspbench.trial.grasp", "graspbench.trial.capture", "graspbench.trial.executor", "graspbench.world.scene"):
        assert "graspbench.trial.run" not in graph[low] and "graspbench.policies.registry" not in graph[low], low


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
