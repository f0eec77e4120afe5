"""``python -m services.sim --world W --clock realtime|lockstep --speed F --seed N``."""

import sys

from services.sim.service import SimService

sys.exit(SimService.main())
