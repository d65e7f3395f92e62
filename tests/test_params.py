"""Protocol parameters: one definition, read by every layer."""

import inspect

from graspbench import params
from graspbench.gripper_spec import DEFAULT_GRIPPER
from graspbench.observation import Observation
from graspbench.trial import executor, run, targets
from graspbench.world import motion


def test_one_definition_re_exported_for_existing_importers():
    assert run.TrialParams is params.TrialParams
    assert motion.MotionLimits is params.MotionLimits
    assert executor.PAD_CONTACT_MIN_FORCE_N is params.PAD_CONTACT_MIN_FORCE_N
    assert params.TrialParams().motion == params.MotionLimits()


def test_to_world_defaults_are_the_trial_s():
    sig = inspect.signature(targets.to_world).parameters
    t = params.TrialParams()
    assert sig["grasp_depth_m"].default == t.grasp_depth_m
    assert sig["width_margin_m"].default == t.width_margin_m
    assert sig["fingertip_below_tcp_m"].default == DEFAULT_GRIPPER.fingertip_below_tcp_m


def test_the_stroke_has_one_source():
    assert Observation.__dataclass_fields__["gripper_max_width"].default == DEFAULT_GRIPPER.stroke_m
