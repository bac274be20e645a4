"""The DroneCAN multicast bus as a python-can interface: ``can.Bus(interface="dronecan_mcast", channel="0")``.

ArduPilot SITL (SIM_CAN_TYPE=1), AP_Periph SITL, pydronecan (``mcast:0``) and the DroneCAN GUI Tool share
CAN buses as UDP multicast; python-can's own ``udp_multicast`` speaks msgpack on other groups, so none of
them would hear it. Registered under python-can's ``can.interface`` entry point, so ``CAN_INTERFACE=
dronecan_mcast`` works for any python-can program.

Wire format (pydronecan ``dronecan/driver/mcast.py``, ArduPilot ``libraries/AP_HAL_SITL/CAN_Multicast.cpp``)
=============================================================================================================
One CAN frame per datagram to group 239.65.82.<bus> (bus 0..255 = the channel), UDP port 57732::

    u16 magic 0x2934 | u16 CRC-16-CCITT-FALSE of every byte after it | u16 flags (bit 0 = CAN FD)
    | u32 message id (bit 31 = 29-bit extended id) | data (0..8 bytes, or a CAN FD length up to 64)

all little endian. A datagram that is short, has another magic, a reserved id bit, a data length CAN cannot
carry (``framing_errors``) or a wrong CRC (``crc_errors``) is counted and dropped, never raised.

Where packets go
================
``interface_address`` (default ``127.0.0.1``) is where the socket joins the group and sends from
(IP_MULTICAST_IF), with TTL ``ttl`` (default 0): on loopback neither a frame nor a membership report leaves
the host, and every process on it that joined on loopback hears the bus. pydronecan and ArduPilot SITL join on
INADDR_ANY, which is the interface of the default route; to share a bus with them give
``interface_address="0.0.0.0"`` (or that interface's address): frames still stay on the host at TTL 0, but
the kernel announces the membership (IGMP) on that interface's network.

Our own frames come back through the loopback; they are told by their source address (the sending socket's
own address and port, as pydronecan does) and dropped unless ``receive_own_messages=True``.
"""

from __future__ import annotations

import binascii
import errno
import ipaddress
import logging
import select
import socket
import struct
import time

import can

GROUP_BASE = "239.65.82."
PORT = 57732
MAGIC = 0x2934
FLAG_CANFD = 0x0001
EXTENDED_ID = 1 << 31
HEADER = struct.Struct("<HHHI")
CRC_BODY = struct.Struct("<HI")
MAX_DATAGRAM = HEADER.size + 64
FD_LENGTHS = frozenset((*range(9), 12, 16, 20, 24, 32, 48, 64))
DEFAULT_INTERFACE_ADDRESS = "127.0.0.1"
# a datagram costs ~1 KiB of socket buffer whatever its size: the default ~200 KiB holds a burst of only ~250 frames
RECEIVE_BUFFER_BYTES = 4 << 20

log = logging.getLogger(__name__)


def bus_number(channel: object) -> int:
    """The logical bus of a channel ("0".."255", or an int); ValueError says what is accepted."""
    text = str(channel).strip()
    if text.startswith("mcast:"):
        text = text[len("mcast:"):] or "0"
    if not text.isdigit() or not 0 <= int(text) <= 255:
        raise ValueError(f"dronecan_mcast channel must be a bus number 0..255 (group {GROUP_BASE}<bus>), "
                         f"got {channel!r}")
    return int(text)


def encode(msg: can.Message) -> bytes:
    """The datagram of one data frame; ValueError for what the format cannot carry."""
    if msg.is_error_frame or msg.is_remote_frame:
        raise ValueError("the DroneCAN multicast format carries data frames only, not error or remote frames")
    return encode_frame(msg.arbitration_id, bytes(msg.data), extended=msg.is_extended_id, fd=msg.is_fd)


