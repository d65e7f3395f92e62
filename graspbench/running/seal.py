"""The seal of a run folder: an HMAC-SHA256 chain over its records and a MAC over its manifest.

Each run folder gets its own random key (:data:`KEY_BYTES` bytes from :func:`secrets.token_bytes`)
when the folder is created, kept in ``KEY_FILE`` inside it (mode 0600, the key as hex text). The
seals, all HMAC-SHA256 under that key, hex-encoded:

- the chain's start: ``seal_0 = HMAC(key, "graspbench trials\\n")``;
- record ``i`` (the ``i``-th complete line of trials.jsonl): ``seal_i = HMAC(key,
  "graspbench record\\n" + bytes(seal_{i-1}) + canonical(record i))``, kept in the line itself as
  the extra field :data:`SEAL_FIELD`, which is left out of ``canonical`` and of the record read back;
- the manifest: ``HMAC(key, "graspbench manifest\\n" + canonical(manifest))`` (the manifest
  without its own :data:`SEAL_FIELD`), kept in manifest.json under :data:`SEAL_FIELD`.

``canonical``: JSON with sorted keys and no spaces, non-finite floats as ``null`` (the store's
convention), numpy scalars as Python ones. A record changed, inserted, removed from the middle or
moved breaks the chain at its line; a manifest changed breaks its MAC. The manifest has a MAC of
its own, not the chain's start, because the run rewrites it while its records are being
appended (the resumes, the trials re-run): resealing it then leaves the chain whole.

Who cannot forge a seal: whoever cannot read ``KEY_FILE`` (a policy process kept out of the run
folder). Who can: anyone who reads it (the run's owner, a policy running in the run's own process).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import math
import os
import secrets
from pathlib import Path
from typing import Any

import numpy as np

from graspbench._io import fsync_dir
from graspbench.errors import GraspbenchError

#: The key's file in a run folder; whoever can read it can forge the folder's seals.
KEY_FILE = "seal.key"
#: The field of a record line and of the manifest that holds its seal.
SEAL_FIELD = "seal"
KEY_BYTES = 32  # the key's length (bytes)
SEAL_HEX_CHARS = 2 * hashlib.sha256().digest_size  # a seal's length as hex text

_START = b"graspbench trials\n"
_RECORD = b"graspbench record\n"
_MANIFEST = b"graspbench manifest\n"


class SealError(GraspbenchError):
    """A run folder whose seal does not hold (a record or the manifest changed after the run
    wrote it, a sealed record without its key, ...): refused, in one line naming the file and
    the line."""


def key_path(out_dir: str | os.PathLike[str]) -> Path:
    """Where the run folder ``out_dir`` keeps its key."""
    return Path(out_dir) / KEY_FILE


def read_key(out_dir: str | os.PathLike[str]) -> bytes | None:
    """The folder's key (None when it has no key file); a SealError for a file that holds no key."""
    path = key_path(out_dir)
    try:
        text = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise SealError(f"{path}: cannot read the run's key ({exc.strerror or exc})") from None
    try:
        key = bytes.fromhex(text.decode("ascii").strip())
    except (UnicodeDecodeError, ValueError):
        key = b""
    if len(key) != KEY_BYTES:
        raise SealError(f"{path}: not a key (expected {2 * KEY_BYTES} hex digits); the folder's seals cannot be "
                        f"checked")
    return key


def create_key(out_dir: str | os.PathLike[str]) -> bytes:
    """A new random key in ``out_dir``'s key file (mode 0600), or the key already there.

    The file appears whole or not at all (written to a private temporary file, then hard-linked
    into place, which fails if another process got there first: its key is returned then; where
    the file system has no hard links, created in place, exclusively)."""
    out_dir = Path(out_dir)
    path = key_path(out_dir)
    key = secrets.token_bytes(KEY_BYTES)
    tmp = out_dir / f".{KEY_FILE}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    _write_new(tmp, key)
    try:
        os.link(tmp, path)
    except FileExistsError:
        return read_key(out_dir)  # type: ignore[return-value]  (it exists)
    except OSError:  # a file system without hard links: an exclusive create in place
        try:
            _write_new(path, key)
        except FileExistsError:
            return read_key(out_dir)  # type: ignore[return-value]
    finally:
        tmp.unlink()
    fsync_dir(out_dir)
    return key


def _write_new(path: Path, key: bytes) -> None:
    """Create ``path`` (mode 0600; FileExistsError if it exists) holding ``key`` in hex, synced."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        os.write(fd, (key.hex() + "\n").encode("ascii"))
        os.fsync(fd)
    finally:
        os.close(fd)


def _plain(obj: Any) -> Any:
    """``obj`` with numpy scalars as Python ones and non-finite floats as None, recursively."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def canonical(obj: Any) -> bytes:
    """The bytes a seal covers: JSON with sorted keys, no spaces, ASCII only, non-finite floats
    as null. The same for a value and for its JSON written and read back."""
    return json.dumps(_plain(obj), sort_keys=True, separators=(",", ":"), allow_nan=False).encode("ascii")


def _mac(key: bytes, message: bytes) -> str:
    return hmac.new(key, message, hashlib.sha256).hexdigest()


def chain_start(key: bytes) -> str:
    """``seal_0``: what the first record's seal chains from."""
    return _mac(key, _START)


def record_seal(key: bytes, previous: str, record: dict[str, Any]) -> str:
    """The seal of ``record`` (its fields without :data:`SEAL_FIELD`) following the seal ``previous``."""
    return _mac(key, _RECORD + bytes.fromhex(previous) + canonical(record))


def manifest_seal(key: bytes, manifest: dict[str, Any]) -> str:
    """The seal of ``manifest`` (its fields without :data:`SEAL_FIELD`)."""
    return _mac(key, _MANIFEST + canonical({k: v for k, v in manifest.items() if k != SEAL_FIELD}))


def is_seal(value: Any) -> bool:
    """Whether ``value`` has a seal's form (hex text of an HMAC-SHA256)."""
    if not isinstance(value, str) or len(value) != SEAL_HEX_CHARS:
        return False
    try:
        bytes.fromhex(value)
    except ValueError:
        return False
    return True


def matches(expected: str, value: Any) -> bool:
    """Whether ``value`` is the seal ``expected`` (compared in constant time)."""
    return is_seal(value) and hmac.compare_digest(expected, value)
