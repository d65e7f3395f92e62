"""graspbench.renamed: every old identifier is refused with its new one, every new one exists, and
docs/names.md lists each rename."""

from pathlib import Path

import pytest

from graspbench.analysis.reproduce import table_names
from graspbench.analysis.report import STYLES
from graspbench.cli import main
from graspbench.policies.registry import known_policies
from graspbench.renamed import RENAMED, RENAMED_NETS, current_net_name, renamed_hint
from graspbench.world.suite import available_suites

REPO = Path(__file__).resolve().parents[1]


def _known() -> set[str]:
    return set(available_suites()) | set(table_names()) | set(known_policies()) | set(STYLES)


@pytest.mark.parametrize("old,new", sorted(RENAMED.items()))
def test_the_new_name_exists_and_the_old_one_does_not(old, new):
    known = _known()
    assert new in known and old not in known


def test_every_renamed_network_is_a_network():
    pytest.importorskip("torch")
    from graspbench.learning.nets.registry import available_nets

    for old, new in RENAMED_NETS.items():
        assert new in available_nets() and old not in available_nets()
        assert current_net_name(old) == new
    assert current_net_name("ggcnn") == "ggcnn"


def test_the_hint_names_the_new_identifier_with_or_without_options():
    assert "renamed rgbd-fusion" in renamed_hint("fusion-004[refine=false]")
    assert "renamed rgbd-fusion" in renamed_hint("fusion-004:refine=false")
    assert renamed_hint("ur5-wrist-single") == ""


@pytest.mark.parametrize("argv,new", [
    (["scene", "--suite", "seed000-single"], "ur5-wrist-single"),
    (["reproduce", "seed001-table6", "--trials", "1"], "dcsfc2023-table6"),
    (["run", "--suite", "ur5-wrist-single", "--policy", "fusion-004", "--trials", "1"], "rgbd-fusion"),
])
def test_a_command_given_an_old_name_says_the_new_one_in_one_line(argv, new, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"was renamed {new}" in err[0], err


def test_names_md_lists_every_rename():
    text = (REPO / "docs" / "names.md").read_text()
    for old, new in RENAMED.items():
        assert f"`{old}`" in text and f"`{new}`" in text, old


def test_the_shipped_rgbd_fusion_weights_keep_their_bytes_and_load_under_the_new_name():
    torch = pytest.importorskip("torch")
    from graspbench.learning.training import _read_init
    from graspbench.learning.weights import TRAINED_DIR, load_weights

    path = TRAINED_DIR / "rgbd-fusion.pt"
    assert torch.load(path, weights_only=True)["net"] == "fusion-004"  # as it was written
    assert load_weights(path)["net"] == "rgbd-fusion"
    assert _read_init(path)[0]["net"] == "rgbd-fusion"  # train --init takes it too
