"""Autopilot end of the sim link: the UDP socket ODOMETRY and the sensor readings arrive on (protocols.simlink).

Non-blocking: :meth:`SimLinkReceiver.receive` drains every pending datagram
and returns its ODOMETRY states and sensor samples (protocols.simlink_sensors)
in arrival order; :meth:`SimLinkReceiver.wait` blocks until a datagram is
pending or a timeout passes (lockstep). Malformed datagrams, and messages that
break their contract (each dropped alone), are counted and dropped, never
raised: the plant's state is judged by its freshness, not by one bad packet.
Socket errors become LinkError; a port already in use says so.
"""

from __future__ import annotations

import errno
import logging
import select
import socket

from protocols.errors import LinkError, ProtocolError
from protocols.sensor_samples import SensorSample
from protocols.simlink import DEFAULT_SIM_HOST, DEFAULT_SIM_PORT, MAX_DATAGRAM_BYTES, SimState
from protocols.simlink_sensors import SimLinkDecoder

log = logging.getLogger(__name__)

MAX_PER_RECEIVE = 256


class SimLinkReceiver:
    """Listens for sim-link datagrams on (host, port)."""

    def __init__(self, port: int = DEFAULT_SIM_PORT, host: str = DEFAULT_SIM_HOST) -> None:
        if not 0 <= port <= 65535:
            raise ValueError(f"sim-link port must be 0..65535, got {port!r}")
        self._decoder = SimLinkDecoder()
        self.received = 0
        self.rejected = 0  # datagrams that were not MAVLink 2, and messages of ours that broke their contract
        self.last_error: str | None = None
        try:
            family = socket.AF_INET6 if ":" in host else socket.AF_INET
            self._sock = socket.socket(family, socket.SOCK_DGRAM)
        except OSError as ex:
            raise LinkError(f"cannot open the sim-link UDP socket: {ex.strerror or ex}") from ex
        try:
            self._sock.bind((host, port))
        except OSError as ex:
            self._sock.close()
            in_use = ex.errno == errno.EADDRINUSE
            hint = " (another process uses that port: stop it or give --sim-port)" if in_use else ""
            raise LinkError(f"cannot listen for the sim link on UDP {host}:{port}: {ex.strerror or ex}{hint}") from ex
        self._sock.setblocking(False)
        self._closed = False

    @property
    def address(self) -> tuple[str, int]:
        return self._sock.getsockname()[:2]

    def fileno(self) -> int:
        return self._sock.fileno()

    def wait(self, timeout_s: float) -> bool:
        """Block until a datagram is pending (True) or timeout_s passed (False)."""
        try:
            ready, _, _ = select.select([self._sock], [], [], max(0.0, timeout_s))
        except (OSError, ValueError) as ex:
            raise LinkError(f"waiting on the sim-link socket failed: {ex}") from ex
        return bool(ready)

    def receive(self) -> list[SimState | SensorSample]:
        """Every state and sample pending now, in arrival order (possibly none)."""
        items: list[SimState | SensorSample] = []
        for _ in range(MAX_PER_RECEIVE):
            try:
                data = self._sock.recv(MAX_DATAGRAM_BYTES)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:
                continue
            except OSError as ex:
                raise LinkError(f"sim-link receive failed: {ex.strerror or ex}") from ex
            before = self._decoder.rejected
            try:
                decoded = self._decoder.decode(data)
            except ProtocolError as ex:
                self.rejected += 1
                self.last_error = str(ex)
                log.debug("dropped sim-link datagram: %s", ex)
                continue
            if self._decoder.rejected > before:  # messages of ours dropped alone, the rest of the datagram kept
                self.rejected += self._decoder.rejected - before
                self.last_error = self._decoder.last_error
                log.debug("dropped sim-link message: %s", self.last_error)
            self.received += len(decoded)
            items.extend(decoded)
        return items

    @property
    def skipped(self) -> int:
        """Datagram contents that were neither ODOMETRY nor a sensor reading (or not MAVLink)."""
        return self._decoder.skipped

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._sock.close()
