"""Which policy runs where: built-ins in the workers and the rest sandboxed by default, every
policy as the mode says otherwise, a plain process with a one-line warning where bubblewrap does
not work, and a refusal in one line where the sandbox was asked for."""

from __future__ import annotations

import warnings

import pytest

from graspbench.policies.registry import parse_policy
from graspbench.running.isolation import modes, sandbox

SPECS = [parse_policy(p) for p in ("random", "ggcnn:weights=a.pt", "top-surface", "nets/mine.py:Mine:width=3")]


def _hows(placement):
    return [placement[s].how for s in SPECS if s in placement]


def test_by_default_the_built_ins_run_in_the_workers_and_the_rest_in_the_sandbox(monkeypatch):
    monkeypatch.setattr(sandbox, "unusable", lambda: "")
    placement = modes.plan(None, SPECS, hide=["/runs/x"])
    assert _hows(placement) == ["none", "none", "sandbox", "sandbox"]
    assert placement[SPECS[2]].hide == ("/runs/x",) and not placement[SPECS[0]].isolated
    assert _hows(modes.plan("sandbox", SPECS)) == ["sandbox"] * 4
    assert _hows(modes.plan("process", SPECS)) == ["process"] * 4
    assert _hows(modes.plan("none", SPECS)) == ["none"] * 4
    with pytest.raises(modes.IsolationError, match="unknown isolation 'jail'; known: auto, sandbox, process, none"):
        modes.plan("jail", SPECS)


def test_without_bubblewrap_the_default_warns_in_one_line_and_the_sandbox_is_refused(monkeypatch):
    monkeypatch.setattr(sandbox, "unusable", lambda: "bubblewrap (bwrap) is not installed")
    with pytest.warns(modes.NoSandbox) as caught:
        placement = modes.plan("auto", SPECS)
    assert _hows(placement) == ["none", "none", "process", "process"]
    text = str(caught[0].message)
    assert "\n" not in text and text.startswith("bubblewrap (bwrap) is not installed: top-surface, nets/mine.py")
    assert "free to read and write files" in text and "network" in text
    with pytest.raises(modes.IsolationError, match="--isolation sandbox: bubblewrap .bwrap. is not installed; "
                                                   "--isolation process"):
        modes.plan("sandbox", SPECS)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # built-ins alone need no sandbox: no probe, no warning
        assert _hows(modes.plan("auto", SPECS[:2])) == ["none", "none"]


def test_the_run_command_takes_every_mode():
    from graspbench.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    action = next(a for a in sub.choices["run"]._actions if "--isolation" in a.option_strings)
    assert tuple(action.choices) == modes.MODES and action.default == "auto"


def test_the_sandbox_hides_the_run_folder_and_binds_back_what_the_host_imports(tmp_path):
    (tmp_path / "run").mkdir()
    argv = sandbox.command(["python", "-c", ""], hide=[str(tmp_path / "run")], show=[str(tmp_path), "/usr"])
    text = " ".join(argv)
    run = tmp_path / "run"
    assert f"--ro-bind {tmp_path} {tmp_path}" in text and f"--tmpfs {run} --remount-ro {run}" in text
    assert text.index("--tmpfs /tmp") < text.index(f"--ro-bind {tmp_path}") < text.index(f"--tmpfs {tmp_path}/run")
    assert "--ro-bind /usr" not in text  # outside /tmp everything is there, read-only
    for flag in ("--unshare-net", "--unshare-pid", "--new-session", "--die-with-parent", "--cap-drop ALL"):
        assert flag in text
    assert argv[-4:] == ["--", "python", "-c", ""]
