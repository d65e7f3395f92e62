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


def test_a_folder_of_user_meshes_becomes_a_scene(tmp_path):
    import trimesh

    from graspbench.scene import build_world

    meshes = tmp_path / "my_objects"
    meshes.mkdir()
    trimesh.creation.box(extents=(40, 60, 50)).export(meshes / "block.stl")  # millimetres
    trimesh.creation.cylinder(radius=25, height=80).export(meshes / "can.obj")
    suite = tmp_path / "mine.toml"
    suite.write_text('[suite]\nname = "mine"\n[scene]\nobject_set = "my_objects"\nn_objects = 2\n')
    s = load_suite(str(suite))
    assert s.scene.object_set == str(meshes.resolve())  # relative to the suite file
    import graspbench.objects as objects

    objects._object_set_cached.cache_clear()
    # the folder is in millimetres: without a scale the objects are rejected as far too big
    with pytest.raises(Exception, match="scale"):
        build_world(s.scene, 0)
    suite.write_text('[suite]\nname = "mine"\n[scene]\nobject_set = "my_objects"\nobject_scale = 0.001\n'
                     'object_density_kg_m3 = 800\nn_objects = 2\n')
    w = build_world(load_suite(str(suite)).scene, 0)
    assert sorted(o.model.name for o in w.objects) in (["block", "can"], ["block", "block"], ["can", "can"])
    block = next((o.model for o in w.objects if o.model.name == "block"), None) or objects.get_object_set(
        str(meshes), scale=0.001, density_kg_m3=800)["block"]
    assert block.mass_kg == pytest.approx(800 * 0.04 * 0.06 * 0.05, rel=0.02)


def test_bad_object_set_names_the_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[suite]\nname = "x"\n[scene]\nobject_set = "no/such/folder"\n')
    with pytest.raises(SuiteError, match="scene.object_set"):
        load_suite(str(path))
