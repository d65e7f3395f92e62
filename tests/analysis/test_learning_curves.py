"""Learning curves: read from a checkpoint and from the weights file exported from it alike, drawn
one colour a curve, and a file without a record refused in one line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import graspbench

pytest.importorskip("torch")

from graspbench.analysis.learning_curves import CurveError, curve_rows, curves_markdown, plot_curves  # noqa: E402
from graspbench.cli import main  # noqa: E402
from graspbench.learning.dataset import DatasetMeta, DatasetWriter  # noqa: E402
from graspbench.learning.training import train  # noqa: E402
from graspbench.learning.weights import export_weights  # noqa: E402
from tests.learning.test_train import SIZE, SPLITS, _scene  # noqa: E402


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("curves")
    rng = np.random.default_rng(3)
    with DatasetWriter(root / "data", DatasetMeta(name="tiny", split=SPLITS), scenes_per_shard=4) as w:
        seed = 0
        for split, objs in SPLITS.items():
            for o in objs:
                for _ in range(2):
                    rgb, depth, grasps = _scene(rng)
                    w.add_scene(rgb, depth, np.full((3, 3), np.nan), None, grasps, [o], seed=seed, split=split)
                    seed += 1
    ckpt = root / "ggcnn.ckpt"
    summary = train("ggcnn", root / "data", ckpt, epochs=3, progress=False, input_size=SIZE)
    weights = root / "ggcnn.pt"
    export_weights(ckpt, weights, pick="best")
    return ckpt, weights, summary


def test_a_checkpoint_and_its_weights_file_give_the_same_curve(trained):
    ckpt, weights, summary = trained
    a, b = curve_rows(ckpt), curve_rows(weights, label="exported")
    assert a.net == b.net == "ggcnn" and b.label == "exported" and a.label == "ggcnn"
    assert [r["epoch"] for r in a.rows] == [1, 2, 3]
    for ra, rb, h in zip(a.rows, b.rows, summary["history"]):
        assert ra["loss"] == pytest.approx(h["loss"]) and rb["loss"] == pytest.approx(h["loss"], abs=1e-6)
        assert ra["val_accuracy"] == rb["val_accuracy"] == h["val"]["accuracy"]
        assert ra["angle_error_deg"] == rb["angle_error_deg"] == h["val"]["angle_error_deg"]
        assert 0 <= ra["angle_error_deg"] <= 90
    assert a.best_epoch == b.best_epoch and 1 <= a.best_epoch <= 3
    table = curves_markdown([a, b])
    assert table.count("\n") == 3 and "| exported | ggcnn | 3 |" in table


def _colour(img, hex_rgb: str):
    rgb = [int(hex_rgb[i:i + 2], 16) / 255 for i in (0, 2, 4)]
    return np.all(np.abs(img[..., :3] - rgb) < 0.06, axis=-1)


def test_the_picture_has_three_panels_of_lines(trained, tmp_path):
    import matplotlib.image as mpimg

    ckpt, weights, _ = trained
    img = mpimg.imread(plot_curves([curve_rows(ckpt)], tmp_path / "one.png", title="t"))
    assert img.shape[:2] == (540, 1800)
    for third in np.array_split(_colour(img, "1f77b4"), 3, axis=1):  # matplotlib's C0 in every panel
        assert third.sum() > 20
    # a second curve takes the next colour (C1) in every panel; drawn last, it lies on top
    img = mpimg.imread(plot_curves([curve_rows(ckpt), curve_rows(weights)], tmp_path / "two.png"))
    for third in np.array_split(_colour(img, "ff7f0e"), 3, axis=1):
        assert third.sum() > 20


def test_a_file_without_a_record_is_one_line(tmp_path, capsys):
    with pytest.raises(CurveError, match="no per-epoch record"):
        curve_rows(Path(graspbench.__file__).parent / "trained" / "published" / "ggcnn-cornell.pt")
    (tmp_path / "x.pt").write_text("not torch")
    assert main(["curves", str(tmp_path / "x.pt")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "x.pt" in err


def test_the_command_prints_the_table_and_draws(trained, tmp_path, capsys):
    ckpt, weights, _ = trained
    assert main(["curves", str(ckpt), str(weights), "--label", "run", "--plot", str(tmp_path / "c.png")]) == 0
    out = capsys.readouterr()
    assert "| run | ggcnn | 3 |" in out.out and "| ggcnn | ggcnn | 3 |" in out.out and "wrote" not in out.out
    assert (tmp_path / "c.png").stat().st_size > 0 and "c.png" in out.err
    assert main(["curves", str(ckpt), "--label", "a", "--label", "b"]) == 2
    assert "2 --label for 1 file" in capsys.readouterr().err
    (tmp_path / "file").write_text("")
    assert main(["curves", str(ckpt), "--plot", str(tmp_path / "file" / "c.png")]) == 2  # no traceback
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--plot" in err
