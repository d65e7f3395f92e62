"""Judging a settled scene: which ones a suite keeps by how graspable its objects lie."""

import dataclasses

import numpy as np
import pytest

from graspbench.params import ENCLOSE_CLEARANCE_M
from graspbench.world.settle import check_graspable, placed_grasp_width
from graspbench.world.spec import SceneSpec
from graspbench.world.suite import SuiteError, load_suite, parse_suite
from graspbench.world.scene import build_world
from tests.helpers import box_object, single_box_world

LIMIT_M = SceneSpec().gripper.stroke_m - ENCLOSE_CLEARANCE_M  # 73 mm


@pytest.mark.parametrize("size, wide", [((0.04, 0.10, 0.05), False), ((0.10, 0.10, 0.04), True),
                                        ((0.07, 0.12, 0.04), False), ((0.078, 0.12, 0.04), True)])
def test_a_box_is_graspable_from_above_only_across_a_side_the_jaws_enclose(size, wide):
    world = single_box_world(obj=box_object(size=size))
    width = placed_grasp_width(world, 0)
    assert min(size[:2]) - 0.02 < width <= min(size[:2]) + 0.002  # across its narrower side or a corner
    assert (width > LIMIT_M) == wide
    for mode, kept in (("any", True), ("from-above", not wide), ("too-wide", wide)):
        w = single_box_world(dataclasses.replace(SceneSpec(), graspable=mode), box_object(size=size))
        ok, why = check_graspable(w)
        assert ok == kept, why
        assert ok or "as it lies" in why


def test_a_suite_keeps_only_the_scenes_it_selects():
    """ycb-single keeps the scenes whose object the jaws can enclose as it lies, ycb-single-wide
    only the others; both are the same objects dropped in any pose."""
    narrow, wide = load_suite("ycb-single"), load_suite("ycb-single-wide")
    assert dataclasses.replace(narrow.scene, graspable="any") == dataclasses.replace(
        wide.scene, graspable="any", max_layout_tries=narrow.scene.max_layout_tries)
    for seed in range(3):
        w = build_world(narrow.scene, seed)
        assert placed_grasp_width(w, 0) <= LIMIT_M
        w = build_world(wide.scene, seed)
        assert placed_grasp_width(w, 0) > LIMIT_M


def test_an_unselective_scene_is_unchanged(monkeypatch):
    """graspable = "any" (every suite but the two YCB single-object ones) builds the scene a build
    without the selection builds: nothing is measured, nothing redrawn."""
    import graspbench.world.scene as scene_module

    spec = load_suite("ur5-wrist-single").scene
    assert spec.graspable == "any"
    monkeypatch.setattr("graspbench.world.settle.placed_grasp_width", lambda *a: pytest.fail("measured"))
    kept = [build_world(spec, s) for s in (3, 4)]
    monkeypatch.setattr(scene_module, "check_graspable", lambda world: (True, ""))  # no selection at all
    for s, a in zip((3, 4), kept):
        b = build_world(spec, s)
        np.testing.assert_array_equal(a.data.qpos, b.data.qpos)
        assert [o.model.name for o in a.objects] == [o.model.name for o in b.objects]
        assert a.layout_tries == b.layout_tries


def test_a_bad_graspable_value_is_refused_in_one_line():
    with pytest.raises(SuiteError, match=r"graspable.*'any' or 'from-above' or 'too-wide'") as exc:
        parse_suite({"suite": {"name": "x"}, "scene": {"graspable": "sometimes"}}, "x.toml")
    assert "\n" not in str(exc.value)
