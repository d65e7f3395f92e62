"""TrialRecord: one flat row per grasp attempt, the unit every result is built from."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from enum import Enum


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
    wall_s: float = 0.0  # host wall time of the whole trial
    detail: str = ""  # free text: exception message, etc.

    def to_row(self) -> dict:
        return asdict(self)

    @classmethod
    def columns(cls) -> list[str]:
        return [f.name for f in fields(cls)]
