"""Meshes as users have them (graspbench.objects.mesh_io): non-manifold, open, multi-body and thin meshes
load with a warning saying what was done; what cannot be an object is left out of its folder
with one summary warning (or raises when strict); graspability from the narrowest strip."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

from graspbench.objects import decomposition, mesh_io, mesh_repair
from graspbench.objects.graspability import narrowest_grasp_width
from graspbench.objects.library import (
    GRIPPER_MAX_OPENING_M,
    GraspabilityWarning,
    MeshError,
    ObjectSetError,
    ObjectSetWarning,
    get_object_set,
)


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv("GRASPBENCH_CACHE", str(d))
    return d


def _write(path, v, f):
    import trimesh

    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.Trimesh(np.asarray(v, dtype=float), np.asarray(f), process=False).export(path)
    return path


def _box(extents=(0.05, 0.04, 0.03), offset=(0.0, 0.0, 0.0)):
    import trimesh

    b = trimesh.creation.box(extents=extents)
    return np.asarray(b.vertices) + offset, np.asarray(b.faces)


def _box_with_sheet():
    """A closed box with a diagonal sheet inside it, from one vertical edge to the opposite one:
    three faces meet at each of the sheet's edges."""
    v, f = _box()
    a = [k for k in range(8) if v[k, 0] < 0 and v[k, 1] < 0]
    b = [k for k in range(8) if v[k, 0] > 0 and v[k, 1] > 0]
    sheet = [[a[0], a[1], b[1]], [a[0], b[1], b[0]]]
    return v, np.vstack([f, sheet])


def _box_with_touching_holes(extents=(0.05, 0.04, 0.03), offset=(0.0, 0.0, 0.0)):
    """A box missing two triangles that share only a corner: its boundary passes that corner
    twice, so it is not a set of simple loops and cannot be fan-filled."""
    v, f = _box(extents, offset)
    for i in range(len(f)):
        for j in range(i + 1, len(f)):
            if len(set(f[i]) & set(f[j])) == 1:
                keep = np.ones(len(f), dtype=bool)
                keep[[i, j]] = False
                return v, f[keep]
    raise AssertionError("no two faces share exactly one vertex")


def _messages(record, category=UserWarning):
    return [str(w.message) for w in record if issubclass(w.category, category)]


# ----------------------------------------------------------------------------- mesh classes


def test_non_manifold_edges_are_counted():
    # two cubes sharing one edge: four faces on it, nothing open
    v1, f1 = _box((0.03, 0.03, 0.03), (0.015, 0.015, 0.0))
    v2, f2 = _box((0.03, 0.03, 0.03), (-0.015, -0.015, 0.0))
    v = np.concatenate([v1, v2])
    f = np.concatenate([f1, f2 + len(v1)])
    _, first = np.unique(np.round(v, 9), axis=0, return_inverse=True)
    assert mesh_repair.defects(first.reshape(-1)[f]) == "1 non-manifold edge, 0 open boundary loops"
    assert mesh_repair.defects(_box_with_touching_holes()[1]) == "0 non-manifold edges, 1 open boundary loop"


def test_non_manifold_solid_is_decomposed_from_the_manifold_remesh(tmp_path, cache):
    path = _write(tmp_path / "set" / "sheet_box.obj", *_box_with_sheet())
    with pytest.warns(UserWarning) as record:
        o = mesh_io.load_mesh_object(path)
    assert any(m.startswith(f"{path}: not a closed manifold (3 non-manifold edges, 1 open boundary loop): "
                            "decomposed from CoACD's manifold remesh") for m in _messages(record))
    # the volume of the parts, not of the broken surface: the box, within the remesh's voxels
    assert o.volume_m3 == pytest.approx(0.05 * 0.04 * 0.03, rel=0.15)
    np.testing.assert_allclose(sorted(o.size_m), [0.03, 0.04, 0.05], atol=0.002)


@pytest.mark.parametrize("coacd_gives, note", [
    ("skin", r"CoACD's manifold remesh kept \d+% of the enclosed volume; convex hull of the body"),
    ("error", r"CoACD failed \(RuntimeError: no part\); convex hull of the body"),
])
def test_a_failed_or_leaking_remesh_falls_back_to_the_hull(tmp_path, cache, monkeypatch, coacd_gives, note):
    def fake(v, f, **kw):
        if coacd_gives == "error":
            raise RuntimeError("no part")
        return [np.array([[0, 0, 0], [0.05, 0, 0], [0, 0.04, 0], [0, 0, 0.001]]) - [0.025, 0.02, 0.015]]

    monkeypatch.setattr(decomposition, "decompose", fake)
    path = _write(tmp_path / "set" / "sheet_box.obj", *_box_with_sheet())
    with pytest.warns(UserWarning, match=note):
        o = mesh_io.load_mesh_object(path)
    assert o.volume_m3 == pytest.approx(0.05 * 0.04 * 0.03, rel=1e-6)


