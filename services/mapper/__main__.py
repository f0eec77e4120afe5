"""``python -m services.mapper --world W``: the occupancy grid, from the map and every scan."""

import sys

from services.mapper.service import MapperService

sys.exit(MapperService.main())
