"""Bus selection and the one adapter over python-can both CAN ends use.

Which bus, in order of precedence:

1. command-line flags (``--can-interface``, ``--can-channel``, ``--can-bitrate``,
   ``--can-port``, ``--can-log``), see ``add_bus_arguments``;
2. python-can's own configuration: ``CAN_INTERFACE``/``CAN_CHANNEL``/``CAN_BITRATE``/
   ``CAN_CONFIG`` environment variables and ``~/.canrc``-style files
   (``can.util.load_config``);
3. the default: ``socketcan`` on ``vcan0`` when ``/sys/class/net/vcan0`` exists,
   falling back to ``dronecan_mcast`` bus 0 (protocols.dronecan_mcast: the bus ArduPilot
   SITL, pydronecan and the DroneCAN GUI Tool call ``mcast:0``), on loopback with TTL 0.

python-can's own ``udp_multicast`` stays available as a private bus of our processes
(``--can-port`` picks it apart from other stacks); it is only accepted on an interface-local (scope 1) IPv6 group with
hop limit 0, so no frame and no MLD report ever leaves this host; site-scope (ff15,
python-can's default) and IPv4 groups are refused with a ConfigError.

A ``.log`` recording path gives a ``candump -L`` compatible file through python-can's
CanutilsLogWriter (other suffixes pick python-can's other writers).
"""

from __future__ import annotations

import argparse
import ipaddress
import logging
import os
import select
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import can

from protocols.dronecan_frames import CanFrame
from protocols.dronecan_mcast import DroneCanMulticastBus, bus_number
from protocols.errors import ConfigError, LinkError

MULTICAST_GROUP = "ff11:7079:7468:6f6e:6465:6d6f:6d63:6173"
MULTICAST_HOP_LIMIT = 0
VCAN_CHANNEL = "vcan0"
VIRTUAL_CHANNEL = "uuv-can"
DEFAULT_BITRATE = 1_000_000
SYS_CLASS_NET = "/sys/class/net"

_DEFAULT_CHANNELS = {"socketcan": VCAN_CHANNEL, "udp_multicast": MULTICAST_GROUP, "virtual": VIRTUAL_CHANNEL,
                     "dronecan_mcast": "0"}
_PORTED = ("udp_multicast", "dronecan_mcast")
_OWN_KEYS = {"interface", "channel", "bitrate", "port", "bustype"}

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class BusConfig:
    """One way to open a python-can bus, and where that choice came from.

    ``origin`` is "flags", "python-can config" or "default"; ``options`` are further
    keyword arguments from python-can's configuration, passed through to can.Bus.
    """

    interface: str
    channel: str
    bitrate: int = DEFAULT_BITRATE
    port: int | None = None
    log_path: str | None = None
    origin: str = "default"
    options: tuple[tuple[str, object], ...] = ()

    def __post_init__(self) -> None:
        if self.interface not in can.VALID_INTERFACES:
            raise ConfigError(
                f"unknown python-can interface {self.interface!r} ({self.origin}); "
                f"expected one of {', '.join(sorted(can.VALID_INTERFACES))}"
            )
        if self.bitrate <= 0:
            raise ConfigError(f"CAN bitrate must be > 0 bit/s, got {self.bitrate!r} ({self.origin})")
        if self.port is not None and not 0 < self.port < 65536:
            raise ConfigError(f"{self.interface} port must be 1..65535, got {self.port!r} ({self.origin})")
        if self.interface == "dronecan_mcast":
            try:
                bus_number(self.channel)
            except ValueError as ex:
                raise ConfigError(f"{ex} ({self.origin})") from None
        if self.interface == "udp_multicast":
            _check_multicast_group(self.channel, self.origin)
            hop = dict(self.options).get("hop_limit", MULTICAST_HOP_LIMIT)
            if hop != MULTICAST_HOP_LIMIT:
                raise ConfigError(
                    f"udp_multicast hop_limit must be 0 to keep frames on this host, got {hop!r} ({self.origin})"
                )

    def describe(self) -> str:
        where = f" port {self.port}" if self.port is not None else ""
        return f"{self.interface} on {self.channel}{where} ({self.origin})"

    def bus_kwargs(self) -> dict[str, object]:
        """Keyword arguments for can.Bus."""
        kwargs: dict[str, object] = dict(self.options)
        kwargs.update(interface=self.interface, channel=self.channel, bitrate=self.bitrate)
        if self.interface == "udp_multicast":
            kwargs["hop_limit"] = MULTICAST_HOP_LIMIT
        if self.interface in _PORTED and self.port is not None:
            kwargs["port"] = self.port
        return kwargs


