"""The dronecan_mcast python-can interface: its datagrams, and buses on this host's loopback.

pydronecan's CRC routine is the independent check of the datagram CRC; tests/integration/
test_dronecan_mcast_interop.py runs pydronecan's own mcast driver against our bus and plant.
"""

import random
import socket
import struct

import can
import pytest
from dronecan.dsdl.common import crc16_from_bytes

from protocols.canbus import BusConfig, open_bus, resolve_bus_configs
from protocols.dronecan_mcast import MAGIC, PORT, DroneCanMulticastBus, bus_number, decode, encode
from protocols.errors import ConfigError


def frame(can_id=0x1234567, data=b"\x01\x02\x03", **kw) -> can.Message:
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=kw.pop("is_extended_id", True), **kw)


def test_datagram_is_magic_crc_flags_id_data_little_endian():
    datagram = encode(frame(0x0A0B0C0D, b"\xaa\xbb"))
    magic, crc, flags, message_id = struct.unpack_from("<HHHI", datagram)
    assert (magic, flags, message_id, datagram[10:]) == (0x2934, 0, 0x0A0B0C0D | 1 << 31, b"\xaa\xbb")
    assert crc == crc16_from_bytes(datagram[4:])


def test_crc_matches_pydronecan_for_every_length_and_fd_flag():
    rng = random.Random(1)
    for n in (0, 1, 7, 8, 12, 64):
        data = bytes(rng.randrange(256) for _ in range(n))
        datagram = encode(frame(rng.randrange(1 << 29), data, is_fd=n > 8))
        assert struct.unpack_from("<H", datagram, 2)[0] == crc16_from_bytes(datagram[4:])
        assert decode(datagram)[3] == data


def test_standard_and_fd_frames_round_trip():
    assert decode(encode(frame(0x7FF, b"x", is_extended_id=False))) == (0x7FF, False, False, b"x")
    assert decode(encode(frame(5, bytes(48), is_fd=True))) == (5, True, True, bytes(48))


@pytest.mark.parametrize("datagram, says", [
    (b"\x34\x29\x00", "shorter than the 10-byte header"),
    (struct.pack("<HHHI", 0x1234, 0, 0, 0), "magic 0x1234, expected 0x2934"),
    (struct.pack("<HHHI", MAGIC, 0xDEAD, 0, 1 << 31) + b"\x01", "crc: CRC 0xdead does not match"),
])
def test_malformed_datagrams_say_what_is_wrong(datagram, says):
    assert says in decode(datagram)


def with_crc(flags: int, message_id: int, data: bytes) -> bytes:
    body = struct.pack("<HI", flags, message_id) + data
    return struct.pack("<HH", MAGIC, crc16_from_bytes(body)) + body


@pytest.mark.parametrize("datagram, says", [
    (with_crc(0, 0x800, b""), "sets bits a 11-bit CAN id does not have"),
    (with_crc(0, (1 << 31) | (1 << 29), b""), "sets bits a 29-bit CAN id does not have"),
    (with_crc(0, 1 << 31, bytes(9)), "9 data bytes, which a classic CAN frame cannot carry"),
    (with_crc(1, 1 << 31, bytes(13)), "13 data bytes, which a CAN FD frame cannot carry"),
])
def test_frames_can_cannot_carry_are_refused(datagram, says):
    assert says in decode(datagram)


@pytest.mark.parametrize("msg, says", [
    (frame(is_remote_frame=True, data=b""), "data frames only"),
    (frame(is_error_frame=True), "data frames only"),
    (frame(1 << 29), "does not fit a 29-bit id"),
    (frame(0x800, is_extended_id=False), "does not fit a 11-bit id"),
    (frame(data=bytes(9), check=False), "cannot carry 9 data bytes"),
])
def test_encode_refuses_what_the_format_cannot_carry(msg, says):
    with pytest.raises(ValueError, match=says):
        encode(msg)


