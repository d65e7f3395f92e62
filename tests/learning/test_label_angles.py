"""How much a dataset's labels say about the angle: labels near each positive, by angle difference."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from graspbench.cli import main
from graspbench.errors import GraspbenchError
from graspbench.learning.dataset import DatasetMeta, DatasetWriter
from graspbench.learning.label_angles import angle_agreement

D = math.radians


@pytest.fixture(scope="module")
def labelled(tmp_path_factory):
    """Scene 0 (train): positives at (10, 10, 0 deg) and (12, 10, 25 deg), a negative at
    (10, 12, 80 deg), a positive far away; scene 1 (val): negatives only; scene 2 (val): one
    positive and a negative 4 px away, 45 deg off."""
    root = tmp_path_factory.mktemp("angles") / "d"
    rgb, depth, k = np.zeros((32, 32, 3), np.uint8), np.full((32, 32), 0.7, np.float32), np.full((3, 3), np.nan)
    scenes = [
        ("a", "train", [[10, 10, D(0), 20, 8, 1], [12, 10, D(25), 20, 8, 1], [10, 12, D(80), 20, 8, 0],
                        [28, 28, D(0), 20, 8, 1]]),
        ("b", "val", [[10, 10, D(0), 20, 8, 0], [11, 10, D(5), 20, 8, 0]]),
        ("b", "val", [[5, 5, D(-80), 20, 8, 1], [5, 9, D(-35), 20, 8, 0]]),
    ]
    meta = DatasetMeta(name="angles", split={"train": ["a"], "val": ["b"], "test": []})
    with DatasetWriter(root, meta, scenes_per_shard=2) as w:
        for seed, (obj, split, grasps) in enumerate(scenes):
            w.add_scene(rgb, depth, k, None, np.array(grasps), [obj], seed=seed, split=split)
    return root


def test_neighbours_of_each_positive_are_binned_by_angle_difference(labelled):
    res = angle_agreement(labelled, radius_px=8)
    assert res["scenes"] == 2  # the scene without a positive is not counted
    assert res["bin_edges_deg"] == pytest.approx(list(range(0, 91, 10)))
    # from (10, 10, 0): the 25 deg positive (bin 2) and the 80 deg negative (bin 8); from (12, 10, 25):
    # the 0 deg positive (bin 2) and the negative, 55 deg off (bin 5); scene 2: the negative 45 deg off (bin 4)
    assert res["positive"] == [0, 0, 2, 0, 0, 0, 0, 0, 0]
    assert res["negative"] == [0, 0, 0, 0, 1, 1, 0, 0, 1]
    assert res["pairs"] == 5
    assert res["positive_fraction"][2] == 1.0 and res["positive_fraction"][4] == 0.0
    assert res["positive_fraction"][0] is None
    assert angle_agreement(labelled, radius_px=3)["pairs"] == 4  # the scene-2 pair is 4 px apart
    train = angle_agreement(labelled, split="train", bins=3)
    assert train["scenes"] == 1 and train["positive"] == [2, 0, 0] and train["negative"] == [0, 1, 1]


def test_bad_arguments_are_one_clear_error(labelled, capsys):
    with pytest.raises(GraspbenchError, match="radius must be > 0"):
        angle_agreement(labelled, radius_px=0)
    with pytest.raises(GraspbenchError, match="bins must be >= 1"):
        angle_agreement(labelled, bins=0)
    assert main(["dataset", "angles", str(labelled), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["pairs"] == 5
    assert main(["dataset", "angles", str(labelled), "--bins", "3"]) == 0
    out = capsys.readouterr().out
    assert "0-30" in out and "1.000" in out and "2 scenes, 5 pairs" in out
