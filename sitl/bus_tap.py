"""What the plant's ESC nodes hear of the CAN bus: every RawCommand is watched (lockstep runs on it), and
frames of other nodes may be lost to a seeded fault (``uuv-plant --can-drop``).

BusTap is the ESC port's ``admit`` filter (protocols.canbus.CanPort); FrameDropFilter is the loss.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from protocols.dronecan_frames import CanFrame, Reassembler
from protocols.dronecan_messages import RAW_COMMAND
from protocols.errors import ProtocolError
from sitl.physics import Rng


class FrameDropFilter:
    """Seeded Bernoulli loss of received CAN frames: ``keep()`` is False with probability ``rate``."""

    def __init__(self, rate: float, rng: Rng) -> None:
        if not 0.0 <= rate < 1.0:
            raise ValueError(f"CAN frame drop rate must be in [0, 1), e.g. 0.2, got {rate!r}")
        self.rate = float(rate)
        self._rng = rng
        self.dropped = 0
        self.kept = 0

    def keep(self) -> bool:
        if self.rate and self._rng.random() < self.rate:
            self.dropped += 1
            return False
        self.kept += 1
        return True



class BusTap:
    """What the ESC nodes hear of the bus: frames from other nodes may be lost.

    The ESC nodes' port (``protocols.canbus.CanPort``, ``admit``) shows it every frame
    from another node, the plant's own echoes and non-DroneCAN frames already dropped,
    and records each one, lost or not. A frame goes first to a RawCommand watcher (the
    simulator's own view of the bus, which drives lockstep), then to the seeded loss
    filter (the fault: the ESCs miss it). The plant's own frames never reach it, so
    they draw no random number and their timing cannot disturb the seeded loss
    sequence. A malformed RawCommand is counted in ``protocol_errors`` (its text in
    ``last_protocol_error``), as the nodes count theirs.
    """

    def __init__(self, on_raw_command: Callable[[float], object], drop: FrameDropFilter | None = None) -> None:
        self._watch = Reassembler((RAW_COMMAND,))
        self._on_raw_command = on_raw_command
        self._drop = drop
        self.raw_commands = 0
        self.protocol_errors = 0
        self.last_protocol_error: str | None = None

    def __call__(self, frame: CanFrame) -> bool:
        """True when the ESCs receive ``frame``."""
        now = time.monotonic()
        try:
            transfer = self._watch.push(frame.can_id, frame.data, now)
        except ProtocolError as ex:
            self.protocol_errors += 1
            self.last_protocol_error = str(ex)
            transfer = None
        if transfer is not None:
            self.raw_commands += 1
            self._on_raw_command(now)
        return self._drop is None or self._drop.keep()
