"""Bus selection (flags > python-can config > default), multicast safety, errors, recording."""

import argparse
import random
import time

import can
import pytest

from protocols import canbus
from protocols.canbus import BusConfig, CanPort, open_bus, resolve_bus_configs
from protocols.dronecan import raw_command_frames
from protocols.errors import ConfigError, LinkError
from tests.protocols.dronecan_oracle import decode_candump_log, parse_candump_log


@pytest.fixture(autouse=True)
def no_python_can_config(monkeypatch, tmp_path):
    """Isolate from this machine's python-can environment and config files."""
    for var in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(can.util, "CONFIG_FILES", [str(tmp_path / "none.conf")])
    monkeypatch.setattr(can, "rc", {})


def udp_port() -> int:
    # A private port per test keeps concurrent test runs on this host apart.
    return random.randint(20000, 60000)


def test_default_without_vcan_is_the_dronecan_multicast_bus_zero():
    (config,) = resolve_bus_configs(have_vcan=False)
    assert (config.interface, config.channel, config.origin) == ("dronecan_mcast", "0", "default")
    assert config.bus_kwargs()["bitrate"] == 1_000_000


def test_udp_multicast_is_kept_to_this_host_with_hop_limit_zero():
    (config,) = resolve_bus_configs(interface="udp_multicast")
    assert config.channel == canbus.MULTICAST_GROUP and config.bus_kwargs()["hop_limit"] == 0


def test_default_with_vcan_tries_socketcan_first_then_multicast():
    first, second = resolve_bus_configs(have_vcan=True)
    assert (first.interface, first.channel) == ("socketcan", "vcan0")
    assert second.interface == "dronecan_mcast"


def test_flags_win_over_python_can_config(monkeypatch):
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    (config,) = resolve_bus_configs(interface="socketcan", channel="can1", bitrate=500_000, have_vcan=False)
    assert (config.interface, config.channel, config.bitrate, config.origin) == ("socketcan", "can1", 500_000, "flags")


def test_interface_flag_alone_gets_that_interfaces_default_channel():
    (config,) = resolve_bus_configs(interface="socketcan")
    assert config.channel == "vcan0"
    with pytest.raises(ConfigError, match="needs --can-channel"):
        resolve_bus_configs(interface="pcan")


def test_python_can_environment_is_honoured_without_flags(monkeypatch):
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "bench")
    monkeypatch.setenv("CAN_CONFIG", '{"receive_own_messages": true}')
    (config,) = resolve_bus_configs(have_vcan=True)
    assert (config.interface, config.channel, config.origin) == ("virtual", "bench", "python-can config")
    assert dict(config.options) == {"receive_own_messages": True}


def test_python_can_config_file_is_honoured(monkeypatch, tmp_path):
    path = tmp_path / "can.conf"
    path.write_text("[default]\ninterface = udp_multicast\nport = 45000\n")
    monkeypatch.setattr(can.util, "CONFIG_FILES", [str(path)])
    (config,) = resolve_bus_configs(have_vcan=True)
    assert (config.interface, config.channel, config.port) == ("udp_multicast", canbus.MULTICAST_GROUP, 45000)


def test_channel_without_interface_is_a_config_error():
    with pytest.raises(ConfigError, match="without --can-interface"):
        resolve_bus_configs(channel="vcan1")


@pytest.mark.parametrize(
    "channel",
    ["ff15:7079:7468:6f6e:6465:6d6f:6d63:6173", "239.74.163.2", "ff02::1", "fe80::1", "not-an-address"],
)
def test_multicast_groups_that_could_leave_this_host_are_refused(channel):
    with pytest.raises(ConfigError, match="udp_multicast"):
        BusConfig("udp_multicast", channel)


def test_multicast_hop_limit_other_than_zero_is_refused():
    with pytest.raises(ConfigError, match="hop_limit"):
        BusConfig("udp_multicast", canbus.MULTICAST_GROUP, options=(("hop_limit", 1),))


def test_unknown_interface_is_a_config_error():
    with pytest.raises(ConfigError, match="unknown python-can interface 'nope'"):
        BusConfig("nope", "x")


def test_argparse_flags_reach_the_config():
    parser = argparse.ArgumentParser()
    canbus.add_bus_arguments(parser)
    args = parser.parse_args(
        ["--can-interface", "virtual", "--can-channel", "c", "--can-bitrate", "250000", "--can-log", "x.log"]
    )
    (config,) = canbus.bus_configs_from_args(args)
    assert (config.interface, config.channel, config.bitrate, config.log_path) == ("virtual", "c", 250_000, "x.log")


