"""What every command module shares: the one-line argument parser, argument types, the usage error, and the lines that name a run's policies and failures."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from graspbench.errors import GraspbenchError


class UsageError(GraspbenchError):
    """A command line that names something the data does not hold."""


class Parser(argparse.ArgumentParser):
    """argparse, with a bad argument reported in one line (exit 2) instead of the usage block,
    and an unknown option named before anything else is checked (argparse would first complain
    of the required option it mistook it for)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} -h)\n")

    def parse_known_args(self, args=None, namespace=None):
        args = sys.argv[1:] if args is None else list(args)
        self._refuse_unknown_options(args)
        return super().parse_known_args(args, namespace)

    def _refuse_unknown_options(self, args: list[str]) -> None:
        """One line naming the first option in ``args`` that this parser does not know (with the
        nearest known one), for a parser without subcommands; one with subcommands checks only
        the options before its subcommand (the subcommand's parser checks the rest)."""
        import difflib

        known = [o for o in self._option_string_actions if o.startswith("--")]
        has_sub = any(isinstance(a, argparse._SubParsersAction) for a in self._actions)
        for arg in args:
            if arg == "--":
                return
            if not arg.startswith("-") or arg == "-" or is_number(arg):
                if has_sub:
                    return  # the subcommand: its own parser checks what follows
                continue
            name = arg.split("=", 1)[0]
            if name in self._option_string_actions or (name.startswith("--") and any(k.startswith(name) for k in known)):
                continue
            if not name.startswith("--") and name[:2] in self._option_string_actions:
                continue  # a short option with its value attached (-n3)
            near = difflib.get_close_matches(name, known, n=1)
            self.error(f"unknown option {name}" + (f" (did you mean {near[0]}?)" if near else ""))


def is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def int_at_least(lo: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lo}, got {text!r}") from None
        if value < lo:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lo}, got {text!r}")
        return value

    parse.__name__ = f"integer >= {lo}"
    return parse


def seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds > 0, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected seconds > 0, got {text!r}")
    return value


def frame_rate(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected frames per second > 0, got {text!r}") from None
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"expected frames per second > 0, got {text!r}")
    return value


def frame_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels (640x480), got {text!r}") from None
    if w < 16 or h < 16:
        raise argparse.ArgumentTypeError(f"expected a width and a height of at least 16 px, got {text!r}")
    return w, h


def print_failures(df, command: str, file=None, with_lines: bool = True) -> None:
    """Each policy's failures with their most frequent detail (``file``, default stdout; not with
    ``with_lines=False``), and a one-line warning on stderr for each policy that never produced a
    usable grasp."""
    from graspbench.analysis.report import broken_policy_warnings, failure_summary

    lines = failure_summary(df) if with_lines else []
    if lines:
        print("Failures by policy (most frequent detail):", file=file or sys.stdout)
        for line in lines:
            print(f"- {line}", file=file or sys.stdout)
    for w in broken_policy_warnings(df):
        print(f"graspbench {command}: warning: {w}", file=sys.stderr)


def record_name(text: str, present: list[str], where) -> str:
    """The record name of a policy given as the records spell it (``rgbd-fusion[refine=false]``)
    or as ``--policy`` does (``rgbd-fusion:refine=false``); a UsageError naming what ``where``
    holds if neither is there."""
    if text in present:
        return text
    from graspbench.policies.registry import policy_label

    try:
        label = policy_label(text)
    except GraspbenchError:
        label = text
    if label not in present:
        also = f" (recorded as {label!r})" if label != text else ""
        raise UsageError(f"no policy {text!r}{also} in {where}; it holds: {', '.join(present)}")
    return label


def writable(path: str, option: str) -> None:
    """A UsageError in one line unless a file can be written at ``path`` (its folder made)."""
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        existed = p.exists()
        with open(p, "ab"):
            pass
        if not existed:
            p.unlink()
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot write it ({exc.strerror or exc})") from None
