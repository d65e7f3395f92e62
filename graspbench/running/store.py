"""ResultStore: an append-only, crash-safe, resumable, sealed store of TrialRecords.

Layout of a results directory::

    trials.jsonl    the source of truth: one JSON object per line, one line per trial,
                    flushed and fsync'ed as each trial ends, each line sealed
    manifest.json   the run's config, package versions, python, platform, git commit, time; sealed
    seal.key        the run's own random key (mode 0600), made when the folder is first written
    trials.parquet  a convenience copy written by ``export_parquet`` after a run (not sealed)

A crash (SIGKILL, power loss) can at worst leave a torn last line. Loading ignores it, and the
next append first truncates it, so later records never land glued onto a fragment.
Non-finite floats (NaN, inf) are written as JSON ``null`` and read back as NaN, so the file
stays strict JSON.

Seal (:mod:`graspbench.running.seal`): every line carries the HMAC-SHA256 chain's seal of its
record (the field ``seal``, left out of the record read back) and the manifest a MAC of its own,
under the key in ``seal.key``; ``append`` continues the chain from the file's last line, so a
resumed run, and an append after a torn line was cut, keep it whole. Every read of a sealed folder
(:func:`load`, ``rows``, ``done_keys``, ``repair``, the manifest's readers) checks it and refuses
the folder with a :class:`~graspbench.running.seal.SealError` naming the file and the line: a
record changed, inserted, moved or without its seal, a manifest changed, a key file removed from
a folder whose records are sealed. A folder without a key file and without seals (one written
before graspbench sealed its records) is read as before, unchecked (:func:`sealed` tells which);
appending to it keeps it so.

Trust: a record is used only if it is well-formed (:func:`graspbench.record.check_row`): every
field of the type its ``TrialRecord`` annotation names, a failure a ``Failure`` value, a success
with its hold figures (``lift_m``, ``slip_m``, ``turn_deg``). ``append`` refuses anything else, a
success whose figures lie outside the trial's tolerances (:class:`Tolerances`), and a success the
trial cannot have produced (:class:`graspbench.trial.plausible.SuccessEvidence`: the protocol's lift
and hold durations, both pads pressing at the end of the hold). In a sealed folder a line that
fails any of these is an error naming the file and the line. In an unsealed one, loading leaves
out every line that fails the first two (unparsable JSON included) with a warning naming the path,
the line number and the field; ``ResultStore.repair`` (run by ``--resume``) rewrites the file with
only the valid records, keeping the old one as ``trials.jsonl.bak-<utc>``.

Duplicates: a (trial_id, policy, attempt) key seen twice keeps its first record when both copies
have the same outcome (a re-run of a clutter round cut short); copies with different outcomes
refuse the folder (:class:`ConflictingRecordsError`). In single mode ``attempt`` is always 0, so
this is the (trial_id, policy) key; clutter rounds hold several attempts under one trial_id and
keep all of them.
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
from graspbench.running import seal
from graspbench.running.seal import KEY_FILE, SEAL_FIELD, SealError  # noqa: F401  (re-exported with the store)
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


def _normalise(record: TrialRecord | dict, tolerances: Tolerances | None = None,
               evidence: Any = None) -> dict[str, Any]:
    """Validate a record for ``append`` and return it as a plain row dict in schema order:
    :func:`check_row` with ``tolerances``, then a success held to ``evidence`` (a
    :class:`~graspbench.trial.plausible.SuccessEvidence`, when given)."""
    if isinstance(record, TrialRecord):
        row = record.to_row()
    elif isinstance(record, dict):
        row = record
    else:
        raise TypeError(f"expected TrialRecord or dict, got {type(record).__name__}")
    if SEAL_FIELD in row:
        raise InvalidRecordError(f"a record to append carries a {SEAL_FIELD!r} field: the store seals it itself",
                                 SEAL_FIELD)
    row = check_row(row, tolerances)
    if evidence is not None:
        _check_evidence(row, evidence)
    return row


def _check_evidence(row: dict[str, Any], evidence: Any) -> None:
    """InvalidRecordError naming the first field by which the success ``row`` is not one the
    trial can have produced."""
    bad = evidence.violations(row)
    if bad:
        raise InvalidRecordError("a success the trial cannot have produced: " + "; ".join(w for _, w in bad),
                                 bad[0][0])


def _plain_row(row: dict[str, Any]) -> dict[str, Any]:
    """A row as it is written: non-finite floats as None, numpy scalars as Python ones."""
    return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in _finite_or_none(row).items()}


def _encode(row: dict[str, Any], mark: str | None = None) -> bytes:
    """One record as one newline-terminated UTF-8 JSON line, its seal ``mark`` last when given."""
    plain = _plain_row(row)
    if mark is not None:
        plain[SEAL_FIELD] = mark
    text = json.dumps(plain, default=_json_default, allow_nan=False)
    return (text + "\n").encode("utf-8")


def _encode_chain(rows: Iterable[dict[str, Any]], key: bytes | None) -> bytes:
    """Records as lines, sealed from the chain's start under ``key`` (unsealed when None)."""
    out = []
    prev = seal.chain_start(key) if key is not None else None
    for row in rows:
        if key is None:
            out.append(_encode(row))
            continue
        prev = seal.record_seal(key, prev, _plain_row(row))
        out.append(_encode(row, prev))
    return b"".join(out)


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


