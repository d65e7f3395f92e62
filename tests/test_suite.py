"""Suite files: every shipped suite loads; bad files name the file, the key and the expectation."""

import pytest

from graspbench.suite import SuiteError, available_suites, load_suite

SHIPPED = ["seed000-single", "seed000-multi", "seed001-rm65", "clutter-low", "clutter-medium", "clutter-high",
           "vgn-pile", "vgn-packed"]


def test_all_shipped_suites_load():
    assert set(SHIPPED) <= set(available_suites())
    for name in SHIPPED:
        s = load_suite(name)
        assert s.name == name
    assert load_suite("seed000-single").scene.arm == "ur5"
    rm = load_suite("seed001-rm65").scene
    assert (rm.arm, rm.camera, rm.camera_mount) == ("rm65", "azure-kinect", "fixed")
    assert load_suite("vgn-pile").mode == "clutter" and load_suite("vgn-pile").scene.layout == "pile"
    counts = [load_suite(f"clutter-{lvl}").scene.n_objects[0] for lvl in ("low", "medium", "high")]
    assert counts == sorted(counts) and counts[0] < counts[-1]


@pytest.mark.parametrize("body,needle", [
    ('[suite]\nname = "x"\n[scene]\narm = "ur10"\n', "scene.arm"),
    ('[suite]\nname = "x"\n[scene]\nn_objects = 0\n', "scene.n_objects"),
    ('[suite]\nname = "x"\n[scene]\nlayot = "pile"\n', "unknown key scene.layot"),
    ('[suite]\nname = "x"\n[trial]\nhold_s = "long"\n', "trial.hold_s"),
    ('[suite]\nname = "x"\nmode = "forever"\n', "suite.mode"),
    ('[scene]\narm = "ur5"\n', "suite.name"),
    ('[suite]\nname = "x"\n[depth_noise]\nmodel = "laser"\n', "depth-noise model"),
    ('[suite]\nname = "x"\n[extra]\na = 1\n', "unknown table or key 'extra'"),
    ('[suite\nname = "x"\n', "not valid TOML"),
])
def test_bad_suite_names_file_and_key(tmp_path, body, needle):
    path = tmp_path / "bad.toml"
    path.write_text(body)
    with pytest.raises(SuiteError) as info:
        load_suite(str(path))
    msg = str(info.value)
    assert str(path) in msg and needle in msg


def test_unknown_suite_lists_known():
    with pytest.raises(SuiteError, match="known suites: .*seed000-single"):
        load_suite("no-such-suite")
