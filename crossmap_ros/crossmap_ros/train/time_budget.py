"""The `--max-minutes` budget of one invocation, shared by the nav, DBT and speaker phases."""

from __future__ import annotations

import time


class TimeBudget:
    """Counted on the monotonic clock from construction; no budget when `max_minutes` is None."""

    def __init__(self, max_minutes: float | None) -> None:
        self._deadline = None if max_minutes is None else time.monotonic() + 60.0 * max_minutes

    def spent(self) -> bool:
        return self._deadline is not None and time.monotonic() > self._deadline
