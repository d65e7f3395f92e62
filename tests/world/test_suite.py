"""Suite files: every shipped suite loads; bad files name the file, the key and the expectation."""

import numpy as np
import pytest

from graspbench.world.suite import SuiteError, available_suites, check_objects, load_suite

SHIPPED = ["ur5-wrist-single", "ur5-wrist-multi", "rm65-kinect-single", "clutter-low", "clutter-medium", "clutter-high",
           "vgn-pile", "vgn-packed"]


def test_all_shipped_suites_load():
    assert set(SHIPPED) <= set(available_suites())
    for name in SHIPPED:
        s = load_suite(name)
        assert s.name == name
    assert load_suite("ur5-wrist-single").scene.arm == "ur5"
    rm = load_suite("rm65-kinect-single").scene
    assert (rm.arm, rm.camera, rm.camera_mount) == ("rm65", "azure-kinect", "fixed")
    assert load_suite("vgn-pile").mode == "clutter" and load_suite("vgn-pile").scene.layout == "pile"
    packed = load_suite("procedural-packed").scene  # training clutter laid out as clutter-high's
    assert (packed.layout, packed.n_objects, packed.object_set) == ("packed", (10, 10), "procedural:200:0")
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
    with pytest.raises(SuiteError, match="known suites: .*ur5-wrist-single"):
        load_suite("no-such-suite")


def test_a_folder_of_user_meshes_becomes_a_scene(tmp_path):
    import trimesh

    from graspbench.world.scene import build_world

    meshes = tmp_path / "my_objects"
    meshes.mkdir()
    trimesh.creation.box(extents=(40, 60, 50)).export(meshes / "block.stl")  # millimetres
    trimesh.creation.cylinder(radius=25, height=80).export(meshes / "can.obj")
    suite = tmp_path / "mine.toml"
    suite.write_text('[suite]\nname = "mine"\n[scene]\nobject_set = "my_objects"\nn_objects = 2\n')
    import graspbench.objects.library as objects

    objects._object_set_cached.cache_clear()
    # the folder is in millimetres: without a scale the objects are rejected as far too big, when
    # the suite is loaded, naming the key and the file
    with pytest.raises(SuiteError, match=r"scene.object_set.*block.stl.*scale=0.001"):
        load_suite(str(suite))
    suite.write_text('[suite]\nname = "mine"\n[scene]\nobject_set = "my_objects"\nobject_scale = 0.001\n'
                     'object_density_kg_m3 = 800\nn_objects = 2\n')
    s = load_suite(str(suite))
    assert s.scene.object_set == str(meshes.resolve())  # relative to the suite file
    w = build_world(s.scene, 0)
    assert sorted(o.model.name for o in w.objects) in (["block", "can"], ["block", "block"], ["can", "can"])
    block = next((o.model for o in w.objects if o.model.name == "block"), None) or objects.get_object_set(
        str(meshes), scale=0.001, density_kg_m3=800)["block"]
    assert block.mass_kg == pytest.approx(800 * 0.04 * 0.06 * 0.05, rel=0.02)


def test_bad_object_set_names_the_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[suite]\nname = "x"\n[scene]\nobject_set = "no/such/folder"\n')
    with pytest.raises(SuiteError, match="scene.object_set"):
        load_suite(str(path))


# ----------------------------------------------------------------------------- what a suite names


def _suite(tmp_path, scene: str) -> str:
    path = tmp_path / "s.toml"
    path.write_text(f'[suite]\nname = "s"\n[scene]\n{scene}\n')
    return str(path)


def test_unknown_object_name_is_reported_at_load_with_close_matches(tmp_path):
    path = _suite(tmp_path, 'objects = ["mug", "screwdrivr"]')
    with pytest.raises(SuiteError) as info:
        load_suite(path)
    msg = str(info.value)
    assert path in msg and "scene.objects" in msg and "'screwdrivr'" in msg and "did you mean 'screwdriver'" in msg
    path = _suite(tmp_path, 'objects = ["xylophone"]')
    with pytest.raises(SuiteError, match="valid names: .*apple.*wrench"):
        load_suite(path)


def test_unknown_category_is_reported_at_load_with_the_valid_ones(tmp_path):
    path = _suite(tmp_path, 'categories = ["can", "furniture"]')
    with pytest.raises(SuiteError) as info:
        load_suite(path)
    msg = str(info.value)
    assert path in msg and "scene.categories" in msg and "'furniture'" in msg
    assert "box, bottle, can, cup, tool, toy, other" in msg


def test_categories_and_names_that_select_nothing_are_reported(tmp_path):
    path = _suite(tmp_path, 'categories = ["can"]\nobjects = ["mug"]')
    with pytest.raises(SuiteError, match="select no object"):
        load_suite(path)


