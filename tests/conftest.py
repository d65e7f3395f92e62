"""Test set-up: offscreen rendering through EGL, chosen before mujoco is first imported, and
torch's CPU kernels at AVX2, chosen before torch is first imported."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
# torch picks its CPU kernels by the machine's instruction set; AVX-512 kernels round differently
# from AVX2 ones, and the tests' short trainings (tests/policies/test_learned.py) end elsewhere on an
# AVX-512 machine. So AVX2, which every x86 machine the tests run on has.
os.environ.setdefault("ATEN_CPU_CAPABILITY", "avx2")


import pytest  # noqa: E402


@pytest.fixture
def two_torch_threads():
    """torch at two CPU threads for the test (the machine's cores), as it was before afterwards."""
    torch = pytest.importorskip("torch")
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(before)


# --------------------------------------------------------------------------- test tiers
#
# Markers (pyproject.toml registers them): ray, torch, browser, packaging say what a test needs;
# slow marks the tests that take seconds each. `make test-fast` runs the rest
# (-m "not slow and not ray and not browser and not packaging"); `make test` runs everything.

#: Test modules and the markers of every test in them.
MODULE_MARKS: dict[str, tuple[str, ...]] = {
    "test_ray_backend": ("ray", "slow"),
    "test_ray_cluster": ("ray", "slow"),
    "test_policy_server": ("ray", "torch", "slow"),
    "test_wheel": ("packaging", "slow"),
    "test_bench": ("slow",),
    "test_learned": ("torch", "slow"),
    "test_gates": ("torch", "slow"),
    "test_train": ("torch", "slow"),
    "test_nets": ("torch", "slow"),
    **{m: ("torch",) for m in ("test_angle_net", "test_carafe", "test_cascade_detector", "test_dcsfc",
                                "test_deform_conv", "test_fusion_grasp", "test_grasp_dsc", "test_map_pictures",
                                "test_se_resunet", "test_sgnet", "test_tf_grasp", "test_weights")},
}

#: Single tests that take seconds (worker pools, resumed runs, rebuilt assets); by function name.
SLOW_TESTS = frozenset({
    "test_clutter_rounds_identical_on_one_and_two_workers",
    "test_resume_reruns_a_clutter_round_killed_part_way",
    "test_every_module_imports_first_in_a_fresh_interpreter",
    "test_same_run_twice_and_one_vs_two_workers_identical",
    "test_resume_after_a_kill_completes_every_trial_exactly_once",
    "test_a_trial_whose_worker_dies_once_is_re_run_to_a_clean_runs_record_and_the_manifest_names_it",
    "test_a_rebuild_gives_the_committed_parts",
    "test_large_mesh_is_simplified_shows_progress_and_loads_from_the_cache",
    "test_a_hung_trial_times_out_and_the_run_goes_on",
    "test_gallery_reruns_reproduce_their_records",
    "test_ctrl_c_keeps_the_finished_scenes_and_resume_continues",
    "test_serial_run_isolates_a_trial_that_kills_its_worker_and_resume_completes",
    "test_a_timed_out_worker_takes_the_processes_its_policy_started_along",
    "test_a_suite_sets_the_trial_timeout",
    "test_resume_says_what_it_adds_when_the_policies_or_the_trial_count_change",
    "test_clutter_removal_round_records_attempts",
    "test_a_second_run_into_a_locked_folder_refuses_and_the_lock_dies_with_its_holder",
    "test_resume_repairs_the_file_and_reruns_the_bad_trials",
    "test_ctrl_c_stops_the_run_in_one_line_and_ends_its_workers",
    "test_every_shipped_suite_builds_without_any_holding_shortcut",
    "test_generate_with_the_free_hand",
    "test_backend_reports_a_policy_that_hangs_while_loading",
    "test_a_full_disk_is_one_line_saying_what_is_recorded",
    "test_non_convex_objects_have_several_parts_whose_union_is_the_solid",
    "test_a_resumed_run_asks_for_as_many_workers_ahead_as_trials_are_left",
    "test_report_of_two_clutter_levels",
    "test_a_coacd_object_is_byte_identical_from_a_cold_cache",
    "test_render_trial_video_films_the_keyframes_trial",
    "test_reproduce_prints_the_paper_beside_graspbench",
    "test_table6_sets_the_authors_weights_beside_the_real_robot_and_pairs_them_with_graspbench_s",
    "test_the_authors_ggcnn_sees_the_fixed_kinect_view_in_its_own_frame_only",
    "test_graspbench_s_ggcnn_sees_the_fixed_kinect_view_through_the_virtual_top_down_camera",
    "test_the_fast_tier_leaves_out_slow_ray_browser_and_packaging_tests",
    "test_training_on_patches_learns_the_residual_angle",
    "test_csv_format_is_one_csv_table",
    "test_a_run_of_nothing_but_harness_errors_exits_non_zero",
    "test_report_and_table_of_a_folder_of_runs",
    "test_resume_accepts_a_run_recorded_before_a_scene_key_existed_only_at_its_default",
    "test_a_few_adam_steps_learn_the_grasp_and_the_box",
    "test_gallery_says_when_a_rerun_differs_from_the_record",
    "test_an_isolated_runs_records_are_an_in_process_runs_field_for_field",
    "test_a_plugin_that_patches_the_harness_fakes_no_success_isolated",
    "test_a_hung_policys_processes_end_with_its_killed_worker",
})

#: Single tests that drive a browser.
BROWSER_TESTS = frozenset({"test_the_page_in_headless_chromium"})


def pytest_collection_modifyitems(config, items):
    for item in items:
        module = item.module.__name__.rsplit(".", 1)[-1] if item.module else ""
        name = getattr(item, "originalname", item.name)
        marks = list(MODULE_MARKS.get(module, ()))
        marks += ["slow"] if name in SLOW_TESTS else []
        marks += ["browser", "slow"] if name in BROWSER_TESTS else []
        for mark in dict.fromkeys(marks):
            item.add_marker(getattr(pytest.mark, mark))
