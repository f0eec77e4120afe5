"""A service's progress file: what a restarted supervisor or fleet manager goes on from.

The progress (the supervisor's queue, the cabinet being announced, the visits; the fleet's
routes, visits and robots gone) is written whenever it changes, atomically, so that a process
killed at any moment leaves the old progress or the new one, never half of one. Without a file
nothing is kept.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from common.config import write_json_atomic


@dataclass
class ProgressStore:
    """The progress at ``path`` (None: not kept), and the last one written."""

    path: Path | None
    saved: dict[str, Any] | None = field(default=None, init=False)

    def load(self) -> dict[str, Any] | None:
        """The progress a supervisor before this one left, or None to start afresh."""
        if self.path is None or not self.path.exists():
            return None
        progress: dict[str, Any] = json.loads(self.path.read_text())
        self.saved = progress
        return progress

    def save(self, progress: dict[str, Any]) -> bool:
        """Write ``progress`` if it changed since the last write; whether it was written."""
        if self.path is None or progress == self.saved:
            return False
        write_json_atomic(self.path, progress)
        self.saved = progress
        return True
