"""Object library: built-in assets, decomposition + cache, user mesh folders, selection."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import ConvexHull

import graspbench.objects.library as objects
from graspbench.objects import asset_build, catalogue, rest_pose
from graspbench.objects import primitives
from graspbench.objects.decomposition import decompose
from graspbench.objects.library import (
    CATEGORIES,
    GraspabilityWarning,
    MeshError,
    ObjectModel,
    ObjectSetError,
    builtin_library,
    get_object_set,
    objects_table,
    select,
)
from graspbench.objects.mesh_io import load_object_set

SEED_003 = {
    "milk_carton": "box",
    "ballpoint_pen": "tool",
    "plate": "other",
    "tape_roll": "other",
    "screwdriver": "tool",
    "pliers": "tool",
}


@pytest.fixture()
def cache(tmp_path, monkeypatch) -> Path:
    """A private, empty decomposition cache."""
    d = tmp_path / "cache"
    monkeypatch.setenv("GRASPBENCH_CACHE", str(d))
    return d


def _part_com(parts) -> np.ndarray:
    """Volume-weighted centroid of the parts' hulls (m), a stand-in for the centre of mass."""
    vols, cs = [], []
    for p in parts:
        h = ConvexHull(p)
        v, f = primitives.convex_hull_mesh(p)
        vols.append(h.volume)
        cs.append(primitives.mesh_centroid(v, f))
    return np.average(np.array(cs), axis=0, weights=vols)


def _inside_any(parts, q) -> bool:
    for p in parts:
        eq = ConvexHull(p).equations
        if np.all(eq[:, :3] @ q + eq[:, 3] <= 0):
            return True
    return False


# ----------------------------------------------------------------------------- built-in library


def test_library_has_enough_objects_in_every_category():
    lib = builtin_library()
    assert len(lib) >= 30
    assert {o.category for o in lib.values()} == set(CATEGORIES)
    for name, cat in SEED_003.items():
        assert lib[name].category == cat
    for name, o in lib.items():
        assert o.name == name and o.source == "builtin"


def test_every_builtin_is_graspable_and_physically_plausible():
    for o in builtin_library().values():
        sx, sy, sz = o.size_m
        assert min(sx, sy) < objects.GRIPPER_MAX_OPENING_M - 0.01, o.name
        assert sz >= 0.015, o.name
        assert 0.03 <= max(o.size_m) <= 0.25, o.name
        assert 0.02 <= o.mass_kg <= 1.0, o.name
        assert 0.5 <= o.friction <= 1.0, o.name
        density = o.mass_kg / o.volume_m3
        assert 100 <= density <= 8000, (o.name, density)
        if o.category in ("bottle", "can"):  # closed containers: contents + thin shell
            assert density <= 1200, (o.name, density)
        assert 1 <= len(o.parts) <= objects.MAX_PARTS, o.name
        for p in o.parts:
            assert p.dtype == np.float64 and p.ndim == 2 and p.shape[1] == 3
            assert 4 <= len(p) <= objects.MAX_PART_VERTICES, o.name
            assert ConvexHull(p).volume > 1e-9, o.name
        assert len(o.rgba) == 4 and all(0 <= c <= 1 for c in o.rgba)


def test_hollow_objects_are_lighter_than_their_solid_envelope():
    lib = builtin_library()
    for name in ("mug", "paper_cup", "espresso_cup", "drinking_glass", "bowl", "plate"):
        o = lib[name]
        envelope = ConvexHull(np.concatenate(o.parts)).volume
        assert o.volume_m3 < 0.6 * envelope, name


def test_object_frame_is_centred_and_objects_rest_stably():
    for o in builtin_library().values():
        allp = np.concatenate(o.parts)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        np.testing.assert_allclose(0.5 * (lo + hi), 0.0, atol=2e-6, err_msg=o.name)
        np.testing.assert_allclose(hi - lo, o.size_m, atol=2e-6, err_msg=o.name)
        margin = rest_pose.support_margin(o.parts, _part_com(o.parts))
        assert margin > 0.001, (o.name, margin)


