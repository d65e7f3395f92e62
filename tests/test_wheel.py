"""Packaging: a wheel built from the repository holds the suites and the object assets.

The wheel is built offline (no build isolation, this environment's setuptools) from a copy of
the files a build reads, installed without its dependencies into a fresh venv that borrows this
environment's installed dependencies through a .pth line, and run from a folder outside the
repository: the suites, the 46 objects and a trial must all work from the installed copy alone.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
BUILD_INPUTS = ("pyproject.toml", "README.md", "graspbench", "scenes", "assets")


def _run(cmd: list[str], cwd: Path, env: dict, timeout: float = 300) -> str:
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, f"{' '.join(map(str, cmd))} failed ({out.returncode}):\n{out.stdout}\n{out.stderr}"
    return out.stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> tuple[Path, dict, Path]:
    """(the fresh venv's python, an environment for it, a working folder outside the repo)."""
    import importlib.util

    if not (importlib.util.find_spec("wheel") or importlib.util.find_spec("setuptools.command.bdist_wheel")):
        pytest.fail("building a wheel offline needs setuptools >= 70.1 or the 'wheel' package: pip install -e '.[dev]'")
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    for name in BUILD_INPUTS:
        p = REPO / name
        if p.is_dir():
            shutil.copytree(p, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            src.mkdir(exist_ok=True)
            shutil.copy2(p, src / name)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "GRASPBENCH_CACHE")}
    env["MUJOCO_GL"] = os.environ.get("MUJOCO_GL", "egl")
    env["PIP_NO_INDEX"] = "1"  # nothing may come from a package index
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    dist = tmp / "dist"
    _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(dist), str(src)],
         cwd=tmp, env=env)
    (wheel,) = dist.glob("graspbench-*.whl")
    prefix = tmp / "venv"
    venv.EnvBuilder(with_pip=False).create(prefix)
    py = prefix / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps", str(wheel)], cwd=tmp, env=env)
    site = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=tmp, env=env).strip())
    # the installed dependencies of this environment, after the venv's own site-packages
    (site / "_graspbench_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    work = tmp / "elsewhere"
    work.mkdir()
    return py, env, work


def test_wheel_holds_the_suites_and_the_assets(installed):
    py, env, work = installed
    where = _run([str(py), "-c", "import graspbench, graspbench.objects.library as o, graspbench.world.suite as s; "
                  "print(graspbench.__file__); print(o.ASSETS_DIR); print(s.SUITES_DIR)"], cwd=work, env=env).split()
    prefix = py.parent.parent
    for p in where:
        assert Path(p).is_relative_to(prefix), f"{p} is not inside the fresh venv {prefix}"
        assert not Path(p).is_relative_to(REPO)
    package, assets, suites = (Path(p) for p in where)
    assert assets.is_relative_to(package.parent) and suites.is_relative_to(package.parent)  # inside the package
    assert (assets / "index.json").is_file() and len(list(assets.glob("*.json"))) == 47
    ycb = assets.parent / "ycb"  # the YCB decompositions and their attribution
    committed = sorted(p.name for p in (REPO / "assets" / "ycb").iterdir())
    assert sorted(p.name for p in ycb.iterdir() if p.is_file()) == committed and "LICENSE.md" in committed
    assert sorted(p.name for p in suites.glob("*.toml")) == sorted(p.name for p in (REPO / "scenes").glob("*.toml"))
    # every module of the source tree is in the wheel (pyproject.toml lists the packages by name)
    source = sorted(str(p.relative_to(REPO)) for p in (REPO / "graspbench").rglob("*.py") if "__pycache__" not in p.parts)
    shipped = sorted(str(p.relative_to(package.parent.parent)) for p in package.parent.rglob("*.py")
                     if "__pycache__" not in p.parts)
    assert shipped == source
    # the learned policies' weights, byte for byte
    trained = sorted((REPO / "graspbench" / "trained").glob("*.pt"))
    assert trained and all((package.parent / "trained" / f.name).read_bytes() == f.read_bytes() for f in trained)


def test_installed_command_lists_suites_and_objects_and_runs_a_trial(installed):
    py, env, work = installed
    gb = str(py.parent / "graspbench")
    suites = _run([gb, "suites"], cwd=work, env=env)
    shipped = sorted(p.stem for p in (REPO / "scenes").glob("*.toml"))
    assert [line.split()[0] for line in suites.splitlines() if line.strip()] == shipped
    objects = _run([gb, "objects"], cwd=work, env=env)
    assert objects.strip().splitlines()[-1] == "46 objects"
    _run([gb, "run", "--suite", "ur5-wrist-single", "--policy", "oracle", "--trials", "1", "--workers", "1",
          "--out", str(work / "run"), "--no-progress"], cwd=work, env=env)
    records = (work / "run" / "trials.jsonl").read_text().splitlines()
    assert len(records) == 1
    policies = _run([gb, "policies"], cwd=work, env=env)
    assert {"ggcnn", "ggcnn2", "grconvnet"} <= {line.split()[0] for line in policies.splitlines() if line.strip()}
    _run([gb, "run", "--suite", "ur5-wrist-single", "--policy", "ggcnn", "--trials", "1", "--workers", "1",
          "--out", str(work / "run-ggcnn"), "--no-progress"], cwd=work, env=env)
    assert json.loads((work / "run-ggcnn" / "trials.jsonl").read_text().splitlines()[0])["policy"] == "ggcnn"


# import name of each declared dependency; None: used without an import, for the reason given
IMPORT_NAMES = {
    "mujoco": "mujoco", "mink": "mink", "trimesh": "trimesh", "coacd": "coacd",
    "fast-simplification": "fast_simplification", "opencv-python-headless": "cv2", "numpy": "numpy",
    "pandas": "pandas", "scipy": "scipy", "tqdm": "tqdm", "matplotlib": "matplotlib", "tomli": "tomli",
    "daqp": None,  # the QP solver mink.solve_ik is asked for by name (solver="daqp")
    "pyarrow": None,  # the engine pandas' to_parquet writes trials.parquet with
}


def test_every_declared_dependency_is_used():
    import re
    import tomllib

    deps = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"]
    names = [re.split(r"[<>=!~; \[]", d, maxsplit=1)[0].strip().lower() for d in deps]
    source = "\n".join(p.read_text() for p in (REPO / "graspbench").rglob("*.py"))
    for name in names:
        assert name in IMPORT_NAMES, f"{name}: declared in pyproject.toml but not known to this test"
        module = IMPORT_NAMES[name]
        if module is None:
            continue
        assert re.search(rf"^\s*(import|from) {module}\b", source, re.M), f"{name}: declared but never imported"
    assert "daqp" in (REPO / "graspbench" / "world" / "motion.py").read_text()
    assert "to_parquet" in source