def _last_line(fd: int) -> bytes | None:
    """The last non-blank line of a file that ends in a newline (None for a file of none)."""
    size = os.fstat(fd).st_size
    end, tail = size, b""
    chunk = 65536
    while end > 0:
        start = max(0, end - chunk)
        tail = os.pread(fd, end - start, start) + tail
        end = start
        lines = [ln for ln in tail.split(b"\n")[1 if end else 0:] if ln.strip()]
        if lines:
            return lines[-1]
    return None


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def _has_records(path: Path) -> bool:
    """Whether ``path`` (a trials.jsonl) holds a complete non-blank line."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return False
    return any(line.strip() for line in data.split(b"\n")[:-1])


def sealed(out_dir: str | os.PathLike[str]) -> bool:
    """Whether the run folder ``out_dir`` (or the folder of the trials.jsonl it names) is sealed:
    it holds its key file. A folder written before graspbench sealed its records is not;
    :func:`load` reads it unchecked."""
    path = Path(out_dir)
    return seal.key_path(path.parent if path.is_file() else path).exists()


def _unsealed_mark(path: Path, lineno: int, key_file: Path) -> SealError:
    return SealError(f"{path} line {lineno}: the record is sealed, but the folder's key file {key_file} is missing: "
                     f"its seals cannot be checked")


def scan(path: str | os.PathLike[str], tolerances: Tolerances | None = None, evidence: Any = None
         ) -> tuple[list[tuple[int, dict[str, Any]]], list[RecordProblem]]:
    """Read a trials.jsonl: ([(line number, valid row), ...], [problem, ...]), silently.

    A torn last line (no newline after it) is not a problem: a crash leaves one and the next
    append cuts it. Blank lines are skipped.

    In a sealed folder (its key file beside ``path``) every complete line must be a JSON
    object whose seal continues the chain and whose record passes :func:`check_row` (with
    ``tolerances``) and, for a success, ``evidence`` (default: the folder's manifest's, see
    :func:`expected_success`): the first that does not raises a SealError (the seal) or an
    InvalidRecordError (the record) naming the file and the line; the problems are then empty.
    Elsewhere every line that does not parse as a JSON object or fails :func:`check_row` is a
    problem naming its path and line number, and a sealed line (its key file gone) a SealError.
    """
    path = Path(path)
    key = seal.read_key(path.parent)
    if key is not None:
        read_manifest(path.parent)  # its seal checked (a SealError if it does not hold)
        if evidence is None:
            evidence = expected_success(path.parent)
    data = path.read_bytes()
    lines = data.split(b"\n")
    good: list[tuple[int, dict[str, Any]]] = []
    problems: list[RecordProblem] = []
    prev = seal.chain_start(key) if key is not None else None
    # The piece after the last newline is b"" for a clean file, else a torn write: ignore it.
    for lineno, raw in enumerate(lines[:-1], start=1):
        if not raw.strip():
            continue
        try:
            obj = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            obj, why = None, f"unparsable line ({exc})"
        else:
            why = "" if isinstance(obj, dict) else f"not a JSON object ({type(obj).__name__})"
        if why:
            if key is not None:
                raise SealError(f"{path} line {lineno}: {why}; a sealed folder holds only whole, sealed records "
                                f"(the line was changed after the run wrote it)")
            problems.append(RecordProblem(path, lineno, why))
            continue
        mark = obj.pop(SEAL_FIELD, None)
        if key is None and mark is not None:
            raise _unsealed_mark(path, lineno, seal.key_path(path.parent))
        if key is not None:
            if mark is None:
                raise SealError(f"{path} line {lineno}: the record has no seal, but the folder is sealed "
                                f"({seal.key_path(path.parent)}): it was added after the run wrote its records")
            if not seal.matches(seal.record_seal(key, prev, obj), mark):
                raise SealError(f"{path} line {lineno}: the seal does not match (the record was changed, inserted "
                                f"or reordered after the run wrote it)")
            prev = mark
        try:
            row = check_row(obj, tolerances, keep_extra=True)
            if key is not None:
                _check_evidence(row, evidence)
            good.append((lineno, row))
        except InvalidRecordError as exc:
            if key is not None:
                raise InvalidRecordError(f"{path} line {lineno}: {exc}; refusing the sealed folder", exc.field) from None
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


def _manifest_config(out_dir: Path, name: str) -> Mapping | None:
    """The manifest's ``config[name]`` table of the run in ``out_dir`` (None without one)."""
    try:
        table = (read_manifest(out_dir) or {})["config"][name]
    except (KeyError, TypeError):  # no manifest, or one without that table
        return None
    return table if isinstance(table, Mapping) else None


