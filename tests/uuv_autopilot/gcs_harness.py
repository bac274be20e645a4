"""Test helpers: a pymavlink ground-station client on a real UDP socket, and a
minimal vehicle-side service that answers the parameter protocol and streams
telemetry through GcsLink (the real loop does more; this is only what the
link-level tests need)."""

from __future__ import annotations

import socket
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocols.ardusub import Mode
from protocols.mavlink_signing import signing_timestamp_now
from uuv_autopilot.gcs_link import GcsLink
from uuv_autopilot.mavlink_messages import ParamRequestList, ParamRequestRead, ParamSet
from uuv_autopilot.params import ParamProtocol, ParamStore
from uuv_autopilot.telemetry import StatusSnapshot, encode_heartbeat, encode_param_value


class Client:
    """A ground station: its own UDP socket and pymavlink MAVLink object."""

    def __init__(self, system_id: int = 255, component_id: int = 190, key: bytes | None = None, bind_port: int = 0):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", bind_port))
        self.sock.settimeout(0.05)
        self.mav = mavlink.MAVLink(None, system_id, component_id)
        self.rx = mavlink.MAVLink(None, system_id, component_id)
        if key is not None:
            for m in (self.mav, self.rx):
                m.signing.secret_key = key
                m.signing.link_id = 1
                m.signing.timestamp = signing_timestamp_now(time.time())
            self.mav.signing.sign_outgoing = True

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def send(self, msg, to: tuple[str, int]) -> bytes:
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sock.sendto(data, to)
        return data

    def receive(self, timeout_s: float = 0.05) -> list:
        """Messages (decoded by pymavlink, with its own signature check when keyed) received within timeout_s."""
        out = []
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                data, _ = self.sock.recvfrom(4096)
            except TimeoutError:
                continue
            try:
                out.extend(self.rx.parse_buffer(data) or [])
            except mavlink.MAVError:
                continue
        return out

    def close(self) -> None:
        self.sock.close()


class Service:
    """Polls GcsLinks, answers parameter messages, streams PARAM_VALUE lists, sends heartbeats."""

    def __init__(self, links: list[GcsLink], store: ParamStore | None = None):
        self.links = links
        self.store = store if store is not None else ParamStore()
        self.params = ParamProtocol(self.store)
        self.inbound: list = []
        self.refusals: list[str] = []
        self.status = StatusSnapshot(armed=False, mode=Mode.MANUAL, failsafe_active=False,
                                     state_healthy=True, escs_healthy=True)

    def step(self, now_s: float) -> None:
        for link in self.links:
            for msg in link.poll(now_s):
                self.inbound.append(msg)
                if isinstance(msg, ParamRequestList):
                    self.params.request_list(link.index)
                elif isinstance(msg, ParamRequestRead):
                    value = self.params.request_read(msg)
                    if value is not None:
                        link.send(encode_param_value(link.mav, value))
                elif isinstance(msg, ParamSet):
                    value, reason = self.params.set(msg)
                    if reason:
                        self.refusals.append(reason)
                    if value is not None:
                        for each in self.links:
                            each.send(encode_param_value(each.mav, value))
            for value in self.params.pending(link.index, now_s):
                link.send(encode_param_value(link.mav, value))

    def heartbeat(self) -> None:
        for link in self.links:
            link.send(encode_heartbeat(link.mav, self.status))

    def run_until(self, client: Client, predicate, timeout_s: float = 3.0) -> list:
        """Step the service and collect client messages until predicate(collected) or timeout."""
        got: list = []
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.step(time.monotonic())
            got.extend(client.receive(0.005))
            if predicate(got):
                return got
        return got
