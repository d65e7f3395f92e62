"""What travels with a task to a worker on another machine: the suite's text, its meshes, a policy file.

A cluster worker may run on a machine that has graspbench installed and nothing else: not the
suite file the run named, not the folder of meshes that suite draws its objects from, not a
``path/to/file.py:Class`` policy. The driver packs them (:func:`pack_suite`, :func:`pack_policy`);
the worker unpacks them into a folder of its own named by their content hash
(:func:`unpack_root`) and builds the suite and the policy from the copies (:func:`unpack_suite`,
:func:`unpack_policy`). A trial is a function of the bytes alone, so the records are the same.

What travels:
  - the suite: always its TOML text (a built-in suite's too, so every worker runs the driver's suite);
  - the suite's ``[scene] object_set`` folder, when it names one: every file directly in it (the
    meshes, and the .mtl/.bin files they refer to), at most ``MAX_OBJECT_SET_BYTES`` in all;
  - a ``file.py:Class`` policy: that one file. A worker that already has the identical file at the
    same path (the driver's machine, a shared file system) loads it where it is, so a policy that
    reads files beside itself works there.
What does not: anything a policy opens by itself (weights named in its options, files beside a
policy file on a machine that lacks them, modules it imports from its own folder) and plugin
policies (entry points): those must be installed, or sit at the same path, on every worker.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from graspbench.policies.registry import PolicyNotFound, PolicySpec
from graspbench.running.backends.base import BackendError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: The most an object-set folder may weigh to travel with a run's tasks (bytes).
MAX_OBJECT_SET_BYTES = 256 * 2**20


@dataclass(frozen=True)
class PackedSuite:
    """A suite as it travels: the file's text and, when it names a folder, that folder's files."""

    source: str  # the suite as the run named it (a name or a path)
    path: str  # the file it was read from (errors name it)
    text: str  # the file's TOML text
    digest: str  # sha256 of the text and the object files (hex)
    objects: Any = field(default=None, compare=False)  # {file name: bytes}, a reference to them, or None

    @property
    def key(self) -> str:
        """The suite's name in a worker's cache: the same text and files, the same key."""
        return f"{self.source}@{self.digest[:16]}"


@dataclass(frozen=True)
class PackedPolicy:
    """A policy as it travels: its spec, and for a ``file.py:Class`` policy the file's bytes."""

    spec: PolicySpec  # as the run named it
    source: bytes = b""  # a policy file's contents (empty for a built-in or plugin policy)
    digest: str = ""  # sha256 of ``source`` (hex)


def _sha256(*chunks: bytes) -> str:
    h = hashlib.sha256()
    for c in chunks:
        h.update(len(c).to_bytes(8, "little"))
        h.update(c)
    return h.hexdigest()


def _is_file_policy(spec: PolicySpec) -> bool:
    return ".py:" in spec.name


def pack_suite(source: str) -> PackedSuite:
    """Read the suite ``source`` names (as ``load_suite`` takes it) and its object-set folder's files."""
    from graspbench.objects.model import NAMED_OBJECT_SETS
    from graspbench.objects.procedural import is_procedural_spelling
    from graspbench.world.suite import load_suite, suite_path

    suite = load_suite(source)  # a bad suite fails here, with load_suite's message
    path = suite_path(source)
    text = path.read_text()
    objects = None
    if suite.scene.object_set not in NAMED_OBJECT_SETS and not is_procedural_spelling(suite.scene.object_set):  # a folder
        folder = Path(suite.scene.object_set)
        objects = {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}
        size = sum(len(b) for b in objects.values())
        if size > MAX_OBJECT_SET_BYTES:
            raise BackendError(f"suite {source!r}: its object set {folder} holds {size / 2**20:.0f} MiB, more than the "
                               f"{MAX_OBJECT_SET_BYTES / 2**20:.0f} MiB that travel with a task; run it with --backend local")
    chunks = [text.encode()] + [c for name, data in (objects or {}).items() for c in (name.encode(), data)]
    return PackedSuite(source=str(source), path=str(path), text=text, digest=_sha256(*chunks), objects=objects)


def pack_policy(spec: PolicySpec) -> PackedPolicy:
    """A built-in or plugin policy travels as its spec; a ``file.py:Class`` one with the file's bytes."""
    if not _is_file_policy(spec):
        return PackedPolicy(spec)
    path = Path(spec.name.rpartition(":")[0])
    if not path.is_file():
        raise PolicyNotFound(f"policy file {path} does not exist")
    data = path.read_bytes()
    return PackedPolicy(spec, source=data, digest=_sha256(data))


def unpack_root() -> Path:
    """The folder a worker unpacks what travelled into (kept between runs: same bytes, same folder)."""
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return Path(tempfile.gettempdir()) / f"graspbench-tasks-{uid}"


def _materialize(name: str, files: dict[str, bytes]) -> Path:
    """``unpack_root()/name`` holding ``files``; written once, atomically, whoever gets there first."""
    final = unpack_root() / name
    if final.is_dir():
        return final
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}.", dir=final.parent))
    try:
        for fname, data in files.items():
            if os.sep in fname or fname in ("", ".", ".."):
                raise BackendError(f"a packed file name {fname!r} is not a plain file name")
            (tmp / fname).write_bytes(data)
        try:
            os.rename(tmp, final)
        except OSError:  # another worker on this machine unpacked the same bytes first
            if not final.is_dir():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return final


def unpack_suite(packed: PackedSuite, objects: dict[str, bytes] | None = None):
    """The :class:`~graspbench.world.suite.Suite` built from ``packed`` (``objects``: its object files,
    when ``packed.objects`` holds a reference to them rather than the files)."""
    from graspbench.world.suite import SuiteError, parse_suite

    objects = packed.objects if objects is None else objects
    try:
        data = tomllib.loads(packed.text)
    except tomllib.TOMLDecodeError as exc:
        raise SuiteError(f"{packed.path}: not valid TOML: {exc}") from None
    if objects is not None:
        folder = _materialize(f"objects-{packed.digest[:16]}", objects)
        scene = data.setdefault("scene", {})
        if isinstance(scene, dict):
            scene["object_set"] = str(folder)
    return parse_suite(data, packed.path)


def unpack_policy(packed: PackedPolicy) -> PolicySpec:
    """The spec to load on this machine: ``packed.spec`` itself, or one naming the unpacked file copy."""
    if not packed.source:
        return packed.spec
    path_str, _, cls = packed.spec.name.rpartition(":")
    path = Path(path_str)
    try:
        if path.is_file() and _sha256(path.read_bytes()) == packed.digest:
            return packed.spec  # the identical file is here: load it where it is
    except OSError:
        pass
    folder = _materialize(f"policy-{packed.digest[:16]}", {path.name: packed.source})
    return PolicySpec(f"{folder / path.name}:{cls}", packed.spec.options)
