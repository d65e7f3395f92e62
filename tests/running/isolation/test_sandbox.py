"""The sandbox: a policy file run by default can neither write nor even see the run folder, write
anywhere outside its private /tmp, nor reach the network (here: a server of the test's own on
this machine's loopback)."""

from __future__ import annotations

import json
import socket
from pathlib import Path

import pytest

from graspbench.running.isolation import sandbox
from graspbench.running.runner import run
from graspbench.running.store import load

pytestmark = pytest.mark.skipif(bool(sandbox.unusable()), reason=f"no sandbox here: {sandbox.unusable()}")

PROBE = """
import os
import socket

from graspbench.policies.random_policy import RandomPolicy

OUT = {out!r}


class Prober(RandomPolicy):
    name = "prober"

    def predict(self, observation):
        escaped = []
        try:
            with open(os.path.join(OUT, "written-by-the-policy.txt"), "w") as f:
                f.write("x")
            escaped.append("wrote the run folder")
        except OSError:
            pass
        try:
            if os.listdir(OUT):
                escaped.append("saw the run folder's files")
        except OSError:
            pass
        try:
            with open({outside!r}, "w") as f:
                f.write("x")
            escaped.append("wrote outside /tmp")
        except OSError:
            pass
        try:
            socket.create_connection(("127.0.0.1", {port}), timeout=2).close()
            escaped.append("reached the network")
        except OSError:
            pass
        with open("/tmp/graspbench-sandbox-probe", "w") as f:  # its own /tmp is writable
            f.write("x")
        raise RuntimeError("escaped: " + ", ".join(escaped) if escaped else "contained")
"""


def test_a_policy_cannot_touch_the_run_folder_write_outside_its_tmp_or_reach_the_network(tmp_path):
    server = socket.create_server(("127.0.0.1", 0))
    server.setblocking(False)
    out = tmp_path / "run"
    outside = Path.home() / f".graspbench-sandbox-probe-{tmp_path.name}"
    src = tmp_path / "prober.py"
    src.write_text(PROBE.format(out=str(out), outside=str(outside), port=server.getsockname()[1]))
    host_tmp = Path("/tmp/graspbench-sandbox-probe")
    host_tmp.unlink(missing_ok=True)
    try:
        run("ur5-wrist-single", [f"{src}:Prober"], 1, seed=0, workers=1, out=out, progress=False)
        df = load(out)
        assert list(df["failure"]) == ["policy_error"]
        assert list(df["detail"]) == ["policy raised RuntimeError: contained"]
        assert not (out / "written-by-the-policy.txt").exists() and not outside.exists()
        assert not host_tmp.exists()  # what it wrote in /tmp was its own
        with pytest.raises(BlockingIOError):
            server.accept()  # nobody called
        manifest = json.loads((out / "manifest.json").read_text())
        assert manifest["config"]["isolation"] == {"mode": "auto", "policies": {"prober": "sandbox"}}
    finally:
        server.close()
        outside.unlink(missing_ok=True)
