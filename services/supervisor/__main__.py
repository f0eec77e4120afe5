"""``python -m services.supervisor --mission escape``: the mission's state machine."""

import sys

from services.supervisor.service import SupervisorService

sys.exit(SupervisorService.main())
