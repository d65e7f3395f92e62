"""Where the shipped data lives: the suites (``scenes/``) and the object assets (``assets/``).

The repository keeps both at its top level. A wheel ships them inside the package as
``graspbench/scenes`` and ``graspbench/assets`` (``[tool.setuptools] package-dir`` in
pyproject.toml maps the packages ``graspbench.scenes`` and ``graspbench.assets`` onto the
top-level folders), so an installed copy finds them beside its own modules; a source checkout or
an editable install finds them one level up, at the repository root.
"""

from __future__ import annotations

from importlib import resources as importlib_resources
from pathlib import Path

DATA_FOLDERS = ("scenes", "assets")


def data_dir(name: str) -> Path:
    """The folder of shipped data ``name`` ("scenes" or "assets")."""
    if name not in DATA_FOLDERS:
        raise ValueError(f"unknown data folder {name!r}; expected one of {', '.join(DATA_FOLDERS)}")
    inside = Path(str(importlib_resources.files("graspbench"))) / name  # an installed wheel
    if inside.is_dir():
        return inside
    return Path(__file__).resolve().parent.parent / name  # a source checkout or editable install
