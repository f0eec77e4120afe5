"""``python -m services.controller``: answers every scan with a Twist towards the goal."""

import sys

from services.controller.service import ControllerService

sys.exit(ControllerService.main())
