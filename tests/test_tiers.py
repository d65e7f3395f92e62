"""The test tiers of tests/conftest.py name tests that exist, and the fast tier leaves out what
it says it leaves out."""

import re
import subprocess
import sys
from pathlib import Path

from tests import conftest

TESTS = Path(__file__).resolve().parent


def test_every_test_the_tiers_name_exists():
    defined = {m for p in TESTS.rglob("test_*.py") for m in re.findall(r"^def (test_\w+)\(", p.read_text(), re.M)}
    modules = {p.stem for p in TESTS.rglob("test_*.py")}
    assert not set(conftest.MODULE_MARKS) - modules, "MODULE_MARKS names a test module that is gone"
    assert not (conftest.SLOW_TESTS | conftest.BROWSER_TESTS) - defined, "a tier names a test that is gone"


def test_the_fast_tier_leaves_out_slow_ray_browser_and_packaging_tests():
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "--co", "-p", "no:cacheprovider", "-m",
                          "not slow and not ray and not browser and not packaging", str(TESTS)],
                         capture_output=True, text=True, cwd=TESTS.parent, check=True).stdout
    ids = [ln for ln in out.splitlines() if "::" in ln]
    assert len(ids) > 300
    for gone in ("test_ray_backend.py", "test_wheel.py", "test_the_page_in_headless_chromium",
                 "test_same_run_twice_and_one_vs_two_workers_identical", "test_learned.py"):
        assert not any(gone in i for i in ids), gone
    assert any("test_metrics.py" in i for i in ids) and any("test_carafe.py" in i for i in ids)


def test_make_test_runs_both_tiers_in_two_processes_a_file_to_each():
    import shlex

    for target, extra in (("test", None), ("test-fast", "not slow and not ray and not browser and not packaging")):
        dry = subprocess.run(["make", "-n", "-W", "pyproject.toml", target], cwd=TESTS.parent, capture_output=True,
                             text=True, check=True).stdout
        line = next(ln for ln in dry.splitlines() if " -m pytest " in ln)
        words = shlex.split(line)
        assert words[words.index("-n") + 1] == "2" and words[words.index("--dist") + 1] == "loadfile", line
        after = words[words.index("pytest") + 1:]
        assert (after[after.index("-m") + 1] if "-m" in after else None) == extra, line
    import xdist  # noqa: F401  (the dev extra brings it)