def test_open_mesh_whose_holes_cannot_be_filled_becomes_its_convex_hull(tmp_path, cache):
    v, f = _box_with_touching_holes()
    with pytest.raises(ValueError, match="simple loops"):
        mesh_repair.fill_holes(v, f)  # the repair the loader tries first
    path = _write(tmp_path / "set" / "scan.obj", v, f)
    with pytest.warns(UserWarning) as record:
        o = mesh_io.load_mesh_object(path)
    assert any(m.startswith(f"{path}: not a closed manifold (0 non-manifold edges, 1 open boundary loop): ")
               and m.endswith("convex hull of the body") for m in _messages(record))
    assert o.volume_m3 == pytest.approx(0.05 * 0.04 * 0.03, rel=1e-6)
    assert len(o.parts) == 1
    np.testing.assert_allclose(sorted(o.size_m), [0.03, 0.04, 0.05], atol=1e-6)


def test_separate_open_bodies_become_one_hull_each_and_max_parts_is_kept(tmp_path, cache):
    bodies = [_box_with_touching_holes((0.03, 0.03, 0.03), (x, 0.0, 0.0)) for x in (-0.05, 0.0, 0.05)]
    bodies[2] = _box_with_touching_holes((0.02, 0.02, 0.03), (0.05, 0.0, 0.0))  # the smallest
    v = np.concatenate([b[0] for b in bodies])
    f = np.concatenate([b[1] + 8 * k for k, b in enumerate(bodies)])
    path = _write(tmp_path / "set" / "pieces.obj", v, f)
    with pytest.warns(UserWarning, match=r"pieces\.obj: not a closed manifold .*convex hull of each of 3 connected bodies"):
        o = mesh_io.load_mesh_object(path)
    assert len(o.parts) == 3
    assert o.volume_m3 == pytest.approx(2 * 0.03**3 + 0.02 * 0.02 * 0.03, rel=1e-6)
    with pytest.warns(UserWarning, match=r"the 1 smallest bodies \(.*\) left out; convex hull of each of 3"):
        two = mesh_io.load_mesh_object(path, max_parts=2)
    assert len(two.parts) == 2 and two.volume_m3 == pytest.approx(2 * 0.03**3, rel=1e-6)


def test_separate_closed_bodies_are_summed(tmp_path, cache):
    v1, f1 = _box((0.03, 0.03, 0.03))
    v2, f2 = _box((0.02, 0.02, 0.03), (0.05, 0.0, 0.0))
    path = _write(tmp_path / "set" / "pair.obj", np.concatenate([v1, v2]), np.concatenate([f1, f2 + 8]))
    with pytest.warns(UserWarning, match=r"pair\.obj: 2 separate bodies; their volumes are summed"):
        o = mesh_io.load_mesh_object(path)
    assert o.volume_m3 == pytest.approx(0.03**3 + 0.02 * 0.02 * 0.03, rel=1e-9)
    assert len(o.parts) == 2


def test_overlapping_closed_bodies_are_decomposed_from_the_remesh(tmp_path, cache):
    v1, f1 = _box((0.03, 0.03, 0.03))
    v2, f2 = _box((0.03, 0.03, 0.03), (0.02, 0.0, 0.0))  # a third of each inside the other
    path = _write(tmp_path / "set" / "cad.obj", np.concatenate([v1, v2]), np.concatenate([f1, f2 + 8]))
    with pytest.warns(UserWarning) as record:
        o = mesh_io.load_mesh_object(path)
    msgs = _messages(record)
    assert any(m.startswith(f"{path}: self-intersecting (2 closed bodies overlap by about ")
               and m.endswith("decomposed from CoACD's manifold remesh") for m in msgs)
    assert not any("their volumes are summed" in m for m in msgs)
    assert o.volume_m3 == pytest.approx(0.05 * 0.03 * 0.03, rel=0.1)  # the union, not 2 x 27 cm^3


