"""A ground station's MAVLink 2 link to one vehicle: UDP, signing, its own heartbeat, the telemetry it hears.

Link. ``udpin:HOST:PORT`` (default ``udpin:127.0.0.1:14550``, where the
autopilot sends by default) binds that port and answers the address the
vehicle's heartbeat came from; ``udpout:HOST:PORT`` sends to a vehicle that
listens there. The first non-GCS heartbeat picks the vehicle; messages of
other systems are dropped. The ground station sends its own HEARTBEAT
(MAV_TYPE_GCS) once per wall second or per second of vehicle time, whichever
comes first, so a vehicle that judges the GCS failsafe on a simulated clock
running faster than real time still hears it in time.

Signing. With a key (the format of :mod:`protocols.mavlink_signing`) every
packet sent is signed and the vehicle's signatures are checked; without one a
signing vehicle ignores what we send, and the errors say so.

Time. Waits that belong to the vehicle's motion run on the vehicle's clock:
the largest time_boot_ms of its telemetry (:attr:`Telemetry.vehicle_time_s`),
so they work against a lockstep stack that runs faster or slower than the
wall clock. Link timeouts (no heartbeat, telemetry gone quiet) are wall-clock.
"""

from __future__ import annotations

import math
import select
import socket
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocols.ardusub import MAV_AUTOPILOT_INVALID, MAV_TYPE_GCS, MavState
from protocols.errors import ConfigError, LinkError
from protocols.mavlink_signing import KEY_BYTES, signing_timestamp_now
from tools.gcs_client.reports import NoVehicleError, StatusText, Telemetry, VehicleHeartbeat
from tools.gcs_client.tracking import TelemetryTracker
from uuv_autopilot.gcs_link import DatagramSocket, LinkSpec

DEFAULT_CONNECT = "udpin:127.0.0.1:14550"
GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = 190  # MAV_COMP_ID_MISSIONPLANNER, as MAVProxy and QGroundControl use
MAVLINK_IFLAG_SIGNED = 1
MAX_DATAGRAM_BYTES = 4096


