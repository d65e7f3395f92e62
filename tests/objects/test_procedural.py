"""Procedural objects: determinism, sizes in the gripper's range, convex and non-convex kinds, the
``procedural:N:SEED`` object set through get_object_set, suites and the CLI, settled scenes."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy.spatial import ConvexHull

from graspbench.objects import procedural
from graspbench.objects.library import get_object_set
from graspbench.objects.mesh_io import MIN_EXTENT_M, MIN_INERTIA_KG_M2, MIN_MASS_KG
from graspbench.objects.model import CATEGORIES, MAX_PART_VERTICES, MAX_PARTS, ObjectSetError
from graspbench.objects.rest_pose import support_margin


def _bytes(ob) -> bytes:
    return b"".join(p.tobytes() for p in ob.parts)


def _union_volume(parts, n_points: int = 40_000, seed: int = 0) -> float:
    """Monte Carlo volume (m^3) of the union of convex parts, from points in their bounding box."""
    allp = np.concatenate(parts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    pts = np.random.default_rng(seed).uniform(lo, hi, size=(n_points, 3))
    inside = np.zeros(n_points, dtype=bool)
    for p in parts:
        eq = ConvexHull(p).equations
        inside |= np.all(pts @ eq[:, :3].T + eq[:, 3] <= 1e-12, axis=1)
    return float(inside.mean() * np.prod(hi - lo))


def _com_and_inertia_per_density(parts) -> tuple[np.ndarray, float]:
    """Centre of mass (m) and smallest principal moment (m^5) of the parts as solids of unit density,
    from their hulls' tetrahedra (parts touch but do not overlap much)."""
    vol, first, second = 0.0, np.zeros(3), np.zeros((3, 3))
    for p in parts:
        hull = ConvexHull(p)
        c = p.mean(axis=0)
        for s in hull.simplices:
            a, b, d = p[s] - c
            v = abs(np.dot(a, np.cross(b, d))) / 6.0
            pts = np.array([c, c + a, c + b, c + d])
            m = pts.mean(axis=0)
            cov = (np.einsum("ij,ik->jk", pts - m, pts - m) / 20.0) + np.outer(m, m)  # E[x x^T] of a tet
            vol += v
            first += v * m
            second += v * cov
    com = first / vol
    second -= vol * np.outer(com, com)
    inertia = np.trace(second) * np.eye(3) - second
    return com, float(np.linalg.eigvalsh(inertia).min())


@pytest.fixture(scope="module")
def set32():
    return procedural.generate_objects(32, 0)


# ----------------------------------------------------------------------------- determinism


def test_same_seed_gives_byte_identical_objects_and_a_shorter_set_is_a_prefix():
    big = procedural.generate_objects(10, 7)
    assert list(big) == [f"proc-{i:05d}" for i in range(10)]
    procedural.generate_object.cache_clear()  # regenerate, not recall
    small = procedural.generate_objects(4, 7)
    assert list(small) == list(big)[:4]
    for name, ob in small.items():
        other = big[name]
        assert ob is not other
        assert _bytes(ob) == _bytes(other) and ob.source == other.source
        assert (ob.mass_kg, ob.friction, ob.size_m, ob.rgba, ob.category) == (
            other.mass_kg, other.friction, other.size_m, other.rgba, other.category)
    another = procedural.generate_objects(4, 8)
    assert all(_bytes(another[n]) != _bytes(small[n]) for n in small)


def test_a_coacd_object_is_byte_identical_from_a_cold_cache(tmp_path, monkeypatch):
    # the first star of a set goes through CoACD: twice from empty caches, same micrometres
    index = next(i for i in range(64) if procedural.object_kind(procedural.generate_object(5, i)) == "star")
    runs = []
    for k in range(2):
        monkeypatch.setenv("GRASPBENCH_CACHE", str(tmp_path / f"cache{k}"))
        procedural.generate_object.cache_clear()
        runs.append(procedural.generate_object(5, index))
        assert any((tmp_path / f"cache{k}" / "coacd").iterdir())  # it really ran CoACD
    procedural.generate_object.cache_clear()
    assert len(runs[0].parts) > 1 and _bytes(runs[0]) == _bytes(runs[1])


# ----------------------------------------------------------------------------- geometry


def test_every_object_fits_the_gripper_and_the_library_rules(set32):
    for ob in set32.values():
        sx, sy, sz = ob.size_m
        # graspable: the narrower horizontal side lies inside the 0.085 m stroke, with clearance
        assert 0.01 <= min(sx, sy) <= 0.0705, ob.name
        assert 0.03 <= max(ob.size_m) <= 0.15 and sz >= 0.015, ob.name
        assert 0.02 <= ob.mass_kg <= 1.0 and 0.5 <= ob.friction <= 1.0, ob.name
        assert ob.category in CATEGORIES
        assert len(ob.parts) <= MAX_PARTS and all(len(p) <= MAX_PART_VERTICES for p in ob.parts)
        assert min(ob.size_m) >= MIN_EXTENT_M and ob.mass_kg >= MIN_MASS_KG
        com, inertia_m5 = _com_and_inertia_per_density(ob.parts)
        assert ob.mass_kg / ob.volume_m3 * inertia_m5 >= MIN_INERTIA_KG_M2
        # the object frame: centred on the parts' box, resting on its lowest vertices, stably
        allp = np.concatenate(ob.parts)
        assert np.allclose(allp.min(axis=0) + allp.max(axis=0), 0.0, atol=2e-6)
        assert support_margin(ob.parts, com) >= 0.001, ob.name
        assert ob.mass_kg == pytest.approx(procedural.DEFAULT_DENSITY_KG_M3 * ob.volume_m3, rel=1e-3)


