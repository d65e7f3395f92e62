"""The trial profiler: it counts every physics step, its parts add up to the wall time, and it
changes neither the records nor the functions it wraps once it is done."""

import math

import mujoco
import numpy as np
import pytest

from graspbench.policies.registry import load_policy
from graspbench.running.runner import trial_seed
from graspbench.trial import executor, run
from graspbench.trial.profile import (MOTION_STEPS, PARTS, SETTLE_STEPS, clean_trial_wall, profile_trial,
                                      raw_step_time, replay_step_time, rollout_step_time, rollout_steps,
                                      trial_controls)
from graspbench.world import camera, motion
from graspbench.world.physics import TIMESTEP_S
from graspbench.world.suite import load_suite

HOST_COLUMNS = {"wall_s", "perception_s", "predict_s", "capture_s", "select_s", "cycle_s"}


def _deterministic(records):
    return [{k: v for k, v in r.to_row().items() if k not in HOST_COLUMNS} for r in records]


def test_profile_counts_every_step_and_changes_nothing():
    suite, policy = load_suite("ur5-wrist-single"), load_policy("oracle")
    seed = trial_seed(0, 1)
    originals = (mujoco.mj_step, run.build_world, run.observe, run.plan_grasp, motion.IKSolver.solve,
                 executor.Executor.run, camera.RGBDRenderer.__init__)
    _, clean = clean_trial_wall(suite, seed, policy)
    prof = profile_trial(suite, seed, policy)
    assert (mujoco.mj_step, run.build_world, run.observe, run.plan_grasp, motion.IKSolver.solve,
            executor.Executor.run, camera.RGBDRenderer.__init__) == originals
    assert "predict" not in vars(policy)
    assert str(_deterministic(prof.records)) == str(_deterministic(clean))  # NaN-safe comparison
    rec = prof.records[0]
    assert prof.motion_steps == round(rec.motion_s / TIMESTEP_S)  # every motion step counted once
    assert prof.steps > prof.motion_steps  # the settle's steps too
    assert set(prof.parts_s) == set(PARTS)
    assert math.isclose(sum(prof.parts_s.values()), prof.wall_s, rel_tol=1e-9)  # each second in one part only
    assert prof.parts_s[MOTION_STEPS] > 0 and prof.parts_s[SETTLE_STEPS] > 0


def test_replayed_commands_end_where_the_trial_ended():
    suite, policy = load_suite("ur5-wrist-single"), load_policy("centroid-pca")
    seed = trial_seed(0, 2)
    ctrls, final = trial_controls(suite, seed, policy)
    seconds, replay_final = replay_step_time(suite, seed, ctrls)
    assert len(ctrls) > 100 and seconds > 0
    assert np.array_equal(final, replay_final)
    assert raw_step_time(suite, seed, 10) > 0


def test_commands_stepped_in_c_end_where_the_trial_ended():
    """mujoco.rollout, in one call or in chunks carrying the state and warm start across, ends in
    the trial's own final state bit for bit (qpos, qvel, warm start); a chunk that drops the warm
    start does not."""
    suite, policy = load_suite("ur5-wrist-single"), load_policy("centroid-pca")
    seed = trial_seed(0, 2)
    ctrls, final = trial_controls(suite, seed, policy)
    for chunk in (None, 100, 7):
        _, q = rollout_step_time(suite, seed, ctrls, chunk)
        assert np.array_equal(q, final), chunk
    from mujoco import rollout

    from graspbench.world.scene import build_world

    py, c = build_world(suite.scene, seed), build_world(suite.scene, seed)
    for row in ctrls:
        py.data.ctrl[:] = row
        mujoco.mj_step(py.model, py.data)
    rollout_steps(c.model, c.data, ctrls, 5)
    for field in ("qpos", "qvel", "qacc_warmstart", "act"):
        assert np.array_equal(getattr(py.data, field), getattr(c.data, field)), field
    assert c.data.time == py.data.time
    w = build_world(suite.scene, seed)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.zeros(mujoco.mj_stateSize(w.model, spec))
    for a in range(0, len(ctrls), 100):  # no initial_warmstart: the solver starts cold each chunk
        mujoco.mj_getState(w.model, w.data, state, spec)
        rollout.rollout(w.model, w.data, state, ctrls[None, a:a + 100])
    assert not np.array_equal(w.data.qpos, final)


def test_stepping_in_c_refuses_what_it_cannot_match():
    """No steps is no time and no change; a chunk under one step is refused; a MuJoCo warning
    (here a non-finite command) is RolloutWarning, not a state that silently differs."""
    from graspbench.trial.profile import RolloutWarning
    from graspbench.world.scene import build_world

    w = build_world(load_suite("ur5-wrist-single").scene, 0)
    q0 = w.data.qpos.copy()
    assert rollout_steps(w.model, w.data, np.zeros(0)) == 0.0 and np.array_equal(w.data.qpos, q0)
    with pytest.raises(ValueError, match="at least 1"):
        rollout_steps(w.model, w.data, np.zeros((3, w.model.nu)), 0)
    ctrls = np.tile(w.data.ctrl, (10, 1))
    ctrls[3, 0] = np.nan
    for chunk in (None, 5):
        with pytest.raises(RolloutWarning, match="MuJoCo warning"):
            rollout_steps(w.model, w.data, ctrls, chunk)
