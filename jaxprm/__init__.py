"""jaxprm: a JAX-vectorised batch A*-PRM / DW-A-PRM path planner.

Plans many 2-D grid-map problems in one compiled call, certifies every
returned path against the map, and smooths paths by gradient descent on the
differentiable trajectory cost of the paper's Eq. 2.
"""

from .collision import certify_segments as certify_segments
from .collision import clearance_lower_bound as clearance_lower_bound
from .collision import points_free as points_free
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
from .planner import PlannerConfig as PlannerConfig
from .planner import PlanResult as PlanResult
from .planner import Status as Status
from .planner import describe as describe
from .planner import plan as plan
from .planner import plan_batch as plan_batch
from .roadmap import Roadmap as Roadmap
from .search import extract_path as extract_path
from .search import relax as relax

__version__ = "0.1.0"

__all__ = [
    "GridMap",
    "PlanResult",
    "PlannerConfig",
    "Roadmap",
    "Status",
    "__version__",
    "certify_segments",
    "clearance_lower_bound",
    "describe",
    "extract_path",
    "load_map",
    "pixel_to_world",
    "plan",
    "plan_batch",
    "points_free",
    "reference_problem",
    "relax",
    "save_movingai_map",
    "save_ros_map",
    "sdf_at",
    "signed_distance_field",
    "stack_maps",
    "world_to_pixel",
]