class VehicleConnection:
    """A MAVLink 2 ground station on one UDP socket, talking to one vehicle (the first one heard).

    Every wait runs :meth:`poll`, which receives, updates the telemetry and
    sends the ground station's heartbeat when due. Not thread-safe: use it
    from one thread.
    """

    def __init__(self, connect: str = DEFAULT_CONNECT, *, system_id: int = GCS_SYSTEM_ID,
                 component_id: int = GCS_COMPONENT_ID, heartbeat_period_s: float = 1.0,
                 stale_after_s: float = 5.0, signing_key: bytes | None = None, signing_link_id: int = 1,
                 sock: DatagramSocket | None = None, clock: Callable[[], float] = time.monotonic) -> None:
        """sock and clock: an open datagram endpoint and the clock of an in-process run (tools.campaign.links)
        instead of a UDP socket and the monotonic clock; waits and timeouts are then on that clock."""
        try:
            self.spec = LinkSpec.parse(connect)
        except ConfigError as ex:
            raise ValueError(str(ex).replace("GCS link", "--connect")) from None
        if signing_key is not None and len(signing_key) != KEY_BYTES:
            raise ValueError(f"a MAVLink signing key has 32 bytes, got {len(signing_key)}")
        self.heartbeat_period_s = heartbeat_period_s
        self.stale_after_s = stale_after_s
        self._now = clock
        self._peer: tuple[str, int] | None = None if self.spec.mode == "udpin" else (self.spec.host, self.spec.port)
        if sock is not None:
            self._sock: DatagramSocket = sock
        else:
            self._sock = self._open_udp()
        self._tx = mavlink.MAVLink(self, system_id, component_id)
        self._rx = mavlink.MAVLink(None, system_id, component_id)
        self._rx.robust_parsing = True
        self.signing = signing_key is not None
        self._vehicle_signs = False
        if signing_key is not None:
            for m in (self._tx, self._rx):
                m.signing.secret_key = bytes(signing_key)
                m.signing.link_id = signing_link_id
                m.signing.timestamp = signing_timestamp_now(time.time())
            self._tx.signing.sign_outgoing = True
        self._target: tuple[int, int] | None = None
        self.tracker = TelemetryTracker()
        self._opened_at_s = self._now()
        self._last_hb_wall = -math.inf
        self._last_hb_vehicle: float | None = None

    # -- transport ---------------------------------------------------------------------------------------

    def _open_udp(self) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setblocking(False)
            sock.bind((self.spec.host, self.spec.port) if self.spec.mode == "udpin" else ("127.0.0.1", 0))
        except OSError as ex:
            sock.close()
            raise LinkError(f"cannot open {self.spec}: {ex} (is another ground station using that port?)") from ex
        return sock

    def _readable(self, timeout_s: float) -> bool:
        """Wait up to timeout_s for a datagram; True when one is pending."""
        ready, _, _ = select.select([self._sock], [], [], timeout_s)
        return bool(ready)

    @property
    def local_address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    @property
    def mav(self):
        """The link's pymavlink encoder: ``mav.<message>_send(...)`` sends one message to the vehicle."""
        return self._tx

    @property
    def target(self) -> tuple[int, int]:
        """(system id, component id) of the vehicle; NoVehicleError before its heartbeat."""
        if self._target is None:
            raise NoVehicleError(f"no vehicle heard on {self.spec} yet: call wait_heartbeat() first")
        return self._target

    def write(self, data: bytes) -> None:
        """File interface for pymavlink's encoder: one packet to the vehicle."""
        if self._peer is None or self._sock.fileno() == -1:
            return
        if self.signing:
            # for the next packet: pymavlink adds one per packet, a signed stream must keep up with the wall clock
            self._tx.signing.timestamp = max(self._tx.signing.timestamp, signing_timestamp_now(time.time()))
        try:
            self._sock.sendto(data, self._peer)
        except OSError as ex:
            raise LinkError(f"cannot send to the vehicle at {self._peer[0]}:{self._peer[1]}: {ex}") from ex

    def close(self) -> None:
        if self._sock.fileno() != -1:
            self._sock.close()

    def __enter__(self) -> VehicleConnection:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def poll(self, timeout_s: float = 0.0) -> list:
        """Receive for up to timeout_s (returning as soon as something arrived); the vehicle's messages."""
        out: list = []
        deadline = self._now() + timeout_s
        while True:
            remaining = deadline - self._now()
            if self._readable(max(0.0, remaining)):
                self._drain(out)
            self._maybe_heartbeat()
            if out or remaining <= 0.0:
                return out

    def poll_for(self, duration_s: float) -> None:
        """Keep receiving for duration_s (wall)."""
        end = self._now() + duration_s
        while self._now() < end:
            self.poll(end - self._now())

    def _drain(self, out: list) -> None:
        while True:
            try:
                data, addr = self._sock.recvfrom(MAX_DATAGRAM_BYTES)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:
                continue  # ICMP port unreachable from an earlier send: the vehicle is not there yet
            except OSError:
                return
            for msg in self._rx.parse_buffer(data) or []:
                if msg.get_type() == "BAD_DATA":
                    continue
                if self._accept(msg, addr):
                    out.append(msg)

    def _accept(self, msg, addr: tuple[str, int]) -> bool:
        if msg.get_header().incompat_flags & MAVLINK_IFLAG_SIGNED:
            self._vehicle_signs = True
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if self._target is None:
            if msg.get_type() != "HEARTBEAT" or msg.type == MAV_TYPE_GCS:
                return False
            self._target = src
            if self.spec.mode == "udpin":
                self._peer = addr
        elif src[0] != self._target[0]:
            return False
        if self.spec.mode == "udpin" and src == self._target:
            self._peer = addr
        self.tracker.update(msg, self._now(), self._target)
        return True

    def _maybe_heartbeat(self) -> None:
        if self._peer is None:
            return
        now = self._now()
        vt = self.tracker.vehicle_time_s
        vehicle_due = (vt is not None and self._last_hb_vehicle is not None
                       and vt - self._last_hb_vehicle >= self.heartbeat_period_s)
        if now - self._last_hb_wall >= self.heartbeat_period_s or vehicle_due:
            self._last_hb_wall = now
            self._last_hb_vehicle = vt
            self._tx.heartbeat_send(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MavState.ACTIVE)

    def signing_hint(self) -> str:
        """Why the vehicle may be ignoring us, for the errors of an unanswered request."""
        if self._vehicle_signs and not self.signing:
            return " (its packets are signed: it ignores unsigned commands; give its key with --signing-key)"
        return ""

    # -- state ---------------------------------------------------------------------------------------------

    def telemetry(self) -> Telemetry:
        return self.tracker.snapshot()

    def take_statustexts(self) -> tuple[StatusText, ...]:
        """The STATUSTEXTs received since the last call (oldest first)."""
        return self.tracker.take_statustexts()

    @property
    def vehicle_time_s(self) -> float | None:
        return self.tracker.vehicle_time_s

    def wait_heartbeat(self, timeout_s: float = 5.0) -> VehicleHeartbeat:
        """The vehicle's next heartbeat; NoVehicleError with the fix when none arrives within timeout_s."""
        deadline = self._now() + timeout_s
        seen = self.tracker.heartbeat
        while self._now() < deadline:
            for msg in self.poll(min(0.1, max(0.0, deadline - self._now()))):
                heartbeat = self.tracker.heartbeat
                if msg.get_type() == "HEARTBEAT" and heartbeat is not None and heartbeat is not seen:
                    return heartbeat
        where = (f"{self.spec}" if self.spec.mode == "udpin" else f"{self.spec} (sending to it)")
        raise NoVehicleError(f"no vehicle heartbeat on {where} within {timeout_s:g} s: "
                             f"is uuv-autopilot running and sending there?")

    def wait_telemetry(self, timeout_s: float = 5.0, *, attitude: bool = True, position: bool = True) -> Telemetry:
        """The snapshot once position and/or attitude have been heard (NoVehicleError after timeout_s, wall)."""
        deadline = self._now() + timeout_s
        while True:
            t = self.tracker
            if (not position or t.position is not None) and (not attitude or t.q is not None):
                return self.telemetry()
            if self._now() >= deadline:
                missing = [n for n, want, got in (("LOCAL_POSITION_NED", position, t.position),
                                                  ("ATTITUDE", attitude, t.q)) if want and got is None]
                raise NoVehicleError(f"no {' or '.join(missing)} from the vehicle within {timeout_s:g} s")
            self.poll(0.05)

    def wait_vehicle_time(self, t_s: float) -> float:
        """Poll until the vehicle's clock reaches t_s; NoVehicleError when its telemetry stops for stale_after_s."""
        while True:
            vt = self.tracker.vehicle_time_s
            if vt is not None and vt >= t_s:
                return vt
            self.poll(0.02)
            self.check_fresh()

    def check_fresh(self) -> None:
        """NoVehicleError when nothing timed came from the vehicle for stale_after_s (wall; since opening at first)."""
        last = self.tracker.timed_at_s if self.tracker.timed_at_s is not None else self._opened_at_s
        quiet = self._now() - last
        if quiet > self.stale_after_s:
            raise NoVehicleError(f"the vehicle's telemetry stopped: nothing timed from it for {quiet:.1f} s")

    def wait_state(self, predicate: Callable[[VehicleHeartbeat], bool],
                   timeout_s: float = 3.0) -> VehicleHeartbeat | None:
        """The first heartbeat (within timeout_s, wall) for which predicate holds, None if none does."""
        deadline = self._now() + timeout_s
        while True:
            hb = self.tracker.heartbeat
            if hb is not None and predicate(hb):
                return hb
            if self._now() >= deadline:
                return None
            self.poll(min(0.1, max(0.0, deadline - self._now())))
