"""The user docs are the code's: the generated policy list (docs/policies.md) is the registry's,
the policy API page names every Observation field, the README is an entry point of at most 300
lines, every relative link of the README and docs/ resolves, and `make demo` writes nothing that
git tracks."""

import dataclasses
import re
import shlex
import subprocess
from pathlib import Path
from urllib.parse import unquote

import pytest

from graspbench.observation import Observation
from graspbench.policies.learned_table import LEARNED_POLICIES
from graspbench.policies.registry import BASELINES, BUILTINS, policies_markdown

REPO = Path(__file__).resolve().parent.parent
README = REPO / "README.md"
POLICIES_PAGE = REPO / "docs" / "policies.md"
DOC_PAGES = [README, *sorted((REPO / "docs").glob("*.md"))]
README_MAX_LINES = 300


def test_the_policy_list_is_the_registry_s():
    text = POLICIES_PAGE.read_text()
    m = re.search(r"<!-- policies:begin -->\n(.*?)<!-- policies:end -->", text, re.S)
    assert m, "docs/policies.md has no generated policy list between <!-- policies:begin/end -->"
    assert m.group(1) == policies_markdown(), \
        "docs/policies.md's policy list is stale: paste `graspbench policies --markdown`"
    listed = re.findall(r"^\| `([^`]+)` \|", m.group(1), re.M)
    assert listed == list(BUILTINS) and len(listed) == len(BASELINES) + len(LEARNED_POLICIES)
    assert "(docs/policies.md)" in README.read_text(), "the README does not link the policy list"


def test_the_readme_is_an_entry_point():
    lines = README.read_text().splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines; at most {README_MAX_LINES}"
    assert "(docs/index.md)" in README.read_text(), "the README does not link the docs' map"


_FENCE = re.compile(r"^```.*?^```", re.S | re.M)
_CODE = re.compile(r"`[^`\n]*`")
_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
_HEADING = re.compile(r"^#{1,6}\s+(.*?)\s*#*\s*$", re.M)


def _links(text: str) -> list[str]:
    """The targets of the Markdown links and images of ``text``, outside code."""
    return _LINK.findall(_CODE.sub("", _FENCE.sub("", text)))


def _anchors(page: Path) -> set[str]:
    """The heading anchors of a Markdown page, as GitHub makes them."""
    out = set()
    for title in _HEADING.findall(_FENCE.sub("", page.read_text())):
        slug = re.sub(r"[^\w\- ]", "", title.replace("`", "").strip().lower()).replace(" ", "-")
        out.add(slug)
    return out


def test_the_link_reader():
    text = "see [a](docs/a.md#x), ![pic](results/p.png) and `[no](code.md)`\n```\n[no](fenced.md)\n```\n"
    assert _links(text) == ["docs/a.md#x", "results/p.png"]


@pytest.mark.parametrize("page", DOC_PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_every_relative_link_resolves(page):
    bad = []
    for target in _links(page.read_text()):
        if re.match(r"[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        dest = (page.parent / unquote(path)).resolve() if path else page
        if not dest.exists():
            bad.append(f"{target} (no such file)")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            bad.append(f"{target} (no heading #{anchor} in {dest.relative_to(REPO)})")
    assert not bad, f"{page.relative_to(REPO)}: broken links: {'; '.join(bad)}"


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


def test_the_demo_table_in_the_docs_is_the_committed_one():
    committed = (REPO / "results" / "ur5-wrist-single.md").read_text().split("\n\n")[0].strip()
    assert committed.startswith("| Algorithm |")
    assert committed in (REPO / "docs" / "results.md").read_text(), \
        "docs/results.md's demo table differs from results/ur5-wrist-single.md (make example-results remade it)"