@pytest.mark.parametrize("channel, bus", [("0", 0), (7, 7), ("mcast:3", 3), ("mcast:", 0), ("255", 255)])
def test_channel_is_the_logical_bus_number(channel, bus):
    assert bus_number(channel) == bus


@pytest.mark.parametrize("channel", ["256", "-1", "vcan0", "239.65.82.0", ""])
def test_a_channel_that_is_no_bus_number_is_refused(channel):
    with pytest.raises(ValueError, match="bus number 0..255"):
        bus_number(channel)


@pytest.fixture
def bus_kwargs():
    """A bus of this test's own (number and port), so parallel runs and other DroneCAN tools never meet it."""
    return {"channel": str(random.randrange(100, 256)), "port": random.randrange(20000, 60000)}


@pytest.fixture
def open_buses():
    buses = []

    def make(**kwargs) -> DroneCanMulticastBus:
        bus = can.Bus(interface="dronecan_mcast", **kwargs)
        buses.append(bus)
        return bus

    yield make
    for b in buses:
        b.shutdown()


def test_python_can_finds_the_interface_by_its_entry_point_name(open_buses, bus_kwargs):
    assert "dronecan_mcast" in can.VALID_INTERFACES
    assert isinstance(open_buses(**bus_kwargs), DroneCanMulticastBus)


def test_frames_reach_every_other_bus_and_not_their_sender(open_buses, bus_kwargs):
    a, b, c = open_buses(**bus_kwargs), open_buses(**bus_kwargs), open_buses(**bus_kwargs)
    a.send(frame(0x10203, b"\x05\x06"))
    for other in (b, c):
        got = other.recv(2.0)
        assert (got.arbitration_id, got.is_extended_id, got.is_rx) == (0x10203, True, True)
        assert bytes(got.data) == b"\x05\x06"
    assert a.recv(0.2) is None


def test_receive_own_messages_delivers_the_echo_marked_as_sent(open_buses, bus_kwargs):
    a = open_buses(receive_own_messages=True, **bus_kwargs)
    a.send(frame(0x42, b"\x01"))
    got = a.recv(2.0)
    assert (got.arbitration_id, got.is_rx) == (0x42, False)


def test_buses_of_other_numbers_do_not_hear_each_other(open_buses, bus_kwargs):
    a = open_buses(**bus_kwargs)
    other = open_buses(channel=str((int(bus_kwargs["channel"]) + 1) % 256), port=bus_kwargs["port"])
    a.send(frame())
    assert other.recv(0.3) is None


def test_can_filters_apply(open_buses, bus_kwargs):
    a = open_buses(**bus_kwargs)
    b = open_buses(can_filters=[{"can_id": 0x100, "can_mask": 0x1FFFFFFF, "extended": True}], **bus_kwargs)
    a.send(frame(0x200))
    a.send(frame(0x100))
    assert b.recv(2.0).arbitration_id == 0x100


def send_raw(bus_kwargs, *datagrams: bytes) -> None:
    """Datagrams onto the test's bus from a plain socket on loopback, as any program could send them."""
    group = (f"239.65.82.{bus_kwargs['channel']}", bus_kwargs["port"])
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        raw.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
        raw.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
        for datagram in datagrams:
            raw.sendto(datagram, group)


def test_malformed_datagrams_are_counted_and_dropped_and_the_bus_goes_on(open_buses, bus_kwargs):
    bus = open_buses(**bus_kwargs)
    send_raw(bus_kwargs, b"\x00", struct.pack("<HHHI", 0x1111, 0, 0, 0), with_crc(0, 1 << 31, bytes(10)),
             struct.pack("<HHHI", MAGIC, 0, 0, 1 << 31), encode(frame(0x77, b"ok")))
    got = bus.recv(2.0)
    assert bytes(got.data) == b"ok"
    assert (bus.framing_errors, bus.crc_errors) == (3, 1)
    assert "CRC" in bus.last_error and "from 127.0.0.1:" in bus.last_error


