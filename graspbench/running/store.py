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

Trust: a record is used only if it is well-formed (:func:`graspbench.record.check_row`): every
field of the type its ``TrialRecord`` annotation names, a failure a ``Failure`` value, a success
with its hold figures (``lift_m``, ``slip_m``, ``turn_deg``). ``append`` refuses anything else,
and also a success whose figures lie outside the trial's tolerances (:class:`Tolerances`). Loading
leaves out every line that fails these checks (unparsable JSON included) with a warning naming
the path, the line number and the field; ``ResultStore.repair`` (run by ``--resume``) rewrites
the file with only the valid records, keeping the old one as ``trials.jsonl.bak-<utc>``.

Duplicates: a (trial_id, policy, attempt) key seen twice keeps its first record. In single
mode ``attempt`` is always 0, so this is the (trial_id, policy) key; clutter rounds hold
several attempts under one trial_id and keep all of them.
"""

from __future__ import annotations

import importlib.metadata
import json
import math
import os
import platform
import sys
import warnings
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np
import pandas as pd

from graspbench._io import atomic_write_bytes, fsync_dir, git_state
from graspbench.errors import GraspbenchError
from graspbench.record import (  # noqa: F401  (HOLD_FIELDS, Tolerances: re-exported with the store)
    FIELDS,
    FIELD_TYPES,
    HOLD_FIELDS,
    InvalidRecordError,
    Tolerances,
    TrialRecord,
    check_row,
)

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

#: How many bad lines ``load`` names one by one before it sums up the rest.
MAX_NAMED_PROBLEMS = 20


class NoResultsError(GraspbenchError, FileNotFoundError):
    """The directory holds no trial records."""


@dataclass(frozen=True)
class RecordProblem:
    """One line of a trials.jsonl that is left out: where it is and what is wrong with it."""

    path: Path
    line: int  # 1-based line number in the file
    message: str
    field: str = ""  # the offending field, "" for an unparsable line or the whole record
    trial_id: str = ""  # when the line names one
    policy: str = ""

    def __str__(self) -> str:
        return f"{self.path}:{self.line}: {self.message}"


@dataclass(frozen=True)
class RepairReport:
    """What :meth:`ResultStore.repair` did.

    ``problems`` are the lines it dropped, ``duplicates`` the later copies of a
    (trial_id, policy, attempt) key it dropped, ``kept`` the records left in the file, and
    ``backup`` the copy of the old file (None when the file was clean and left untouched).
    """

    path: Path
    kept: int
    problems: tuple[RecordProblem, ...] = ()
    duplicates: int = 0
    backup: Path | None = None

    @property
    def rewritten(self) -> bool:
        return self.backup is not None

    @property
    def rerun_keys(self) -> set[tuple[str, str]]:
        """(trial_id, policy) of the dropped lines that named both (they are run again)."""
        return {(p.trial_id, p.policy) for p in self.problems if p.trial_id and p.policy}

    def __str__(self) -> str:
        if not self.rewritten:
            return f"{self.path}: {self.kept} records, nothing to repair"
        parts = [f"{self.path}: kept {self.kept} valid records"]
        if self.problems:
            parts.append(f"dropped {len(self.problems)} bad line(s) "
                         f"({', '.join(str(p.line) for p in self.problems[:10])}"
                         f"{', ...' if len(self.problems) > 10 else ''})")
        if self.duplicates:
            parts.append(f"dropped {self.duplicates} duplicate(s)")
        parts.append(f"old file kept as {self.backup}")
        return "; ".join(parts)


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


def _normalise(record: TrialRecord | dict, tolerances: Tolerances | None = None) -> dict[str, Any]:
    """Validate a record for ``append`` and return it as a plain row dict in schema order."""
    if isinstance(record, TrialRecord):
        row = record.to_row()
    elif isinstance(record, dict):
        row = record
    else:
        raise TypeError(f"expected TrialRecord or dict, got {type(record).__name__}")
    return check_row(row, tolerances)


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


def scan(path: str | os.PathLike[str], tolerances: Tolerances | None = None
         ) -> tuple[list[tuple[int, dict[str, Any]]], list[RecordProblem]]:
    """Read a trials.jsonl: ([(line number, valid row), ...], [problem, ...]), silently.

    A torn last line (no newline after it) is not a problem: a crash leaves one and the next
    append cuts it. Blank lines are skipped. Every other line that does not parse as a JSON
    object or fails :func:`check_row` is a problem naming its path and line number.
    """
    path = Path(path)
    data = path.read_bytes()
    lines = data.split(b"\n")
    good: list[tuple[int, dict[str, Any]]] = []
    problems: list[RecordProblem] = []
    # The piece after the last newline is b"" for a clean file, else a torn write: ignore it.
    for lineno, raw in enumerate(lines[:-1], start=1):
        if not raw.strip():
            continue
        try:
            obj = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            problems.append(RecordProblem(path, lineno, f"unparsable line ({exc})"))
            continue
        if not isinstance(obj, dict):
            problems.append(RecordProblem(path, lineno, f"not a JSON object ({type(obj).__name__})"))
            continue
        try:
            good.append((lineno, check_row(obj, tolerances, keep_extra=True)))
        except InvalidRecordError as exc:
            tid, pol = obj.get("trial_id"), obj.get("policy")
            problems.append(RecordProblem(path, lineno, str(exc), exc.field,
                                          tid if isinstance(tid, str) else "", pol if isinstance(pol, str) else ""))
    return good, problems


def _warn_problems(problems: list[RecordProblem], stacklevel: int = 3) -> None:
    """One warning per bad line (path:line: why), the rest summed up past MAX_NAMED_PROBLEMS."""
    for p in problems[:MAX_NAMED_PROBLEMS]:
        warnings.warn(f"{p}; record left out (graspbench run --resume re-runs it)", stacklevel=stacklevel)
    if len(problems) > MAX_NAMED_PROBLEMS:
        rest = problems[MAX_NAMED_PROBLEMS:]
        warnings.warn(f"{problems[0].path}: {len(rest)} more bad line(s) left out "
                      f"(lines {rest[0].line}..{rest[-1].line})", stacklevel=stacklevel)


def _manifest_tolerances(out_dir: Path) -> Tolerances | None:
    """The tolerances of the run in ``out_dir`` from its manifest's config["trial"], if any."""
    try:
        trial = read_manifest(out_dir)["config"]["trial"]
    except (KeyError, TypeError):  # no manifest, or one without a trial table
        return None
    if not isinstance(trial, Mapping):
        return None
    try:
        return Tolerances.from_trial(trial)
    except InvalidRecordError:
        return None


