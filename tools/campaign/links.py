"""In-process stand-ins for the two UDP links of the stack: the same bytes, handed over in memory.

The GCS link and the sim link carry exactly what they carry between the
processes (MAVLink 2 packets encoded by pymavlink, parsed by the autopilot's
own parser and the ground station's), only the socket is replaced: a
:class:`DatagramEndpoint` is one end of a pair, with the methods of a
non-blocking UDP socket that uuv_autopilot.gcs_link and
tools.gcs_client.connection use (sendto, recvfrom, getsockname, fileno,
close). No port is opened, so runs side by side never collide.
"""

from __future__ import annotations

from collections import deque

from protocols.errors import ProtocolError
from protocols.simlink import OdometryDecoder, SimState


class DatagramEndpoint:
    """One end of an in-memory datagram pair; what is sent arrives at the peer, in order, none lost."""

    def __init__(self, address: tuple[str, int]) -> None:
        self.address = address
        self.peer: DatagramEndpoint | None = None
        self._inbox: deque[tuple[bytes, tuple[str, int]]] = deque()
        self._open = True

    @staticmethod
    def pair(a: tuple[str, int], b: tuple[str, int]) -> tuple[DatagramEndpoint, DatagramEndpoint]:
        """Two connected endpoints with the addresses a and b (what each peer sees as the other's address)."""
        x, y = DatagramEndpoint(a), DatagramEndpoint(b)
        x.peer, y.peer = y, x
        return x, y

    @property
    def pending(self) -> int:
        return len(self._inbox)

    def sendto(self, data: bytes, address: tuple[str, int], /) -> int:
        # the pair has one peer: the address only names it (a link sends to its destination and its peers)
        if self._open and self.peer is not None and self.peer._open:
            self.peer._inbox.append((bytes(data), self.address))
        return len(data)

    def recvfrom(self, size: int, /) -> tuple[bytes, tuple[str, int]]:
        if not self._inbox:
            raise BlockingIOError("no datagram pending")
        data, source = self._inbox.popleft()
        return data[:size], source

    def getsockname(self) -> tuple[str, int]:
        return self.address

    def fileno(self) -> int:
        return 0 if self._open else -1

    def close(self) -> None:
        self._open = False
        self._inbox.clear()


class SimLinkPipe:
    """The sim link in memory: the plant's sender (send) and the autopilot's receiver (wait, receive).

    Datagrams are decoded by the autopilot's OdometryDecoder, so the state the
    controller sees is the float32 state of the wire, as through UDP.
    """

    def __init__(self) -> None:
        self._queue: deque[bytes] = deque()
        self._decoder = OdometryDecoder()
        self.received = 0
        self.rejected = 0

    def send(self, data: bytes) -> bool:
        self._queue.append(bytes(data))
        return True

    def wait(self, timeout_s: float) -> bool:
        # the lockstep driver sends before it lets the autopilot run: nothing is worth waiting for
        return bool(self._queue)

    def receive(self) -> list[SimState]:
        states: list[SimState] = []
        while self._queue:
            try:
                decoded = self._decoder.decode(self._queue.popleft())
            except ProtocolError:
                self.rejected += 1
                continue
            self.received += len(decoded)
            states.extend(decoded)
        return states
