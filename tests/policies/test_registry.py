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


def test_policy_options_parse_as_int_float_bool_or_string():
    from graspbench.policies.registry import PolicySpec, parse_policy

    assert parse_policy("oracle") == PolicySpec("oracle")
    spec = parse_policy("ggcnn:ckpt=w/a.pt,device=cuda:0,n=3,lr=1e-3,fast=True,tag=x=y")
    assert spec.name == "ggcnn"
    assert spec.kwargs == {"ckpt": "w/a.pt", "device": "cuda:0", "n": 3, "lr": 1e-3, "fast": True, "tag": "x=y"}
    assert isinstance(spec.kwargs["n"], int) and isinstance(spec.kwargs["fast"], bool)
    assert parse_policy("nets/mine.py:Mine:width=300") == PolicySpec("nets/mine.py:Mine", (("width", 300),))
    assert parse_policy("nets/mine.py:Mine") == PolicySpec("nets/mine.py:Mine")
    assert str(parse_policy("random:n_grasps=2,batch=64")) == "random:n_grasps=2,batch=64"
    assert policy_label("random:n_grasps=2") == "random[n_grasps=2]"


def test_bad_policy_options_are_one_clear_error():
    from graspbench.policies.registry import PolicyLoadError, parse_policy

    with pytest.raises(PolicyLoadError, match="given twice"):
        parse_policy("random:n_grasps=2,n_grasps=3")
    with pytest.raises(PolicyLoadError, match="not key=value"):
        parse_policy("random:n_grasps=2,oops")
    with pytest.raises(PolicyLoadError, match="no option 'n_grasp'.*n_grasps"):
        load_policy("random:n_grasp=2")
    assert load_policy("random:n_grasps=2").n_grasps == 2


def test_broken_policy_files_name_the_file(tmp_path):
    from graspbench.policies.registry import PolicyLoadError

    (tmp_path / "syntax.py").write_text("x = 1\ndef f(:\n")
    with pytest.raises(PolicyLoadError, match=r"syntax\.py: syntax error at line 2"):
        load_policy(f"{tmp_path / 'syntax.py'}:P")
    (tmp_path / "imports.py").write_text("import graspbench_no_such_module\n")
    with pytest.raises(PolicyLoadError, match=r"imports\.py: importing it raised ModuleNotFoundError"):
        load_policy(f"{tmp_path / 'imports.py'}:P")
    (tmp_path / "exits.py").write_text(
        "import sys\nfrom graspbench.policies.random_policy import RandomPolicy\n"
        "class P(RandomPolicy):\n    def __init__(self):\n        sys.exit(4)\n")
    with pytest.raises(PolicyLoadError, match=r"sys\.exit\(4\)"):
        load_policy(f"{tmp_path / 'exits.py'}:P")