def _manifest_tolerances(out_dir: Path) -> Tolerances | None:
    """The tolerances of the run in ``out_dir`` from its manifest's config["trial"], if any."""
    trial = _manifest_config(out_dir, "trial")
    if trial is None:
        return None
    try:
        return Tolerances.from_trial(trial)
    except InvalidRecordError:
        return None


def _timestep(scene: Any) -> float | None:
    """The physics step (s) of a SceneSpec or of a manifest's config["scene"] (None: the default)."""
    step = scene.get("timestep") if isinstance(scene, Mapping) else getattr(scene, "timestep", None)
    return float(step) if isinstance(step, (int, float)) and not isinstance(step, bool) and step > 0 else None


def expected_success(out_dir: str | os.PathLike[str], trial: Any = None, timestep_s: float | None = None):
    """What a success must carry in the run in ``out_dir``
    (:class:`~graspbench.trial.plausible.SuccessEvidence`): from ``trial`` and ``timestep_s``
    when given, else from the manifest's ``config["trial"]`` and ``config["scene"]``, else the
    protocol's defaults."""
    from graspbench.trial.plausible import SuccessEvidence

    out_dir = Path(out_dir)
    if trial is None:
        trial = _manifest_config(out_dir, "trial")
    if timestep_s is None:
        timestep_s = _timestep(_manifest_config(out_dir, "scene") or {})
    try:
        return SuccessEvidence.from_trial(trial, timestep_s)
    except (TypeError, ValueError):  # a manifest's trial table that is no TrialParams
        return SuccessEvidence.from_trial(None, timestep_s)


