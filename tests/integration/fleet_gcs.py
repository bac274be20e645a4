"""A ground station for several vehicles on one UDP port, as QGroundControl is one: pymavlink only, no project code.

Every vehicle sends to the port; the ground station tells them apart by the
system id of their packets and learns the address each sends from. It sends
its HEARTBEAT to every vehicle, and every request to every vehicle, addressed
by target_system (QGroundControl's UDP link also writes to every peer it has
heard), so a vehicle that acted on a request meant for another would show.
"""

from __future__ import annotations

import select
import socket
import time
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = 190
MAV_TYPE_SUBMARINE = 12
GUIDED = 4
HEARTBEAT_PERIOD_S = 0.5
POSITION_ONLY = (mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                 | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)


@dataclass
class SeenVehicle:
    """What one system id sent: where from, its last messages by type, its clock and its positions."""

    system_id: int
    address: tuple[str, int]
    last: dict[str, object] = field(default_factory=dict)
    time_s: float = 0.0  # its clock: the largest time_boot_ms it reported
    track: list[tuple[float, tuple[float, float, float]]] = field(default_factory=list)  # (time_s, LOCAL_POSITION_NED)
    acks: list[object] = field(default_factory=list)
    texts: list[str] = field(default_factory=list)

    @property
    def armed(self) -> bool:
        hb = self.last.get("HEARTBEAT")
        return hb is not None and bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def position(self) -> tuple[float, float, float] | None:
        return self.track[-1][1] if self.track else None


class FleetGcs:
    """One UDP port, every vehicle on it (module docstring). Not thread-safe."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.setblocking(False)
        self.mav = mavlink.MAVLink(None, GCS_SYSTEM_ID, GCS_COMPONENT_ID)
        self._parsers: dict[tuple[str, int], mavlink.MAVLink] = {}
        self.vehicles: dict[int, SeenVehicle] = {}
        self._last_heartbeat = 0.0

    def close(self) -> None:
        self.sock.close()

    def send(self, msg) -> None:
        """msg to every vehicle heard (its target_system says which one it is for)."""
        data = msg.pack(self.mav)
        for v in self.vehicles.values():
            self.sock.sendto(data, v.address)

    def poll(self, timeout_s: float = 0.05) -> None:
        now = time.monotonic()
        if now - self._last_heartbeat >= HEARTBEAT_PERIOD_S and self.vehicles:
            self._last_heartbeat = now
            self.send(self.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                mavlink.MAV_STATE_ACTIVE))
        ready, _, _ = select.select([self.sock], [], [], timeout_s)
        while ready:
            try:
                data, address = self.sock.recvfrom(65536)
            except BlockingIOError:
                return
            parser = self._parsers.setdefault(address, mavlink.MAVLink(None, GCS_SYSTEM_ID, GCS_COMPONENT_ID))
            parser.robust_parsing = True
            for msg in parser.parse_buffer(data) or []:
                if msg.get_type() != "BAD_DATA":
                    self._take(msg, address)

    def _take(self, msg, address) -> None:
        sysid = msg.get_srcSystem()
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.type == mavlink.MAV_TYPE_GCS:
            return
        v = self.vehicles.get(sysid)
        if v is None:
            if kind != "HEARTBEAT":
                return
            v = self.vehicles[sysid] = SeenVehicle(sysid, address)
        v.address = address
        v.last[kind] = msg
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is not None:
            v.time_s = max(v.time_s, boot_ms * 1e-3)
        if kind == "LOCAL_POSITION_NED":
            v.track.append((msg.time_boot_ms * 1e-3, (msg.x, msg.y, msg.z)))
        elif kind == "COMMAND_ACK":
            v.acks.append(msg)
        elif kind == "STATUSTEXT":
            v.texts.append(msg.text)

    def wait(self, predicate, timeout_s: float, what: str):
        """Poll until predicate() is true (and return its value); AssertionError naming what after timeout_s (wall)."""
        deadline = time.monotonic() + timeout_s
        while True:
            value = predicate()
            if value:
                return value
            if time.monotonic() > deadline:
                seen = {k: (v.time_s, v.texts[-3:]) for k, v in self.vehicles.items()}
                raise AssertionError(f"{what} within {timeout_s:g} s; vehicles (time, last texts): {seen}")
            self.poll()

    def command(self, sysid: int, command: int, *params: float, timeout_s: float = 10.0) -> int:
        """COMMAND_LONG for system sysid (to every vehicle, again each second); the result of its COMMAND_ACK."""
        v = self.vehicles[sysid]
        p = list(params) + [0.0] * (7 - len(params))
        deadline = time.monotonic() + timeout_s
        for confirmation in range(int(timeout_s) + 1):
            seen = len(v.acks)
            self.send(self.mav.command_long_encode(sysid, 1, command, confirmation, *p))
            end = min(deadline, time.monotonic() + 1.0)
            while time.monotonic() < end:
                self.poll()
                ack = next((a for a in v.acks[seen:] if a.command == command), None)
                if ack is not None:
                    return ack.result
        raise AssertionError(f"system {sysid} never answered command {command}; its texts {v.texts[-5:]}")

    def param_set(self, sysid: int, name: str, value: float, timeout_s: float = 10.0) -> float:
        """PARAM_SET for sysid (to every vehicle) with the type its PARAM_VALUE gives; the value it echoes."""
        v = self.vehicles[sysid]

        def answer():
            pv = v.last.get("PARAM_VALUE")
            return pv if pv is not None and pv.param_id == name else None

        v.last.pop("PARAM_VALUE", None)
        self.send(self.mav.param_request_read_encode(sysid, 1, name.encode(), -1))
        current = self.wait(answer, timeout_s, f"system {sysid}'s PARAM_VALUE {name}")
        v.last.pop("PARAM_VALUE", None)
        self.send(self.mav.param_set_encode(sysid, 1, name.encode(), value, current.param_type))
        return self.wait(answer, timeout_s, f"system {sysid}'s PARAM_VALUE {name} after PARAM_SET").param_value

    def arm_guided(self, sysid: int) -> None:
        for command, params in ((mavlink.MAV_CMD_DO_SET_MODE, (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED)),
                                (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,))):
            result = self.command(sysid, command, *params)
            assert result == mavlink.MAV_RESULT_ACCEPTED, (sysid, command, result, self.vehicles[sysid].texts[-5:])
        self.wait(lambda: self.vehicles[sysid].armed, 10.0, f"system {sysid} armed in its heartbeat")

    def goto(self, sysid: int, ned_m: tuple[float, float, float]) -> float:
        """SET_POSITION_TARGET_LOCAL_NED (position only) for sysid, sent to every vehicle; the vehicle's time then."""
        v = self.vehicles[sysid]
        self.send(self.mav.set_position_target_local_ned_encode(
            int(v.time_s * 1e3), sysid, 1, mavlink.MAV_FRAME_LOCAL_NED, POSITION_ONLY, *ned_m, 0.0, 0.0, 0.0,
            0.0, 0.0, 0.0, 0.0, 0.0))
        return v.time_s
