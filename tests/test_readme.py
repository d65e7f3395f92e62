"""The docs' protocol figures are the code's: every `name` = value the README or a docs/ page
writes, the protocol figures the README and docs/protocol.md must state, the figures of the trial
diagram (README, docs/protocol.md) and of the physical model (docs/physics.md) are read from the
code's constants."""

import dataclasses
import re
from pathlib import Path

import pytest

from graspbench import params
from graspbench.gripper_spec import DEFAULT_GRIPPER, GripperSpec
from graspbench.params import MotionLimits, TrialParams
from graspbench.world import physics

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
PROTOCOL = ROOT / "docs" / "protocol.md"
PHYSICS = ROOT / "docs" / "physics.md"
# every page whose `name` = value figures are checked: the README and every docs/ page
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]
# unit -> factor to the code's unit (SI; angles in degrees, fractions for %)
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "s": 1.0, "ms": 0.001, "deg": 1.0, "N": 1.0, "kg": 1.0,
         "m/s": 1.0, "mm/s": 0.001, "m/s^2": 1.0, "%": 0.01, "": 1.0}
FIGURE = re.compile(r"`([A-Za-z_][A-Za-z0-9_ +\-*/().]*)`\s*=\s*(-?\d+(?:\.\d+)?)\s*(m/s\^2|mm/s|m/s|cm|mm|ms|deg|kg|m|s|N|%)?(?![\w/])")
# figures the protocol paragraphs must state, on each of these pages
REQUIRED_ON = (README, PROTOCOL)
REQUIRED = ("lift_height_m", "lift_tol_m", "hold_s", "slip_tol_m", "turn_tol_deg", "pregrasp_height_m",
            "closing_speed_m_s", "PAD_CONTACT_MIN_FORCE_N", "stroke_m", "grip_force_n", "grasp_depth_m",
            "width_margin_m", "max_candidates", "collision_force_n", "approach_speed_m_s")


def _namespace() -> dict[str, float]:
    ns: dict[str, float] = {}
    for obj in (TrialParams(), MotionLimits(), DEFAULT_GRIPPER):
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                ns[f.name] = value
    for name in ("fingertip_z", "tcp_z", "fingertip_below_tcp_m", "finger_travel_m"):
        ns[name] = getattr(GripperSpec, name).fget(DEFAULT_GRIPPER)
    for mod in (params, physics):
        ns.update({k: v for k, v in vars(mod).items() if k.isupper() and isinstance(v, (int, float))})
    return ns


def readme_figures(text: str) -> list[tuple[str, float, str]]:
    """(expression, value in the code's unit, the page's words) for each `expr` = value unit."""
    out = []
    for m in FIGURE.finditer(text):
        expr, number, unit = m.group(1), float(m.group(2)), m.group(3) or ""
        out.append((expr, number * UNITS[unit], m.group(0)))
    return out


def test_the_figure_reader():
    figs = readme_figures("lifts by `lift_height_m` = 12 cm, then `hold_s` = 2 s at `closing_speed_m_s` = 100 mm/s; "
                          "`lift_height_m - lift_tol_m` = 11 cm; `max_candidates` = 3 tries")
    assert [(e, pytest.approx(v)) for e, v, _ in figs] == [
        ("lift_height_m", 0.12), ("hold_s", 2.0), ("closing_speed_m_s", 0.1), ("lift_height_m - lift_tol_m", 0.11),
        ("max_candidates", 3.0)]


def _page_id(page: Path) -> str:
    return str(page.relative_to(ROOT))


def test_the_pages_exist():
    for page in (README, PROTOCOL, PHYSICS):
        assert page.is_file(), f"{_page_id(page)} is missing"


@pytest.mark.parametrize("page", PAGES, ids=_page_id)
def test_every_named_figure_on_the_page_is_the_code_s(page):
    text = page.read_text()
    ns = _namespace()
    seen = set()
    for expr, value, words in readme_figures(text):
        names = set(re.findall(r"[A-Za-z_][A-Za-z0-9_]*", expr))
        unknown = names - set(ns)
        assert not unknown, f"{_page_id(page)} {words!r}: no constant named {', '.join(sorted(unknown))} in the code"
        code = eval(expr, {"__builtins__": {}}, ns)
        assert code == pytest.approx(value, rel=1e-9, abs=1e-12), f"{_page_id(page)} {words!r}, the code has {code}"
        seen |= names
    if page in REQUIRED_ON:
        missing = set(REQUIRED) - seen
        assert not missing, f"the protocol on {_page_id(page)} does not state {', '.join(sorted(missing))}"


def _g(x: float) -> str:
    return f"{x:g}"


def _flat(page: Path) -> str:
    return " ".join(page.read_text().split())  # line breaks as spaces


def test_the_trial_diagram_and_the_physical_model_match_the_code():
    t, m, g = TrialParams(), MotionLimits(), DEFAULT_GRIPPER
    diagram = [
        f"close (force-limited, {_g(g.closing_speed_m_s * 1000)} mm/s)",
        f"-> lift {_g(t.lift_height_m * 100)} cm -> hold {_g(t.hold_s)} s -> place",
    ]
    model = [
        f"force-limited position servo ({_g(g.grip_force_n)} N per finger)",
        f'target ramps past "closed" at {_g(g.closing_speed_m_s * 1000)} mm/s',
        f"pads {_g(g.pad_width_m * 1000)} x {_g(g.pad_height_m * 1000)} mm",
        f"{physics.CONE.name.removeprefix('mjCONE_').lower()} cones, impratio {_g(physics.IMPRATIO)}",
        f"bounded by {_g(m.joint_speed_scale * 100)}% of the joint speed limits",
        f"whose protocol has no {_g(t.hold_s)} s hold",
    ]
    for page, phrases in ((README, diagram), (PROTOCOL, diagram), (PHYSICS, model)):
        text = _flat(page)
        for phrase in phrases:
            assert phrase in text, f"{_page_id(page)} does not say {phrase!r} (the code's figures)"


def test_the_suite_figures_the_protocol_paragraph_names():
    from graspbench.world.suite import load_suite

    pile = load_suite("vgn-pile").trial
    assert pile.hold_s == 0
    for page in (README, PROTOCOL):
        assert f"vgn-pile lifts {_g(pile.lift_height_m * 100)} cm and does not hold" in _flat(page), _page_id(page)