def test_collision_parts_keep_cavities_open():
    lib = builtin_library()
    for name in ("paper_cup", "drinking_glass", "bowl", "tape_roll"):
        o = lib[name]
        assert not _inside_any(o.parts, np.array([0.0, 0.0, 0.1 * o.size_m[2]])), name
    for name in ("mug", "espresso_cup"):  # handle along +x: the cup axis sits left of centre
        o = lib[name]
        x_axis = -0.5 * o.size_m[0] + 0.5 * o.size_m[1]
        assert not _inside_any(o.parts, np.array([x_axis, 0.0, 0.0])), name
    plate = lib["plate"]
    assert not _inside_any(plate.parts, np.array([0.0, 0.0, -0.5 * plate.size_m[2] + 0.008]))


def test_parts_roughly_match_mesh_volume():
    for o in builtin_library().values():
        parts_volume = sum(ConvexHull(p).volume for p in o.parts)
        assert 0.85 <= parts_volume / o.volume_m3 <= 1.6, o.name  # cups' walls thicken a little


def test_builtin_loading_never_runs_coacd(monkeypatch):
    import coacd

    def boom(*a, **k):
        raise AssertionError("builtin_library() must not run CoACD")

    monkeypatch.setattr(coacd, "run_coacd", boom)
    monkeypatch.setattr(objects, "_BUILTIN_CACHE", None)
    lib = builtin_library()
    assert len(lib) >= 30


