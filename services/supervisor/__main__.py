"""``python -m services.supervisor``: not implemented yet; idles so that the procfile starts."""

import sys

from common.service import placeholder_main

sys.exit(placeholder_main("supervisor"))
