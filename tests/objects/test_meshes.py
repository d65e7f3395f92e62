"""Mesh steps that must scale: rest-pose facets, winding repair, simplification, the object cache."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from graspbench.objects import catalogue, decomposition, library, mesh_io, mesh_repair, primitives, rest_pose


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv("GRASPBENCH_CACHE", str(d))
    return d


def _reference_hull_facets(vertices, tol=5e-5, angle_tol=1.5e-3):
    """The former quadratic merge: every hull triangle compared with every facet so far."""
    hull = ConvexHull(vertices)
    eq = hull.equations
    order = np.argsort(eq[:, 2], kind="stable")
    cos_tol = np.cos(angle_tol)
    reps = np.empty((len(eq), 4))
    members: list[list[int]] = []
    for i in order:
        e = eq[i]
        k = len(members)
        if k:
            hit = np.flatnonzero((reps[:k, :3] @ e[:3] > cos_tol) & (np.abs(reps[:k, 3] - e[3]) < tol))
            if len(hit):
                members[int(hit[0])].append(int(i))
                continue
        reps[k] = e
        members.append([int(i)])
    return [(reps[k, :3] / np.linalg.norm(reps[k, :3]), np.unique(hull.simplices[m])) for k, m in enumerate(members)]


def _reference_rest_rotation(vertices, com, min_margin):
    for n, idx in _reference_hull_facets(vertices):
        m = rest_pose.facet_margin(vertices[idx], n, com)
        if m >= min_margin:
            return rest_pose.rotation_between(n, np.array([0.0, 0.0, -1.0])), m
    raise ValueError("no stable resting facet")


def _library_point_sets():
    """(points, com, min_margin) for every catalogue design and every committed part set."""
    out = []
    for spec in catalogue.BUILTIN_SPECS:
        bodies = spec.build()
        v = np.concatenate([b.vertices for b in bodies])
        vols = [primitives.mesh_volume(b.vertices, b.faces) for b in bodies]
        com = np.average([primitives.mesh_centroid(b.vertices, b.faces) for b in bodies], axis=0, weights=vols)
        out.append((v, com, 0.002))
    index = json.loads((library.ASSETS_DIR / "index.json").read_text())
    for e in index["objects"]:
        parts = library.builtin_library()[e["name"]].parts
        out.append((np.concatenate(parts), np.array(e["com_m"]), 0.001))
    return out


def test_hull_facets_and_rest_poses_match_the_former_merge_on_the_whole_library():
    for v, com, min_margin in _library_point_sets():
        new, ref = rest_pose.hull_facets(v), _reference_hull_facets(v)
        assert len(new) == len(ref)
        for (n1, i1), (n2, i2) in zip(new, ref):
            np.testing.assert_array_equal(n1, n2)
            np.testing.assert_array_equal(i1, i2)
        R1, m1 = rest_pose.rest_rotation(v, com, min_margin)
        R2, m2 = _reference_rest_rotation(v, com, min_margin)
        np.testing.assert_array_equal(R1, R2)
        assert m1 == pytest.approx(m2, abs=1e-12)
        margins = [m for _, m in rest_pose.rest_facets(v, com)]
        ref_margins = [rest_pose.facet_margin(v[i], n, com) for n, i in ref]
        np.testing.assert_allclose(margins, ref_margins, atol=1e-12)


def test_hull_facets_of_a_dense_sphere_are_its_triangles():
    # the time at 327,680 triangles (subdivision 7) is make bench's meshes section
    v, f = primitives.icosphere(5)  # 10242 vertices, every hull triangle its own facet
    v = v * 0.05
    facets = rest_pose.hull_facet_table(v)
    assert len(facets) == len(f)  # a sphere has no coplanar neighbours at this tolerance
    with pytest.raises(ValueError, match="no stable"):
        rest_pose.rest_rotation(v, np.zeros(3))  # a sphere rolls


def test_flat_facets_merge_micrometre_noise():
    v, _ = primitives.box((0.04, 0.03, 0.02))
    rng = np.random.default_rng(0)
    dense = np.concatenate([v, rng.uniform(-1, 1, (400, 3)) * [0.02, 0.015, 0.0]
                            + [0, 0, -0.01] + rng.normal(0, 1e-6, (400, 3))])
    facets = rest_pose.hull_facets(dense)
    np.testing.assert_allclose(facets[0][0], [0, 0, -1], atol=1e-3)
    bottom = dense[facets[0][1]]
    assert np.all(np.abs(bottom[:, 2] + 0.01) < 1e-5) and len(bottom) >= 4


def test_winding_repair_rejoins_flipped_faces(tmp_path, cache):
    v, f = catalogue.u_bracket_mesh()
    f = f.copy()
    rng = np.random.default_rng(1)
    flip = rng.random(len(f)) < 0.5
    f[flip] = f[flip][:, ::-1]
    fixed = mesh_repair.fix_winding(f)
    assert primitives.is_closed_manifold(fixed)
    assert abs(primitives.mesh_volume(v, fixed)) == pytest.approx(primitives.mesh_volume(*catalogue.u_bracket_mesh()))
    # a Moebius strip cannot be oriented
    n = 12
    ring = np.array([[np.cos(2 * np.pi * k / n), np.sin(2 * np.pi * k / n)] for k in range(n)])
    strip = []
    for k in range(n):
        a, b = 2 * k, 2 * k + 1
        c, d = (2 * k + 2, 2 * k + 3) if k < n - 1 else (1, 0)  # the last quad joins with a half twist
        strip += [[a, b, d], [a, d, c]]
    assert ring.shape == (n, 2) and mesh_repair.fix_winding(np.array(strip)) is None


def test_simplification_keeps_a_closed_surface_and_its_volume():
    from graspbench.running.bench import _blob_mesh

    v, f = _blob_mesh(5)
    vs, fs = decomposition.simplify_for_decomposition(v, f, 1500)
    assert len(fs) <= 1.4 * 1500
    assert primitives.is_closed_manifold(fs)
    assert primitives.mesh_volume(vs, fs) == pytest.approx(primitives.mesh_volume(v, f), rel=0.02)


def test_large_mesh_is_simplified_shows_progress_and_loads_from_the_cache(tmp_path, cache, monkeypatch, capsys):
    import coacd
    import trimesh

    from graspbench.running.bench import _blob_mesh

    monkeypatch.setattr(decomposition, "COACD_MAX_FACES", 600)
    monkeypatch.setattr(mesh_io, "LARGE_MESH_BYTES", 0)  # every file counts as large here
    v, f = _blob_mesh(4)  # 5120 triangles
    path = tmp_path / "blob.stl"
    trimesh.Trimesh(v, f, process=False).export(path)
    real, seen = coacd.run_coacd, []

    def counting(mesh, **kw):
        seen.append(len(mesh.indices))
        return real(mesh, **kw)

    monkeypatch.setattr(coacd, "run_coacd", counting)
    with warnings.catch_warnings(record=True) as first_warnings:
        warnings.simplefilter("always")
        first = mesh_io.load_mesh_object(path)
    assert len(seen) == 1 and seen[0] <= 1.4 * 600  # CoACD saw the simplified mesh
    assert len(first.parts) > 1
    assert first.volume_m3 == pytest.approx(primitives.mesh_volume(v, f), rel=1e-9)  # from the full mesh
    err = capsys.readouterr().err
    assert "blob.stl: decomposing 5120 triangles" in err and "step" in err

    def boom(*a, **k):
        raise AssertionError("should have come from the cache")

    monkeypatch.setattr(mesh_io, "_compute_object", boom)  # the cache's speed is make bench's
    with warnings.catch_warnings(record=True) as again_warnings:
        warnings.simplefilter("always")
        again = mesh_io.load_mesh_object(path, density_kg_m3=1000.0)
    assert [str(w.message) for w in again_warnings] == [str(w.message) for w in first_warnings]
    assert len(again.parts) == len(first.parts)
    for a, b in zip(first.parts, again.parts):
        np.testing.assert_array_equal(a, b)
    assert again.mass_kg == pytest.approx(2 * first.mass_kg)  # density is applied after the cache
    assert capsys.readouterr().err == ""  # nothing to show from the cache


def test_cached_object_warnings_name_the_file_being_loaded(tmp_path, cache):
    import shutil

    import trimesh

    box = trimesh.creation.box(extents=(0.05, 0.04, 0.03))
    keep = box.face_normals[:, 2] > -0.5  # an open box: repaired with a warning
    a = tmp_path / "a" / "open_box.obj"
    a.parent.mkdir()
    trimesh.Trimesh(box.vertices, box.faces[keep], process=False).export(a)
    b = tmp_path / "b" / "other_name.obj"
    b.parent.mkdir()
    shutil.copy(a, b)  # the same bytes: one cache entry
    with pytest.warns(UserWarning, match=r"a/open_box\.obj: mesh was not watertight"):
        mesh_io.load_mesh_object(a)
    with pytest.warns(UserWarning, match=r"b/other_name\.obj: mesh was not watertight") as record:
        o = mesh_io.load_mesh_object(b)
    assert not any("open_box" in str(w.message) for w in record)
    assert o.name == "other_name" and o.source == str(b)
    assert len(list((cache / "objects").glob("*.npz"))) == 1
