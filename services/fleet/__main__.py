"""``python -m services.fleet --world W --robots r1,r2 --cabinets 0 1 2 [--progress F]``."""

import sys

from services.fleet.service import FleetService

sys.exit(FleetService.main())
