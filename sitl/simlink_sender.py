"""UDP sender of the sim link (plant -> autopilot ODOMETRY datagrams).

Socket errors become LinkError. A peer that is not listening yet (ICMP port
unreachable, reported by Linux as ECONNREFUSED on a later send) is not an
error: the autopilot may start after the plant; such sends are counted.
"""

from __future__ import annotations

import ipaddress
import socket

from protocols.errors import LinkError
from protocols.simlink import DEFAULT_SIM_HOST, DEFAULT_SIM_PORT


def parse_endpoint(text: str, *, default_host: str = DEFAULT_SIM_HOST) -> tuple[str, int]:
    """'HOST:PORT', ':PORT' or 'PORT' -> (host, port); ValueError saying what is expected."""
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = "", text
    host = host.strip("[]") or default_host
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(
            f"endpoint {text!r}: port {port_text!r} is not a number; expected HOST:PORT, e.g. 127.0.0.1:14560"
        ) from None
    if not 0 <= port <= 65535:
        raise ValueError(f"endpoint {text!r}: port {port} is outside 0..65535")
    return host, port


class SimLinkSender:
    """Sends datagrams to one UDP target from an ephemeral (or given) local port."""

    def __init__(
        self,
        target: tuple[str, int] = (DEFAULT_SIM_HOST, DEFAULT_SIM_PORT),
        *,
        bind: tuple[str, int] | None = None,
    ) -> None:
        self.target = target
        self.sent = 0
        self.refused = 0
        try:
            family = socket.AF_INET6 if ipaddress.ip_address(target[0]).version == 6 else socket.AF_INET
        except ValueError:
            raise LinkError(
                f"sim-link target host {target[0]!r} is not an IP address; expected e.g. 127.0.0.1"
            ) from None
        try:
            self._sock = socket.socket(family, socket.SOCK_DGRAM)
        except OSError as ex:
            raise LinkError(f"cannot open a UDP socket for the sim link: {ex.strerror}") from ex
        if bind is not None:
            try:
                self._sock.bind(bind)
            except OSError as ex:
                self._sock.close()
                raise LinkError(
                    f"cannot bind the sim-link socket to {bind[0]}:{bind[1]}: {ex.strerror}"
                    + (" (another process uses that port)" if ex.errno == 98 else "")
                ) from ex
        self._closed = False

    @property
    def local_address(self) -> tuple[str, int]:
        return self._sock.getsockname()[:2]

    def send(self, data: bytes) -> bool:
        """Send one datagram; False if the peer refused it (not listening)."""
        try:
            self._sock.sendto(data, self.target)
        except ConnectionRefusedError:
            self.refused += 1
            return False
        except OSError as ex:
            raise LinkError(
                f"sim-link send to {self.target[0]}:{self.target[1]} failed: {ex.strerror or ex}"
            ) from ex
        self.sent += 1
        return True

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._sock.close()

    def __enter__(self) -> SimLinkSender:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