def test_overlapping_closed_bodies_fall_back_to_one_hull_when_coacd_fails(tmp_path, cache, monkeypatch):
    def fail(v, f, **kw):
        raise RuntimeError("no part")

    monkeypatch.setattr(decomposition, "decompose", fail)
    v1, f1 = _box((0.03, 0.03, 0.03))
    v2, f2 = _box((0.03, 0.03, 0.03), (0.02, 0.0, 0.0))
    path = _write(tmp_path / "set" / "cad.obj", np.concatenate([v1, v2]), np.concatenate([f1, f2 + 8]))
    with pytest.warns(UserWarning, match=r"CoACD failed \(RuntimeError: no part\); convex hull of its 2 overlapping "
                                         r"bodies together"):
        o = mesh_io.load_mesh_object(path)
    assert len(o.parts) == 1
    assert o.volume_m3 == pytest.approx(0.05 * 0.03 * 0.03, rel=1e-6)  # the union's hull, not 2 x 27 cm^3


def test_thin_closed_shell_keeps_the_volume_of_its_walls(tmp_path, cache, monkeypatch):
    import trimesh

    r, h, t = 0.03, 0.08, 0.002  # a cup: 2 mm walls and bottom
    cup = trimesh.creation.revolve(np.array([[0, 0], [r, 0], [r, h], [r - t, h], [r - t, t], [0, t]]), sections=32)
    path = tmp_path / "set" / "cup.stl"
    path.parent.mkdir()
    cup.export(path)
    calls = []

    def quick(v, f, **kw):  # CoACD itself is not what this test is about (and takes seconds here)
        calls.append(len(f))
        return [decomposition.hull_vertices(v)]

    monkeypatch.setattr(decomposition, "decompose", quick)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # closed and manifold: nothing to report
        o = mesh_io.load_mesh_object(path)
    assert calls  # concave: it went to the decomposition
    assert o.volume_m3 == pytest.approx(float(cup.volume), rel=1e-6)
    assert o.volume_m3 < 0.3 * np.pi * r * r * h  # the walls, not the envelope
    np.testing.assert_allclose(sorted(o.size_m), [0.06, 0.06, 0.08], atol=0.001)


@pytest.mark.parametrize("module, name, mesh", [
    ("graspbench.objects.decomposition", "decompose", "sheet_box"),  # CoACD on the manifold remesh
    ("graspbench.objects.decomposition", "hull_vertices", "sheet_box"),  # the hulls of CoACD's parts
    ("graspbench.objects.decomposition", "hull_vertices", "scan"),  # each body's hull, the fallback
    ("graspbench.objects.primitives", "hull_volume", "scan"),  # is the surface flat?
    ("scipy.spatial", "ConvexHull", "scan"),  # how much of its hull the surface covers
])
def test_a_bug_in_a_hull_or_coacd_call_is_raised_not_a_fallback(tmp_path, cache, monkeypatch, module, name, mesh):
    import importlib

    import coacd

    def bug(*args, **kwargs):
        raise TypeError("a bug, not bad geometry")

    def one_part(m, **kw):  # CoACD's answer for a box, at once
        return [(np.asarray(m.vertices), np.asarray(m.indices))]

    monkeypatch.setattr(coacd, "run_coacd", one_part)
    monkeypatch.setattr(importlib.import_module(module), name, bug)
    v, f = _box_with_sheet() if mesh == "sheet_box" else _box_with_touching_holes()
    path = _write(tmp_path / "set" / f"{mesh}.obj", v, f)
    with pytest.raises(TypeError, match="a bug, not bad geometry"):
        mesh_io.load_mesh_object(path)


def test_flat_non_manifold_sheet_is_rejected_naming_the_file(tmp_path, cache):
    # a square with a third face on one of its edges, all in one plane
    v = [[0, 0, 0], [0.05, 0, 0], [0.05, 0.05, 0], [0, 0.05, 0], [0.025, -0.03, 0], [0.025, 0.03, 0]]
    f = [[0, 1, 2], [0, 2, 3], [0, 1, 4], [0, 1, 5]]
    path = _write(tmp_path / "flat" / "sheet.obj", v, f)
    with pytest.raises(MeshError) as err:
        mesh_io.load_mesh_object(path)
    assert str(err.value).startswith(f"{path}: encloses no volume (flat: ") and "\n" not in str(err.value)


# ----------------------------------------------------------------------------- folders