@pytest.mark.parametrize("scene", [
    'n_objects = 30\nworkspace_size_m = 0.1\nlayout = "packed"',
    'n_objects = 12\ncategories = ["box"]\nworkspace_size_m = 0.15\nmin_spacing_m = 0.05',
    'n_objects = [2, 25]\nworkspace_size_m = 0.2\norientation = "random"\nmin_spacing_m = 0.1',
])
def test_n_objects_that_cannot_fit_on_the_table_is_rejected(tmp_path, scene):
    path = _suite(tmp_path, scene)
    with pytest.raises(SuiteError) as info:
        load_suite(path)
    msg = str(info.value)
    assert path in msg and "scene.n_objects" in msg and "m^2" in msg


def test_shipped_layouts_fit_and_piles_are_not_area_checked(tmp_path):
    from graspbench.world.scene import build_world

    path = _suite(tmp_path, 'n_objects = 30\nworkspace_size_m = 0.1\nlayout = "pile"')
    assert load_suite(path).scene.n_objects == (30, 30)
    # a tight but possible layout loads, and builds
    path = _suite(tmp_path, 'n_objects = 4\ncategories = ["can"]\nworkspace_size_m = 0.2\nlayout = "packed"')
    s = load_suite(path)
    assert len(build_world(s.scene, 0).objects) == 4


def test_bad_mesh_in_object_set_is_reported_at_load(tmp_path, monkeypatch):
    import trimesh

    from graspbench.objects.library import ObjectSetWarning

    monkeypatch.setenv("GRASPBENCH_CACHE", str(tmp_path / "cache"))
    folder = tmp_path / "meshes"
    folder.mkdir()
    trimesh.creation.box(extents=(0.04, 0.05, 0.06)).export(folder / "good.stl")
    (folder / "broken.obj").write_bytes(b"\x00\x01\x02 not an obj at all")
    path = _suite(tmp_path, 'object_set = "meshes"')
    with pytest.warns(ObjectSetWarning, match=r"broken\.obj: no triangles could be read") as record:
        s = load_suite(path)
    assert len([w for w in record if issubclass(w.category, ObjectSetWarning)]) == 1
    assert sorted(check_objects(s.scene)) == ["good"]  # the good file is the set
    strict = _suite(tmp_path, 'object_set = "meshes"\nobject_set_strict = true')
    with pytest.raises(SuiteError) as info:
        load_suite(strict)
    msg = str(info.value)
    assert strict in msg and "scene.object_set" in msg and "broken.obj" in msg and "no triangles could be read" in msg
    assert "good.stl" not in msg


@pytest.mark.parametrize("line, needle", [
    ("object_set_strict = 1", "scene.object_set_strict = 1: expected true or false"),
    ("object_coacd_threshold = 0", "scene.object_coacd_threshold = 0: expected CoACD's concavity threshold"),
    ("object_coacd_threshold = 1.5", "scene.object_coacd_threshold = 1.5: expected"),
    ("object_max_parts = 0", "scene.object_max_parts = 0: expected an integer 1-64"),
    ("object_max_parts = 2.5", "scene.object_max_parts = 2.5: expected an integer 1-64"),
])
def test_object_set_decomposition_keys_are_checked(tmp_path, line, needle):
    path = _suite(tmp_path, line)
    with pytest.raises(SuiteError) as info:
        load_suite(path)
    assert str(info.value).count("\n") == 0 and needle in str(info.value)


def test_object_set_decomposition_keys_reach_the_loader(tmp_path, monkeypatch):
    import trimesh

    from graspbench.objects import library as objects, mesh_io

    monkeypatch.setenv("GRASPBENCH_CACHE", str(tmp_path / "cache"))
    folder = tmp_path / "meshes"
    folder.mkdir()
    trimesh.creation.box(extents=(0.04, 0.05, 0.06)).export(folder / "good.stl")
    seen = []
    real = mesh_io.load_object_set

    def spy(*a, **kw):
        seen.append(kw)
        return real(*a, **kw)

    monkeypatch.setattr(mesh_io, "load_object_set", spy)
    objects._object_set_cached.cache_clear()
    s = load_suite(_suite(tmp_path, 'object_set = "meshes"\nobject_coacd_threshold = 0.2\nobject_max_parts = 5'))
    assert (s.scene.object_coacd_threshold, s.scene.object_max_parts) == (0.2, 5)
    assert seen and seen[0]["coacd_threshold"] == 0.2 and seen[0]["max_parts"] == 5 and seen[0]["strict"] is False
    from graspbench.world.layout import choose_objects

    choose_objects(s.scene, np.random.default_rng(0))  # a scene asks for the same set: no second load
    assert len(seen) == 1


