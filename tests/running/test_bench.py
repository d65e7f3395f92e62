"""The bench (``make bench``) runs every section; here on its smallest setting (``--smoke``)."""

from __future__ import annotations

import os
import re
import subprocess
import sys

from graspbench.running.bench import SECTIONS

HEADERS = {
    "scenes": "## Scene build + settle",
    "physics": "## Physics, arm still at home",
    "render": "## Rendering",
    "trials": "## Trials",
    "overhead": "## Harness overhead",
    "stepping": "## Stepping a trial's commands",
    "backends": "## Backends",
    "server": "## Policy server",
    "isolation": "## Policy isolation",
    "labels": "## Dataset labels",
    "meshes": "## Large mesh",
    "nets": "## Network inference (",
    "training": "## Network training (",
}


def test_every_bench_section_prints_its_table():
    assert set(HEADERS) == set(SECTIONS)
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    out = subprocess.run([sys.executable, "-m", "graspbench.cli", "bench", "--smoke"], capture_output=True, text=True,
                         env=env, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    text = out.stdout
    blocks = re.split(r"\n(?=## )", text)
    for section, header in HEADERS.items():
        block = next((b for b in blocks if b.startswith(header)), None)
        assert block is not None, f"section {section!r} printed no table:\n{text}"
        rows = [line for line in block.splitlines() if line.startswith("|") and not line.startswith("|---")]
        assert len(rows) >= 2, f"section {section!r} has a header but no rows:\n{block}"  # header + data
    render = next(b for b in blocks if b.startswith(HEADERS["render"]))
    assert "d435i wrist | 300x300" in render and "d435i wrist | 640x480" in render
    server = next(b for b in blocks if b.startswith(HEADERS["server"]))
    assert "| with / without |" in server and "| NO |" not in server  # same records with the server
    ratio = r"\d+\.\d\dx \((repeats )?\d+\.\d\d-\d+\.\d\dx\)"  # of the medians, with the repeats' range
    trials = next(b for b in blocks if b.startswith(HEADERS["trials"]))
    assert re.search(r"\| ur5-wrist-single \| 2 vs 1 \| \| " + ratio, trials), trials
    overhead = next(b for b in blocks if b.startswith(HEADERS["overhead"]))
    assert "| all |" in overhead and "| motion: mj_step |" in overhead
    assert "| no |" not in overhead  # the replayed controls end where the trial ended
    stepping = next(b for b in blocks if b.startswith(HEADERS["stepping"]))
    steps = [line for line in stepping.splitlines() if re.match(r"\| \d+ \|", line)]
    assert len(steps) == 2 and all(line.endswith("| yes |") for line in steps), stepping  # C ends as Python
    assert "two threads at once" in stepping
    learned = next(b for b in blocks if b.startswith("## Learned policies"))
    assert "| predict ms, bfloat16 |" in learned
    rows = {line.split("|")[1].strip(): line for line in learned.splitlines() if line.startswith("| ")}
    assert re.search(r"\| \d+\.\d \|$", rows["ggcnn"]) and rows["cascaded-angle"].endswith("| - |")
    mesh = next(b for b in blocks if b.startswith(HEADERS["meshes"]))
    assert "| first load" in mesh and "| from the cache" in mesh and "| narrowest grasp width" in mesh
    assert "| hull facets of a sphere, 20480 triangles, each its own facet |" in mesh  # icosphere(5)
