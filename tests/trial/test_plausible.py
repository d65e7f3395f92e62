"""What a recorded success must carry: the lift and hold the executor runs (from the trial's
parameters and the physics step) and both pads pressing at the end of the hold; real trials do."""

import dataclasses

import pytest

from graspbench.params import TrialParams
from graspbench.trial.plausible import SuccessEvidence, trial_params
from tests.helpers import box_object, single_box_world
from tests.trial.test_run import _attempt, _box_grasp


def test_the_lift_and_hold_a_success_needs_follow_the_trial_and_the_step():
    default = SuccessEvidence.from_trial(None)
    assert (default.hold_s, default.min_lift_s, default.step_s) == pytest.approx((2.0, 0.9, 0.002))
    # 10 cm at 0.25 m/s, minimum jerk: 0.75 s; no hold is one physics step (vgn-pile, duan2025-table4)
    vgn = SuccessEvidence.from_trial(TrialParams(lift_height_m=0.10, hold_s=0.0), 0.002)
    assert (vgn.hold_s, vgn.min_lift_s) == pytest.approx((0.002, 0.75))
    # a manifest's config["trial"] gives the same as the TrialParams it was written from
    slow = TrialParams(hold_s=1.5, motion=dataclasses.replace(TrialParams().motion, lift_speed_m_s=0.1))
    as_dict = {**dataclasses.asdict(slow), "a_key_of_a_later_graspbench": 1}
    assert trial_params(as_dict) == slow
    assert SuccessEvidence.from_trial(as_dict) == SuccessEvidence.from_trial(slow)
    assert SuccessEvidence.from_trial(slow).min_lift_s == pytest.approx(2.248)  # 1.875 x 0.1198 m / 0.1 m/s, whole steps
    assert SuccessEvidence.from_trial(None).violations({"success": False, "lift_s": 0.0}) == []


def test_a_real_success_carries_what_the_checks_ask_and_a_slip_is_measured_too():
    params = TrialParams()
    evidence = SuccessEvidence.from_trial(params)
    world = single_box_world(obj=box_object(size=(0.05, 0.10, 0.06), mass_kg=0.4))
    rec = _attempt(world, _box_grasp(world), params)
    assert rec.success and rec.hold_pads == 2
    assert evidence.violations(rec.to_row()) == []
    assert abs(rec.hold_s - evidence.hold_s) < 1e-9 and rec.lift_s >= evidence.min_lift_s - 1e-9
    heavy = single_box_world(obj=box_object(size=(0.06, 0.06, 0.08), mass_kg=3.0, friction=0.1))
    slipped = _attempt(heavy, _box_grasp(heavy), params)
    assert slipped.failure == "slipped" and 0 <= slipped.hold_pads <= 2  # measured at the end of the hold
    missed = single_box_world(obj=box_object(size=(0.05, 0.05, 0.06)), yaw=0.0)
    rec = _attempt(missed, _box_grasp(missed, dy=0.096))
    assert rec.failure == "missed" and rec.hold_pads == -1  # the hold was never reached
