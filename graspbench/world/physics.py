"""Simulation settings every graspbench model shares: time step, integrator, friction cone,
and the softness of the contacts that hold an object (object geoms and finger pads).

Each value is defined here once; ``scene.py`` (the world), ``robots.py`` (the arm alone, for
kinematics and IK) and ``gripper.py`` (pads and pad-object pairs) apply it to the ``mujoco.MjSpec``
they build. This module imports nothing of graspbench.
"""

from __future__ import annotations

import mujoco
import numpy as np

TIMESTEP_S = 0.002  # physics step (s)
INTEGRATOR = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
CONE = mujoco.mjtCone.mjCONE_ELLIPTIC  # elliptic friction cones: no pyramid artefacts in the grip
IMPRATIO = 10.0  # frictional-to-normal impedance ratio: sticky, non-creeping friction
# object and pad contacts: time constant (s) and damping ratio; impedance dmin, dmax, width (m)
CONTACT_SOLREF = (0.004, 1.0)
CONTACT_SOLIMP = (0.95, 0.99, 0.001)
# numbers given to a model keep this many significant digits (mesh vertices 7): the precision
# the models were always written with, so compiled models stay bit-identical across versions
DIGITS = 9


def configure(spec: mujoco.MjSpec, timestep_s: float = TIMESTEP_S) -> mujoco.MjSpec:
    """Radians, automatic limits and the shared solver settings on ``spec``; returns it."""
    spec.compiler.degree = False
    spec.compiler.autolimits = True
    spec.option.timestep = timestep_s
    spec.option.integrator = INTEGRATOR
    spec.option.cone = CONE
    spec.option.impratio = IMPRATIO
    return spec


def soften(element) -> None:
    """Give a geom, a geom default or a contact pair the shared contact softness."""
    element.solref = list(CONTACT_SOLREF)
    solimp = list(element.solimp)
    solimp[:3] = CONTACT_SOLIMP
    element.solimp = solimp


def sig(values, digits: int = DIGITS) -> list[float]:
    """``values`` (any shape, flattened) rounded to ``digits`` significant digits."""
    return [float(f"{float(v):.{digits}g}") for v in np.ravel(values)]