def encode_frame(can_id: int, data: bytes, *, extended: bool = True, fd: bool = False) -> bytes:
    """The datagram of the data frame (can_id, data); ValueError for what the format cannot carry."""
    if len(data) not in (FD_LENGTHS if fd else range(9)):
        raise ValueError(f"a {'CAN FD' if fd else 'classic CAN'} frame cannot carry {len(data)} data bytes")
    if not 0 <= can_id <= (0x1FFFFFFF if extended else 0x7FF):
        raise ValueError(f"CAN id {can_id:#x} does not fit a {'29' if extended else '11'}-bit id")
    body = CRC_BODY.pack(FLAG_CANFD if fd else 0, can_id | (EXTENDED_ID if extended else 0)) + data
    return struct.pack("<HH", MAGIC, binascii.crc_hqx(body, 0xFFFF)) + body


def decode(datagram: bytes) -> tuple[int, bool, bool, bytes] | str:
    """(id, extended, fd, data) of a datagram, or what is wrong with it ("crc: ..." for a CRC mismatch)."""
    if len(datagram) < HEADER.size:
        return f"{len(datagram)} bytes, shorter than the {HEADER.size}-byte header"
    magic, crc, flags, message_id = HEADER.unpack_from(datagram)
    if magic != MAGIC:
        return f"magic {magic:#06x}, expected {MAGIC:#06x}"
    if binascii.crc_hqx(datagram[4:], 0xFFFF) != crc:
        return f"crc: CRC {crc:#06x} does not match the packet's {binascii.crc_hqx(datagram[4:], 0xFFFF):#06x}"
    extended = bool(message_id & EXTENDED_ID)
    can_id = message_id & ~EXTENDED_ID
    if can_id > (0x1FFFFFFF if extended else 0x7FF):
        return f"message id {message_id:#010x} sets bits a {'29' if extended else '11'}-bit CAN id does not have"
    fd = bool(flags & FLAG_CANFD)
    data = datagram[HEADER.size:]
    if len(data) not in (FD_LENGTHS if fd else range(9)):
        return f"{len(data)} data bytes, which a {'CAN FD' if fd else 'classic CAN'} frame cannot carry"
    return can_id, extended, fd, data


