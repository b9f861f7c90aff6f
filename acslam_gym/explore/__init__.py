"""Frontier exploration (Section 4) and potential-field path planning (Section 5), numpy only.

- :mod:`.params`: :class:`ExploreParams`, every knob with documented defaults, in groups
  (:class:`FieldParams`, :class:`FrontierParams`, :class:`PlannerParams`,
  :class:`RobotParams`, :class:`StallParams`).
- :mod:`.frontiers`: frontier creation / deletion / merging / give-up, :class:`FrontierMap`.
- :mod:`.potential_field`: Eq. 17-22 and the conversion to ``(v, omega)``.
- :mod:`.planner`: extension: :class:`GridPlanner`, cheapest paths over the known free
  space, to escape the field's local minima (``ExploreParams.use_planner``).
- :mod:`.controller`: :class:`ExplorerCore`, the whole explorer per control step.
"""

from .controller import (
    CHOICE_REASONS,
    EVENT_COVERED,
    EVENT_DONE,
    EVENT_GAVE_UP,
    EVENT_REACHED,
    EVENT_REPLANNED,
    ExploreCommand,
    ExplorerCore,
    ExploreState,
    GoalChoice,
    GoalSelector,
    discard_on_obstacles,
    merge_landmarks,
    nearest_selector,
    run_step,
    validate_landmarks,
)
from .frontiers import (
    FrontierMap,
    beam_endpoints,
    covered_mask,
    create_frontiers,
    default_scan_angles,
    hit_points,
    validate_pose,
    validate_scan,
)
from .params import (
    PAPER_FRONTIER_ANGLES,
    PARAM_GROUP,
    ExploreParams,
    FieldParams,
    FrontierParams,
    PlannerParams,
    RobotParams,
    StallParams,
    explore_params_for,
    explore_params_for_world,
)
from .planner import GridPlanner, PathGeometry, Plan, lookahead_point, path_length
from .potential_field import (
    attractive,
    attractive_along,
    field_on_grid,
    repulsive,
    repulsive_points,
    repulsive_terms,
    to_velocity_command,
    total_field,
)
from .selectors import GreedyGainSelector, RandomSelector, straight_line_selector

#: Alias named in the design brief.
FrontierController = ExplorerCore

__all__ = [
    "CHOICE_REASONS",
    "GoalChoice",
    "GoalSelector",
    "GreedyGainSelector",
    "RandomSelector",
    "explore_params_for",
    "PARAM_GROUP",
    "FieldParams",
    "FrontierParams",
    "PlannerParams",
    "RobotParams",
    "StallParams",
    "explore_params_for_world",
    "nearest_selector",
    "run_step",
    "straight_line_selector",
    "EVENT_COVERED",
    "EVENT_DONE",
    "EVENT_GAVE_UP",
    "EVENT_REACHED",
    "EVENT_REPLANNED",
    "PAPER_FRONTIER_ANGLES",
    "ExploreCommand",
    "ExploreParams",
    "ExploreState",
    "ExplorerCore",
    "FrontierController",
    "FrontierMap",
    "GridPlanner",
    "PathGeometry",
    "Plan",
    "attractive",
    "attractive_along",
    "beam_endpoints",
    "covered_mask",
    "create_frontiers",
    "default_scan_angles",
    "discard_on_obstacles",
    "field_on_grid",
    "hit_points",
    "lookahead_point",
    "merge_landmarks",
    "path_length",
    "repulsive",
    "repulsive_points",
    "repulsive_terms",
    "to_velocity_command",
    "total_field",
    "validate_landmarks",
    "validate_pose",
    "validate_scan",
]