def test_builtin_loads_fast_without_trimesh_or_coacd():
    code = (
        "import sys, time; import graspbench.objects.library as o; t = time.perf_counter(); "
        "lib = o.builtin_library(); dt = time.perf_counter() - t; "
        "print(len(lib), dt, 'trimesh' in sys.modules, 'coacd' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert int(out[0]) >= 30
    assert float(out[1]) < 0.1
    assert out[2:] == ["False", "False"]


def test_builtin_is_cached_and_immutable():
    a, b = builtin_library(), builtin_library()
    assert a is not b  # callers may edit their dict
    assert all(a[n] is b[n] for n in a)
    a.pop("mug")
    assert "mug" in builtin_library()
    part = b["mug"].parts[0]
    with pytest.raises(ValueError):
        part[0, 0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        b["mug"].mass_kg = 2.0  # type: ignore[misc]


def test_index_matches_the_procedural_catalogue():
    index = json.loads((objects.ASSETS_DIR / "index.json").read_text())
    entries = {e["name"]: e for e in index["objects"]}
    assert [s.name for s in catalogue.BUILTIN_SPECS] == list(entries)
    for spec in catalogue.BUILTIN_SPECS:
        bodies = spec.build()
        volume = 0.0
        for b in bodies:
            assert primitives.is_closed_manifold(b.faces), spec.name
            volume += primitives.mesh_volume(b.vertices, b.faces)
            if b.convex:
                assert ConvexHull(b.vertices).volume <= 1.005 * primitives.mesh_volume(b.vertices, b.faces)
        e = entries[spec.name]
        assert e["volume_m3"] == pytest.approx(volume, rel=1e-5), spec.name
        assert e["mass_kg"] == pytest.approx(spec.density_kg_m3 * volume, rel=1e-3), spec.name
        assert e["category"] == spec.category and e["friction"] == spec.friction


@pytest.mark.parametrize("name", ["soda_can", "ballpoint_pen", "hammer"])
def test_committed_convex_parts_rebuild_identically(name, cache):
    entry, q = asset_build._build_builtin(name)
    stored = json.loads((objects.ASSETS_DIR / entry["file"]).read_text())["parts"]
    assert [p.reshape(-1).tolist() for p in q] == stored


def test_build_assets_writes_the_committed_files_and_sweeps_stale_ones(tmp_path, cache, monkeypatch, capsys):
    names = ["ballpoint_pen", "soda_can", "hammer"]  # convex bodies only: no CoACD
    specs = tuple(s for s in catalogue.BUILTIN_SPECS if s.name in names)
    monkeypatch.setattr(asset_build, "BUILTIN_SPECS", specs)
    out = tmp_path / "objects"
    out.mkdir()
    (out / "gone.json").write_text("{}")  # an object no longer in the catalogue
    (out / "notes.txt").write_text("not an object file")
    entries = asset_build.build_assets(out, jobs=2)
    committed = {e["name"]: e for e in json.loads((objects.ASSETS_DIR / "index.json").read_text())["objects"]}
    assert entries == [committed[s.name] for s in specs]  # catalogue order
    assert sorted(p.name for p in out.iterdir()) == sorted([f"{n}.json" for n in names] + ["index.json", "notes.txt"])
    for n in names:
        assert (out / f"{n}.json").read_text() == (objects.ASSETS_DIR / f"{n}.json").read_text()
    index = json.loads((out / "index.json").read_text())
    assert index["objects"] == entries and index["format"] == 1 and index["coacd"] == json.loads(
        (objects.ASSETS_DIR / "index.json").read_text())["coacd"]
    printed = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in printed[:3]] == [s.name for s in specs]
    assert printed[3].startswith(f"3 objects written to {out} in ")


def test_build_assets_writes_nothing_when_an_object_fails(tmp_path, monkeypatch):
    def broken(name, cache=True):
        raise RuntimeError(f"{name}: too wide" if name == "soda_can" else "no part")

    monkeypatch.setattr(asset_build, "BUILTIN_SPECS", catalogue.BUILTIN_SPECS[:14])  # milk_carton ... soda_can
    monkeypatch.setattr(asset_build, "_build_builtin", broken)
    with pytest.raises(RuntimeError) as err:
        asset_build.build_assets(tmp_path / "out", jobs=1, verbose=False)
    lines = str(err.value).splitlines()
    assert lines[0] == "build-assets failed (nothing written):" and len(lines) == 15
    assert lines[1] == "  milk_carton: RuntimeError: no part" and "  soda_can: too wide" in lines
    assert list((tmp_path / "out").iterdir()) == []


def test_committed_coacd_parts_match_a_rebuild(cache):
    # CoACD is seeded, but allow for floating-point differences between machines
    entry, q = asset_build._build_builtin("u_bracket")
    stored = builtin_library()["u_bracket"].parts
    rebuilt = [p * 1e-6 for p in q]
    assert len(rebuilt) == len(stored)
    vol = lambda parts: sum(ConvexHull(p).volume for p in parts)  # noqa: E731
    assert vol(rebuilt) == pytest.approx(vol(stored), rel=0.01)
    np.testing.assert_allclose(np.concatenate(rebuilt).min(axis=0), np.concatenate(stored).min(axis=0), atol=1e-4)


# ----------------------------------------------------------------------------- decomposition


def test_decompose_splits_a_u_bracket_and_keeps_its_volume(cache):
    v, f = catalogue.u_bracket_mesh()
    parts = decompose(v, f)
    assert len(parts) > 1
    mesh_vol = primitives.mesh_volume(v, f)
    parts_vol = sum(ConvexHull(p).volume for p in parts)
    assert abs(parts_vol - mesh_vol) / mesh_vol < 0.15
    assert all(len(p) <= objects.MAX_PART_VERTICES for p in parts)
    assert len(list((cache / "coacd").glob("*.npz"))) == 1


def test_decompose_hits_the_cache_second_time(cache, monkeypatch):
    import coacd

    v, f = catalogue.u_bracket_mesh()
    real = coacd.run_coacd
    calls = []

    def counting(*a, **k):
        if calls:
            raise AssertionError("CoACD ran twice for the same mesh and parameters")
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(coacd, "run_coacd", counting)
    first = decompose(v, f)
    second = decompose(v, f)
    assert len(calls) == 1
    assert len(first) == len(second)
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(AssertionError, match="twice"):  # other parameters: another cache entry
        decompose(v, f, threshold=0.08)


def test_decompose_rejects_bad_input(cache):
    v, f = catalogue.u_bracket_mesh()
    with pytest.raises(ValueError):
        decompose(v[:, :2], f)
    with pytest.raises(ValueError):
        decompose(v, f, threshold=0.0)


def test_rest_rotation_sets_a_hammer_down_on_head_and_handle():
    bodies = [b for s in catalogue.BUILTIN_SPECS if s.name == "hammer" for b in s.build()]
    v = np.concatenate([b.vertices for b in bodies])
    vols = [primitives.mesh_volume(b.vertices, b.faces) for b in bodies]
    com = np.average([primitives.mesh_centroid(b.vertices, b.faces) for b in bodies], axis=0, weights=vols)
    R, margin = rest_pose.rest_rotation(v, com)
    assert margin > 0.005
    tilt = np.degrees(np.arccos((np.trace(R) - 1) / 2))
    assert 0.5 < tilt < 3.0  # the head alone is not a stable base: it tips onto the handle end
    vr = v @ R.T
    low = vr[:, 2] < vr[:, 2].min() + 1e-6
    assert vr[low, 0].min() < -0.09 and vr[low, 0].max() > 0.08  # handle end and head both touch


def test_primitives_are_closed_with_exact_volume():
    v, f = primitives.extrude(np.array([(0, 0), (0.04, 0), (0.04, 0.01), (0.01, 0.01), (0.01, 0.03), (0, 0.03)]), 0.02)
    assert primitives.is_closed_manifold(f)
    assert primitives.mesh_volume(v, f) == pytest.approx((0.04 * 0.01 + 0.01 * 0.02) * 0.02)
    v, f = primitives.revolve(np.array([(0.01, 0.0), (0.02, 0.0), (0.02, 0.01), (0.01, 0.01)]), 64)
    assert primitives.is_closed_manifold(f)
    ring = 0.5 * 64 * np.sin(2 * np.pi / 64) * (0.02**2 - 0.01**2) * 0.01  # polygonal annulus
    assert primitives.mesh_volume(v, f) == pytest.approx(ring)


# ----------------------------------------------------------------------------- user meshes


def _write_meshes(folder: Path) -> None:
    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=(0.05, 0.04, 0.03)).export(folder / "block.stl")
    trimesh.creation.cylinder(radius=0.02, height=0.06, sections=24).export(folder / "rod.ply")
    v, f = catalogue.u_bracket_mesh()
    trimesh.Trimesh(v, f).export(folder / "channel.obj")
    (folder / "README.txt").write_text("not a mesh, ignored")


