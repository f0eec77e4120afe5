"""``python -m services.localizer --world W``: the pose of PICO on the map, per scan."""

import sys

from services.localizer.service import LocalizerService

sys.exit(LocalizerService.main())
