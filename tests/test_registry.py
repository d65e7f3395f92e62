"""Policy discovery: built-ins, the installed example plugin (entry point) and policy files."""

import textwrap

import pytest

from graspbench.policies.api import Policy
from graspbench.policies.registry import PolicyNotFound, known_policies, load_policy, policy_label


def test_builtins_load():
    for name in ("random", "centroid-pca", "antipodal-depth", "oracle"):
        p = load_policy(name)
        assert isinstance(p, Policy) and p.name == name


def test_example_plugin_is_found_through_its_entry_point():
    assert "top-surface" in known_policies()
    p = load_policy("top-surface")
    assert type(p).__module__ == "graspbench_example.policy"


def test_policy_file_loading(tmp_path):
    f = tmp_path / "mine.py"
    f.write_text(textwrap.dedent('''
        from graspbench.policies.api import ImageGrasp, Policy
        class Mine(Policy):
            name = "mine"
            def predict(self, observation):
                return [ImageGrasp(u=1, v=2, angle=0.0, width_px=10)]
    '''))
    p = load_policy(f"{f}:Mine")
    assert p.predict(None)[0].v == 2
    assert policy_label(f"{f}:Mine") == "mine"
    with pytest.raises(PolicyNotFound, match="no class"):
        load_policy(f"{f}:Other")


def test_unknown_policy_lists_known_ones():
    with pytest.raises(PolicyNotFound) as info:
        load_policy("gg-cnn-9000")
    msg = str(info.value)
    for name in ("random", "centroid-pca", "antipodal-depth", "oracle"):
        assert name in msg
