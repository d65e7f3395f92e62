"""The RGB-D fusion paper's pose refinement: the surface normal from the covariance of neighbouring points and the
grasp turned onto it (graspbench.trial.surface_normal)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from graspbench.policies.api import ImageGrasp
from graspbench.trial.surface_normal import surface_normal, tilt_angle, tilt_to_normal
from graspbench.trial.targets import to_world
from tests import synthetic as syn


def _inclined(normal: np.ndarray, T=None):
    """An observation of the plane through the workspace centre (on the table) with ``normal``."""
    obs = syn.make_observation((), T_world_camera=T)
    n = normal / np.linalg.norm(normal)
    p0 = np.array([syn.WS_CENTRE[0], syn.WS_CENTRE[1], syn.TABLE_Z + 0.05])
    u, v = np.meshgrid(np.arange(obs.width, dtype=float), np.arange(obs.height, dtype=float))
    rays = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(obs.K).T @ obs.T_world_camera[:3, :3].T
    o = obs.T_world_camera[:3, 3]
    depth = ((p0 - o) @ n) / (rays @ n)  # the ray parameter is the camera-frame depth (ray z = 1)
    return syn.make_observation((), T_world_camera=T, depth=depth.astype(np.float32)), n


def test_the_normal_of_the_table_and_of_an_inclined_plane():
    flat = syn.make_observation(())
    assert np.allclose(surface_normal(flat, 150, 150), [0, 0, 1], atol=1e-6)
    for normal in (np.array([0.3, 0.0, 1.0]), np.array([-0.2, 0.4, 1.0])):
        for T in (None, syn.tilted_camera(30.0)):
            obs, n = _inclined(normal, T)
            got = surface_normal(obs, 140.0, 160.0)
            assert got is not None and math.degrees(math.acos(min(1.0, got @ n))) < 0.5  # facing the camera: up


def test_the_table_behind_an_edge_is_left_out():
    """At the edge of a box top the window holds table pixels 6 cm further: the normal is the top's."""
    box = syn.Box(0.5, 0.0, 0.08, 0.08, 0.06)
    obs = syn.make_observation((box,))
    u, v = _project(obs, np.array([0.5 + 0.038, 0.0, syn.TABLE_Z + 0.06]))
    assert np.allclose(surface_normal(obs, u, v), [0, 0, 1], atol=1e-3)


def _project(obs, p):
    from graspbench.observation import project

    u, v, _ = project(obs.K, obs.T_world_camera, p)[0]
    return float(u), float(v)


def test_no_normal_without_enough_readings():
    obs = syn.make_observation(())
    depth = obs.depth.copy()
    depth[100:200, 100:200] = 0.0
    assert surface_normal(replace(obs, depth=depth), 150, 150) is None
    assert surface_normal(obs, -5, 150) is None


def test_a_grasp_turned_onto_the_normal_keeps_its_depth_and_closing_axis():
    obs, n = _inclined(np.array([0.5, 0.0, 1.0]))  # 26.6 deg from vertical, 5 cm above the table
    target = to_world(ImageGrasp(150.0, 150.0, 0.3, 30.0, 0.8), obs)
    tilted = tilt_to_normal(target, n, math.radians(45), syn.TABLE_Z)
    R = tilted.R_world_tcp
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) == pytest.approx(1.0)
    assert np.allclose(R[:, 2], -n, atol=1e-9)  # approaches against the normal
    assert tilt_angle(R) == pytest.approx(math.atan(0.5)) and tilt_angle(target.R_world_tcp) == pytest.approx(0.0)
    x0 = target.R_world_tcp[:, 0]  # the closing axis turned with the jaw: the least turn that makes it tangent
    expect = x0 - (x0 @ R[:, 2]) * R[:, 2]
    assert R[:, 0] @ n == pytest.approx(0.0, abs=1e-9) and np.allclose(R[:, 0], expect / np.linalg.norm(expect), atol=0.05)
    pivot = np.array([*target.position[:2], target.surface_z])
    depth_in = pivot[2] - target.position[2]
    assert np.allclose(tilted.position, pivot + depth_in * R[:, 2], atol=1e-9)  # as deep along the new approach
    assert (tilted.width_m, tilted.quality, tilted.surface_z) == (target.width_m, target.quality, target.surface_z)
    capped = tilt_to_normal(target, n, math.radians(10), syn.TABLE_Z)
    assert tilt_angle(capped.R_world_tcp) == pytest.approx(math.radians(10))
    assert tilt_to_normal(target, np.array([0.0, 0.0, 1.0]), 1.0, syn.TABLE_Z) is target  # vertical: unchanged
    near = np.array([math.sin(math.radians(4)), 0.0, math.cos(math.radians(4))])
    assert tilt_to_normal(target, near, 1.0, syn.TABLE_Z) is target  # within 5 deg: taken as vertical
    assert tilt_to_normal(target, n, 0.0, syn.TABLE_Z) is target  # a cap of 0: the top-down grasp


def test_a_tilted_jaw_backs_off_rather_than_reach_into_the_table():
    """A grasp 2 cm above the table turned by 30 deg: its lower pad would dip below the table at
    the top-down depth; the target backs off along the approach until every pad corner clears it."""
    from graspbench.gripper_spec import DEFAULT_GRIPPER
    from graspbench.params import TABLE_CLEARANCE_M
    from graspbench.trial.surface_normal import _pad_corners_z

    obs = syn.make_observation((syn.Box(0.5, 0.0, 0.08, 0.08, 0.02),))
    target = to_world(ImageGrasp(150.0, 150.0, 0.0, 60.0, 0.8), obs)
    n = np.array([math.sin(math.radians(30)), 0.0, math.cos(math.radians(30))])  # tilts the closing axis
    plain = tilt_to_normal(target, n, math.radians(30), -10.0)  # a table far below: no back-off
    assert min(_pad_corners_z(plain.position, plain.R_world_tcp, target.width_m, DEFAULT_GRIPPER)) < syn.TABLE_Z
    tilted = tilt_to_normal(target, n, math.radians(30), syn.TABLE_Z)
    lowest = min(_pad_corners_z(tilted.position, tilted.R_world_tcp, target.width_m, DEFAULT_GRIPPER))
    assert lowest == pytest.approx(syn.TABLE_Z + TABLE_CLEARANCE_M)
    back = tilted.position - plain.position  # along the approach, backwards
    assert np.allclose(back / np.linalg.norm(back), -tilted.R_world_tcp[:, 2], atol=1e-9)
