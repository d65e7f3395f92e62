"""Process trees on Linux: subreapers, death signals, and ending every descendant of a process.

A process's descendants are found by walking the parent links in ``/proc`` (``/proc/PID/stat``),
so a process that left its parent's session or process group (``setsid``, ``start_new_session``)
is still found. A *child subreaper* (``prctl(PR_SET_CHILD_SUBREAPER)``) adopts the orphans of its
descendants (a double fork leaves its grandchild to the nearest subreaper instead of init), so
they stay in its tree. Elsewhere than Linux every function here does nothing and says so.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import time
from collections.abc import Callable, Iterable

PR_SET_PDEATHSIG = 1
PR_SET_CHILD_SUBREAPER = 36
#: Rounds of kill-and-look-again before :func:`end_descendants` gives up on a tree that keeps forking.
KILL_ROUNDS = 8


def _prctl(option: int, arg: int) -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(ctypes.c_int(option), ctypes.c_ulong(arg), ctypes.c_ulong(0), ctypes.c_ulong(0),
                          ctypes.c_ulong(0)) == 0
    except (OSError, AttributeError):
        return False


def become_subreaper() -> bool:
    """Make this process adopt the orphans of its descendants; whether it could."""
    return _prctl(PR_SET_CHILD_SUBREAPER, 1)


def die_with_parent(sig: int = signal.SIGKILL) -> bool:
    """Have the kernel send ``sig`` to this process when its parent ends (exit at once if the
    parent ended while this was set: the signal would never come). Whether it could."""
    parent = os.getppid()
    ok = _prctl(PR_SET_PDEATHSIG, int(sig))
    if os.getppid() != parent:
        os._exit(1)
    return ok


def _stat(pid: int) -> tuple[str, int, int] | None:
    """(state, parent pid, start time in clock ticks) of process ``pid``, None once it is gone."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            text = f.read().decode("ascii", "replace")
    except OSError:
        return None
    fields = text.rpartition(")")[2].split()  # the command name may hold spaces and parentheses
    try:
        return fields[0], int(fields[1]), int(fields[19])
    except (IndexError, ValueError):
        return None


def processes() -> dict[int, tuple[str, int, int]]:
    """Every live process this one can see: pid -> (state, parent pid, start time)."""
    out = {}
    try:
        names = os.listdir("/proc")
    except OSError:
        return out
    for name in names:
        if name.isdigit():
            st = _stat(int(name))
            if st is not None:
                out[int(name)] = st
    return out


def descendants(root: int, table: dict[int, tuple[str, int, int]] | None = None,
                prune: Callable[[int], bool] = lambda pid: False) -> list[int]:
    """The descendants of ``root`` (not ``root`` itself), parents before children; a pid for
    which ``prune(pid)`` holds is left out with its whole subtree."""
    table = processes() if table is None else table
    children: dict[int, list[int]] = {}
    for pid, (_, ppid, _) in table.items():
        children.setdefault(ppid, []).append(pid)
    out, todo = [], list(children.get(root, ()))
    while todo:
        pid = todo.pop()
        if prune(pid):
            continue
        out.append(pid)
        todo.extend(children.get(pid, ()))
    return out


def inner_pid(pid: int) -> int | None:
    """The pid that process ``pid`` has in its own (innermost) PID namespace, None once it is gone."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("NSpid:"):
                    return int(line.split()[-1])
    except (OSError, ValueError):
        return None
    return pid


def kill(pids: Iterable[int]) -> None:
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


def end_descendants(root: int, spare: Callable[[int], bool] = lambda pid: False,
                    prune: Callable[[int], bool] = lambda pid: False) -> bool:
    """SIGKILL every live descendant of ``root`` except those ``spare`` names (their children are
    killed) and the subtrees ``prune`` names, looking again after each round so that what forked
    meanwhile goes too; reap the killed ones that are this process's own children. Returns whether
    none is left (False after :data:`KILL_ROUNDS` rounds of a tree that keeps forking)."""
    killed: set[int] = set()
    for _ in range(KILL_ROUNDS):
        table = processes()
        targets = [p for p in descendants(root, table, prune) if table[p][0] not in "ZX" and not spare(p)]
        if not targets:
            _reap(killed)
            return True
        kill(targets)
        killed.update(targets)
        time.sleep(0.001)
    _reap(killed)
    return False


def _reap(pids: Iterable[int], within_s: float = 1.0) -> None:
    """Collect the exit status of those of ``pids`` that are this process's children (killed),
    so they leave no zombie; others are their own parent's to reap."""
    deadline = time.monotonic() + within_s
    for pid in pids:
        while True:
            try:
                done, _ = os.waitpid(pid, os.WNOHANG)
            except ChildProcessError:  # not ours, or already reaped
                break
            if done or time.monotonic() > deadline:
                break
            time.sleep(0.001)


def reap_children() -> None:
    """Collect every child of this process that has ended (they would stay zombies otherwise)."""
    while True:
        try:
            pid, _ = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