def _backup_name(path: Path) -> Path:
    """trials.jsonl.bak-<utc>, with a counter when that name is taken."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    cand = path.with_name(f"{path.name}.bak-{stamp}")
    k = 1
    while cand.exists():
        cand = path.with_name(f"{path.name}.bak-{stamp}-{k}")
        k += 1
    return cand


def _checked_manifest(path: Path, text: str) -> dict[str, Any]:
    """The manifest in ``text`` (read from ``path``), its seal checked and removed; raises
    ValueError for text that is no JSON, SealError for a seal that does not hold."""
    m = json.loads(text)
    key = seal.read_key(path.parent)
    mark = m.pop(SEAL_FIELD, None) if isinstance(m, dict) else None
    if key is None:
        if mark is not None:
            raise SealError(f"{path}: the manifest is sealed, but the folder's key file {seal.key_path(path.parent)} "
                            f"is missing: its seal cannot be checked")
        return m
    if not isinstance(m, dict):
        raise SealError(f"{path}: not a manifest object ({type(m).__name__}), but the folder is sealed")
    if mark is None:
        raise SealError(f"{path}: the manifest has no seal, but the folder is sealed ({seal.key_path(path.parent)}): "
                        f"it was rewritten after the run wrote it")
    if not seal.matches(seal.manifest_seal(key, m), mark):
        raise SealError(f"{path}: the seal does not match (the manifest was changed after the run wrote it)")
    return m


def read_manifest(out_dir: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The run's manifest (None when the folder has none or, unsealed, it cannot be read); in a
    sealed folder its seal is checked (a SealError, one line, when it does not hold or the
    manifest is unreadable)."""
    path = Path(out_dir) / MANIFEST_FILE
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as exc:
        if seal.key_path(out_dir).exists():
            raise SealError(f"{path}: cannot read the sealed manifest ({exc})") from None
        return None
    try:
        m = _checked_manifest(path, text)
    except ValueError as exc:  # not JSON
        if seal.key_path(out_dir).exists():
            raise SealError(f"{path}: unparsable ({exc}); the folder is sealed, so the manifest was changed after "
                            f"the run wrote it") from None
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


def _first_of_each_key(rows: Iterable[dict[str, Any]], where: str | None = None,
                       lines: Iterable[int] | None = None) -> list[dict[str, Any]]:
    """The rows in order, the first of each (trial_id, policy, attempt) key kept. A later copy
    must have the first's outcome (:data:`OUTCOME_FIELDS`, as a re-run of a round cut short has);
    one with another raises a ConflictingRecordsError naming the file ``where`` and both lines
    (``lines``: the rows' line numbers in it; without ``where``, the rows' places) and the field."""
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
                at = f"{where} lines {line0} and {line}" if where else f"records {line0} and {line}"
                raise ConflictingRecordsError(
                    f"{at}: two different records of {key[1]} on {key[0]} (attempt {key[2]}): {name} is {a!r} in "
                    f"one, {b!r} in the other; a run writes one record a trial, so something else wrote to this "
                    f"folder: refusing it")
    return kept


