"""How much the logs of one process may still write (``--log-max-mb``): a byte budget the writers share.

The controller log and the telemetry log of the autopilot take their bytes
from one :class:`LogBudget`; once it is spent a writer writes nothing more
(whole rows and packets only, so every log stays readable) and the first
refusal is logged once, naming the cap.
"""

from __future__ import annotations

import logging

log = logging.getLogger("uuv-autopilot")


class LogBudget:
    """max_bytes for all the writers sharing it; None: no cap."""

    def __init__(self, max_bytes: int | None = None, *, flag: str = "--log-max-mb") -> None:
        if max_bytes is not None and max_bytes < 0:
            raise ValueError(f"a log cap must be >= 0 bytes, got {max_bytes}")
        self.max_bytes = max_bytes
        self.used_bytes = 0
        self.spent = False
        self._flag = flag

    def charge(self, n: int) -> None:
        """Count n bytes that are written in any case (a log's header: a log is never left without one)."""
        self.used_bytes += n

    def take(self, n: int, what: str) -> bool:
        """True (and counted) if n more bytes of the log named what may be written."""
        if self.max_bytes is not None and self.used_bytes + n > self.max_bytes:
            if not self.spent:
                self.spent = True
                log.warning("%s: the logs reached their cap of %.3g MB (%s): no more is written",
                            what, self.max_bytes / 1e6, self._flag)
            return False
        self.used_bytes += n
        return True
