"""TrialRecord: one flat row per grasp attempt, the unit every result is built from, and what
makes a record valid (:func:`check_row`).

Validity: every field has the type its annotation names (bool, int, float or null, str; numpy
scalars count as their Python kind, and a bool is not an int), a failure is a
:class:`Failure` value ("" on a success), and a success carries the hold figures its verdict
rests on (``lift_m``, ``slip_m``, ``turn_deg``), inside the trial's :class:`Tolerances` when
they are given.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, asdict, dataclass, fields
from enum import Enum
from typing import Any, Mapping, get_type_hints

import numpy as np

from graspbench.errors import GraspbenchError


class Failure(str, Enum):
    """Why a trial failed: one name per record, used by the trial, the store and the metrics."""

    NO_GRASP = "no_grasp"  # the policy returned nothing
    INVALID_PREDICTION = "invalid_prediction"  # NaN, outside the image, negative width, wrong type, ...
    UNREACHABLE = "unreachable"  # no candidate had an IK solution inside the joint limits
    COLLISION = "collision"  # arm or hand hit the table hard before closing
    MISSED = "missed"  # fingers closed on nothing
    SLIPPED = "slipped"  # lifted at first but dropped, slid or turned during lift/hold
    SIM_UNSTABLE = "sim_unstable"  # the physics diverged (NaN or absurd velocities)
    TIMEOUT = "timeout"  # the trial ran past its wall-clock limit (a hung policy); its worker was replaced
    POLICY_ERROR = "policy_error"  # the policy raised, exited or returned garbage: a failed attempt of that policy
    ERROR = "error"  # the harness could not run the trial: excluded from rates, times and the Final Score

    def __str__(self) -> str:
        return self.value


FAILURE_REASONS = tuple(f.value for f in Failure)

#: Failures that are the harness's own, not the policy's: such a trial is no attempt of the
#: policy and is left out of its success rate, cycle time and Final Score (counted apart).
HARNESS_FAILURES = frozenset({Failure.ERROR.value})

#: Failures that are failed attempts of the policy (every reason but the harness's own).
ATTEMPT_FAILURES = tuple(r for r in FAILURE_REASONS if r not in HARNESS_FAILURES)


@dataclass
class TrialRecord:
    trial_id: str  # names the scene: same for every policy (suite, seed, index)
    policy: str
    suite: str
    arm: str  # "ur5" | "rm65"
    seed: int  # the trial seed the scene was built from
    mode: str = "single"  # "single" | "clutter"
    attempt: int = 0  # attempt index inside a clutter-removal round (0 in single mode)
    round_attempts: int = 1  # records this trial wrote in all (attempts of the round)
    success: bool = False
    failure: str = ""  # "" on success, else one of FAILURE_REASONS (a Failure value)
    cycle_s: float = 0.0  # motion_s + perception_s
    motion_s: float = 0.0  # simulated time home -> home (deterministic)
    perception_s: float = 0.0  # capture_s + predict_s + select_s, measured on the host
    capture_s: float = 0.0
    predict_s: float = 0.0
    select_s: float = 0.0
    approach_s: float = 0.0  # simulated stage durations
    close_s: float = 0.0
    lift_s: float = 0.0
    hold_s: float = 0.0
    place_s: float = 0.0
    return_s: float = 0.0
    object: str = ""  # the object lifted (or nearest the grasp on failure)
    category: str = ""
    n_objects: int = 1
    confidence: float = float("nan")  # quality of the executed grasp
    candidates_tried: int = 0
    grasp_x: float = float("nan")  # executed TCP position, world (m)
    grasp_y: float = float("nan")
    grasp_z: float = float("nan")
    grasp_yaw: float = float("nan")  # rad
    grasp_width_m: float = float("nan")
    lift_m: float = float("nan")  # object rise at the end of the hold (m)
    slip_m: float = float("nan")  # object motion relative to the TCP during the hold (m)
    turn_deg: float = float("nan")  # object rotation relative to the TCP during the hold
    hold_pads: int = -1  # finger pads (0-2) pressing the object at the end of the hold; -1: not measured
    #                      (the hold was not reached, or a record written before graspbench measured it)
    wall_s: float = 0.0  # host wall time of the whole trial
    detail: str = ""  # free text: exception message, etc.

    def to_row(self) -> dict:
        return asdict(self)

    @classmethod
    def columns(cls) -> list[str]:
        return [f.name for f in fields(cls)]


# --------------------------------------------------------------------------- validity

FIELD_TYPES: dict[str, type] = get_type_hints(TrialRecord)
FIELDS = [f.name for f in fields(TrialRecord)]
_REQUIRED = [f.name for f in fields(TrialRecord) if f.default is MISSING and f.default_factory is MISSING]
_DEFAULTS: dict[str, Any] = {f.name: f.default for f in fields(TrialRecord) if f.name not in _REQUIRED}

#: Figures a successful record must carry (the end-of-hold measurements the verdict rests on).
HOLD_FIELDS = ("lift_m", "slip_m", "turn_deg")

class InvalidRecordError(GraspbenchError, ValueError):
    """A record is malformed: a field has the wrong type, a success lacks its hold figures, ...

    ``field`` names the offending field ("" when the whole record is at fault).
    """

    def __init__(self, message: str, field: str = "") -> None:
        super().__init__(message)
        self.field = field


@dataclass(frozen=True)
class Tolerances:
    """What a success must show at the end of the hold, from the trial parameters.

    A success needs ``lift_m >= min_lift_m`` (``lift_height_m - lift_tol_m``, metres),
    ``slip_m < slip_tol_m`` (metres) and ``turn_deg < turn_tol_deg`` (degrees): the same
    comparisons the trial makes when it decides success.
    """

    min_lift_m: float
    slip_tol_m: float
    turn_tol_deg: float

    @classmethod
    def from_trial(cls, trial: Any = None) -> "Tolerances":
        """From a ``TrialParams`` (or any object with its attributes), a dict such as the
        manifest's ``config["trial"]``, or None (the protocol's defaults); a key a dict lacks
        takes its ``TrialParams`` default."""
        from graspbench.params import TrialParams

        default = TrialParams()
        names = ("lift_height_m", "lift_tol_m", "slip_tol_m", "turn_tol_deg")
        if trial is None:
            values = {n: getattr(default, n) for n in names}
        elif isinstance(trial, Mapping):
            values = {n: trial.get(n, getattr(default, n)) for n in names}
        else:
            values = {n: getattr(trial, n) for n in names}
        try:
            v = {n: float(values[n]) for n in names}
        except (TypeError, ValueError) as exc:
            raise InvalidRecordError(f"trial tolerances are not numbers: {values}") from exc
        return cls(v["lift_height_m"] - v["lift_tol_m"], v["slip_tol_m"], v["turn_tol_deg"])

    def violations(self, lift_m: float, slip_m: float, turn_deg: float) -> list[tuple[str, str]]:
        """(field, why) for each figure of a success that breaks its tolerance (empty if none)."""
        out = []
        if not lift_m >= self.min_lift_m:
            out.append(("lift_m", f"lift_m = {lift_m:.4f} m is below {self.min_lift_m:.4f} m"))
        if not slip_m < self.slip_tol_m:
            out.append(("slip_m", f"slip_m = {slip_m:.4f} m is not below {self.slip_tol_m:.4f} m"))
        if not turn_deg < self.turn_tol_deg:
            out.append(("turn_deg", f"turn_deg = {turn_deg:.2f} deg is not below {self.turn_tol_deg:.2f} deg"))
        return out


def _type_name(kind: type) -> str:
    return {bool: "a bool", int: "an integer", float: "a number or null", str: "a string"}[kind]


def _type_ok(value: Any, kind: type) -> bool:
    """Does ``value`` have the type a TrialRecord annotation names? (numpy scalars allowed)"""
    if kind is bool:
        return isinstance(value, (bool, np.bool_))
    if isinstance(value, (bool, np.bool_)):
        return False  # True is an int to Python, not to a record
    if kind is int:
        return isinstance(value, (int, np.integer))
    if kind is float:
        return value is None or isinstance(value, (int, float, np.integer, np.floating))
    if kind is str:
        return isinstance(value, str)
    return True  # pragma: no cover - the schema holds only the four above


def _finite(value: Any) -> bool:
    return value is not None and math.isfinite(float(value))


def check_row(row: Mapping[str, Any], tolerances: Tolerances | None = None,
              keep_extra: bool = False) -> dict[str, Any]:
    """Validate one record given as a field -> value mapping; returns it as a plain row dict.

    Checks: no unknown field (``keep_extra=True``, as when loading a file another schema
    version wrote, keeps them after the schema fields instead); the required fields present; each value of the type its
    TrialRecord annotation names (a float may be null, read as NaN; only floats may be null);
    an absent optional field takes its default; trial_id and policy non-empty; failure "" on a
    success, else a Failure value; a success carries finite lift_m, slip_m and turn_deg and,
    when ``tolerances`` are given, lies inside them. Raises InvalidRecordError naming the field.
    """
    unknown = [k for k in row if k not in FIELD_TYPES]
    if unknown and not keep_extra:
        raise InvalidRecordError(f"unknown TrialRecord field(s): {sorted(unknown)}", sorted(unknown)[0])
    missing = [k for k in _REQUIRED if row.get(k) is None]
    if missing:
        raise InvalidRecordError(f"record lacks required field(s): {missing}", missing[0])
    for name, value in row.items():
        kind = FIELD_TYPES.get(name)
        if kind is None or (value is None and kind is float) or _type_ok(value, kind):
            continue
        raise InvalidRecordError(
            f"field {name!r} must be {_type_name(kind)}, got {type(value).__name__} {value!r}", name
        )
    out = {**_DEFAULTS, **{k: v for k, v in row.items() if k in FIELD_TYPES}}
    out = {name: out[name] for name in FIELDS}
    for name in FIELDS:  # numpy scalars -> Python ones, null floats -> NaN
        kind, v = FIELD_TYPES[name], out[name]
        if kind is float:
            out[name] = math.nan if v is None else float(v)
        elif kind is int:
            out[name] = int(v)
        elif kind is bool:
            out[name] = bool(v)
        else:
            out[name] = str(v)  # a Failure member -> its value
    for k in ("trial_id", "policy"):
        if not out[k]:
            raise InvalidRecordError(f"{k} must be a non-empty string, got {out[k]!r}", k)
    if out["success"] and out["failure"]:
        raise InvalidRecordError(f"a successful trial has failure={out['failure']!r}", "failure")
    if not out["success"] and out["failure"] not in FAILURE_REASONS:
        raise InvalidRecordError(
            f"a failed trial needs a failure reason from {FAILURE_REASONS}, got {out['failure']!r}", "failure"
        )
    if out["success"]:
        absent = [k for k in HOLD_FIELDS if not _finite(out[k])]
        if absent:
            raise InvalidRecordError(
                f"a successful trial lacks its hold figure(s) {absent} (null, NaN or missing)", absent[0]
            )
        if tolerances is not None:
            bad = tolerances.violations(out["lift_m"], out["slip_m"], out["turn_deg"])
            if bad:
                raise InvalidRecordError(
                    "a successful trial outside the trial's tolerances: " + "; ".join(w for _, w in bad), bad[0][0]
                )
    for k in unknown:
        out[k] = row[k]
    return out
