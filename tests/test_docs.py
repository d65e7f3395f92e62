"""The user docs are the code's: the README's policy list is the registry's, the policy API page
names every Observation field, and `make demo` writes nothing that git tracks."""

import dataclasses
import re
import shlex
import subprocess
from pathlib import Path

import pytest

from graspbench.observation import Observation
from graspbench.policies.registry import BUILTINS, policies_markdown

REPO = Path(__file__).resolve().parent.parent


def test_the_readme_s_policy_list_is_the_registry_s():
    text = (REPO / "README.md").read_text()
    m = re.search(r"<!-- policies:begin -->\n(.*?)<!-- policies:end -->", text, re.S)
    assert m, "README.md has no generated policy list between <!-- policies:begin/end -->"
    assert m.group(1) == policies_markdown(), "README's policy list is stale: paste `graspbench policies --markdown`"
    listed = re.findall(r"^\| `([^`]+)` \|", m.group(1), re.M)
    assert listed == list(BUILTINS) and len(listed) == 14


def test_the_policy_api_page_names_every_observation_field_and_the_rgb_rule():
    text = (REPO / "docs" / "policy-api.md").read_text()
    first_cells = re.findall(r"^\| ([^|]+) \|", text, re.M)
    rows = [name for cell in first_cells for name in re.findall(r"`([a-z_A-Z]+)", cell)]
    for f in dataclasses.fields(Observation):
        assert f.name in rows, f"docs/policy-api.md does not describe Observation.{f.name}"
    for needle in ("every pixel is zero", "| m |", "| px |"):
        assert needle in text


def test_make_demo_writes_only_untracked_paths(tmp_path):
    dry = subprocess.run(["make", "-n", "-W", "pyproject.toml", "demo"], cwd=REPO, capture_output=True, text=True)
    if dry.returncode != 0:
        pytest.skip(f"make -n failed: {dry.stderr.strip()[:200]}")
    written = []
    for line in dry.stdout.replace("\\\n", " ").splitlines():
        if "graspbench" not in line or line.startswith("bash scripts/setup.sh"):
            continue
        words = shlex.split(line.replace("|", " | "))
        for i, w in enumerate(words[:-1]):
            if w in ("--out", "--plot", "--calibration", "tee"):
                written.append(words[i + 1])
    assert len(written) >= 7, dry.stdout
    for path in written:
        assert path.startswith("runs/"), f"make demo writes {path}, outside runs/"
        tracked = subprocess.run(["git", "ls-files", path], cwd=REPO, capture_output=True, text=True).stdout
        assert not tracked.strip(), f"make demo writes the tracked path {path}"
    ignored = subprocess.run(["git", "check-ignore", "-q", "runs/demo"], cwd=REPO)
    assert ignored.returncode == 0, "runs/ must be ignored by git"