def _check_multicast_group(channel: str, origin: str) -> None:
    try:
        address = ipaddress.ip_address(channel)
    except ValueError:
        raise ConfigError(
            f"udp_multicast channel must be an IPv6 multicast group, got {channel!r} ({origin})") from None
    if address.version != 6 or not address.is_multicast or (address.packed[1] & 0x0F) != 1:
        raise ConfigError(
            f"udp_multicast channel {channel} ({origin}) would leave this host; use an interface-local "
            f"IPv6 group (ff11::/16 scope 1) such as {MULTICAST_GROUP}"
        )


def vcan_present(channel: str = VCAN_CHANNEL) -> bool:
    """True when the network interface ``channel`` (e.g. vcan0) exists on this host."""
    return os.path.exists(os.path.join(SYS_CLASS_NET, channel))


def _python_can_config() -> dict[str, object] | None:
    """python-can's own configuration, or None when it names no interface."""
    sources = [can.rc, can.util.load_environment_config(), can.util.load_file_config()]
    if not any(s.get("interface") or s.get("bustype") for s in sources):
        return None
    try:
        return dict(can.util.load_config())
    except (can.CanInterfaceNotImplementedError, ValueError, TypeError) as ex:
        raise ConfigError(f"python-can configuration (environment or config file) is invalid: {ex}") from ex


