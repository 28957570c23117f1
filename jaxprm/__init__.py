"""jaxprm: a JAX-vectorised batch A*-PRM / DW-A-PRM path planner.

Plans many 2-D grid-map problems in one compiled call, certifies every
returned path against the map, and smooths paths by gradient descent on the
differentiable trajectory cost of the paper's Eq. 2.
"""

from .collision import certify_segments as certify_segments
from .collision import clearance_lower_bound as clearance_lower_bound
from .collision import points_free as points_free
from .dynamic import MovingObstacles as MovingObstacles
from .dynamic import TimedMap as TimedMap
from .dynamic import check_timed as check_timed
from .dynamic import moving_obstacles as moving_obstacles
from .dynamic import smooth_timed_path as smooth_timed_path
from .dynamic import time_trajectory as time_trajectory
from .dynamic import timed_distance as timed_distance
from .dynamic import timed_map as timed_map
from .dynamic import timed_trajectory_cost as timed_trajectory_cost
from .dynamic import window_map as window_map
from .map_files import load_map as load_map
from .map_files import reference_problem as reference_problem
from .map_files import save_movingai_map as save_movingai_map
from .map_files import save_ros_map as save_ros_map
from .maps import GridMap as GridMap
from .maps import pixel_to_world as pixel_to_world
from .maps import sdf_at as sdf_at
from .maps import signed_distance_field as signed_distance_field
from .maps import stack_maps as stack_maps
from .maps import world_to_pixel as world_to_pixel
from .metrics import PathMetrics as PathMetrics
from .metrics import path_metrics as path_metrics
from .planner import PlannerConfig as PlannerConfig
from .planner import PlanResult as PlanResult
from .planner import Status as Status
from .planner import describe as describe
from .planner import plan as plan
from .planner import plan_batch as plan_batch
from .replanning import ReplanConfig as ReplanConfig
from .replanning import ReplanResult as ReplanResult
from .replanning import replan as replan
from .replanning import replan_batch as replan_batch
from .report import merge_results as merge_results
from .report import summary_table as summary_table
from .report import trimmed_stats as trimmed_stats
from .resources import ResourceError as ResourceError
from .resources import estimate_plan_bytes as estimate_plan_bytes
from .roadmap import Roadmap as Roadmap
from .roadmap_files import load_roadmap as load_roadmap
from .roadmap_files import save_roadmap as save_roadmap
from .scenarios import load_scenarios as load_scenarios
from .search import extract_path as extract_path
from .search import relax as relax
from .sharding import batch_mesh as batch_mesh
from .smoothing import SmoothingWeights as SmoothingWeights
from .smoothing import bspline_path as bspline_path
from .smoothing import certified_bspline as certified_bspline
from .smoothing import resample_keeping_vertices as resample_keeping_vertices
from .smoothing import resample_path as resample_path
from .smoothing import smooth_path as smooth_path
from .smoothing import trajectory_cost as trajectory_cost
from .sweep import SweepSpec as SweepSpec
from .sweep import load_sweep_yaml as load_sweep_yaml
from .sweep import run_sweep as run_sweep
from .xla_options import FAST_COMPILE as FAST_COMPILE

__version__ = "0.1.0"

__all__ = [
    "FAST_COMPILE",
    "ResourceError",
    "batch_mesh",
    "estimate_plan_bytes",
    "GridMap",
    "MovingObstacles",
    "PathMetrics",
    "PlanResult",
    "PlannerConfig",
    "ReplanConfig",
    "ReplanResult",
    "Roadmap",
    "SmoothingWeights",
    "Status",
    "SweepSpec",
    "TimedMap",
    "__version__",
    "bspline_path",
    "certified_bspline",
    "certify_segments",
    "check_timed",
    "clearance_lower_bound",
    "describe",
    "extract_path",
    "load_map",
    "load_roadmap",
    "load_scenarios",
    "load_sweep_yaml",
    "merge_results",
    "moving_obstacles",
    "path_metrics",
    "pixel_to_world",
    "plan",
    "plan_batch",
    "points_free",
    "reference_problem",
    "relax",
    "replan",
    "replan_batch",
    "resample_keeping_vertices",
    "resample_path",
    "run_sweep",
    "save_movingai_map",
    "save_roadmap",
    "save_ros_map",
    "sdf_at",
    "signed_distance_field",
    "smooth_path",
    "smooth_timed_path",
    "stack_maps",
    "summary_table",
    "time_trajectory",
    "timed_distance",
    "timed_map",
    "timed_trajectory_cost",
    "trajectory_cost",
    "trimmed_stats",
    "window_map",
    "world_to_pixel",
]