def _backup_name(path: Path) -> Path:
    """trials.jsonl.bak-<utc>, with a counter when that name is taken."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    cand = path.with_name(f"{path.name}.bak-{stamp}")
    k = 1
    while cand.exists():
        cand = path.with_name(f"{path.name}.bak-{stamp}-{k}")
        k += 1
    return cand


def read_manifest(out_dir: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The run's manifest (None when the folder has none or it cannot be read)."""
    try:
        m = json.loads((Path(out_dir) / MANIFEST_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return m if isinstance(m, dict) else None


def incomplete(df: pd.DataFrame, manifest: dict[str, Any] | None) -> dict[str, tuple[int, int]]:
    """Policies of the run with fewer trials recorded than its manifest planned: name -> (trials
    recorded, trials planned); empty for a complete run or one without a manifest."""
    config = (manifest or {}).get("config") or {}
    planned, policies = config.get("trials"), config.get("policies") or []
    if not isinstance(planned, int) or not len(df):
        return {}
    out = {}
    for p in policies:
        got = int(df.loc[df["policy"].astype(str) == p, "trial_id"].nunique())
        if got < planned:
            out[p] = (got, planned)
    return out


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


# --------------------------------------------------------------------------- the store


#: What two copies of one trial's record must agree on: the outcome. A re-run of a round cut short
#: repeats it; its figures may differ in the last digits (threads, batching) and its host times do.
OUTCOME_FIELDS = ("success", "failure")


class ConflictingRecordsError(GraspbenchError, ValueError):
    """Two records of one (trial, policy, attempt) that differ in what the trial decided: the
    folder was written to by something else than its run, and is refused."""


def _first_of_each_key(rows: Iterable[dict[str, Any]], where: str = "the records",
                       lines: Iterable[int] | None = None) -> list[dict[str, Any]]:
    """The rows in order, the first of each (trial_id, policy, attempt) key kept. A later copy
    must have the first's outcome (:data:`OUTCOME_FIELDS`, as a re-run of a round cut short has);
    one with another raises a ConflictingRecordsError naming both lines (``lines``: the rows' line
    numbers in ``where``) and the field."""
    first: dict[tuple, tuple[int, dict[str, Any]]] = {}
    kept: list[dict[str, Any]] = []
    numbers = iter(lines) if lines is not None else None
    for i, row in enumerate(rows, 1):
        line = next(numbers) if numbers is not None else i
        key = tuple(row[k] for k in KEY)
        if key not in first:
            first[key] = (line, row)
            kept.append(row)
            continue
        line0, row0 = first[key]
        for name in OUTCOME_FIELDS:
            a, b = row0.get(name), row.get(name)
            if str(a) != str(b):  # bool / numpy bool, a Failure member / its value
                raise ConflictingRecordsError(
                    f"{where}: lines {line0} and {line} are two different records of {key[1]} on {key[0]} "
                    f"(attempt {key[2]}): {name} is {a!r} in one, {b!r} in the other; a run writes one record a "
                    f"trial, so something else wrote to this folder: refusing it")
    return kept


class ResultStore:
    """Append-only store of trial records in ``out_dir`` (created if missing).

    Opening the store repairs a torn last line left by a crash. Each ``append`` is one locked
    ``write`` of one line followed by ``fsync``, so a killed run loses at most the trial that
    was being written, and several processes may append to the same store on POSIX.

    ``trial`` gives the tolerances a success must meet (a ``TrialParams``, its dict, or
    :class:`Tolerances`); without it they are read from the manifest's ``config["trial"]``
    when one exists, else the protocol's defaults apply.
    """

    def __init__(self, out_dir: str | os.PathLike[str], trial: Any = None) -> None:
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.path = self.out_dir / TRIALS_FILE
        self.manifest_path = self.out_dir / MANIFEST_FILE
        self.parquet_path = self.out_dir / PARQUET_FILE
        self._tolerances: Tolerances | None = (
            trial if isinstance(trial, Tolerances) or trial is None else Tolerances.from_trial(trial)
        )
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

    @property
    def tolerances(self) -> Tolerances:
        """The tolerances ``append`` holds a success to (see the class docstring)."""
        if self._tolerances is None:
            self._tolerances = _manifest_tolerances(self.out_dir) or Tolerances.from_trial(None)
        return self._tolerances

    def check(self, record: TrialRecord | dict) -> None:
        """Raise what :meth:`append` would for ``record`` (InvalidRecordError naming the field),
        writing nothing."""
        _normalise(record, self.tolerances)

    def append(self, record: TrialRecord | dict) -> None:
        """Validate one record and write it durably (returns once it is on disk).

        Raises InvalidRecordError (naming the field) for a malformed record or a success
        outside the tolerances; nothing is written then.
        """
        data = _encode(_normalise(record, self.tolerances))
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
            fsync_dir(self.out_dir)

    def _scan(self) -> tuple[list[tuple[int, dict[str, Any]]], list[RecordProblem]]:
        if not self.path.exists():
            return [], []
        return scan(self.path, _manifest_tolerances(self.out_dir) if self._tolerances is None else self._tolerances)

    def rows(self) -> list[dict[str, Any]]:
        """The valid records (:func:`~graspbench.record.check_row`) in file order, as row dicts;
        bad lines are left out silently here (:meth:`problems` lists them, :func:`load` warns)."""
        return [row for _, row in self._scan()[0]]

    def problems(self) -> list[RecordProblem]:
        """The complete lines that are left out: unparsable or failing :func:`check_row`."""
        return self._scan()[1]

    def repair(self) -> RepairReport:
        """Rewrite trials.jsonl with only its valid records, first copy of each key, in order (a
        ConflictingRecordsError, rewriting nothing, where two copies have different outcomes).

        Does nothing when the file is clean. Otherwise the old file is kept as
        ``trials.jsonl.bak-<utc>`` and the new one replaces it atomically (written whole to a
        temporary file, fsynced, renamed), under the store's lock; a warning names the lines
        dropped. The trials of the dropped lines are then no longer done (:meth:`done_keys`),
        so ``--resume`` runs them again.
        """
        if not self.path.exists():
            return RepairReport(self.path, 0)
        fd = os.open(self.path, os.O_RDWR)
        try:
            _lock(fd)
            _truncate_torn_tail(fd)
            good, problems = self._scan()
            kept = _first_of_each_key((row for _, row in good), str(self.path), (n for n, _ in good))
            duplicates = len(good) - len(kept)
            if not problems and not duplicates:
                return RepairReport(self.path, len(kept))
            backup = _backup_name(self.path)
            try:
                os.link(self.path, backup)  # the old file stays whole under its new name
            except OSError:
                atomic_write_bytes(backup, self.path.read_bytes())
            fsync_dir(self.out_dir)
            atomic_write_bytes(self.path, b"".join(_encode(r) for r in kept))
        finally:
            _unlock(fd)
            os.close(fd)
        report = RepairReport(self.path, len(kept), tuple(problems), duplicates, backup)
        warnings.warn(f"repaired {report}", stacklevel=2)
        return report

    def done_keys(self) -> set[tuple[str, str]]:
        """The (trial_id, policy) pairs whose trial is completely recorded, for ``--resume``.

        Only valid records count, so a trial whose line is corrupt is run again. A
        clutter-removal round writes one record per attempt, each carrying the round's
        ``round_attempts``; a round killed part-way (fewer distinct attempts on disk) is not
        done and is run again. Its re-run records are identical (trials are deterministic) and
        ``load`` keeps the first copy of each (trial_id, policy, attempt); copies with different
        outcomes are refused (:class:`ConflictingRecordsError`).
        """
        attempts: dict[tuple[str, str], set[int]] = {}
        expected: dict[tuple[str, str], int] = {}
        for r in self.rows():
            key = (r["trial_id"], r["policy"])
            attempts.setdefault(key, set()).add(r["attempt"])
            expected[key] = max(expected.get(key, 1), r["round_attempts"])
        return {k for k, seen in attempts.items() if len(seen) >= expected[k]}

    def __len__(self) -> int:
        """Complete records on disk, valid or not (a folder of bad lines is not empty)."""
        good, problems = self._scan()
        return len(good) + len(problems)

    def write_manifest(self, config: dict) -> dict[str, Any]:
        """Write manifest.json (config + provenance) atomically; returns what was written."""
        repo_dir = Path(__file__).resolve().parents[1]
        manifest = {
            "config": config,
            "versions": _package_versions(),
            "python": sys.version.split()[0],
            "python_full": sys.version,
            "platform": platform.platform(),
            "git": git_state(repo_dir),
            "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        }
        text = json.dumps(manifest, indent=2, sort_keys=False, default=str)
        atomic_write_bytes(self.manifest_path, (text + "\n").encode("utf-8"))
        return json.loads(text)

    def record_resume(self, info: dict) -> dict[str, Any]:
        """Append ``info`` (plus the code's git state and a UTC time) to the manifest's
        ``resumes`` list, keeping the original run's config and provenance."""
        manifest = self.read_manifest()
        entry = dict(info)
        entry["git"] = git_state(Path(__file__).resolve().parents[1])
        entry["utc"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
        manifest.setdefault("resumes", []).append(entry)
        text = json.dumps(manifest, indent=2, sort_keys=False, default=str)
        atomic_write_bytes(self.manifest_path, (text + "\n").encode("utf-8"))
        return manifest

    def record_extra(self, key: str, value: Any) -> dict[str, Any]:
        """Set ``manifest[key] = value`` (what a run learns only as it ends, e.g. the policy
        server's batch sizes), keeping everything else; atomic like the other writes."""
        manifest = self.read_manifest()
        manifest[key] = value
        text = json.dumps(manifest, indent=2, sort_keys=False, default=str)
        atomic_write_bytes(self.manifest_path, (text + "\n").encode("utf-8"))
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

    Each row is validated by :func:`check_row` (InvalidRecordError naming the row and field);
    missing optional fields take their TrialRecord default.
    """
    checked = []
    for i, r in enumerate(rows):
        try:
            checked.append(check_row(r, keep_extra=True))
        except InvalidRecordError as exc:
            raise InvalidRecordError(f"record {i}: {exc}", exc.field) from None
    return _frame(_first_of_each_key(checked))


def _frame(kept: list[dict[str, Any]]) -> pd.DataFrame:
    """Validated rows -> DataFrame: schema columns with their dtypes, then any extra fields."""
    extras = list(dict.fromkeys(k for r in kept for k in r if k not in FIELD_TYPES))
    data = {name: _column([r[name] for r in kept], FIELD_TYPES[name], name) for name in FIELDS}
    for name in extras:
        data[name] = pd.Series([r.get(name) for r in kept])
    return pd.DataFrame(data, columns=[*FIELDS, *extras])


def run_folders(path: str | os.PathLike[str], depth: int = 3) -> list[Path]:
    """The run folders at or below ``path``: ``[path]`` if it holds a ``trials.jsonl``, else every
    folder up to ``depth`` levels down that does (as ``graspbench reproduce`` writes one per
    condition), in path order, without looking inside a run folder."""
    root = Path(path)
    if (root / TRIALS_FILE).is_file():
        return [root]
    if depth <= 0 or not root.is_dir():
        return []
    found: list[Path] = []
    try:
        children = sorted(p for p in root.iterdir() if p.is_dir() and not p.is_symlink())
    except OSError:
        return []
    for child in children:
        found += run_folders(child, depth - 1)
    return found


def load(out_dir: str | os.PathLike[str], strict: bool = False) -> pd.DataFrame:
    """Load a results directory's trials.jsonl as a DataFrame of its valid records.

    Columns follow ``TrialRecord.columns()`` with their schema dtypes (bool ``success``,
    float64 times, int64 counts, str text; null floats read as NaN). The first record of each
    (trial_id, policy, attempt) key wins. A line that is unparsable or fails :func:`check_row`
    (types, failure reason, a success's hold figures, and the tolerances of the manifest's
    ``config["trial"]`` when there is one) is left out with a warning naming path, line and
    field; ``strict=True`` raises InvalidRecordError naming them instead.
    Raises NoResultsError when there are no valid records.
    """
    path = Path(out_dir)
    if path.is_dir():
        path = path / TRIALS_FILE
    if not path.exists():
        inside = run_folders(out_dir) if Path(out_dir).is_dir() else []
        hint = ""
        if inside:
            names = ", ".join(str(p.relative_to(out_dir)) for p in inside[:6]) + (", ..." if len(inside) > 6 else "")
            hint = (f"; it holds {len(inside)} run folder{'s' if len(inside) > 1 else ''} ({names}): name one, or "
                    f"give {Path(out_dir)} to graspbench report, which reports them all")
        raise NoResultsError(f"no results in {Path(out_dir)}: {TRIALS_FILE} does not exist{hint}")
    good, problems = scan(path, _manifest_tolerances(path.parent))
    if problems and strict:
        raise InvalidRecordError("; ".join(str(p) for p in problems[:MAX_NAMED_PROBLEMS])
                                 + (f"; and {len(problems) - MAX_NAMED_PROBLEMS} more"
                                    if len(problems) > MAX_NAMED_PROBLEMS else ""), problems[0].field)
    _warn_problems(problems)
    if not good:
        what = "no complete record" if not problems else f"no valid record ({len(problems)} bad line(s))"
        raise NoResultsError(f"no results in {Path(out_dir)}: {TRIALS_FILE} holds {what}")
    return _frame(_first_of_each_key((row for _, row in good), str(path), (n for n, _ in good)))