def test_user_folder_becomes_an_object_set(tmp_path, cache):
    _write_meshes(tmp_path / "set")
    objs = load_object_set(tmp_path / "set", density_kg_m3=1000.0, friction=0.6, category="toy")
    assert sorted(objs) == ["block", "channel", "rod"]
    block = objs["block"]
    assert isinstance(block, ObjectModel) and block.category == "toy" and block.friction == 0.6
    np.testing.assert_allclose(sorted(block.size_m), [0.03, 0.04, 0.05], atol=1e-6)
    assert block.volume_m3 == pytest.approx(0.05 * 0.04 * 0.03)
    assert block.mass_kg == pytest.approx(1000.0 * 0.05 * 0.04 * 0.03)
    assert len(block.parts) == 1 and block.source.endswith("block.stl")
    assert objs["rod"].size_m[2] == pytest.approx(0.06, abs=1e-6)
    channel = objs["channel"]
    assert len(channel.parts) > 1  # non-convex: decomposed
    assert channel.volume_m3 == pytest.approx(primitives.mesh_volume(*catalogue.u_bracket_mesh()))
    for o in objs.values():
        allp = np.concatenate(o.parts)
        np.testing.assert_allclose(allp.min(axis=0) + allp.max(axis=0), 0.0, atol=1e-9)