def test_a_learned_policy_is_its_table_row():
    """The rows of learned_table drive the registry: each learned built-in's class takes its name,
    summary, inputs, networks and weights file from its row, without torch being loaded."""
    import subprocess
    import sys
    from pathlib import Path

    import shlex

    from graspbench.cli import build_parser
    from graspbench.policies.learned_table import DATASETS, LEARNED_POLICIES, class_name, weights_steps
    from graspbench.policies.registry import BUILTINS, LEARNED

    assert LEARNED == tuple(r.name for r in LEARNED_POLICIES)
    for row in LEARNED_POLICIES:
        assert BUILTINS[row.name] == f"graspbench.policies.learned:{class_name(row)}"
    repo = Path(__file__).resolve().parents[2]
    trained = repo / "graspbench" / "trained"
    for row in LEARNED_POLICIES:
        assert (trained / row.weights_file).is_file(), f"{row.name}: no shipped {row.weights_file}"
        own = " ".join(weights_steps([row.name]))
        assert f"--out graspbench/trained/{row.weights_file}" in own, f"{row.name}: its steps do not make {row.weights_file}"
    steps = weights_steps()
    assert steps[len(steps) - sum(len(r.steps) for r in LEARNED_POLICIES if r.needs_data) - len(DATASETS):][
        :len(DATASETS)] == list(DATASETS)  # the datasets before the first training
    parser = build_parser()
    for step in steps:  # every step is a graspbench command as the command line parses it
        args = parser.parse_args(shlex.split(step))
        assert args.command in ("train", "export-weights", "dataset", "import-weights"), step
    make = subprocess.run(["make", "-n", "-W", "pyproject.toml", "weights"], cwd=repo, capture_output=True,
                          text=True).stdout
    assert "graspbench weights" in make  # make weights runs these steps
    code = ("import sys; from graspbench.policies.registry import known_policies; known_policies(); "
            "assert 'torch' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_the_learned_classes_carry_their_rows():
    pytest.importorskip("torch")
    from graspbench.learning.nets import available_nets
    from graspbench.policies.learned_table import LEARNED_POLICIES
    from graspbench.policies.registry import policy_class

    for row in LEARNED_POLICIES:
        cls = policy_class(row.name)
        assert (cls.name, cls.summary, cls.inputs, cls.nets, cls.weights_file) == (
            row.name, row.summary, frozenset(row.inputs), row.nets, row.weights_file)
        assert set(row.nets) <= set(available_nets()), f"{row.name}: a network the nets registry lacks"


def test_graspbench_weights_prints_its_steps_and_refuses_bad_input_in_one_line(capsys):
    from graspbench.cli import main

    assert main(["weights", "--dry-run", "--policy", "ggcnn", "--epochs", "ggcnn=2"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("[1/10] graspbench dataset generate --suite ur5-wrist-single")
    assert any("train --net ggcnn " in ln and "--epochs 2 " in ln for ln in out)
    assert out[-1].endswith("--out graspbench/trained/ggcnn.pt --pick last --view topdown")
    assert main(["weights", "--dry-run", "--policy", "ggcnn-cornell", "--published", "/pw"]) == 0
    (line,) = capsys.readouterr().out.splitlines()  # an import needs no dataset
    assert "import-weights /pw/ggcnn_epoch_23_cornell_statedict.pt" in line and "--licence /pw/LICENSE-ggcnn.txt" in line
    for argv in (["--policy", "oracle"], ["--epochs", "ggcnn=0"], ["--epochs", "gcnn=2"], ["--epochs", "ggcnn"]):
        assert main(["weights", "--dry-run", *argv]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln]
    assert len(err) == 4 and all(ln.startswith("graspbench weights: ") for ln in err), err


def test_weights_steps_quote_a_published_folder_and_run_a_policy_once():
    import shlex

    from graspbench.policies.learned_table import weights_steps

    (step,) = weights_steps(["ggcnn-cornell", "ggcnn-cornell"], published="/my weights")
    argv = shlex.split(step)
    assert argv[1] == "/my weights/ggcnn_epoch_23_cornell_statedict.pt"
    assert argv[argv.index("--licence") + 1] == "/my weights/LICENSE-ggcnn.txt"


def test_weights_steps_label_only_the_datasets_the_chosen_rows_train_on():
    from graspbench.policies.learned_table import DATASETS, weights_steps

    views = [d for d in DATASETS if "--view topdown" in d]
    assert len(views) == 2
    ggcnn = weights_steps(["ggcnn"])  # trained on the wrist view's four sets
    assert [d for d in DATASETS if d in ggcnn] == [d for d in DATASETS if d not in views]
    grconvnet = weights_steps(["grconvnet"])  # its three stages add the two view sets
    assert [s for s in grconvnet if s.startswith("dataset")] == list(DATASETS)
    assert all("--data runs/data/kinect-topdown-s5000 --data runs/data/random-topdown-s6000" in s
               for s in grconvnet if s.startswith("train"))
    assert weights_steps(["ggcnn", "grconvnet"])[:len(DATASETS)] == list(DATASETS)
