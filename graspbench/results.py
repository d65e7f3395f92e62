"""ResultStore: an append-only, crash-safe, resumable store of TrialRecords.

Layout of a results directory::

    trials.jsonl    the source of truth: one JSON object per line, one line per trial,
                    flushed and fsync'ed as each trial ends
    manifest.json   the run's config, package versions, python, platform, git commit, time
    trials.parquet  a convenience copy written by ``export_parquet`` after a run

A crash (SIGKILL, power loss) can at worst leave a torn last line. Loading ignores it, and the
next append first truncates it, so later records never land glued onto a fragment.
Non-finite floats (NaN, inf) are written as JSON ``null`` and read back as NaN, so the file
stays strict JSON.

Duplicates: a (trial_id, policy, attempt) key seen twice keeps its first record. In single
mode ``attempt`` is always 0, so this is the (trial_id, policy) key; clutter rounds hold
several attempts under one trial_id and keep all of them.
"""

from __future__ import annotations

from graspbench.errors import GraspbenchError

import importlib.metadata
import json
import math
import os
import platform
import subprocess
import sys
import warnings
from dataclasses import MISSING, fields
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterator, get_type_hints

import numpy as np
import pandas as pd

from graspbench.record import FAILURE_REASONS, TrialRecord

try:  # POSIX advisory locks; on other platforms one writer at a time is assumed
    import fcntl as _fcntl
except ImportError:  # pragma: no cover - non-POSIX
    _fcntl = None

TRIALS_FILE = "trials.jsonl"
MANIFEST_FILE = "manifest.json"
PARQUET_FILE = "trials.parquet"
KEY = ("trial_id", "policy", "attempt")

#: Distributions whose versions the manifest records (missing ones are recorded as null).
MANIFEST_PACKAGES = ("graspbench", "mujoco", "mink", "numpy", "pandas", "trimesh", "coacd", "torch")

_TYPES: dict[str, type] = get_type_hints(TrialRecord)
_FIELDS = [f.name for f in fields(TrialRecord)]
_REQUIRED = [f.name for f in fields(TrialRecord) if f.default is MISSING and f.default_factory is MISSING]
_DEFAULTS: dict[str, Any] = {
    f.name: f.default for f in fields(TrialRecord) if f.name not in _REQUIRED
}


class NoResultsError(GraspbenchError, FileNotFoundError):
    """The directory holds no trial records."""


# --------------------------------------------------------------------------- serialisation


def _json_default(obj: Any) -> Any:
    """Turn numpy scalars into Python ones for json.dumps."""
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def _finite_or_none(row: dict[str, Any]) -> dict[str, Any]:
    """Replace non-finite floats by None (JSON null)."""
    out = {}
    for k, v in row.items():
        if isinstance(v, (float, np.floating)) and not math.isfinite(float(v)):
            v = None
        out[k] = v
    return out


def _normalise(record: TrialRecord | dict) -> dict[str, Any]:
    """Validate a record and return it as a plain row dict in schema order."""
    if isinstance(record, TrialRecord):
        row = record.to_row()
    elif isinstance(record, dict):
        unknown = sorted(set(record) - set(_FIELDS))
        if unknown:
            raise ValueError(f"unknown TrialRecord field(s): {unknown}")
        missing = [k for k in _REQUIRED if k not in record]
        if missing:
            raise ValueError(f"record lacks required field(s): {missing}")
        row = TrialRecord(**record).to_row()
    else:
        raise TypeError(f"expected TrialRecord or dict, got {type(record).__name__}")
    for k in ("trial_id", "policy"):
        if not isinstance(row[k], str) or not row[k]:
            raise ValueError(f"{k} must be a non-empty string, got {row[k]!r}")
    if not isinstance(row["success"], (bool, np.bool_)):
        raise ValueError(f"success must be a bool, got {row['success']!r}")
    row["success"] = bool(row["success"])
    if row["success"] and row["failure"]:
        raise ValueError(f"a successful trial has failure={row['failure']!r}")
    if not row["success"] and row["failure"] not in FAILURE_REASONS:
        raise ValueError(
            f"a failed trial needs a failure reason from {FAILURE_REASONS}, got {row['failure']!r}"
        )
    return row


def _encode(row: dict[str, Any]) -> bytes:
    """One record as one newline-terminated UTF-8 JSON line."""
    text = json.dumps(_finite_or_none(row), default=_json_default, allow_nan=False)
    return (text + "\n").encode("utf-8")


# --------------------------------------------------------------------------- file helpers


def _lock(fd: int) -> None:
    if _fcntl is not None:
        _fcntl.flock(fd, _fcntl.LOCK_EX)


def _unlock(fd: int) -> None:
    if _fcntl is not None:
        _fcntl.flock(fd, _fcntl.LOCK_UN)