def test_user_meshes_scale_and_second_load_uses_the_cache(tmp_path, cache, monkeypatch):
    import coacd
    import trimesh

    d = tmp_path / "mm"
    d.mkdir()
    v, f = catalogue.u_bracket_mesh()
    trimesh.Trimesh(v * 1000.0, f).export(d / "channel_mm.stl")  # millimetres
    with pytest.raises(MeshError, match="scale=0.001"):
        load_object_set(d)
    first = load_object_set(d, scale=0.001)["channel_mm"]
    np.testing.assert_allclose(sorted(first.size_m), [0.03, 0.04, 0.05], atol=1e-4)  # CoACD hulls

    def boom(*a, **k):
        raise AssertionError("should have come from the cache")

    monkeypatch.setattr(coacd, "run_coacd", boom)
    again = load_object_set(d, scale=0.001)["channel_mm"]
    assert len(again.parts) == len(first.parts)


def test_glb_loads(tmp_path, cache):
    import trimesh

    d = tmp_path / "glb"
    d.mkdir()
    trimesh.creation.box(extents=(0.06, 0.03, 0.02)).export(d / "brick.glb")
    o = load_object_set(d)["brick"]
    np.testing.assert_allclose(sorted(o.size_m), [0.02, 0.03, 0.06], atol=1e-6)


@pytest.mark.parametrize(
    "filename, content",
    [
        ("empty.stl", b""),
        ("notes.stl", b"this is a shopping list\nmilk\neggs\n"),
        ("broken.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1 2\n"),
        ("garbage.obj", b"\x00\x01\x02 not an obj at all"),
        ("truncated.stl", b"\x00" * 80 + (100).to_bytes(4, "little") + b"\x00" * 60),
    ],
)
def test_unreadable_files_raise_mesh_error_naming_the_file(tmp_path, cache, filename, content):
    d = tmp_path / "bad"
    d.mkdir()
    (d / filename).write_bytes(content)
    with pytest.raises(MeshError) as err:
        load_object_set(d)
    assert filename in str(err.value)


def test_open_mesh_is_repaired_with_a_warning(tmp_path, cache):
    import trimesh

    box = trimesh.creation.box(extents=(0.05, 0.04, 0.03))
    d = tmp_path / "holes"
    d.mkdir()
    keep = box.face_normals[:, 2] > -0.5  # drop both triangles of the bottom side
    trimesh.Trimesh(box.vertices, box.faces[keep], process=False).export(d / "open_box.obj")
    with pytest.warns(UserWarning, match=r"open_box\.obj.*filled 1 hole"):
        o = load_object_set(d)["open_box"]
    assert o.volume_m3 == pytest.approx(0.05 * 0.04 * 0.03, rel=1e-6)


def test_unrepairable_meshes_are_rejected(tmp_path, cache):
    d = tmp_path / "flat"
    d.mkdir()
    (d / "sheet.obj").write_text("v 0 0 0\nv 0.05 0 0\nv 0.05 0.05 0\nv 0 0.05 0\nf 1 2 3\nf 1 3 4\nf 1 2 4\nf 2 3 4\n")
    with pytest.raises(MeshError, match=r"sheet\.obj.*(volume|solid)"):
        load_object_set(d)
    d2 = tmp_path / "fin"
    d2.mkdir()
    # three fins sharing an edge: non-manifold, and no volume between them
    (d2 / "fin.obj").write_text(
        "v 0 0 0\nv 0 0 0.05\nv 0.05 0 0.02\nv -0.03 0.04 0.02\nv -0.03 -0.04 0.02\n"
        "f 1 2 3\nf 1 2 4\nf 1 2 5\nf 2 3 4\n"
    )
    with pytest.raises(MeshError, match=r"fin\.obj: encloses no volume \(1 non-manifold edge"):
        load_object_set(d2)