class ResultStore:
    """Append-only, sealed store of trial records in ``out_dir`` (created if missing).

    Opening the store repairs a torn last line left by a crash. Each ``append`` is one locked
    ``write`` of one line followed by ``fsync``, so a killed run loses at most the trial that
    was being written, and several processes may append to the same store on POSIX.

    Seal: the first write to a folder that holds no record (the manifest, or the first record)
    makes the folder's key (``seal.key``, see the module docstring); from then on every line and
    the manifest are sealed under it. A folder that already holds unsealed records (written
    before graspbench sealed them) stays unsealed.

    ``trial`` gives the tolerances a success must meet (a ``TrialParams``, its dict, or
    :class:`Tolerances`) and, with ``timestep_s`` (the scene's physics step, s), the lift and hold
    it must carry; without them they are read from the manifest's ``config["trial"]`` and
    ``config["scene"]`` when one exists, else the protocol's defaults apply.
    """

    def __init__(self, out_dir: str | os.PathLike[str], trial: Any = None, timestep_s: float | None = None) -> None:
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.path = self.out_dir / TRIALS_FILE
        self.manifest_path = self.out_dir / MANIFEST_FILE
        self.parquet_path = self.out_dir / PARQUET_FILE
        self.key_path = seal.key_path(self.out_dir)
        self._trial = None if isinstance(trial, Tolerances) else trial
        self._timestep_s = timestep_s
        self._tolerances: Tolerances | None = (
            trial if isinstance(trial, Tolerances) or trial is None else Tolerances.from_trial(trial)
        )
        self._evidence = None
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

    @property
    def evidence(self):
        """What ``append`` requires of a success beyond its tolerances: the lift and hold the trial
        runs, both pads pressing (:class:`~graspbench.trial.plausible.SuccessEvidence`)."""
        if self._evidence is None:
            self._evidence = expected_success(self.out_dir, self._trial, self._timestep_s)
        return self._evidence

    @property
    def sealed(self) -> bool:
        """Whether the folder is sealed (it holds its key file)."""
        return self.key_path.exists()

    def _writing_key(self, no_records: bool) -> bytes | None:
        """The key to seal a write with: the folder's, or a new one when the folder holds no record
        yet (``no_records``); None for a folder of unsealed records (it stays so)."""
        key = seal.read_key(self.out_dir)
        if key is None and no_records:
            key = seal.create_key(self.out_dir)
        return key

    def check(self, record: TrialRecord | dict) -> None:
        """Raise what :meth:`append` would for ``record`` (InvalidRecordError naming the field),
        writing nothing."""
        _normalise(record, self.tolerances, self.evidence)

    def append(self, record: TrialRecord | dict) -> None:
        """Validate one record, seal it and write it durably (returns once it is on disk).

        Raises InvalidRecordError (naming the field) for a malformed record, a success outside
        the tolerances or one the trial cannot have produced; nothing is written then. The seal
        continues the chain from the file's last line (a SealError if that line has none in a
        sealed folder).
        """
        row = _normalise(record, self.tolerances, self.evidence)
        created = not self.path.exists()
        fd = os.open(self.path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            _lock(fd)
            _truncate_torn_tail(fd)  # a writer that died since we opened
            last = _last_line(fd)
            key = self._writing_key(no_records=last is None and not self.manifest_path.exists())
            mark = None if key is None else seal.record_seal(key, self._previous(key, last), _plain_row(row))
            _write_all(fd, _encode(row, mark))
            os.fsync(fd)
        finally:
            _unlock(fd)
            os.close(fd)
        if created:
            fsync_dir(self.out_dir)

    def _previous(self, key: bytes, last: bytes | None) -> str:
        """The seal a new record chains from: the last line's, or the chain's start for an empty file."""
        if last is None:
            return seal.chain_start(key)
        try:
            mark = json.loads(last).get(SEAL_FIELD)
        except (ValueError, AttributeError):
            mark = None
        if not seal.is_seal(mark):
            raise SealError(f"{self.path}: its last line has no seal, but the folder is sealed ({self.key_path}): "
                            f"the chain cannot be continued")
        return mark

    def _scan(self) -> tuple[list[tuple[int, dict[str, Any]]], list[RecordProblem]]:
        if not self.path.exists():
            return [], []
        tolerances = _manifest_tolerances(self.out_dir) if self._tolerances is None else self._tolerances
        return scan(self.path, tolerances, self.evidence if self.sealed else None)

    def rows(self) -> list[dict[str, Any]]:
        """The valid records (:func:`~graspbench.record.check_row`) in file order, as row dicts; in
        a sealed folder the seal checked (a SealError naming the line where it fails), elsewhere
        bad lines left out silently (:meth:`problems` lists them, :func:`load` warns)."""
        return [row for _, row in self._scan()[0]]

    def problems(self) -> list[RecordProblem]:
        """The complete lines that are left out: unparsable or failing :func:`check_row` (none in
        a sealed folder, which refuses them instead)."""
        return self._scan()[1]

    def repair(self) -> RepairReport:
        """Rewrite trials.jsonl with only its valid records, first copy of each key, in order (a
        ConflictingRecordsError, rewriting nothing, where two copies have different outcomes).

        Does nothing when the file is clean. Otherwise the old file is kept as
        ``trials.jsonl.bak-<utc>`` and the new one replaces it atomically (written whole to a
        temporary file, fsynced, renamed), under the store's lock, its records sealed afresh in a
        sealed folder; a warning names the lines dropped. The trials of the dropped lines are
        then no longer done (:meth:`done_keys`), so ``--resume`` runs them again. A sealed folder
        whose seal does not hold is refused (SealError), never repaired: only duplicates are
        dropped from it.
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
            atomic_write_bytes(self.path, _encode_chain(kept, seal.read_key(self.out_dir)))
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
        """Complete non-blank lines on disk, valid or not, unchecked (a folder of bad lines is not
        empty)."""
        try:
            data = self.path.read_bytes()
        except FileNotFoundError:
            return 0
        return sum(1 for line in data.split(b"\n")[:-1] if line.strip())

    def _write_manifest_obj(self, manifest: dict[str, Any]) -> dict[str, Any]:
        """Write ``manifest`` atomically, sealed in a sealed folder (or one that holds no record
        yet, which this makes sealed); returns it as written, without its seal."""
        plain = json.loads(json.dumps(manifest, default=str))  # what the file will say
        plain.pop(SEAL_FIELD, None)
        key = self._writing_key(no_records=not _has_records(self.path))
        out = dict(plain)
        if key is not None:
            out[SEAL_FIELD] = seal.manifest_seal(key, plain)
        text = json.dumps(out, indent=2, sort_keys=False)
        atomic_write_bytes(self.manifest_path, (text + "\n").encode("utf-8"))
        return plain

    def write_manifest(self, config: dict) -> dict[str, Any]:
        """Write manifest.json (config + provenance) atomically, sealed; returns what was written
        (without the seal)."""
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
        return self._write_manifest_obj(manifest)

    def record_resume(self, info: dict) -> dict[str, Any]:
        """Append ``info`` (plus the code's git state and a UTC time) to the manifest's
        ``resumes`` list, keeping the original run's config and provenance (the manifest's seal
        checked first, then renewed)."""
        manifest = self.read_manifest()
        entry = dict(info)
        entry["git"] = git_state(Path(__file__).resolve().parents[1])
        entry["utc"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
        manifest.setdefault("resumes", []).append(entry)
        return self._write_manifest_obj(manifest)

    def record_extra(self, key: str, value: Any) -> dict[str, Any]:
        """Set ``manifest[key] = value`` (what a run learns only as it ends, e.g. the policy
        server's batch sizes), keeping everything else; atomic like the other writes, the seal
        checked first, then renewed."""
        manifest = self.read_manifest()
        manifest[key] = value
        return self._write_manifest_obj(manifest)

    def read_manifest(self) -> dict[str, Any]:
        """Read manifest.json, its seal checked and left out (FileNotFoundError if the run never
        wrote one, ValueError if it is no JSON, SealError if its seal does not hold)."""
        return _checked_manifest(self.manifest_path, self.manifest_path.read_text(encoding="utf-8"))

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
    (trial_id, policy, attempt) key is kept; a later copy with another outcome refuses the
    folder (:class:`ConflictingRecordsError` naming the file and both lines).

    A sealed folder (:func:`sealed`) is checked whole: the manifest's seal, every line's seal
    in the chain, every record (:func:`check_row`, the tolerances of the manifest's
    ``config["trial"]``, and for a success the lift and hold the trial runs and both pads
    pressing): the first that fails raises a SealError or an InvalidRecordError naming the file
    and the line. In a folder without seals, a line that is unparsable or fails
    :func:`check_row` (types, failure reason, a success's hold figures and tolerances) is left
    out with a warning naming path, line and field; ``strict=True`` raises InvalidRecordError
    naming them instead. Raises NoResultsError when there are no valid records.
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
    good, problems = scan(path, _manifest_tolerances(path.parent))  # the manifest's seal checked first
    if problems and strict:
        raise InvalidRecordError("; ".join(str(p) for p in problems[:MAX_NAMED_PROBLEMS])
                                 + (f"; and {len(problems) - MAX_NAMED_PROBLEMS} more"
                                    if len(problems) > MAX_NAMED_PROBLEMS else ""), problems[0].field)
    _warn_problems(problems)
    if not good:
        what = "no complete record" if not problems else f"no valid record ({len(problems)} bad line(s))"
        raise NoResultsError(f"no results in {Path(out_dir)}: {TRIALS_FILE} holds {what}")
    return _frame(_first_of_each_key((row for _, row in good), str(path), (n for n, _ in good)))
