"""Simulation settings every graspbench model shares: time step, integrator, friction cone,
and the softness of the contacts that hold an object (object geoms and finger pads).

Each value is defined here once; ``scene.py`` (the world), ``robots.py`` (the arm alone, for
kinematics and IK) and ``gripper.py`` (pads and pad-object pairs) read it. This module imports
nothing of graspbench.
"""

from __future__ import annotations

TIMESTEP_S = 0.002  # physics step (s)
INTEGRATOR = "implicitfast"
CONE = "elliptic"  # elliptic friction cones: no pyramid artefacts in the grip
IMPRATIO = 10.0  # frictional-to-normal impedance ratio: sticky, non-creeping friction
# object and pad contacts: time constant (s) and damping ratio; impedance dmin, dmax, width (m)
CONTACT_SOLREF = (0.004, 1.0)
CONTACT_SOLIMP = (0.95, 0.99, 0.001)


def _fmt(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def option_xml(timestep_s: float = TIMESTEP_S) -> str:
    """MJCF ``<option>`` element with the shared solver settings."""
    return f'<option timestep="{timestep_s!r}" integrator="{INTEGRATOR}" cone="{CONE}" impratio="{IMPRATIO:.9g}"/>'


def contact_attrs() -> str:
    """MJCF ``solref`` and ``solimp`` attributes of object and pad contacts."""
    return f'solref="{_fmt(CONTACT_SOLREF)}" solimp="{_fmt(CONTACT_SOLIMP)}"'
