"""Frontier exploration (Section 4) and potential-field path planning (Section 5), numpy only.

- :mod:`.params`: :class:`ExploreParams`, every knob with documented defaults.
- :mod:`.frontiers`: frontier creation / deletion / merging / give-up, :class:`FrontierMap`.
- :mod:`.potential_field`: Eq. 17-22 and the conversion to ``(v, omega)``.
- :mod:`.controller`: :class:`ExplorerCore`, the whole explorer per control step.
"""

from .controller import (
    EVENT_COVERED,
    EVENT_DONE,
    EVENT_GAVE_UP,
    EVENT_REACHED,
    ExploreCommand,
    ExplorerCore,
    ExploreState,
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
from .params import PAPER_FRONTIER_ANGLES, ExploreParams
from .potential_field import (
    attractive,
    field_on_grid,
    repulsive,
    repulsive_points,
    repulsive_terms,
    to_velocity_command,
    total_field,
)

#: Alias named in the design brief.
FrontierController = ExplorerCore

__all__ = [
    "EVENT_COVERED",
    "EVENT_DONE",
    "EVENT_GAVE_UP",
    "EVENT_REACHED",
    "PAPER_FRONTIER_ANGLES",
    "ExploreCommand",
    "ExploreParams",
    "ExploreState",
    "ExplorerCore",
    "FrontierController",
    "FrontierMap",
    "attractive",
    "beam_endpoints",
    "covered_mask",
    "create_frontiers",
    "default_scan_angles",
    "field_on_grid",
    "hit_points",
    "repulsive",
    "repulsive_points",
    "repulsive_terms",
    "to_velocity_command",
    "total_field",
    "validate_landmarks",
    "validate_pose",
    "validate_scan",
]
