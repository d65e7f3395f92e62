"""The sandbox: a command run under bubblewrap (``bwrap``), in Linux namespaces of its own.

What the sandboxed process gets (:func:`command`):
  - the whole filesystem read-only (``--ro-bind / /``): the Python, graspbench and the policy's
    own files are there to import, nothing can be written;
  - a private, empty, writable ``/tmp`` (``--tmpfs /tmp``), the paths under ``/tmp`` it needs to
    run (the interpreter's import path, the policy file's folder, the working folder) bound back
    read-only, and each folder of ``hide`` (the run folder) covered by an empty read-only tmpfs,
    so none of its files (records, manifest, keys) can be read, and nothing written there;
  - a minimal ``/dev`` (the GPU device nodes bound in, where there are any) and a ``/proc`` of
    its own PID namespace (``--unshare-pid``): it sees and can signal only its own processes,
    every one of which the kernel ends when the namespace's first process ends;
  - no network (``--unshare-net``: a loopback of its own, nothing reachable), no System V IPC
    shared with the host (``--unshare-ipc``), a session of its own (``--new-session``: no
    terminal to inject input into), no capabilities (``--cap-drop ALL``), and death with the
    process that started it (``--die-with-parent``).

What it does not stop: reading any file the user can read outside ``/tmp`` and the hidden
folders, using the CPU, memory and GPU without limit, or a kernel exploit. :func:`unusable`
probes once per process whether bubblewrap works here (installed, and namespaces allowed).
"""

from __future__ import annotations

import glob
import os
import shutil
import subprocess
import sys
from collections.abc import Sequence

#: What every sandboxed command runs with (besides the filesystem's mounts).
FLAGS = ("--unshare-net", "--unshare-pid", "--unshare-ipc", "--new-session", "--die-with-parent",
         "--cap-drop", "ALL")
#: Seconds the probe may take.
PROBE_TIMEOUT_S = 20.0

_probed: list[str] = []  # the probe's answer once made: "" (works) or why not


def bwrap() -> str | None:
    """The bubblewrap executable, None where it is not installed."""
    return shutil.which("bwrap")


def _under(path: str, folder: str) -> bool:
    return path == folder or path.startswith(folder.rstrip("/") + "/")


def command(argv: Sequence[str], *, hide: Sequence[str] = (), show: Sequence[str] = ()) -> list[str]:
    """``argv`` under bubblewrap (the module docstring says what it gets). ``show``: paths under
    /tmp to bind back read-only (the others under /tmp are not there); ``hide``: folders to
    cover with an empty read-only tmpfs (one that does not exist here is left out)."""
    exe = bwrap() or "bwrap"
    args = [exe, "--ro-bind", "/", "/", "--dev", "/dev"]
    for dev in sorted(glob.glob("/dev/nvidia*")) + [d for d in ("/dev/dri",) if os.path.exists(d)]:
        args += ["--dev-bind", dev, dev]
    args += ["--proc", "/proc", "--tmpfs", "/tmp"]
    shown = sorted({f(p) for p in show if p for f in (os.path.abspath, os.path.realpath)})
    for path in shown:
        if _under(path, "/tmp") and path != "/tmp" and os.path.exists(path):
            args += ["--ro-bind", path, path]
    for folder in sorted({f(h) for h in hide if h for f in (os.path.abspath, os.path.realpath)}):
        if os.path.isdir(folder):
            args += ["--tmpfs", folder, "--remount-ro", folder]
    return [*args, *FLAGS, "--", *argv]


def interpreter_paths() -> list[str]:
    """Where this Python lives (its prefixes and its executable's folder), for :func:`command`'s
    ``show``: a virtual environment under /tmp stays there for the sandboxed interpreter."""
    return [sys.prefix, sys.base_prefix, os.path.dirname(os.path.abspath(sys.executable)),
            os.path.dirname(os.path.realpath(sys.executable))]


def unusable() -> str:
    """Why bubblewrap cannot sandbox a process here, in one line; "" when it can (probed once)."""
    if not _probed:
        _probed.append(_probe())
    return _probed[0]


def _probe() -> str:
    if not sys.platform.startswith("linux"):
        return "bubblewrap runs on Linux only"
    if bwrap() is None:
        return "bubblewrap (bwrap) is not installed"
    try:
        done = subprocess.run(command([sys.executable, "-S", "-c", ""], show=interpreter_paths()),
                              capture_output=True, text=True, timeout=PROBE_TIMEOUT_S, stdin=subprocess.DEVNULL)
    except (OSError, subprocess.SubprocessError) as exc:
        return f"bubblewrap does not start ({type(exc).__name__}: {exc})"
    if done.returncode != 0:
        lines = [ln.strip() for ln in done.stderr.splitlines() if ln.strip()]
        return f"bubblewrap does not work here ({lines[-1] if lines else f'exit code {done.returncode}'})"
    return ""
