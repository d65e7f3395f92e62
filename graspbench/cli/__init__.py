"""The ``graspbench`` command line: objects, suites, policies, nets, scene, run, table, report, compare, render-trial,
render-grasps, render-maps, dataset, train, evaluate-offline, export-weights, import-weights, weights, curves,
reproduce, build-assets, object-sheet, ycb-assets, bench.

``graspbench run`` takes each policy as ``--policy NAME[:key=value,...]``: a built-in or plugin
name, or ``path/to/file.py:Class``, optionally followed by constructor options
(``--policy ggcnn:weights=weights/a.pt,device=cuda:0``, ``--policy nets/mine.py:Mine:width=300``).
Values read as int, float, bool (true/false) or string; a policy with options is recorded as
``ggcnn[weights=weights/a.pt,device=cuda:0]``, so two option sets of one policy are two policies;
``table --policy`` and ``compare`` take either spelling.
``--trial-timeout SECONDS`` bounds each trial's wall-clock time (default: the suite's
``trial_timeout_s``, else 300 s); a trial past it is recorded as ``timeout`` and the run goes on.
``--backend ray`` runs the trials in Ray actors (``graspbench[ray]``): on a Ray instance of its
own with ``--workers`` CPUs, or with ``--address HOST:PORT`` on a running Ray cluster.

Bad input is one line on stderr, ``graspbench COMMAND: message``, and exit status 2; Ctrl-C
(or SIGTERM) during a run exits 130 and says how to continue. Only graspbench's own errors are caught this
way: a bug shows its traceback.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import warnings

from graspbench.cli import learning, library, maintenance, pictures, runs
from graspbench.cli.common import Parser
from graspbench.errors import GraspbenchError

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The ``graspbench`` parser: each command module adds its own commands."""
    p = Parser(prog="graspbench", description="Physical grasp trials in MuJoCo.")
    sub = p.add_subparsers(dest="command", required=True)
    for module in (library, runs, pictures, learning, maintenance):
        module.add_parsers(sub)
    return p


def _one_line_warning(message, category, filename, lineno, line=None) -> str:
    """Warnings as the command line shows them: one line, no echo of the source line."""
    return f"graspbench: warning: {message}\n"


def main(argv: list[str] | None = None) -> int:
    warnings.formatwarning = _one_line_warning
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # -h, or a bad argument already reported in one line
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    except KeyboardInterrupt:  # Ctrl-C before the command started
        print("graspbench: interrupted", file=sys.stderr)
        return 130
    installed, previous = _stop_on_sigterm()
    try:
        rc = int(args.func(args) or 0)
        sys.stdout.flush()  # here, not at exit: a reader gone early is then caught below
        return rc
    except GraspbenchError as exc:  # bad input or an unusable run: one clear line, no traceback
        print(f"graspbench {args.command}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"graspbench {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader left (`graspbench table DIR | head`): stop quietly, as a shell tool does
        _drop_stdout()
        return 141  # 128 + SIGPIPE
    finally:
        if installed:  # put back what was there (None: a handler set outside Python; the default then)
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


def _drop_stdout() -> None:
    """Point stdout at /dev/null, so that Python's own flush at exit does not fail on the closed pipe."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no real file descriptor (a test's captured stdout)
        pass


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _stop_on_sigterm():
    """Make SIGTERM (``kill PID``, a batch system's stop) stop a command exactly as Ctrl-C does:
    what is whole is kept, the command says how to continue, exit 130. Returns (installed, the
    handler it replaced); nothing is installed off the main thread, where signals cannot be handled."""
    if threading.current_thread() is not threading.main_thread():
        return False, None
    return True, signal.signal(signal.SIGTERM, _interrupt)