def _mixed_folder(folder):
    import trimesh

    folder.mkdir(parents=True)
    trimesh.creation.box(extents=(0.05, 0.04, 0.03)).export(folder / "block.stl")
    trimesh.creation.cylinder(radius=0.02, height=0.06, sections=24).export(folder / "rod.ply")
    (folder / "empty.stl").write_bytes(b"")
    (folder / "flat.obj").write_text("v 0 0 0\nv 0.05 0 0\nv 0.05 0.05 0\nv 0 0.05 0\n"
                                     "f 1 2 3\nf 1 3 4\nf 1 2 4\nf 2 3 4\n")


def test_mixed_folder_loads_the_good_files_with_one_summary_warning(tmp_path, cache):
    folder = tmp_path / "mixed"
    _mixed_folder(folder)
    with pytest.warns(ObjectSetWarning) as record:
        objs = mesh_io.load_object_set(folder)
    assert sorted(objs) == ["block", "rod"]
    summary = _messages(record, ObjectSetWarning)
    assert len(summary) == 1 and "\n" not in summary[0]
    msg = summary[0]
    assert msg.startswith(f"{folder}: 2 of 4 mesh files left out: ")
    assert f"{folder / 'empty.stl'}: file is empty" in msg and f"{folder / 'flat.obj'}: encloses (almost) no volume" in msg
    assert "block" not in msg and "rod" not in msg
    with pytest.raises(MeshError) as err:
        mesh_io.load_object_set(folder, strict=True)
    assert "empty.stl" in str(err.value) and "flat.obj" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(MeshError, match="strict"):
        get_object_set(str(folder), strict=True)
    (folder / "block.stl").unlink()
    (folder / "rod.ply").unlink()
    with pytest.raises(MeshError) as err:
        mesh_io.load_object_set(folder)
    assert str(err.value).startswith(f"{folder}: no usable mesh file: ")
    assert "empty.stl: file is empty" in str(err.value) and "flat.obj" in str(err.value)


@pytest.mark.parametrize("kw, needle", [
    ({"coacd_threshold": 0.0}, "CoACD threshold must be a number in (0, 1], got 0.0"),
    ({"coacd_threshold": 1.5}, "CoACD threshold must be a number in (0, 1], got 1.5"),
    ({"max_parts": 0}, "max_parts must be an integer 1-64, got 0"),
    ({"max_parts": 65}, "max_parts must be an integer 1-64, got 65"),
    ({"max_parts": 2.5}, "max_parts must be an integer 1-64, got 2.5"),
])
def test_decomposition_keywords_are_checked(tmp_path, kw, needle):
    with pytest.raises(ObjectSetError) as err:
        mesh_io.load_object_set(tmp_path, **kw)
    assert str(err.value) == needle
    with pytest.raises(ObjectSetError):
        get_object_set(str(tmp_path), **kw)


def test_decomposition_keywords_key_the_object_cache(tmp_path, cache):
    import trimesh

    folder = tmp_path / "one"
    folder.mkdir()
    trimesh.creation.box(extents=(0.05, 0.04, 0.03)).export(folder / "block.stl")
    mesh_io.load_object_set(folder)
    mesh_io.load_object_set(folder, max_parts=4)
    mesh_io.load_object_set(folder, coacd_threshold=0.2)
    mesh_io.load_object_set(folder, max_parts=4)
    assert len(list((cache / "objects").glob("*.npz"))) == 3