def test_open_bus_error_names_every_attempt():
    tried = (BusConfig("socketcan", "uuvmissing0", origin="flags"), BusConfig("socketcan", "uuvmissing1"))
    with pytest.raises(LinkError) as info:
        open_bus(tried)
    assert "socketcan on uuvmissing0 (flags)" in str(info.value)
    assert "socketcan on uuvmissing1 (default)" in str(info.value)


def test_default_falls_back_to_multicast_when_socketcan_cannot_open():
    socketcan, multicast = resolve_bus_configs(have_vcan=True, port=udp_port())
    broken = BusConfig("socketcan", "uuvmissing0", origin=socketcan.origin)
    opened = open_bus((broken, multicast))
    try:
        assert opened.config == multicast
    finally:
        opened.close()
        opened.close()  # idempotent


def _receive(port, *, frames_read, timeout_s=5.0):
    """What ``port`` hands out until it has read ``frames_read`` frames off the bus (or the timeout)."""
    got = []
    deadline = time.monotonic() + timeout_s
    while port.frames_read < frames_read and time.monotonic() < deadline:
        if (frame := port.receive()) is None:
            time.sleep(0.001)
        else:
            got.append(frame)
    return got


def test_port_drops_own_echoes_and_records_sent_and_foreign_frames_once_in_candump_format(tmp_path):
    path = str(tmp_path / "bus.log")
    port = udp_port()
    opened = open_bus(BusConfig("udp_multicast", canbus.MULTICAST_GROUP, port=port, log_path=path))
    peer = open_bus(BusConfig("udp_multicast", canbus.MULTICAST_GROUP, port=port))
    try:
        me = CanPort(opened.bus, recorder=opened.recorder, own_node_ids=(10,))
        me.send(raw_command_frames(range(8), source_node_id=10, transfer_id=1))
        CanPort(peer.bus).send(raw_command_frames([5], source_node_id=11, transfer_id=0))
        got = _receive(me, frames_read=4)
    finally:
        opened.close()
        peer.close()
    # udp_multicast hands every bus its own frames too: 3 echoed (read, dropped) + 1 from the peer
    assert me.frames_read == 4 and [f.can_id & 0x7F for f in got] == [11]
    lines = parse_candump_log(path)
    assert len(lines) == 4 and all(f.extended for f in lines)  # own frames recorded once, at send
    result = decode_candump_log(path)
    assert result.invalid == 0 and result.incomplete == 0
    assert [(t.source_node_id, tuple(t.payload.cmd)) for t in result.transfers] == [(10, tuple(range(8))), (11, (5,))]


def test_oracle_reads_real_candump_lines(tmp_path):
    path = tmp_path / "candump.log"
    # as `candump -L vcan0` writes them: 29-bit ids are 8 hex digits; an 11-bit frame is skipped
    path.write_text(
        "(1700000000.000100) vcan0 0804060A#0103FFF0C0\n"
        "(1700000000.000200) vcan0 123#00\n"
    )
    result = decode_candump_log(str(path))
    assert result.invalid == 0 and result.skipped == 1
    assert tuple(result.transfers[0].payload.cmd) == (1, -1)


@pytest.mark.parametrize("recording", [False, True])
def test_port_on_the_multicast_bus_skips_other_own_ids_fd_and_standard_frames_with_and_without_a_recorder(
        tmp_path, recording):
    import random

    import can

    bus_no, mport = str(random.randrange(100, 256)), random.randrange(20000, 60000)
    path = str(tmp_path / "bus.log") if recording else None
    opened = open_bus(BusConfig("dronecan_mcast", bus_no, port=mport, log_path=path))
    tool = can.Bus(interface="dronecan_mcast", channel=bus_no, port=mport)
    try:
        me = CanPort(opened.bus, recorder=opened.recorder, own_node_ids=(10,))
        tool.send(can.Message(arbitration_id=0x0A, data=b"\x01", is_extended_id=False))
        tool.send(can.Message(arbitration_id=0x1000000B, data=bytes(12), is_extended_id=True, is_fd=True))
        tool.send(can.Message(arbitration_id=0x1000000A, data=b"\x02", is_extended_id=True))  # "node 10": ours
        CanPort(tool).send(raw_command_frames([5], source_node_id=11, transfer_id=0))
        got = _receive(me, frames_read=4)
    finally:
        opened.close()
        tool.shutdown()
    assert me.frames_read == 4
    assert [f.can_id & 0x7F for f in got] == [11]