def _wait_readable(bus, timeout_s=2.0):
    import select

    select.select([bus.fileno()], [], [], timeout_s)


def test_frame_level_send_and_receive_carry_the_same_datagrams_as_messages(open_buses, bus_kwargs):
    a, b = open_buses(**bus_kwargs), open_buses(**bus_kwargs)
    a.send_frame(0x1401F40A, b"\x01\x02\xc0")
    got = b.recv(2.0)
    assert (got.arbitration_id, got.is_extended_id, bytes(got.data)) == (0x1401F40A, True, b"\x01\x02\xc0")
    a.send(frame(0x42, b"\x07", is_fd=False))
    _wait_readable(b)
    assert b.receive_frame() == (0x42, True, False, b"\x07")
    assert b.receive_frame() is None and a.receive_frame() is None  # never blocks; no own echo


def test_frame_level_receive_counts_and_drops_malformed_datagrams(open_buses, bus_kwargs):
    bus = open_buses(**bus_kwargs)
    send_raw(bus_kwargs, b"\x00", with_crc(0, 1 << 31, bytes(10)), encode(frame(0x77, b"ok")))
    _wait_readable(bus)
    import time

    deadline = time.monotonic() + 2.0
    got = None
    while got is None and time.monotonic() < deadline:
        got = bus.receive_frame()
    assert got == (0x77, True, False, b"ok")
    assert (bus.framing_errors, bus.crc_errors) == (2, 0)


def test_frame_level_send_refuses_what_cannot_be_carried(open_buses, bus_kwargs):
    bus = open_buses(**bus_kwargs)
    with pytest.raises(can.CanOperationError, match="cannot carry 9 data bytes"):
        bus.send_frame(0x42, bytes(9))
    with pytest.raises(can.CanOperationError, match="does not fit a 29-bit id"):
        bus.send_frame(1 << 29, b"")


def test_by_default_nothing_is_sent_beyond_loopback(open_buses):
    bus = open_buses(channel="0")
    assert bus.group == ("239.65.82.0", PORT)
    tx = bus._tx
    assert tx.getsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL) == 0
    assert socket.inet_ntoa(tx.getsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, 4)) == "127.0.0.1"
    assert tx.getsockname()[0] == "127.0.0.1"


@pytest.mark.parametrize("kwargs, says", [
    ({"channel": "300"}, "bus number 0..255"),
    ({"channel": "0", "interface_address": "not-an-ip"}, "IPv4"),
    ({"channel": "0", "ttl": 256}, "ttl must be 0..255"),
    ({"channel": "0", "port": 0}, "port must be 1..65535"),
])
def test_bad_settings_are_refused_by_name(kwargs, says):
    with pytest.raises(can.CanInitializationError, match=says):
        DroneCanMulticastBus(**kwargs)


def test_sending_what_cannot_be_carried_is_a_can_error(open_buses, bus_kwargs):
    with pytest.raises(can.CanOperationError, match="data frames only"):
        open_buses(**bus_kwargs).send(frame(is_remote_frame=True, data=b""))


def test_project_bus_flags_open_it_with_port_and_address():
    (config,) = resolve_bus_configs(interface="dronecan_mcast", port=45001, mcast_address="127.0.0.1")
    assert (config.channel, config.bus_kwargs()["port"], config.bus_kwargs()["interface_address"]) == (
        "0", 45001, "127.0.0.1")
    opened = open_bus(config)
    try:
        assert opened.bus.group == ("239.65.82.0", 45001)
    finally:
        opened.close()


def test_project_bus_flags_refuse_bad_channels_and_misplaced_addresses():
    with pytest.raises(ConfigError, match="bus number 0..255"):
        BusConfig("dronecan_mcast", "vcan0")
    with pytest.raises(ConfigError, match="--can-mcast-address 0.0.0.0 applies to --can-interface dronecan_mcast"):
        resolve_bus_configs(interface="socketcan", channel="vcan0", mcast_address="0.0.0.0")
