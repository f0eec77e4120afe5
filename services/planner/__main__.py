"""``python -m services.planner``: A* paths from the pose to the goal on the occupancy grid."""

import sys

from services.planner.service import PlannerService

sys.exit(PlannerService.main())
