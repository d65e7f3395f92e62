"""The procedural catalogue of the built-in object library: one builder per object.

Each :class:`ObjectSpec` builds its object from the primitives of :mod:`graspbench.objects.primitives`
in a design frame (z up, m) and carries its physical constants. ``graspbench
build-assets`` (:mod:`graspbench.objects.asset_build`) turns the catalogue into the committed
``assets/objects/`` files; loading the library never runs these builders.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from graspbench.objects.primitives import (
    Mesh,
    arc_path,
    box,
    chamfered_box,
    circle,
    convex_hull_mesh,
    cylinder,
    ellipse,
    extrude,
    extrude_xz,
    radial_blob,
    ray_exit_ellipsoid,
    revolve,
    scale,
    superellipsoid_radius,
    sweep,
    transform,
)
from graspbench.transforms import rot_x, rot_y



@dataclass(frozen=True)
class Body:
    """One closed, non-self-intersecting component of a built-in object (design frame, m).

    ``convex`` bodies become one convex hull; others go through CoACD with at most
    ``max_parts`` parts. Bodies of one object may touch or overlap by at most about a millimetre
    (a mug's handle ends sit 1-2 mm inside the wall); the object's volume is their sum.
    """

    vertices: np.ndarray
    faces: np.ndarray
    convex: bool
    max_parts: int = 1


@dataclass(frozen=True)
class ObjectSpec:
    """Design of one built-in object: geometry builder plus physical constants.

    ``density_kg_m3`` is an effective density: closed bottles, cans and boxes are modelled as
    solids, so their density is (contents + shell) mass over enclosed volume. Cups, bowls and the
    plate keep their cavity in the mesh and use the real material density.
    """

    name: str
    category: str
    density_kg_m3: float
    friction: float
    rgba: tuple[float, float, float, float]
    build: Callable[[], list[Body]]
    coacd_threshold: float = 0.05


def _convex(mesh: Mesh) -> Body:
    return Body(mesh[0], mesh[1], convex=True)


def _concave(mesh: Mesh, max_parts: int) -> Body:
    return Body(mesh[0], mesh[1], convex=False, max_parts=max_parts)


def _revolved(profile: list[tuple[float, float]], sections: int = 20, offset: float = 0.0) -> Mesh:
    return revolve(np.array(profile, dtype=np.float64), sections, offset)


# --- boxes


def _milk_carton() -> list[Body]:
    # gable-top 1 l carton, side profile in x-z, 66 x 66 mm footprint, fin on the ridge
    w, h, apex, fin_w, fin_h = 0.066, 0.160, 0.185, 0.006, 0.012
    slope = (apex - h) / (0.5 * w)
    fz = apex - slope * 0.5 * fin_w  # roof height where the fin starts
    prof = np.array([
        (-w / 2, 0.0), (w / 2, 0.0), (w / 2, h), (fin_w / 2, fz), (fin_w / 2, apex + fin_h),
        (-fin_w / 2, apex + fin_h), (-fin_w / 2, fz), (-w / 2, h),
    ])
    return [_concave(extrude_xz(prof, w), 3)]


def _cereal_box() -> list[Body]:
    return [_convex(box((0.14, 0.05, 0.20)))]


def _juice_box() -> list[Body]:
    return [_convex(chamfered_box((0.063, 0.040, 0.105), 0.003))]


def _cube_40() -> list[Body]:
    return [_convex(chamfered_box((0.04, 0.04, 0.04), 0.002))]


def _cube_60() -> list[Body]:
    return [_convex(chamfered_box((0.06, 0.06, 0.06), 0.003))]


def _tea_box() -> list[Body]:
    return [_convex(chamfered_box((0.125, 0.065, 0.07), 0.002))]


def _matchbox() -> list[Body]:
    return [_convex(box((0.06, 0.04, 0.02)))]


# --- bottles


def _water_bottle() -> list[Body]:
    prof = [(0, 0), (0.029, 0), (0.0325, 0.004), (0.0325, 0.145), (0.029, 0.160), (0.020, 0.175),
            (0.0135, 0.182), (0.0135, 0.192), (0.0155, 0.192), (0.0155, 0.212), (0, 0.212)]
    return [_concave(_revolved(prof), 5)]


def _spray_bottle() -> list[Body]:
    prof = [(0, 0), (0.027, 0), (0.030, 0.004), (0.030, 0.140), (0.024, 0.152), (0.012, 0.158),
            (0.012, 0.175), (0, 0.175)]
    body = _revolved(prof)
    head = transform(box((0.065, 0.028, 0.030)), t=(0.0125, 0.0, 0.190))  # z 0.175..0.205
    trigger = transform(box((0.010, 0.016, 0.020)), t=(0.035, 0.0, 0.165))  # hangs below nozzle
    return [_concave(body, 4), _convex(head), _convex(trigger)]


def _ketchup_bottle() -> list[Body]:
    prof = [(0, 0), (0.030, 0), (0.035, 0.010), (0.035, 0.130), (0.030, 0.150), (0.018, 0.160),
            (0.018, 0.190), (0, 0.190)]
    return [_concave(scale(_revolved(prof), (1.0, 0.7, 1.0)), 4)]


def _shampoo_bottle() -> list[Body]:
    prof = [(0, 0), (0.030, 0), (0.0325, 0.006), (0.0325, 0.150), (0.028, 0.158), (0.012, 0.162),
            (0.012, 0.165), (0.016, 0.165), (0.016, 0.185), (0, 0.185)]
    return [_concave(scale(_revolved(prof), (1.0, 0.55, 1.0)), 4)]


def _pill_bottle() -> list[Body]:
    prof = [(0, 0), (0.019, 0), (0.020, 0.002), (0.020, 0.060), (0.0215, 0.060), (0.0215, 0.078),
            (0, 0.078)]
    return [_concave(_revolved(prof), 3)]


def _beer_bottle() -> list[Body]:
    prof = [(0, 0), (0.027, 0), (0.030, 0.004), (0.030, 0.135), (0.027, 0.155), (0.016, 0.175),
            (0.0125, 0.195), (0.0125, 0.222), (0.0140, 0.222), (0.0140, 0.230), (0, 0.230)]
    return [_concave(_revolved(prof), 5)]


# --- cans (convex: 4 rings x 16 sections = 64 hull vertices)


def _can(r: float, h: float, bevel_r: float, bevel_h: float, top_r: float, top_h: float) -> list[Body]:
    prof = [(0, 0), (r - bevel_r, 0), (r, bevel_h), (r, h - top_h), (top_r, h), (0, h)]
    return [_convex(_revolved(prof, 16))]


def _soda_can() -> list[Body]:
    return _can(0.033, 0.122, 0.008, 0.010, 0.027, 0.014)


def _tall_can() -> list[Body]:
    return _can(0.0265, 0.134, 0.0055, 0.008, 0.0225, 0.009)


def _food_can() -> list[Body]:
    return _can(0.034, 0.110, 0.003, 0.004, 0.031, 0.004)


def _tuna_can() -> list[Body]:
    return _can(0.034, 0.035, 0.002, 0.003, 0.032, 0.003)


def _spray_can() -> list[Body]:
    prof = [(0, 0), (0.023, 0), (0.026, 0.005), (0.026, 0.160), (0.020, 0.172), (0.011, 0.178),
            (0.011, 0.186), (0.007, 0.186), (0.007, 0.196), (0, 0.196)]
    return [_concave(_revolved(prof), 4)]


# --- cups (cavity kept in the mesh)


def _cup_handle(x_wall: float, z_top: float, z_bot: float, reach: float, half_t: float, half_w: float) -> Mesh:
    """D-shaped handle in the x-z plane: ends at x = ``x_wall`` inside the cup wall (m)."""
    zc, rz = 0.5 * (z_top + z_bot), 0.5 * (z_top - z_bot)
    arc = arc_path((x_wall + 0.002, zc), (reach, rz), 0.5 * np.pi, -0.5 * np.pi, 15)
    pts2 = np.concatenate([[(x_wall, z_top)], arc, [(x_wall, z_bot)]])
    path = np.column_stack([pts2[:, 0], np.zeros(len(pts2)), pts2[:, 1]])
    # path runs clockwise in the x-z plane seen from -y; binormal -y keeps the section upright
    return sweep(path, ellipse(half_t, half_w, 10), binormal=(0.0, -1.0, 0.0))


def _mug() -> list[Body]:
    prof = [(0, 0), (0.032, 0), (0.034, 0.002), (0.034, 0.090), (0.030, 0.090), (0.030, 0.007),
            (0, 0.007)]
    handle = _cup_handle(0.0320, 0.075, 0.022, 0.022, 0.0045, 0.006)
    return [_concave(_revolved(prof, 24), 9), _concave(handle, 3)]


def _paper_cup() -> list[Body]:
    prof = [(0, 0), (0.0265, 0), (0.0350, 0.092), (0.0330, 0.092), (0.0246, 0.004), (0, 0.004)]
    return [_concave(_revolved(prof, 24), 12)]


def _espresso_cup() -> list[Body]:
    prof = [(0, 0), (0.025, 0), (0.030, 0.006), (0.030, 0.060), (0.026, 0.060), (0.026, 0.008),
            (0, 0.008)]
    handle = _cup_handle(0.0285, 0.050, 0.022, 0.015, 0.003, 0.0045)
    return [_concave(_revolved(prof, 24), 9), _concave(handle, 3)]


def _drinking_glass() -> list[Body]:
    prof = [(0, 0), (0.028, 0), (0.029, 0.002), (0.034, 0.110), (0.031, 0.110), (0.0265, 0.012),
            (0, 0.012)]
    return [_concave(_revolved(prof, 24), 12)]


# --- tools (long objects are designed along x, lying on a flat of their cross-section)


def _ballpoint_pen() -> list[Body]:
    R = 0.0155 / (2 * np.cos(np.pi / 6))  # hexagon, 15.5 mm across flats
    prof = [(0, 0), (0.0008, 0.0005), (R, 0.022), (R, 0.135), (0.007, 0.142), (0, 0.143)]
    return [_convex(transform(_revolved(prof, 6, np.pi / 6), R=rot_y(np.pi / 2)))]


def _screwdriver() -> list[Body]:
    prof = [(0, 0), (0.010, 0), (0.0135, 0.005), (0.0135, 0.085), (0.011, 0.092), (0.005, 0.097),
            (0.003, 0.100), (0.003, 0.175), (0.0012, 0.182), (0, 0.1825)]
    return [_concave(transform(_revolved(prof, 8, np.pi / 8), R=rot_y(np.pi / 2)), 4)]


def _pliers() -> list[Body]:
    outline = np.array([
        (0.085, 0.003), (0.085, -0.003), (0.050, -0.008), (0.030, -0.0125), (0.015, -0.011),
        (-0.085, -0.030), (-0.085, -0.018), (0.004, -0.0035), (0.004, 0.0035), (-0.085, 0.018),
        (-0.085, 0.030), (0.015, 0.011), (0.030, 0.0125), (0.050, 0.008),
    ])
    return [_concave(extrude(outline, 0.015), 6)]


def _wrench() -> list[Body]:
    c1, R1, c2, R2, hw, slot = 0.062, 0.017, -0.065, 0.0125, 0.007, 0.006
    a_slot = np.arcsin(slot / R1)
    a_h1 = np.arcsin(hw / R1)
    a_h2 = np.arcsin(hw / R2)
    top = arc_path((c1, 0.0), (R1, R1), a_slot, np.pi - a_h1, 12)
    box_end = arc_path((c2, 0.0), (R2, R2), a_h2, 2 * np.pi - a_h2, 16)
    bottom = arc_path((c1, 0.0), (R1, R1), np.pi + a_h1, 2 * np.pi - a_slot, 12)
    slot_pts = np.array([(c1 - 0.004, -slot), (c1 - 0.004, slot)])  # bottom of the jaw opening
    outline = np.concatenate([top, box_end, bottom, slot_pts])
    return [_concave(extrude(outline, 0.015), 6)]


def _hammer() -> list[Body]:
    head = transform(box((0.025, 0.070, 0.025)), t=(0.0975, 0.0, 0.0))  # x 0.085..0.11
    handle = transform(box((0.185, 0.024, 0.018)), t=(-0.0075, 0.0, 0.0))  # x -0.1..0.085
    return [_convex(head), _convex(handle)]


def _marker() -> list[Body]:
    prof = [(0, 0), (0.004, 0), (0.009, 0.010), (0.0095, 0.020), (0.0095, 0.130), (0.008, 0.135),
            (0, 0.135)]
    return [_convex(transform(_revolved(prof, 8, np.pi / 8), R=rot_y(np.pi / 2)))]


def _tape_measure() -> list[Body]:
    return [_convex(chamfered_box((0.065, 0.032, 0.065), 0.008))]


# --- toys


def _toy_duck() -> list[Body]:
    body_c, body_r = np.array([0.0, 0.0, 0.024]), np.array([0.040, 0.030, 0.024])
    head_c, head_r = np.array([0.022, 0.0, 0.058]), np.array([0.019, 0.019, 0.019])
    p = np.array([0.015, 0.0, 0.042])  # inside body and head: the union is star-shaped about p
    z_floor = 0.004
    beak_dir = np.array([1.0, 0.0, 0.35]) / np.linalg.norm([1.0, 0.0, 0.35])
    tail_dir = np.array([-1.0, 0.0, 0.25]) / np.linalg.norm([-1.0, 0.0, 0.25])

    def radius(d: np.ndarray) -> np.ndarray:
        r = np.maximum(ray_exit_ellipsoid(d, p, body_c, body_r), ray_exit_ellipsoid(d, p, head_c, head_r))
        with np.errstate(divide="ignore"):
            floor = np.where(d[:, 2] < 0, (p[2] - z_floor) / np.maximum(-d[:, 2], 1e-12), np.inf)
        r = np.minimum(r, floor)
        beak = 0.012 * np.exp(-((1 - d @ beak_dir) / 0.03))
        tail = 0.010 * np.exp(-((1 - d @ tail_dir) / 0.04))
        return r + beak + tail

    return [_concave(radial_blob(radius, tuple(p), 3), 4)]


def _banana() -> list[Body]:
    n, rc, half_angle, r = 25, 0.12, np.radians(36), 0.018
    t = np.linspace(0.0, 1.0, n)
    a = -half_angle + 2 * half_angle * t
    s = 0.22 + 0.78 * np.sin(np.pi * t) ** 0.6
    section = circle(r, 5, np.pi / 2)  # pentagon, vertex up: flat bottom edge
    z = s * r * np.cos(np.pi / 5)  # lift each section so its bottom edge is on z = 0
    path = np.column_stack([rc * np.sin(a), rc * np.cos(a), z])
    # section axes: u = b x tangent (in-plane), v = +z; bottoms stay coplanar
    return [_concave(sweep(path, section, binormal=(0.0, 0.0, 1.0), scales=s), 5)]


def _arch_block() -> list[Body]:
    arc = arc_path((0.0, 0.0), (0.02, 0.02), np.pi, 0.0, 13)
    prof = np.concatenate([[(-0.04, 0.0)], arc, [(0.04, 0.0), (0.04, 0.04), (-0.04, 0.04)]])
    return [_concave(extrude_xz(prof, 0.04), 6)]


def _toy_star() -> list[Body]:
    k = np.arange(10)
    rad = np.where(k % 2 == 0, 0.035, 0.015)
    ang = np.pi / 2 + k * np.pi / 5
    outline = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    return [_concave(extrude(outline, 0.025), 6)]


def _toy_brick() -> list[Body]:
    bodies = [_convex(transform(box((0.0638, 0.0318, 0.0192)), t=(0, 0, 0.0096)))]
    for x in (-0.024, -0.008, 0.008, 0.024):
        for y in (-0.008, 0.008):
            bodies.append(_convex(transform(cylinder(0.0047, 0.0045, 12), t=(x, y, 0.0192))))
    return bodies


def _toy_cylinder() -> list[Body]:
    return [_convex(cylinder(0.02, 0.06, 20))]


def _block_long() -> list[Body]:
    return [_convex(chamfered_box((0.12, 0.03, 0.03), 0.002))]


def _triangle_block() -> list[Body]:
    return [_convex(extrude_xz(np.array([(-0.03, 0.0), (0.03, 0.0), (0.0, 0.052)]), 0.03))]


def _toy_car() -> list[Body]:
    prof = np.array([(-0.05, 0.006), (0.05, 0.006), (0.05, 0.020), (0.022, 0.023), (0.012, 0.036),
                     (-0.025, 0.036), (-0.035, 0.024), (-0.05, 0.023)])
    bodies = [_concave(extrude_xz(prof, 0.035), 3)]
    wheel = transform(cylinder(0.009, 0.007, 12, np.radians(15)), R=rot_x(np.pi / 2))  # along -y
    for x in (-0.032, 0.032):
        bodies.append(_convex(transform(wheel, t=(x, 0.0245, 0.009))))  # y 0.0175..0.0245
        bodies.append(_convex(transform(wheel, t=(x, -0.0175, 0.009))))  # y -0.0245..-0.0175
    return bodies


# --- other


def _plate() -> list[Body]:
    # oval plate 160 x 70 mm, 20 mm tall at the rim (round design squeezed along y)
    prof = [(0, 0), (0.050, 0), (0.080, 0.018), (0.080, 0.020), (0.076, 0.020), (0.049, 0.0045),
            (0, 0.0045)]
    return [_concave(scale(_revolved(prof, 28), (1.0, 0.4375, 1.0)), 12)]


def _tape_roll() -> list[Body]:
    prof = [(0.019, 0.0), (0.033, 0.0), (0.033, 0.025), (0.019, 0.025)]
    return [_concave(_revolved(prof, 20), 10)]


def _bowl() -> list[Body]:
    prof = [(0, 0), (0.022, 0), (0.022, 0.004), (0.031, 0.016), (0.035, 0.040), (0.032, 0.040),
            (0.028, 0.018), (0.019, 0.008), (0, 0.008)]
    return [_concave(_revolved(prof, 24), 12)]


def _l_bracket() -> list[Body]:
    prof = np.array([(0, 0), (0.08, 0), (0.08, 0.005), (0.005, 0.005), (0.005, 0.05), (0, 0.05)])
    return [_concave(extrude_xz(prof, 0.03), 3)]


def u_bracket_mesh() -> Mesh:
    """Open-top steel channel, 50 x 40 x 30 mm, 4 mm walls (also a small CoACD test mesh)."""
    prof = np.array([(0, 0), (0.05, 0), (0.05, 0.03), (0.046, 0.03), (0.046, 0.004),
                     (0.004, 0.004), (0.004, 0.03), (0, 0.03)])
    return extrude_xz(prof, 0.04)


def _u_bracket() -> list[Body]:
    return [_concave(u_bracket_mesh(), 4)]


def _apple() -> list[Body]:
    prof = [(0, 0), (0.012, 0), (0.028, 0.010), (0.035, 0.032), (0.031, 0.055), (0.015, 0.066),
            (0, 0.067)]
    return [_convex(_revolved(prof, 12))]


def _pear() -> list[Body]:
    prof = [(0, 0), (0.012, 0), (0.026, 0.008), (0.032, 0.026), (0.028, 0.045), (0.019, 0.060),
            (0.016, 0.075), (0.012, 0.088), (0, 0.092)]
    return [_concave(_revolved(prof, 16), 3)]


def _soap_bar() -> list[Body]:
    def radius(d: np.ndarray) -> np.ndarray:
        r = superellipsoid_radius(d, (0.045, 0.028, 0.02), 3.0)
        with np.errstate(divide="ignore"):
            cap = 0.013 / np.maximum(np.abs(d[:, 2]), 1e-12)
        return np.minimum(r, cap)

    # the radially mapped tessellation dents slightly at the slab creases: keep its hull
    return [_convex(convex_hull_mesh(radial_blob(radius, (0, 0, 0), 2)[0]))]


def _rgb(r: int, g: int, b: int, a: float = 1.0) -> tuple[float, float, float, float]:
    return (round(r / 255, 3), round(g / 255, 3), round(b / 255, 3), a)


BUILTIN_SPECS: tuple[ObjectSpec, ...] = (
    # box
    ObjectSpec("milk_carton", "box", 600.0, 0.6, _rgb(235, 235, 225), _milk_carton),
    ObjectSpec("cereal_box", "box", 150.0, 0.6, _rgb(220, 160, 40), _cereal_box),
    ObjectSpec("juice_box", "box", 950.0, 0.6, _rgb(250, 140, 30), _juice_box),
    ObjectSpec("cube_40mm", "box", 600.0, 0.7, _rgb(200, 50, 50), _cube_40),
    ObjectSpec("cube_60mm", "box", 400.0, 0.7, _rgb(50, 110, 200), _cube_60),
    ObjectSpec("tea_box", "box", 200.0, 0.6, _rgb(40, 130, 80), _tea_box),
    ObjectSpec("matchbox", "box", 500.0, 0.6, _rgb(200, 60, 40), _matchbox),
    # bottle
    ObjectSpec("water_bottle", "bottle", 700.0, 0.5, _rgb(150, 200, 240, 0.8), _water_bottle),
    ObjectSpec("spray_bottle", "bottle", 600.0, 0.6, _rgb(90, 180, 220), _spray_bottle),
    ObjectSpec("ketchup_bottle", "bottle", 600.0, 0.6, _rgb(190, 30, 30), _ketchup_bottle),
    ObjectSpec("shampoo_bottle", "bottle", 650.0, 0.5, _rgb(240, 200, 220), _shampoo_bottle),
    ObjectSpec("pill_bottle", "bottle", 350.0, 0.6, _rgb(230, 140, 40), _pill_bottle),
    ObjectSpec("beer_bottle", "bottle", 1000.0, 0.5, _rgb(110, 70, 20), _beer_bottle),
    # can
    ObjectSpec("soda_can", "can", 850.0, 0.5, _rgb(200, 20, 30), _soda_can),
    ObjectSpec("tall_can", "can", 850.0, 0.5, _rgb(30, 60, 160), _tall_can),
    ObjectSpec("food_can", "can", 1000.0, 0.5, _rgb(190, 190, 195), _food_can),
    ObjectSpec("tuna_can", "can", 1100.0, 0.5, _rgb(60, 120, 180), _tuna_can),
    ObjectSpec("spray_can", "can", 500.0, 0.5, _rgb(240, 240, 240), _spray_can),
    # cup
    ObjectSpec("mug", "cup", 2300.0, 0.6, _rgb(245, 245, 240), _mug, 0.03),
    ObjectSpec("paper_cup", "cup", 900.0, 0.6, _rgb(250, 250, 250), _paper_cup, 0.03),
    ObjectSpec("espresso_cup", "cup", 2300.0, 0.6, _rgb(60, 60, 70), _espresso_cup, 0.03),
    ObjectSpec("drinking_glass", "cup", 2500.0, 0.5, _rgb(200, 230, 240, 0.6), _drinking_glass, 0.03),
    # tool
    ObjectSpec("ballpoint_pen", "tool", 1000.0, 0.6, _rgb(30, 60, 200), _ballpoint_pen),
    ObjectSpec("screwdriver", "tool", 1400.0, 0.7, _rgb(220, 40, 40), _screwdriver),
    ObjectSpec("pliers", "tool", 4500.0, 0.7, _rgb(200, 30, 30), _pliers),
    ObjectSpec("wrench", "tool", 7800.0, 0.5, _rgb(170, 170, 180), _wrench),
    ObjectSpec("hammer", "tool", 1800.0, 0.6, _rgb(150, 100, 60), _hammer),
    ObjectSpec("marker", "tool", 800.0, 0.6, _rgb(20, 20, 20), _marker),
    ObjectSpec("tape_measure", "tool", 900.0, 0.7, _rgb(250, 200, 0), _tape_measure),
    # toy
    ObjectSpec("toy_duck", "toy", 300.0, 0.9, _rgb(250, 210, 0), _toy_duck),
    ObjectSpec("banana", "toy", 900.0, 0.7, _rgb(240, 210, 60), _banana),
    ObjectSpec("arch_block", "toy", 600.0, 0.7, _rgb(220, 180, 120), _arch_block),
    ObjectSpec("toy_star", "toy", 700.0, 0.8, _rgb(150, 60, 200), _toy_star),
    ObjectSpec("toy_brick", "toy", 600.0, 0.6, _rgb(230, 30, 30), _toy_brick),
    ObjectSpec("toy_cylinder", "toy", 600.0, 0.7, _rgb(40, 160, 70), _toy_cylinder),
    ObjectSpec("block_long", "toy", 600.0, 0.7, _rgb(210, 170, 110), _block_long),
    ObjectSpec("triangle_block", "toy", 600.0, 0.7, _rgb(40, 90, 200), _triangle_block),
    ObjectSpec("toy_car", "toy", 500.0, 0.8, _rgb(30, 150, 230), _toy_car),
    # other
    ObjectSpec("plate", "other", 2300.0, 0.55, _rgb(240, 240, 235), _plate, 0.03),
    ObjectSpec("tape_roll", "other", 1200.0, 0.8, _rgb(200, 180, 130), _tape_roll, 0.03),
    ObjectSpec("bowl", "other", 2300.0, 0.55, _rgb(230, 120, 60), _bowl, 0.03),
    ObjectSpec("l_bracket", "other", 7800.0, 0.5, _rgb(160, 160, 165), _l_bracket),
    ObjectSpec("u_bracket", "other", 7800.0, 0.5, _rgb(150, 150, 160), _u_bracket),
    ObjectSpec("apple", "other", 800.0, 0.7, _rgb(200, 30, 40), _apple),
    ObjectSpec("pear", "other", 900.0, 0.7, _rgb(180, 200, 60), _pear),
    ObjectSpec("soap_bar", "other", 1100.0, 0.5, _rgb(240, 230, 200), _soap_bar),
)