def test_too_wide_object_warns(tmp_path, cache):
    import trimesh

    d = tmp_path / "wide"
    d.mkdir()
    trimesh.creation.box(extents=(0.12, 0.10, 0.03)).export(d / "tray.stl")
    with pytest.warns(GraspabilityWarning, match="tray.stl"):
        objs = load_object_set(d)
    assert "tray" in objs


def test_graspable_object_loads_without_warnings(tmp_path, cache):
    import trimesh

    d = tmp_path / "ok"
    d.mkdir()
    trimesh.creation.box(extents=(0.05, 0.04, 0.03)).export(d / "ok.stl")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_object_set(d)


def test_load_object_set_argument_errors(tmp_path):
    with pytest.raises(ObjectSetError, match="not a directory"):
        load_object_set(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(MeshError, match="no mesh files"):
        load_object_set(tmp_path / "empty")
    with pytest.raises(ObjectSetError, match="category"):
        load_object_set(tmp_path, category="furniture")
    with pytest.raises(ObjectSetError, match="scale"):
        load_object_set(tmp_path, scale=-1.0)
    with pytest.raises(ObjectSetError, match="unknown object set"):
        get_object_set("no-such-set")


# ----------------------------------------------------------------------------- sets, selection, table


def test_get_object_set(tmp_path, cache):
    assert set(get_object_set("builtin")) == set(builtin_library())
    _write_meshes(tmp_path / "s")
    assert sorted(get_object_set(str(tmp_path / "s"))) == ["block", "channel", "rod"]
    with pytest.raises(ValueError, match="builtin"):
        get_object_set("no-such-set")


def test_select_filters_and_names_valid_choices():
    lib = builtin_library()
    tools = select(lib, categories=["tool"])
    assert tools and all(o.category == "tool" for o in tools.values())
    assert set(select(lib, categories="can")) == {n for n, o in lib.items() if o.category == "can"}
    two = select(lib, names=["pliers", "mug"])
    assert list(two) == [n for n in lib if n in ("pliers", "mug")]
    assert list(select(lib, categories=["cup"], names=["mug", "pliers"])) == ["mug"]
    assert select(lib) == lib
    with pytest.raises(KeyError) as err:
        select(lib, names=["pliers", "teapot"])
    assert "teapot" in str(err.value) and "screwdriver" in str(err.value)
    with pytest.raises(ValueError, match="box, bottle"):
        select(lib, categories=["furniture"])
    with pytest.raises(ValueError, match="no object"):
        select(lib, categories=["can"], names=["mug"])


def test_objects_table_rows():
    lib = builtin_library()
    rows = objects_table(lib)
    assert len(rows) == len(lib)
    row = next(r for r in rows if r["name"] == "milk_carton")
    assert set(row) == {"name", "category", "size_m", "mass_kg", "n_parts"}
    assert row["category"] == "box" and isinstance(row["size_m"], list) and len(row["size_m"]) == 3
    assert row["n_parts"] == len(lib["milk_carton"].parts)
    assert row["mass_kg"] == pytest.approx(lib["milk_carton"].mass_kg, abs=1e-4)


def test_assets_stay_small():
    total = sum(p.stat().st_size for p in objects.ASSETS_DIR.rglob("*") if p.is_file())
    assert total < 5 * 1024 * 1024


# ----------------------------------------------------------------------------- MuJoCo's floors


def test_too_small_object_is_rejected_at_load_with_its_file_and_size(tmp_path, cache):
    import trimesh

    d = tmp_path / "tiny"
    d.mkdir()
    trimesh.creation.box(extents=(1e-4, 1e-4, 1e-4)).export(d / "speck.stl")  # 0.1 mm
    with pytest.raises(MeshError) as err:
        load_object_set(d)
    msg = str(err.value)
    assert "speck.stl" in msg and "0.1 x 0.1 x 0.1 mm" in msg and "too small" in msg


@pytest.mark.filterwarnings("ignore:.*stability margin")
def test_light_object_is_rejected_for_its_mass_and_inertia(tmp_path, cache):
    import trimesh

    from graspbench.objects import mesh_io

    d = tmp_path / "light"
    d.mkdir()
    trimesh.creation.box(extents=(0.003, 0.003, 0.003)).export(d / "grain.stl")
    with pytest.raises(MeshError, match=r"grain\.stl: 3 x 3 x 3 mm, .* kg at 20 kg/m\^3 is below"):
        load_object_set(d, density_kg_m3=20.0)
    trimesh.creation.box(extents=(0.002, 0.002, 0.002)).export(d / "grain.stl")
    with pytest.raises(MeshError, match=r"grain\.stl: 2 x 2 x 2 mm, smallest moment of inertia .* below"):
        load_object_set(d, density_kg_m3=150.0)  # 1.2 mg: above the mass floor
    # the inertia estimate is a box's exact one
    v, f = primitives.box((0.01, 0.02, 0.03))
    assert mesh_io._principal_inertia_per_density(v, f) == pytest.approx(0.01 * 0.02 * 0.03 * (0.01**2 + 0.02**2) / 12)


@pytest.mark.filterwarnings("ignore:.*stability margin")
@pytest.mark.filterwarnings("ignore:.*too low for the pads")
def test_smallest_accepted_object_compiles_and_settles_in_a_scene(tmp_path, cache):
    import trimesh

    from graspbench.objects import mesh_io
    from graspbench.world.spec import SceneSpec
    from graspbench.world.scene import world_from_placements

    d = tmp_path / "small"
    d.mkdir()
    side = mesh_io.MIN_EXTENT_M
    trimesh.creation.box(extents=(side, side, side)).export(d / "bead.stl")
    density = 600.0  # just above the mass and inertia floors at this size
    o = load_object_set(d, density_kg_m3=density)["bead"]
    assert o.mass_kg >= mesh_io.MIN_MASS_KG
    w = world_from_placements(SceneSpec(), [(o, np.array([0.5, 0.0, side / 2 + 0.001]), np.array([1.0, 0, 0, 0]))])
    z = w.data.xpos[w.objects[0].body_id][2]
    assert z == pytest.approx(side / 2, abs=5e-4)


def test_objects_command_names_a_too_small_mesh_in_one_line(tmp_path, cache):
    import os

    import trimesh

    d = tmp_path / "tiny"
    d.mkdir()
    trimesh.creation.box(extents=(1e-4, 1e-4, 1e-4)).export(d / "speck.stl")
    out = subprocess.run([sys.executable, "-m", "graspbench.cli", "objects", "--set", str(d)], capture_output=True,
                         text=True, env=dict(os.environ), timeout=120)
    assert out.returncode != 0
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "speck.stl" in lines[0] and "0.1 x 0.1 x 0.1 mm" in lines[0]


def test_a_scale_or_density_for_the_built_in_set_is_refused_not_ignored(tmp_path, capsys):
    from graspbench.cli import main
    from graspbench.objects.model import ObjectSetError

    for kw in ({"scale": 0.001}, {"density_kg_m3": 900.0}):
        with pytest.raises(ObjectSetError, match="object set 'builtin': .* apply to mesh folders only"):
            get_object_set("builtin", **kw)
    assert len(get_object_set("builtin")) == 46
    suite = tmp_path / "scaled.toml"
    suite.write_text('[suite]\nname = "scaled"\n\n[scene]\nobject_set = "builtin"\nobject_scale = 0.001\n')
    assert main(["scene", "--suite", str(suite)]) == 2
    (line,) = [ln for ln in capsys.readouterr().err.splitlines() if ln]
    assert "apply to mesh folders only" in line
