"""``python -m services.viewer --http 127.0.0.1:8080``: the world map and PICO's view, live."""

import sys

from services.viewer.service import ViewerService

sys.exit(ViewerService.main())