def test_coacd_and_folder_progress_shown_only_when_there_is_work(tmp_path, cache, monkeypatch, capsys):
    import coacd

    def one_part(mesh, **kw):  # CoACD's answer for a box, at once
        return [(np.asarray(mesh.vertices), np.asarray(mesh.indices))]

    monkeypatch.setattr(coacd, "run_coacd", one_part)
    folder = tmp_path / "work"
    _write(folder / "sheet_box.obj", *_box_with_sheet())
    _write(folder / "plain.obj", *_box((0.03, 0.03, 0.03)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh_io.load_object_set(folder)
    err = capsys.readouterr().err
    assert "sheet_box.obj: CoACD on the manifold remesh of" in err  # a small file, yet CoACD ran
    assert "work: meshes" in err and "0/2" in err  # the folder's bar over its two files (its first frame)
    assert "plain.obj:" not in err  # a convex box needs no CoACD and is not large
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh_io.load_object_set(folder)
    assert capsys.readouterr().err == ""  # everything from the cache: no bar


def test_objects_command_strict_and_the_one_line_summary(tmp_path, cache):
    from graspbench.cli import main

    folder = tmp_path / "mixed"
    _mixed_folder(folder)
    out = subprocess.run([sys.executable, "-m", "graspbench.cli", "objects", "--set", str(folder)],
                         capture_output=True, text=True, env=dict(os.environ), timeout=120)
    assert out.returncode == 0 and "2 objects" in out.stdout
    lines = [ln for ln in out.stderr.splitlines() if "left out" in ln]
    assert len(lines) == 1 and lines[0].startswith("graspbench: warning: ")
    assert "empty.stl" in lines[0] and "flat.obj" in lines[0]
    assert main(["objects", "--set", str(folder), "--strict"]) == 2


# ----------------------------------------------------------------------------- graspability


def _curved_bar(radius=0.08, span_deg=180.0, section=0.03, n=8):
    """A banana: a bar of ``section`` square cross-section bent along an arc, as n convex parts."""
    parts = []
    for k in range(n):
        a = np.radians(-span_deg / 2 + span_deg * np.array([k, k + 1]) / n)
        pts = [[r * np.cos(x), r * np.sin(x), z] for x in a for r in (radius - section / 2, radius + section / 2)
               for z in (0.0, section)]
        parts.append(np.array(pts))
    return parts


def test_a_banana_is_graspable_across_its_bar():
    parts = _curved_bar()
    allp = np.concatenate(parts)
    footprint = allp.max(axis=0) - allp.min(axis=0)
    assert min(footprint[:2]) > GRIPPER_MAX_OPENING_M  # the old footprint test rejected it
    width, height, angle = narrowest_grasp_width(parts)
    assert width == pytest.approx(0.03, abs=0.004)
    assert 0.0 <= height <= 0.03 and 0.0 <= angle < np.pi


def test_a_100_mm_sphere_is_not_graspable():
    import trimesh

    ball = np.asarray(trimesh.creation.icosphere(subdivisions=2, radius=0.05).vertices)
    width, _, _ = narrowest_grasp_width([ball])
    assert width > GRIPPER_MAX_OPENING_M
    assert narrowest_grasp_width([ball * 0.6])[0] < GRIPPER_MAX_OPENING_M  # a 60 mm one is


def test_open_scissors_are_graspable_but_a_wide_plate_is_not():
    import trimesh

    blades = []
    for sign in (1, -1):
        b = trimesh.creation.box(extents=(0.2, 0.015, 0.006))
        b.apply_transform(trimesh.transformations.rotation_matrix(sign * np.radians(25), [0, 0, 1]))
        blades.append(np.asarray(b.vertices))
    allp = np.concatenate(blades)
    assert min((allp.max(axis=0) - allp.min(axis=0))[:2]) > GRIPPER_MAX_OPENING_M
    assert narrowest_grasp_width(blades)[0] < 0.04
    plate = np.asarray(trimesh.creation.box(extents=(0.2, 0.15, 0.006)).vertices)
    assert narrowest_grasp_width([plate])[0] == pytest.approx(0.15, abs=0.003)


def test_too_wide_object_warns_with_its_narrowest_width(tmp_path, cache):
    import trimesh

    d = tmp_path / "wide"
    d.mkdir()
    trimesh.creation.box(extents=(0.12, 0.10, 0.03)).export(d / "tray.stl")
    with pytest.warns(GraspabilityWarning, match=r"tray\.stl: narrowest width the pads can close across is 100 mm"):
        mesh_io.load_object_set(d)


def test_a_dangling_link_in_a_mesh_folder_is_left_out_with_a_word(tmp_path, cache):
    import trimesh

    folder = tmp_path / "links"
    folder.mkdir()
    trimesh.creation.box(extents=(0.05, 0.04, 0.03)).export(folder / "block.stl")
    (folder / "gone.stl").symlink_to(tmp_path / "nowhere.stl")
    (folder / "notes.txt").symlink_to(tmp_path / "nowhere.txt")  # not a mesh name: ignored
    with pytest.warns(ObjectSetWarning) as record:
        objs = mesh_io.load_object_set(folder)
    assert sorted(objs) == ["block"]
    (msg,) = _messages(record, ObjectSetWarning)
    assert msg.startswith(f"{folder}: 1 of 2 mesh files left out: ") and "gone.stl: a link to" in msg
    assert "which does not exist" in msg and "notes.txt" not in msg
    (folder / "block.stl").unlink()
    with pytest.raises(MeshError, match="gone.stl: a link to .* which does not exist"):
        mesh_io.load_object_set(folder)