def _fsync_dir(path: Path) -> None:
    """Make a new directory entry durable (best effort: not every platform allows it)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _truncate_torn_tail(fd: int) -> int:
    """If the file does not end in a newline, cut it back to its last newline.

    Returns the number of bytes removed. The caller holds the lock.
    """
    size = os.fstat(fd).st_size
    if size == 0 or os.pread(fd, 1, size - 1) == b"\n":
        return 0
    end = size
    chunk = 65536
    keep = 0
    while end > 0:
        start = max(0, end - chunk)
        block = os.pread(fd, end - start, start)
        i = block.rfind(b"\n")
        if i >= 0:
            keep = start + i + 1
            break
        end = start
    os.ftruncate(fd, keep)
    os.fsync(fd)
    return size - keep


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write a file whole or not at all (tmp file + fsync + rename)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def _iter_rows(path: Path) -> Iterator[dict[str, Any]]:
    """Parse a trials.jsonl: a torn last line is skipped silently, other bad lines with a warning."""
    data = path.read_bytes()
    lines = data.split(b"\n")
    # The piece after the last newline is b"" for a clean file, else a torn write: ignore it.
    for lineno, raw in enumerate(lines[:-1], start=1):
        if not raw.strip():
            continue
        try:
            obj = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            warnings.warn(f"{path}:{lineno}: skipping unparsable line ({exc})", stacklevel=3)
            continue
        if not isinstance(obj, dict):
            warnings.warn(f"{path}:{lineno}: skipping non-object line", stacklevel=3)
            continue
        yield obj


# --------------------------------------------------------------------------- manifest helpers


def _package_versions() -> dict[str, str | None]:
    versions: dict[str, str | None] = {}
    for name in MANIFEST_PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    if versions["graspbench"] is None:  # running from a source tree that is not installed
        try:
            from graspbench import __version__

            versions["graspbench"] = __version__
        except ImportError:  # pragma: no cover
            pass
    return versions


def _git_state(repo_dir: Path) -> dict[str, Any]:
    """Commit and dirty flag of the git tree holding ``repo_dir``; nulls when unavailable.

    Read-only: GIT_OPTIONAL_LOCKS=0 keeps ``git status`` from rewriting the index.
    """
    env = {**os.environ, "GIT_OPTIONAL_LOCKS": "0"}

    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(
                ["git", *args],
                cwd=repo_dir,
                env=env,
                capture_output=True,
                text=True,
                timeout=10,
                check=True,
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout

    commit = git("rev-parse", "HEAD")
    if commit is None:
        return {"commit": None, "dirty": None}
    status = git("status", "--porcelain")
    return {"commit": commit.strip(), "dirty": None if status is None else bool(status.strip())}


# --------------------------------------------------------------------------- the store


class ResultStore:
    """Append-only store of trial records in ``out_dir`` (created if missing).

    Opening the store repairs a torn last line left by a crash. Each ``append`` is one locked
    ``write`` of one line followed by ``fsync``, so a killed run loses at most the trial that
    was being written, and several processes may append to the same store on POSIX.
    """

    def __init__(self, out_dir: str | os.PathLike[str]) -> None:
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.path = self.out_dir / TRIALS_FILE
        self.manifest_path = self.out_dir / MANIFEST_FILE
        self.parquet_path = self.out_dir / PARQUET_FILE
        if self.path.exists():
            fd = os.open(self.path, os.O_RDWR)
            try:
                _lock(fd)
                removed = _truncate_torn_tail(fd)
            finally:
                _unlock(fd)
                os.close(fd)
            if removed:
                warnings.warn(f"{self.path}: removed a torn last line ({removed} bytes)", stacklevel=2)

    def append(self, record: TrialRecord | dict) -> None:
        """Validate one record and write it durably (returns once it is on disk)."""
        data = _encode(_normalise(record))
        created = not self.path.exists()
        fd = os.open(self.path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            _lock(fd)
            _truncate_torn_tail(fd)  # a writer that died since we opened
            _write_all(fd, data)
            os.fsync(fd)
        finally:
            _unlock(fd)
            os.close(fd)
        if created:
            _fsync_dir(self.out_dir)

    def rows(self) -> list[dict[str, Any]]:
        """All fully written records, raw, in file order (empty when none)."""
        if not self.path.exists():
            return []
        return list(_iter_rows(self.path))

    def done_keys(self) -> set[tuple[str, str]]:
        """The (trial_id, policy) pairs whose trial is completely recorded, for ``--resume``.

        A clutter-removal round writes one record per attempt, each carrying the round's
        ``round_attempts``; a round killed part-way (fewer distinct attempts on disk) is not
        done and is run again. Its re-run records are identical (trials are deterministic) and
        ``load`` keeps the first copy of each (trial_id, policy, attempt).
        """
        attempts: dict[tuple[str, str], set[int]] = {}
        expected: dict[tuple[str, str], int] = {}
        for r in self.rows():
            if "trial_id" not in r:
                continue
            key = (str(r["trial_id"]), str(r["policy"]))
            attempts.setdefault(key, set()).add(int(r.get("attempt", 0) or 0))
            expected[key] = max(expected.get(key, 1), int(r.get("round_attempts", 1) or 1))
        return {k for k, seen in attempts.items() if len(seen) >= expected[k]}

    def __len__(self) -> int:
        return len(self.rows())

    def write_manifest(self, config: dict) -> dict[str, Any]:
        """Write manifest.json (config + provenance) atomically; returns what was written."""
        repo_dir = Path(__file__).resolve().parent
        manifest = {
            "config": config,
            "versions": _package_versions(),
            "python": sys.version.split()[0],
            "python_full": sys.version,
            "platform": platform.platform(),
            "git": _git_state(repo_dir),
            "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        }
        text = json.dumps(manifest, indent=2, sort_keys=False, default=str)
        _atomic_write_bytes(self.manifest_path, (text + "\n").encode("utf-8"))
        return json.loads(text)

    def record_resume(self, info: dict) -> dict[str, Any]:
        """Append ``info`` (plus the code's git state and a UTC time) to the manifest's
        ``resumes`` list, keeping the original run's config and provenance."""
        manifest = self.read_manifest()
        entry = dict(info)
        entry["git"] = _git_state(Path(__file__).resolve().parent)
        entry["utc"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
        manifest.setdefault("resumes", []).append(entry)
        text = json.dumps(manifest, indent=2, sort_keys=False, default=str)
        _atomic_write_bytes(self.manifest_path, (text + "\n").encode("utf-8"))
        return manifest

    def read_manifest(self) -> dict[str, Any]:
        """Read manifest.json (FileNotFoundError if the run never wrote one)."""
        return json.loads(self.manifest_path.read_text(encoding="utf-8"))

    def load(self) -> pd.DataFrame:
        """The records as a DataFrame; see :func:`load`."""
        return load(self.out_dir)

    def export_parquet(self) -> Path:
        """Write trials.parquet from the jsonl (atomically) and return its path."""
        df = load(self.out_dir)
        tmp = self.parquet_path.with_name(f".{PARQUET_FILE}.{os.getpid()}.tmp")
        df.to_parquet(tmp, index=False)
        os.replace(tmp, self.parquet_path)
        return self.parquet_path


# --------------------------------------------------------------------------- loading


def _column(values: list[Any], kind: type, name: str) -> pd.Series:
    """Build one column with the dtype its TrialRecord annotation names."""
    if kind is float:
        return pd.Series([np.nan if v is None else float(v) for v in values], dtype="float64")
    if kind is bool:
        return pd.Series([bool(v) for v in values], dtype="bool")
    if kind is int:
        return pd.Series([int(v) for v in values], dtype="int64")
    if kind is str:
        return pd.Series(["" if v is None else str(v) for v in values]).astype(str)
    return pd.Series(values, name=name)  # pragma: no cover - schema holds only the four above


def frame_from_rows(rows: list[dict[str, Any]]) -> pd.DataFrame:
    """Rows -> DataFrame in TrialRecord.columns() order with schema dtypes, duplicates dropped.

    Missing optional fields take their TrialRecord default; extra fields (from another
    schema version) are kept after the schema columns.
    """
    extras: list[str] = []
    for r in rows:
        for k in r:
            if k not in _TYPES and k not in extras:
                extras.append(k)
    seen: set[tuple] = set()
    kept: list[dict[str, Any]] = []
    for i, r in enumerate(rows):
        missing = [k for k in _REQUIRED if r.get(k) is None]
        if missing:
            raise ValueError(f"record {i} lacks required field(s) {missing}")
        full = {**_DEFAULTS, **{k: v for k, v in r.items() if v is not None or _TYPES.get(k) is float}}
        key = tuple(full[k] for k in KEY)
        if key in seen:
            continue
        seen.add(key)
        kept.append(full)
    data = {name: _column([r[name] for r in kept], _TYPES[name], name) for name in _FIELDS}
    for name in extras:
        data[name] = pd.Series([r.get(name) for r in kept])
    return pd.DataFrame(data, columns=[*_FIELDS, *extras])


def load(out_dir: str | os.PathLike[str]) -> pd.DataFrame:
    """Load a results directory's trials.jsonl as a DataFrame.

    Columns follow ``TrialRecord.columns()`` with their schema dtypes (bool ``success``,
    float64 times, int64 counts, str text; null floats read as NaN). The first record of each
    (trial_id, policy, attempt) key wins. Raises NoResultsError when there are no records.
    """
    path = Path(out_dir)
    if path.is_dir():
        path = path / TRIALS_FILE
    if not path.exists():
        raise NoResultsError(f"no results in {Path(out_dir)}: {TRIALS_FILE} does not exist")
    rows = list(_iter_rows(path))
    if not rows:
        raise NoResultsError(f"no results in {Path(out_dir)}: {TRIALS_FILE} holds no complete record")
    return frame_from_rows(rows)