def test_a_set_holds_convex_and_non_convex_kinds(set32):
    kinds = {procedural.object_kind(o) for o in set32.values()}
    assert kinds & set(procedural.CONVEX_KINDS) and kinds & set(procedural.NONCONVEX_KINDS)
    assert len(kinds) >= 7  # the families are all drawn, not one or two
    for ob in set32.values():
        if procedural.object_kind(ob) in procedural.CONVEX_KINDS:
            assert len(ob.parts) == 1
            assert ob.part_volumes_m3[0] == pytest.approx(ob.volume_m3, rel=1e-3)  # the part is the solid


def test_non_convex_objects_have_several_parts_whose_union_is_the_solid(set32):
    nonconvex = [o for o in set32.values() if procedural.object_kind(o) in procedural.NONCONVEX_KINDS]
    coacd = {"bent_bar", "star"}
    assert {procedural.object_kind(o) for o in nonconvex} & coacd  # some really went through CoACD
    for ob in nonconvex:
        assert len(ob.parts) > 1, ob.name
        hull_all = ConvexHull(np.concatenate(ob.parts)).volume
        assert hull_all > 1.1 * ob.volume_m3, ob.name  # really not convex
        union = _union_volume(ob.parts)
        tol = 0.08 if procedural.object_kind(ob) in coacd else 0.03
        assert union == pytest.approx(ob.volume_m3, rel=tol), (ob.name, union / ob.volume_m3)


# ----------------------------------------------------------------------------- as an object set


def test_the_procedural_spelling_resolves_through_get_object_set():
    objs = get_object_set("procedural:5:2")
    assert list(objs) == [f"proc-{i:05d}" for i in range(5)]
    direct = procedural.generate_objects(5, 2)
    assert all(_bytes(objs[n]) == _bytes(direct[n]) for n in objs)
    heavy = get_object_set("procedural:5:2", density_kg_m3=1000.0)
    for n, ob in heavy.items():
        assert ob.mass_kg == pytest.approx(1000.0 * objs[n].volume_m3) and _bytes(ob) == _bytes(objs[n])


@pytest.mark.parametrize("name", [
    "procedural", "procedural:", "procedural:8", "procedural:0:1", "procedural:10001:0", "procedural:8:-1",
    "procedural:a:b", "procedural:8:0:1", "procedural:8.5:0", "proc:8:0", "nonsense",
])
def test_a_bad_spelling_is_a_one_line_error_naming_the_valid_forms(name):
    with pytest.raises(ObjectSetError) as info:
        get_object_set(name)
    msg = str(info.value)
    assert len(msg.splitlines()) == 1 and repr(name) in msg
    assert "'builtin'" in msg and "'procedural:N:SEED'" in msg and "directory of mesh files" in msg


def test_a_scale_is_refused_for_a_procedural_set():
    with pytest.raises(ObjectSetError, match="mesh folders only"):
        get_object_set("procedural:4:0", scale=0.001)


def test_a_suite_with_a_procedural_set_loads_and_its_scene_settles(tmp_path):
    from graspbench.world.scene import build_world
    from graspbench.world.settle import check_valid
    from graspbench.world.suite import SuiteError, load_suite

    path = tmp_path / "proc.toml"
    path.write_text('[suite]\nname = "proc"\n[scene]\nobject_set = "procedural:12:3"\nn_objects = 3\n')
    suite = load_suite(str(path))
    assert suite.scene.object_set == "procedural:12:3"
    world = build_world(suite.scene, 0)
    ok, why = check_valid(world)
    assert ok, why
    assert len(world.objects) == 3 and all(o.model.name.startswith("proc-") for o in world.objects)
    for o in world.objects:  # set down upright, still upright after settling
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, world.data.qpos[o.qpos_adr + 3: o.qpos_adr + 7])
        assert R[8] > np.cos(np.radians(3.0)), o.model.name
    path.write_text('[suite]\nname = "proc"\n[scene]\nobject_set = "procedural:12"\n')
    with pytest.raises(SuiteError, match=r"scene\.object_set.*'procedural:N:SEED'"):
        load_suite(str(path))


def test_every_object_of_a_set_rests_stably_alone_on_the_table(set32):
    from graspbench.world.spec import SceneSpec
    from graspbench.world.scene import build_world
    from graspbench.world.settle import check_valid

    for name in list(set32)[:16]:
        world = build_world(SceneSpec(object_set="procedural:32:0", object_names=(name,)), 0)
        ok, why = check_valid(world)
        assert ok and world.layout_tries == 1, (name, why)
        R = np.zeros(9)
        o = world.objects[0]
        mujoco.mju_quat2Mat(R, world.data.qpos[o.qpos_adr + 3: o.qpos_adr + 7])
        assert R[8] > np.cos(np.radians(3.0)), name  # it did not tip onto another face


def test_the_objects_command_lists_a_procedural_set(capsys):
    import json

    from graspbench.cli import main

    assert main(["objects", "--set", "procedural:8:0", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in rows] == [f"proc-{i:05d}" for i in range(8)]
    assert main(["objects", "--set", "procedural:8"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "procedural:N:SEED" in err