class DroneCanMulticastBus(can.BusABC):
    """One logical DroneCAN multicast bus (see the module docstring)."""

    def __init__(
        self,
        channel: object = "0",
        can_filters: can.typechecking.CanFilters | None = None,
        *,
        interface_address: str = DEFAULT_INTERFACE_ADDRESS,
        ttl: int = 0,
        port: int = PORT,
        receive_own_messages: bool = False,
        fd: bool = True,
        **kwargs: object,
    ) -> None:
        try:
            bus = bus_number(channel)
        except ValueError as ex:
            raise can.CanInitializationError(f"dronecan_mcast: {ex}") from None
        try:
            address = ipaddress.IPv4Address(interface_address)
        except ValueError:
            raise can.CanInitializationError(f"dronecan_mcast: interface_address must be an IPv4 address such as "
                                             f"127.0.0.1 or 0.0.0.0, got {interface_address!r}") from None
        if not 0 <= int(ttl) <= 255:
            raise can.CanInitializationError(f"dronecan_mcast: ttl must be 0..255, got {ttl!r}")
        if not 0 < int(port) < 65536:
            raise can.CanInitializationError(f"dronecan_mcast: port must be 1..65535, got {port!r}")
        self.channel = str(bus)
        self.group = (f"{GROUP_BASE}{bus}", int(port))
        self.channel_info = f"DroneCAN multicast bus {bus} ({self.group[0]}:{port} on {address})"
        self.receive_own_messages = receive_own_messages
        self.framing_errors = 0
        self.crc_errors = 0
        self.last_error: str | None = None
        self._rx, self._tx = self._open(address, int(ttl))
        own_ip, self._own_port = self._tx.getsockname()
        self._own_ip = None if own_ip == "0.0.0.0" else own_ip
        if fd:
            self._can_protocol = can.CanProtocol.CAN_FD
        super().__init__(channel=self.channel, can_filters=can_filters, **kwargs)

    def _open(self, address: ipaddress.IPv4Address, ttl: int) -> tuple[socket.socket, socket.socket]:
        """The receiving socket (bound to the group, joined on address) and the sending one (from address)."""
        rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        try:
            rx.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
            rx.bind(self.group)  # bound to the group: no other group's datagrams on this port
            rx.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, socket.inet_aton(self.group[0]) + address.packed)
            rx.setblocking(False)
            tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, address.packed)
            tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, ttl)
            tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            tx.bind((str(address), 0))
        except OSError as ex:
            rx.close()
            tx.close()
            hint = " (no multicast route to it: keep interface_address=127.0.0.1)" if ex.errno == errno.ENODEV else ""
            raise can.CanInitializationError(f"dronecan_mcast: cannot join {self.group[0]}:{self.group[1]} on "
                                             f"{address}: {ex.strerror or ex}{hint}") from ex
        return rx, tx

    def _is_own(self, source: tuple[str, int]) -> bool:
        return source[1] == self._own_port and (self._own_ip is None or source[0] == self._own_ip)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            try:
                datagram, source = self._rx.recvfrom(MAX_DATAGRAM + 1)
            except BlockingIOError:
                wait = None if deadline is None else deadline - time.monotonic()
                if wait is not None and wait <= 0.0:
                    return None, False
                if not select.select([self._rx], [], [], wait)[0]:
                    return None, False
                continue
            except OSError as ex:
                raise can.CanOperationError(f"dronecan_mcast: receive on {self.group[0]} failed: {ex}") from ex
            own = self._is_own(source)
            if own and not self.receive_own_messages:
                continue
            frame = decode(datagram)
            if isinstance(frame, str):
                self._count(frame, source)
                continue
            can_id, extended, fd, data = frame
            return can.Message(timestamp=time.time(), arbitration_id=can_id, is_extended_id=extended, is_fd=fd,
                               data=data, channel=self.channel, is_rx=not own), False

    def _count(self, problem: str, source: tuple[str, int]) -> None:
        if problem.startswith("crc: "):
            self.crc_errors += 1
            problem = problem[len("crc: "):]
        else:
            self.framing_errors += 1
        first = self.last_error is None
        self.last_error = f"{problem} (from {source[0]}:{source[1]})"
        log.log(logging.WARNING if first else logging.DEBUG, "dronecan_mcast bus %s: dropped a datagram: %s",
                self.channel, self.last_error)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        try:
            datagram = encode(msg)
        except ValueError as ex:
            raise can.CanOperationError(f"dronecan_mcast: {ex}") from None
        self._send(datagram)

    def _send(self, datagram: bytes) -> None:
        try:
            self._tx.sendto(datagram, self.group)
        except OSError as ex:
            raise can.CanOperationError(f"dronecan_mcast: send to {self.group[0]} failed: {ex}") from ex

    # Frames without can.Message objects, for protocols.canbus.CanPort (a lockstep tick's cost is per frame).

    def send_frame(self, can_id: int, data: bytes) -> None:
        """Send one classic data frame with a 29-bit id."""
        try:
            datagram = encode_frame(can_id, data)
        except ValueError as ex:
            raise can.CanOperationError(f"dronecan_mcast: {ex}") from None
        self._send(datagram)

    def receive_frame(self) -> tuple[int, bool, bool, bytes] | None:
        """The next pending frame of another sender as (id, extended, fd, data), or None at once.

        As recv(): own frames skipped unless receive_own_messages, bad datagrams counted and
        dropped; python-can's software filters are not applied (CanPort sets none).
        """
        while True:
            try:
                datagram, source = self._rx.recvfrom(MAX_DATAGRAM + 1)
            except BlockingIOError:
                return None
            except OSError as ex:
                raise can.CanOperationError(f"dronecan_mcast: receive on {self.group[0]} failed: {ex}") from ex
            if not self.receive_own_messages and self._is_own(source):
                continue
            frame = decode(datagram)
            if isinstance(frame, str):
                self._count(frame, source)
                continue
            return frame

    def fileno(self) -> int:
        return self._rx.fileno()

    def shutdown(self) -> None:
        super().shutdown()
        self._rx.close()
        self._tx.close()

    @staticmethod
    def _detect_available_configs() -> list[can.typechecking.AutoDetectedConfig]:
        return [{"interface": "dronecan_mcast", "channel": "0"}]
