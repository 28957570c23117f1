"""The public API: every name in __all__ exists and nothing else leaks."""

import jaxprm

EXPECTED = {
    "FAST_COMPILE",
    "ResourceError",
    "batch_mesh",
    "estimate_plan_bytes",
    "replan_batch",
    "replan",
    "ReplanResult",
    "ReplanConfig",
    "window_map",
    "timed_trajectory_cost",
    "timed_map",
    "timed_distance",
    "time_trajectory",
    "smooth_timed_path",
    "moving_obstacles",
    "check_timed",
    "TimedMap",
    "MovingObstacles",
    "GridMap",
    "PathMetrics",
    "PlanResult",
    "PlannerConfig",
    "Roadmap",
    "SmoothingWeights",
    "Status",
    "SweepSpec",
    "__version__",
    "bspline_path",
    "certified_bspline",
    "certify_segments",
    "clearance_lower_bound",
    "describe",
    "extract_path",
    "load_map",
    "load_roadmap",
    "load_scenarios",
    "load_sweep_yaml",
    "merge_results",
    "path_metrics",
    "pixel_to_world",
    "plan",
    "plan_batch",
    "points_free",
    "reference_problem",
    "relax",
    "resample_keeping_vertices",
    "resample_path",
    "run_sweep",
    "save_movingai_map",
    "save_ros_map",
    "save_roadmap",
    "sdf_at",
    "signed_distance_field",
    "smooth_path",
    "stack_maps",
    "summary_table",
    "trajectory_cost",
    "trimmed_stats",
    "world_to_pixel",
}


def test_public_names():
    assert set(jaxprm.__all__) == EXPECTED
    for name in jaxprm.__all__:
        assert hasattr(jaxprm, name), name
    assert isinstance(jaxprm.__version__, str)


def test_core_does_not_import_matplotlib():
    import subprocess
    import sys

    code = (
        "import sys, jaxprm; "
        "sys.exit(int(any(m.startswith('matplotlib') for m in sys.modules)))"
    )
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
