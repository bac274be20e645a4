"""Sim link: ODOMETRY #331 contract (fields, frames, NaN covariances), round trip, UDP sender."""

from __future__ import annotations

import math
import socket

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocols.errors import LinkError, ProtocolError
from protocols.simlink import (
    CHILD_FRAME_ID,
    DEFAULT_SIM_PORT,
    FRAME_ID,
    OdometryDecoder,
    OdometryEncoder,
    SimState,
    time_usec_from_s,
)
from sitl.simlink_sender import SimLinkSender, parse_endpoint

STATE = SimState(
    time_usec=12_345_678,
    position_ned_m=(1.5, -2.25, 3.125),
    q=(0.5, 0.5, -0.5, 0.5),
    velocity_body_ms=(0.25, -0.5, 0.125),
    rates_body_rads=(0.01, -0.02, 0.03),
    reset_counter=7,
)


def parse(data):
    return mavlink.MAVLink(None).parse_buffer(data)[0]


def test_odometry_carries_the_contract_fields():
    msg = parse(OdometryEncoder().encode(STATE))
    assert msg.get_msgId() == 331 and msg.get_type() == "ODOMETRY"
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 197)
    assert msg.frame_id == mavlink.MAV_FRAME_LOCAL_NED == FRAME_ID
    assert msg.child_frame_id == mavlink.MAV_FRAME_BODY_FRD == CHILD_FRAME_ID
    assert msg.time_usec == STATE.time_usec
    assert (msg.x, msg.y, msg.z) == STATE.position_ned_m
    assert tuple(msg.q) == STATE.q
    assert (msg.vx, msg.vy, msg.vz) == STATE.velocity_body_ms
    assert (msg.rollspeed, msg.pitchspeed, msg.yawspeed) == pytest.approx(STATE.rates_body_rads, rel=1e-7)
    assert all(math.isnan(c) for c in msg.pose_covariance) and all(math.isnan(c) for c in msg.velocity_covariance)
    assert msg.reset_counter == 7


def test_round_trip_keeps_the_state_to_float32_precision():
    enc, dec = OdometryEncoder(), OdometryDecoder()
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        s = SimState(int(rng.integers(0, 2**40)), tuple(rng.normal(size=3) * 100), tuple(q),
                     tuple(rng.normal(size=3)), tuple(rng.normal(size=3)), int(rng.integers(0, 256)))
        (out,) = dec.decode(enc.encode(s))
        assert out.time_usec == s.time_usec and out.reset_counter == s.reset_counter
        assert out.position_ned_m == pytest.approx(s.position_ned_m, rel=1e-6, abs=1e-6)
        assert out.q == pytest.approx(s.q, abs=1e-6)
        assert out.velocity_body_ms == pytest.approx(s.velocity_body_ms, rel=1e-6, abs=1e-7)


def test_sequence_numbers_count_up_and_reset_counter_wraps_at_256():
    enc = OdometryEncoder()
    seqs = [parse(enc.encode(STATE)).get_seq() for _ in range(3)]
    assert seqs == [0, 1, 2]
    wrapped = SimState(0, (0.0,) * 3, (1.0, 0.0, 0.0, 0.0), (0.0,) * 3, (0.0,) * 3, 257)
    assert parse(enc.encode(wrapped)).reset_counter == 1


def test_decoder_skips_other_messages_and_garbage_but_refuses_a_broken_odometry():
    mav = mavlink.MAVLink(None, 1, 1)
    heartbeat = mavlink.MAVLink_heartbeat_message(12, 3, 0, 0, 0, 3).pack(mav)
    dec = OdometryDecoder()
    assert dec.decode(heartbeat + b"\x01\x02garbage") == []
    assert dec.skipped >= 1
    good = OdometryEncoder().encode(STATE)
    assert len(dec.decode(good)) == 1
    wrong_frame = mavlink.MAVLink_odometry_message(
        1, mavlink.MAV_FRAME_LOCAL_FRD, CHILD_FRAME_ID, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0,
        [math.nan] * 21, [math.nan] * 21,
    ).pack(mav)
    with pytest.raises(ProtocolError, match="MAV_FRAME_LOCAL_NED"):
        dec.decode(wrong_frame)
    bad_q = mavlink.MAVLink_odometry_message(
        1, FRAME_ID, CHILD_FRAME_ID, 0, 0, 0, [0.5, 0, 0, 0], 0, 0, 0, 0, 0, 0, [math.nan] * 21, [math.nan] * 21,
    ).pack(mav)
    with pytest.raises(ProtocolError, match="unit quaternion"):
        dec.decode(bad_q)
    corrupt = bytearray(good)
    corrupt[20] ^= 0xFF
    assert dec.decode(bytes(corrupt)) == []


def test_time_usec_is_simulation_time_rounded_to_microseconds():
    assert time_usec_from_s(0.01 * 3) == 30_000
    assert time_usec_from_s(3600.0) == 3_600_000_000
    with pytest.raises(ValueError):
        time_usec_from_s(-1.0)


def test_sender_delivers_datagrams_and_tolerates_an_absent_peer():
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    with SimLinkSender(rx.getsockname()) as tx:
        data = OdometryEncoder().encode(STATE)
        assert tx.send(data)
        assert rx.recvfrom(4096)[0] == data
    port = rx.getsockname()[1]
    rx.close()
    with SimLinkSender(("127.0.0.1", port)) as tx:
        for _ in range(3):
            tx.send(b"x")
        assert tx.sent + tx.refused == 3


def test_sender_reports_a_port_in_use_as_a_link_error():
    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    holder.bind(("127.0.0.1", 0))
    try:
        with pytest.raises(LinkError, match="another process uses that port"):
            SimLinkSender(("127.0.0.1", DEFAULT_SIM_PORT), bind=holder.getsockname())
    finally:
        holder.close()
    with pytest.raises(LinkError, match="not an IP address"):
        SimLinkSender(("localhost-ish", 1))


def test_endpoints_parse_with_defaults_and_say_what_is_wrong():
    assert parse_endpoint("127.0.0.1:14560") == ("127.0.0.1", 14560)
    assert parse_endpoint("14561") == ("127.0.0.1", 14561)
    assert parse_endpoint(":14562") == ("127.0.0.1", 14562)
    assert parse_endpoint("[::1]:5000") == ("::1", 5000)
    with pytest.raises(ValueError, match="HOST:PORT"):
        parse_endpoint("127.0.0.1:abc")
    with pytest.raises(ValueError, match="outside"):
        parse_endpoint("70000")


def test_batch_packs_whole_messages_in_order_into_datagrams_within_the_limit():
    from protocols.simlink import batch

    messages = [bytes([i]) * n for i, n in enumerate((300, 500, 200, 900, 150))]
    out = batch(messages, limit=1000)
    assert b"".join(out) == b"".join(messages)
    assert [len(d) for d in out] == [1000, 900, 150]  # a message never cut: 150 does not join the 900
    assert batch([], limit=1000) == []
    with pytest.raises(ValueError, match="does not fit"):
        batch([b"x" * 1001], limit=1000)