def resolve_bus_configs(
    *,
    interface: str | None = None,
    channel: str | None = None,
    bitrate: int | None = None,
    port: int | None = None,
    log_path: str | None = None,
    mcast_address: str | None = None,
    have_vcan: bool | None = None,
) -> tuple[BusConfig, ...]:
    """The bus configurations to try, in order (see the module docstring).

    ``mcast_address`` is where a dronecan_mcast bus joins and sends (its ``interface_address``).
    ``have_vcan`` overrides the check for /sys/class/net/vcan0 (for tests).
    """
    if mcast_address is not None and interface != "dronecan_mcast":
        raise ConfigError(f"--can-mcast-address {mcast_address} applies to --can-interface dronecan_mcast only")
    if interface is not None:
        chosen = channel if channel is not None else _DEFAULT_CHANNELS.get(interface)
        if chosen is None:
            raise ConfigError(f"--can-interface {interface} needs --can-channel (no default channel for it)")
        flagged: tuple[tuple[str, object], ...] = () if mcast_address is None else (
            ("interface_address", mcast_address),)
        return (BusConfig(interface, chosen, bitrate or DEFAULT_BITRATE, port, log_path, "flags", flagged),)
    pc = _python_can_config()
    if pc is not None:
        pc_interface = str(pc["interface"])
        pc_channel = channel if channel is not None else pc.get("channel")
        if pc_channel is None:
            pc_channel = _DEFAULT_CHANNELS.get(pc_interface)
        if pc_channel is None:
            raise ConfigError(f"python-can config selects interface {pc_interface} but no channel")
        pc_bitrate = bitrate or int(pc.get("bitrate") or DEFAULT_BITRATE)
        pc_port = port if port is not None else (int(pc["port"]) if pc.get("port") is not None else None)
        options = tuple(sorted((k, v) for k, v in pc.items() if k not in _OWN_KEYS and v is not None))
        return (
            BusConfig(pc_interface, str(pc_channel), pc_bitrate, pc_port, log_path, "python-can config", options),
        )
    if channel is not None:
        raise ConfigError("--can-channel was given without --can-interface and python-can config names no interface")
    rate = bitrate or DEFAULT_BITRATE
    multicast = BusConfig("dronecan_mcast", "0", rate, port, log_path, "default")
    if have_vcan if have_vcan is not None else vcan_present():
        return (BusConfig("socketcan", VCAN_CHANNEL, rate, None, log_path, "default: vcan0 exists"), multicast)
    return (multicast,)


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the CAN bus flags to a command-line parser."""
    group = parser.add_argument_group("CAN bus (python-can; default socketcan vcan0, else dronecan_mcast bus 0)")
    group.add_argument("--can-interface",
                       help="python-can interface: socketcan, udp_multicast, dronecan_mcast, virtual, ...")
    group.add_argument("--can-channel",
                       help="channel: vcan0, can0, an ff11:: multicast group, a dronecan_mcast bus number, ...")
    group.add_argument("--can-bitrate", type=int, help=f"bit/s (default {DEFAULT_BITRATE})")
    group.add_argument("--can-port", type=int,
                       help="udp_multicast UDP port (default python-can's 43113); dronecan_mcast port (default 57732, "
                            "the one DroneCAN tools use)")
    group.add_argument("--can-mcast-address", metavar="IPV4",
                       help="dronecan_mcast: the interface address to join and send on (default 127.0.0.1, nothing "
                            "leaves the host; 0.0.0.0 joins where ArduPilot SITL and pydronecan do, see README)")
    group.add_argument("--can-log", metavar="FILE", help="record the bus; FILE.log is candump -L format")


def bus_configs_from_args(args: argparse.Namespace, *, have_vcan: bool | None = None) -> tuple[BusConfig, ...]:
    return resolve_bus_configs(
        interface=args.can_interface,
        channel=args.can_channel,
        bitrate=args.can_bitrate,
        port=args.can_port,
        log_path=args.can_log,
        mcast_address=args.can_mcast_address,
        have_vcan=have_vcan,
    )


@dataclass(frozen=True)
class OpenedBus:
    """A python-can bus, the configuration that opened it and its recorder (or None)."""

    bus: can.BusABC
    config: BusConfig
    recorder: can.Listener | None

    def close(self) -> None:
        """Shut the bus and the recorder down; safe to call twice."""
        try:
            self.bus.shutdown()
        finally:
            if self.recorder is not None:
                self.recorder.stop()


def open_recorder(path: str) -> can.Listener:
    """A python-can writer for ``path``; ``*.log`` is candump -L format."""
    try:
        return can.Logger(path)
    except (OSError, ValueError) as ex:
        raise LinkError(f"cannot record the CAN bus to {path}: {ex}") from ex


def open_bus(configs: BusConfig | Sequence[BusConfig]) -> OpenedBus:
    """Open the first configuration that works; LinkError names every attempt."""
    candidates = (configs,) if isinstance(configs, BusConfig) else tuple(configs)
    if not candidates:
        raise ValueError("open_bus needs at least one BusConfig")
    failures = []
    for config in candidates:
        try:
            bus = can.Bus(**config.bus_kwargs())
        except (can.CanError, OSError, ImportError, ValueError, NotImplementedError) as ex:
            failures.append(f"{config.describe()}: {type(ex).__name__}: {ex}")
            log.warning("could not open CAN bus %s: %s", config.describe(), ex)
            continue
        recorder = None
        if config.log_path is not None:
            try:
                recorder = open_recorder(config.log_path)
            except LinkError:
                bus.shutdown()
                raise
        return OpenedBus(bus, config, recorder)
    raise LinkError("could not open a CAN bus; tried " + "; ".join(failures))


def open_bus_from_args(args: argparse.Namespace) -> OpenedBus:
    return open_bus(bus_configs_from_args(args))


class CanPort:
    """Sends DroneCAN frames and drains received ones without blocking: the one place
    that turns python-can messages into the project's frames.

    ``receive`` hands out only what DroneCAN can carry, as ``CanFrame``: classic data
    frames with a 29-bit id. Everything else is read and skipped: error frames, remote
    frames, 11-bit ids, CAN FD frames, and our own frames echoed back (udp_multicast
    delivers every frame to its sender too), told by the source node id in the CAN id
    (one of ``own_node_ids``) before anything decodes them. ``admit``, when given, sees
    every other frame and may refuse it (the plant's simulated frame loss); a refused
    frame is skipped as well. ``frames_read`` counts every frame taken off the bus,
    skipped ones included.

    Translates python-can errors into LinkError. With a recorder, every frame sent and
    every frame received is recorded once: own echoes are not recorded again, refused
    frames are. The bus and the recorder belong to the caller, who closes them
    (``OpenedBus.close``).
    """

    def __init__(
        self,
        bus: can.BusABC,
        *,
        recorder: can.Listener | None = None,
        own_node_ids: Iterable[int] = (),
        admit: Callable[[CanFrame], bool] | None = None,
    ) -> None:
        self.bus = bus
        self.recorder = recorder
        self._own = frozenset(own_node_ids)
        self._admit = admit
        self.frames_read = 0
        # the multicast bus hands frames over without a can.Message each (half of a frame's cost); while
        # recording (the recorder needs can.Message) or filtering (python-can filters messages), through can.Message
        self._frames = (bus if isinstance(bus, DroneCanMulticastBus) and recorder is None and bus.filters is None
                        else None)

    def send(self, frames: Iterable[CanFrame]) -> int:
        """Send frames in order; return how many."""
        if self._frames is not None:
            return self._send_frames(self._frames, frames)
        bus = self.bus
        recorder = self.recorder
        count = 0
        for frame in frames:
            msg = can.Message(arbitration_id=frame.can_id, data=frame.data, is_extended_id=True, is_rx=False)
            try:
                bus.send(msg)
            except can.CanError as ex:
                raise LinkError(f"CAN send of frame {frame.can_id:08X}#{frame.data.hex()} failed: {ex}") from ex
            if recorder is not None:
                # Wall-clock stamp for the log file only; the protocol logic never reads it.
                msg.timestamp = time.time()
                recorder.on_message_received(msg)
            count += 1
        return count

    @staticmethod
    def _send_frames(bus: DroneCanMulticastBus, frames: Iterable[CanFrame]) -> int:
        count = 0
        for frame in frames:
            try:
                bus.send_frame(frame.can_id, frame.data)
            except can.CanError as ex:
                raise LinkError(f"CAN send of frame {frame.can_id:08X}#{frame.data.hex()} failed: {ex}") from ex
            count += 1
        return count

    def _receive_frame(self, bus: DroneCanMulticastBus) -> CanFrame | None:
        own = self._own
        admit = self._admit
        while True:
            try:
                got = bus.receive_frame()
            except can.CanError as ex:
                raise LinkError(f"CAN receive failed: {ex}") from ex
            if got is None:
                return None
            self.frames_read += 1
            can_id, extended, fd, data = got
            if not extended or fd or (can_id & 0x7F) in own:
                continue
            frame = CanFrame(can_id, data)
            if admit is None or admit(frame):
                return frame

    def receive(self) -> CanFrame | None:
        """The next received DroneCAN frame of another node, or None at once when nothing is pending."""
        if self._frames is not None:
            return self._receive_frame(self._frames)
        bus = self.bus
        recorder = self.recorder
        own = self._own
        admit = self._admit
        while True:
            try:
                msg = bus.recv(timeout=0.0)
            except can.CanError as ex:
                raise LinkError(f"CAN receive failed: {ex}") from ex
            if msg is None:
                return None
            self.frames_read += 1
            if msg.is_extended_id and (msg.arbitration_id & 0x7F) in own:
                continue  # our own frame echoed back: recorded when it was sent
            if recorder is not None:
                recorder.on_message_received(msg)
            if not msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame or msg.is_fd:
                continue
            frame = CanFrame(msg.arbitration_id, bytes(msg.data))
            if admit is None or admit(frame):
                return frame

    def wait(self, timeout_s: float) -> None:
        """Block until a frame may be pending or ``timeout_s`` passed (a short sleep where the bus has no fd)."""
        if timeout_s <= 0.0:
            return
        try:
            fd = self.bus.fileno()
        except (NotImplementedError, AttributeError):
            fd = -1
        if fd < 0:
            time.sleep(min(timeout_s, 0.0005))
            return
        select.select([fd], [], [], timeout_s)
