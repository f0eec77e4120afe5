"""``python -m services.localizer``: not implemented yet; idles so that the procfile starts."""

import sys

from common.service import placeholder_main

sys.exit(placeholder_main("localizer"))
