"""The MAVLink 2 ground-station link: UDP transport, parsing, signing, tlog.

One :class:`GcsLink` per configured link (``udpout:HOST:PORT`` sends to a
ground station, ``udpin:HOST:PORT`` listens on a port). Like ArduPilot, a link
sends every message to its configured destination (udpout) and to every peer
that sent it a valid packet within ``peer_timeout_s``, all from its one socket,
so each peer is answered on the socket it talks to.

Receiving never raises: :meth:`GcsLink.poll` reads at most
``max_datagrams_per_poll`` datagrams, scans each one for MAVLink 1/2 frames,
and counts what it drops (garbage bytes, CRC errors, truncated frames, bad
signatures, unknown ids, messages for other systems, malformed content) in
:attr:`GcsLink.stats`. After a failed frame the scan resumes one byte after
its start marker, so the parser resynchronises inside a datagram, and every
datagram starts afresh.

Signing (:class:`Signing`, shared by all links as in ArduPilot): with a key,
incoming packets must carry a valid signature (RADIO_STATUS and RADIO are
accepted unsigned) and every outgoing packet is signed; without a key all
packets are accepted and nothing is signed. A SETUP_SIGNING addressed to us
that passes this check installs a new key (all zeros with timestamp 0
disables signing), persisted to the key file when one is configured.

:class:`TlogWriter` records every packet sent and received in MAVProxy's
.tlog format: an 8-byte big-endian wall-clock timestamp in microseconds
followed by the raw packet.
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import socket
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, BinaryIO, Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocols.ardusub import MAV_COMP_ID_AUTOPILOT1, UNSIGNED_ACCEPTED
from protocols.errors import ConfigError, LinkError, ProtocolError
from protocols.mavlink_signing import read_key_file, signing_timestamp_now
from uuv_autopilot.atomic_file import atomic_write
from uuv_autopilot.log_budget import LogBudget
from uuv_autopilot.mavlink_messages import Inbound, SetupSigning, Source, addressed_to, translate
from uuv_autopilot.mission.messages import translate as translate_mission

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
SIGNATURE_LEN = 13
MAX_DATAGRAM_BYTES = 2048
DEFAULT_GCS_LINK = "udpout:127.0.0.1:14550"
NEW_STREAM_MAX_AGE = 60 * 100_000  # a new signed stream may lag our timestamp by 60 s (10 us units)

Clock = Callable[[], float]


class DatagramSocket(Protocol):
    """What a link needs of its socket: a UDP socket, or an in-process endpoint (tools.campaign.links)."""

    def sendto(self, data: bytes, address: tuple[str, int], /) -> int: ...

    def recvfrom(self, size: int, /) -> tuple[bytes, Any]: ...

    def getsockname(self) -> Any: ...

    def fileno(self) -> int: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class LinkSpec:
    """A GCS link as given on the command line: udpout:HOST:PORT or udpin:HOST:PORT."""

    mode: str
    host: str
    port: int

    @staticmethod
    def parse(text: str) -> LinkSpec:
        mode, _, rest = text.partition(":")
        host, _, port_text = rest.rpartition(":")
        if mode == "udp":
            mode = "udpin"
        if mode not in ("udpout", "udpin") or not host or not port_text.isdigit():
            raise ConfigError(f"GCS link {text!r}: expected udpout:HOST:PORT or udpin:HOST:PORT")
        port = int(port_text)
        if not (0 < port < 65536 or (port == 0 and mode == "udpin")):
            raise ConfigError(f"GCS link {text!r}: port must be 1..65535 (0 only for udpin)")
        try:
            ipaddress.ip_address(host)
        except ValueError:
            raise ConfigError(f"GCS link {text!r}: host must be an IPv4 address like 127.0.0.1") from None
        return LinkSpec(mode, host, port)

    def __str__(self) -> str:
        return f"{self.mode}:{self.host}:{self.port}"


class Signing:
    """MAVLink 2 signing state shared by every GcsLink of the process."""

    def __init__(
        self, key: bytes | None = None, key_path: Path | str | None = None, wall_clock: Clock = time.time
    ) -> None:
        self.state = mavlink.MAVLinkSigning()
        self.state.allow_unsigned_callback = lambda _mav, msg_id: msg_id in UNSIGNED_ACCEPTED
        self.key_path = Path(key_path) if key_path is not None else None
        self._wall_clock = wall_clock
        if key is None and self.key_path is not None and self.key_path.exists():
            key = read_key_file(self.key_path)
        if key is not None:
            self._install(key, 0)

    @property
    def enabled(self) -> bool:
        return self.state.secret_key is not None

    def _install(self, key: bytes, initial_timestamp: int) -> None:
        if len(key) != 32:
            raise ValueError(f"a signing key has 32 bytes, got {len(key)}")
        if key == bytes(32) and initial_timestamp == 0:
            self.state.secret_key = None
            self.state.sign_outgoing = False
            return
        self.state.secret_key = bytes(key)
        self.state.sign_outgoing = True
        self.state.timestamp = max(self.state.timestamp, initial_timestamp, signing_timestamp_now(self._wall_clock()))

    def set_key(self, key: bytes, initial_timestamp: int = 0) -> None:
        """Install (and persist, if a key file is configured) a key; zeros + timestamp 0 disable."""
        self._install(key, initial_timestamp)
        if self.key_path is not None:
            atomic_write(self.key_path, (bytes(key).hex() + "\n").encode("ascii"))

    def refresh_timestamp(self) -> None:
        """Keep the outgoing timestamp at least the wall clock (pymavlink only adds 1 per packet)."""
        self.state.timestamp = max(self.state.timestamp, signing_timestamp_now(self._wall_clock()))


class _MAVLink(mavlink.MAVLink):
    """pymavlink's MAVLink with a signature check that verifies the HMAC before the timestamp.

    pymavlink 2.4.50 records a stream's timestamp before comparing signatures,
    so one forged packet with a future timestamp would lock out the real
    sender; the MAVLink C library (and this check) compare first.
    """

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        signing = self.signing
        digest = hashlib.sha256(signing.secret_key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
            return False
        stream = (msgbuf[-13], srcSystem, srcComponent)
        timestamp = int.from_bytes(msgbuf[-12:-6], "little")
        last = signing.stream_timestamps.get(stream)
        if last is not None and timestamp <= last:
            return False
        if last is None and timestamp + NEW_STREAM_MAX_AGE < signing.timestamp:
            return False
        signing.stream_timestamps[stream] = timestamp
        signing.timestamp = max(signing.timestamp, timestamp)
        return True


class TlogWriter:
    """MAVProxy .tlog: per packet, big-endian uint64 wall-clock microseconds, then the packet."""

    def __init__(self, path: Path | str, wall_clock: Clock = time.time, flush_interval_s: float = 1.0,
                 budget: LogBudget | None = None) -> None:
        try:
            self._file: BinaryIO | None = open(path, "ab")
        except OSError as ex:
            raise LinkError(f"cannot open telemetry log {path}: {ex}") from ex
        self._what = f"telemetry log {path}"
        self._budget = budget if budget is not None else LogBudget()
        self._wall_clock = wall_clock
        self._flush_interval_s = flush_interval_s
        self._last_flush = wall_clock()

    def write(self, packet: bytes) -> None:
        if self._file is None:
            return
        if not self._budget.take(8 + len(packet), self._what):
            return
        now = self._wall_clock()
        self._file.write(struct.pack(">Q", int(now * 1e6)) + packet)
        if now - self._last_flush >= self._flush_interval_s:
            self._file.flush()
            self._last_flush = now

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


@dataclass
class LinkStats:
    """Counters of one link; the drop counters are what the fuzz test watches."""

    datagrams: int = 0
    received: int = 0
    sent: int = 0
    garbage_runs: int = 0
    crc_errors: int = 0
    truncated: int = 0
    parse_errors: int = 0
    signature_rejects: int = 0
    unknown_ids: int = 0
    not_for_us: int = 0
    invalid_content: int = 0
    send_errors: int = 0

    def dropped(self) -> int:
        not_drops = ("datagrams", "received", "sent", "send_errors")
        return sum(getattr(self, f.name) for f in fields(self) if f.name not in not_drops)


def _is_loopback(host: str) -> bool:
    return ipaddress.ip_address(host).is_loopback


class GcsLink:
    """One UDP MAVLink 2 link to ground stations."""

    def __init__(
        self,
        spec: LinkSpec | str,
        *,
        index: int = 0,
        system_id: int = 1,
        component_id: int = MAV_COMP_ID_AUTOPILOT1,
        signing: Signing | None = None,
        tlog: TlogWriter | None = None,
        peer_timeout_s: float = 10.0,
        max_peers: int = 8,
        max_datagrams_per_poll: int = 64,
        sock: DatagramSocket | None = None,
    ) -> None:
        """sock: an open datagram endpoint to use instead of a UDP socket (an in-process run's, already bound)."""
        self.spec = LinkSpec.parse(spec) if isinstance(spec, str) else spec
        self.index = index
        self.signing = signing if signing is not None else Signing()
        self.tlog = tlog
        self.peer_timeout_s = peer_timeout_s
        self.max_peers = max_peers
        self.max_datagrams_per_poll = max_datagrams_per_poll
        self.stats = LinkStats()
        self.mav = _MAVLink(None, system_id, component_id)
        self.mav.signing = self.signing.state
        self._peers: dict[tuple[str, int], float] = {}
        self._dest: tuple[str, int] | None = None
        if sock is not None:
            self._sock: DatagramSocket = sock
            self._dest = None if self.spec.mode == "udpin" else (self.spec.host, self.spec.port)
            return
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setblocking(False)
            if self.spec.mode == "udpin":
                self._sock.bind((self.spec.host, self.spec.port))
            else:
                self._sock.bind(("127.0.0.1" if _is_loopback(self.spec.host) else "0.0.0.0", 0))
                self._dest = (self.spec.host, self.spec.port)
        except OSError as ex:
            self._sock.close()
            raise LinkError(f"GCS link {self.spec}: cannot open UDP socket: {ex}") from ex

    @property
    def system_id(self) -> int:
        return self.mav.srcSystem

    @system_id.setter
    def system_id(self, value: int) -> None:
        if not 1 <= value <= 255:
            raise ValueError(f"system id {value} must be 1..255")
        self.mav.srcSystem = value

    @property
    def component_id(self) -> int:
        return self.mav.srcComponent

    @property
    def local_address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    @property
    def peers(self) -> tuple[tuple[str, int], ...]:
        return tuple(self._peers)

    def destinations(self) -> list[tuple[str, int]]:
        out = [] if self._dest is None else [self._dest]
        out.extend(p for p in self._peers if p != self._dest)
        return out

    def close(self) -> None:
        if self._sock.fileno() != -1:
            self._sock.close()

    def send(self, msg: Any) -> None:
        """Pack msg once (signed if a key is set) and send it to the destination and every live peer."""
        if self._sock.fileno() == -1:
            return
        if self.signing.enabled:
            self.signing.refresh_timestamp()
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.stats.sent += 1
        if self.tlog is not None:
            self.tlog.write(data)
        for addr in self.destinations():
            try:
                self._sock.sendto(data, addr)
            except OSError:
                # a full socket buffer or an unreachable peer must not stop the loop
                self.stats.send_errors += 1

    def poll(self, now_s: float) -> list[Inbound]:
        """Typed messages received since the last poll (bounded work; never raises on bad input)."""
        self._expire_peers(now_s)
        out: list[Inbound] = []
        if self._sock.fileno() == -1:
            return out
        for _ in range(self.max_datagrams_per_poll):
            try:
                data, addr = self._sock.recvfrom(MAX_DATAGRAM_BYTES)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                # ICMP errors from earlier sends surface here on some systems: not fatal
                self.stats.send_errors += 1
                continue
            self.stats.datagrams += 1
            self._parse_datagram(data, addr, now_s, out)
        return out

    def _expire_peers(self, now_s: float) -> None:
        stale = [p for p, t in self._peers.items() if now_s - t > self.peer_timeout_s]
        for p in stale:
            del self._peers[p]

    def _note_peer(self, addr: tuple[str, int], now_s: float) -> None:
        if addr not in self._peers and len(self._peers) >= self.max_peers:
            oldest = min(self._peers, key=self._peers.__getitem__)
            del self._peers[oldest]
        self._peers[addr] = now_s

    def _parse_datagram(self, data: bytes, addr: tuple[str, int], now_s: float, out: list[Inbound]) -> None:
        n = len(data)
        i = 0
        while i < n:
            j = self._next_magic(data, i)
            if j != i:
                self.stats.garbage_runs += 1
                if j < 0:
                    return
                i = j
            frame_len = self._frame_length(data, i)
            if frame_len is None:
                i += 1
                continue
            if i + frame_len > n:
                self.stats.truncated += 1
                i += 1
                continue
            frame = bytearray(data[i:i + frame_len])
            consumed = self._decode_frame(frame, addr, now_s, out)
            i += frame_len if consumed else 1

    @staticmethod
    def _next_magic(data: bytes, start: int) -> int:
        a = data.find(MAGIC_V2, start)
        b = data.find(MAGIC_V1, start)
        if a < 0:
            return b
        if b < 0:
            return a
        return min(a, b)

    def _frame_length(self, data: bytes, i: int) -> int | None:
        if data[i] == MAGIC_V2:
            if len(data) - i < 3:
                self.stats.truncated += 1
                return None
            incompat = data[i + 2]
            if incompat & ~mavlink.MAVLINK_IFLAG_SIGNED:
                self.stats.parse_errors += 1
                return None
            return 12 + data[i + 1] + (SIGNATURE_LEN if incompat & mavlink.MAVLINK_IFLAG_SIGNED else 0)
        if len(data) - i < 2:
            self.stats.truncated += 1
            return None
        return 8 + data[i + 1]

    def _decode_frame(self, frame: bytearray, addr: tuple[str, int], now_s: float, out: list[Inbound]) -> bool:
        """Decode one framed packet; True if the frame was a real packet (skip it whole)."""
        rejects_before = self.signing.state.reject_count + self.signing.state.badsig_count
        try:
            msg = self.mav.decode(frame)
        except mavlink.MAVError as ex:
            if self.signing.state.reject_count + self.signing.state.badsig_count != rejects_before:
                self.stats.signature_rejects += 1
                return True
            if "CRC" in str(ex):
                self.stats.crc_errors += 1
            else:
                self.stats.parse_errors += 1
            return False
        except (struct.error, ValueError, TypeError, IndexError):
            self.stats.parse_errors += 1
            return False
        if isinstance(msg, mavlink.MAVLink_unknown):
            self.stats.unknown_ids += 1
            return True
        self._note_peer(addr, now_s)
        self.stats.received += 1
        if self.tlog is not None:
            self.tlog.write(bytes(frame))
        signed = frame[0] == MAGIC_V2 and bool(frame[2] & mavlink.MAVLINK_IFLAG_SIGNED)
        source = Source(self.index, addr, msg.get_srcSystem(), msg.get_srcComponent(), signed)
        try:
            typed = translate(msg, source, now_s) or translate_mission(msg, source, now_s)
        except (ProtocolError, ValueError, TypeError):
            # ProtocolError is the expected case; the others guard odd field values pymavlink lets through
            self.stats.invalid_content += 1
            return True
        if typed is None:
            return True
        if not addressed_to(typed, self.system_id, self.component_id):
            self.stats.not_for_us += 1
            return True
        if isinstance(typed, SetupSigning):
            self.signing.set_key(typed.secret_key, typed.initial_timestamp)
        out.append(typed)
        return True
