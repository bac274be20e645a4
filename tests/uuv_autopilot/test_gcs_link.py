"""GcsLink over real UDP sockets with a pymavlink client: transport, signing, robustness, tlog."""

import random
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocols.ardusub import Mode, ModeFlag
from protocols.errors import ConfigError, LinkError
from protocols.mavlink_signing import read_key_file
from tests.uuv_autopilot.gcs_harness import Client, Service
from uuv_autopilot.gcs_link import DEFAULT_GCS_LINK, GcsLink, LinkSpec, Signing, TlogWriter
from uuv_autopilot.mavlink_messages import CommandLong, Heartbeat, ManualControl, SetupSigning
from uuv_autopilot.telemetry import StatusSnapshot, encode_heartbeat

KEY = bytes(range(1, 33))
WRONG_KEY = bytes(range(101, 133))


@pytest.fixture
def link():
    lk = GcsLink("udpin:127.0.0.1:0")
    yield lk
    lk.close()


@pytest.fixture
def client():
    c = Client()
    yield c
    c.close()


def arm_cmd(c: Client):
    return c.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)


def poll_until(lk: GcsLink, predicate, timeout_s: float = 2.0) -> list:
    got = []
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        got += lk.poll(time.monotonic())
        if predicate(got):
            break
        time.sleep(0.002)
    return got


def test_link_spec_parses_the_two_forms_and_refuses_others():
    assert LinkSpec.parse("udpout:127.0.0.1:14550") == LinkSpec("udpout", "127.0.0.1", 14550)
    assert LinkSpec.parse("udpin:0.0.0.0:14551") == LinkSpec("udpin", "0.0.0.0", 14551)
    assert LinkSpec.parse("udp:127.0.0.1:0").mode == "udpin"
    assert str(LinkSpec.parse(DEFAULT_GCS_LINK)) == "udpout:127.0.0.1:14550"
    for bad in ("tcp:127.0.0.1:5760", "udpout:127.0.0.1", "udpout:localhost:14550", "udpout:127.0.0.1:0",
                "udpin:127.0.0.1:70000"):
        with pytest.raises(ConfigError):
            LinkSpec.parse(bad)


def test_bind_failure_is_a_link_error(link):
    with pytest.raises(LinkError, match="cannot open UDP socket"):
        GcsLink(f"udpin:127.0.0.1:{link.local_address[1]}")


def test_heartbeat_reaches_the_udpout_destination_with_sub_identity(client):
    out = GcsLink(f"udpout:127.0.0.1:{client.address[1]}")
    try:
        status = StatusSnapshot(armed=True, mode=Mode.GUIDED, failsafe_active=False, state_healthy=True,
                                escs_healthy=True)
        out.send(encode_heartbeat(out.mav, status))
        hb = [m for m in client.receive(0.3) if m.get_type() == "HEARTBEAT"]
        assert len(hb) == 1
        hb = hb[0]
        assert (hb.type, hb.autopilot, hb.custom_mode, hb.system_status) == (12, 3, 4, 4)
        assert hb.base_mode & ModeFlag.SAFETY_ARMED and hb.base_mode & ModeFlag.GUIDED_ENABLED
        assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
        assert mavutil.mode_string_v10(hb) == "GUIDED"
    finally:
        out.close()


def test_udpin_answers_each_peer_from_the_socket_it_talks_to(link):
    a, b = Client(), Client(system_id=254)
    try:
        a.send(a.mav.heartbeat_encode(6, 8, 0, 0, 0), link.local_address)
        b.send(b.mav.heartbeat_encode(6, 8, 0, 0, 0), link.local_address)
        got = poll_until(link, lambda g: len(g) >= 2)
        assert {m.source.system for m in got} == {254, 255}
        assert set(link.peers) == {a.address, b.address}
        link.send(link.mav.heartbeat_encode(12, 3, 0, 0, 0, 3))
        for c in (a, b):
            data, sender = c.sock.recvfrom(512)
            assert sender == link.local_address
            assert c.rx.parse_buffer(data)[0].get_type() == "HEARTBEAT"
    finally:
        a.close()
        b.close()


def test_several_links_run_at_once_each_with_its_own_peers():
    links = [GcsLink("udpin:127.0.0.1:0", index=i) for i in range(3)]
    clients = [Client() for _ in links]
    try:
        for c, lk in zip(clients, links):
            c.send(c.mav.heartbeat_encode(6, 8, 0, 0, 0), lk.local_address)
        for i, lk in enumerate(links):
            got = poll_until(lk, lambda g: g)
            assert got[0].source.link == i and lk.peers == (clients[i].address,)
    finally:
        for x in clients + links:
            x.close()


def test_silent_peers_expire(link, client):
    client.send(client.mav.heartbeat_encode(6, 8, 0, 0, 0), link.local_address)
    t0 = time.monotonic()
    poll_until(link, lambda g: g)
    assert link.peers == (client.address,)
    link.poll(t0 + link.peer_timeout_s + 1.0)
    assert link.peers == ()


def test_messages_for_another_system_are_dropped_and_counted(link, client):
    client.send(client.mav.command_long_encode(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0), link.local_address)
    client.send(client.mav.command_long_encode(1, 5, 400, 0, 1, 0, 0, 0, 0, 0, 0), link.local_address)
    client.send(client.mav.command_long_encode(0, 0, 400, 0, 1, 0, 0, 0, 0, 0, 0), link.local_address)
    got = poll_until(link, lambda g: g)
    assert len(got) == 1 and isinstance(got[0], CommandLong)
    assert link.stats.not_for_us == 2


def test_malformed_content_is_counted_not_raised(link, client):
    client.send(client.mav.manual_control_encode(1, 5000, 0, 500, 0, 0), link.local_address)
    client.send(client.mav.manual_control_encode(1, 500, -1000, 32767, 0, 1), link.local_address)
    got = poll_until(link, lambda g: g)
    assert link.stats.invalid_content == 1
    assert got == [ManualControl(got[0].source, got[0].time_s, 1, 0.5, -1.0, None, 0.0, 1)]


def test_system_id_change_applies_to_filtering_and_sending(link, client):
    link.system_id = 9
    client.send(client.mav.command_long_encode(9, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0), link.local_address)
    assert poll_until(link, lambda g: g)[0].target_system == 9
    link.send(link.mav.heartbeat_encode(12, 3, 0, 0, 0, 3))
    assert client.receive(0.2)[0].get_srcSystem() == 9


def signed_link(key=KEY, **kw):
    return GcsLink("udpin:127.0.0.1:0", signing=Signing(key=key), **kw)


def test_signed_link_accepts_the_right_key_and_rejects_wrong_key_and_unsigned():
    lk = signed_link()
    right, wrong, unsigned = Client(key=KEY), Client(key=WRONG_KEY), Client()
    try:
        for c in (wrong, unsigned, right):
            c.send(arm_cmd(c), lk.local_address)
        got = poll_until(lk, lambda g: g)
        time.sleep(0.05)
        got += lk.poll(time.monotonic())
        assert len(got) == 1 and got[0].source.signed and got[0].source.address == right.address
        assert lk.stats.signature_rejects == 2
        assert lk.peers == (right.address,)
    finally:
        for x in (right, wrong, unsigned, lk):
            x.close()


def test_signed_link_signs_outgoing_and_only_the_key_holder_verifies_it():
    lk = signed_link()
    right, wrong = Client(key=KEY), Client(key=WRONG_KEY)
    try:
        for c in (right, wrong):
            c.send(c.mav.radio_status_encode(0, 0, 0, 0, 0, 0, 0), lk.local_address)  # unsigned-accepted
            c.sock.settimeout(0.5)
        got = poll_until(lk, lambda g: len(g) >= 0 and len(lk.peers) == 2)
        assert len(lk.peers) == 2 and got == []  # RADIO_STATUS is accepted but not a message we handle
        lk.send(lk.mav.heartbeat_encode(12, 3, 0, 0, 0, 3))
        ok = right.receive(0.3)
        assert [m.get_type() for m in ok] == ["HEARTBEAT"] and right.rx.signing.goodsig_count == 1
        assert wrong.receive(0.3) == [] and wrong.rx.signing.badsig_count == 1
    finally:
        for x in (right, wrong, lk):
            x.close()


def test_unsigned_radio_status_is_accepted_with_a_key_as_ardupilot_does():
    lk = signed_link()
    c = Client()
    try:
        c.send(c.mav.radio_status_encode(200, 190, 50, 0, 0, 0, 0), lk.local_address)
        poll_until(lk, lambda g: lk.stats.received)
        assert lk.stats.received == 1 and lk.stats.signature_rejects == 0
    finally:
        c.close()
        lk.close()


def test_forged_future_timestamp_does_not_lock_out_the_key_holder():
    lk = signed_link()
    right, forger = Client(key=KEY), Client(key=WRONG_KEY)
    try:
        forger.mav.signing.timestamp += 10**12
        forger.send(arm_cmd(forger), lk.local_address)
        time.sleep(0.02)
        right.send(arm_cmd(right), lk.local_address)
        got = poll_until(lk, lambda g: g)
        assert len(got) == 1 and got[0].source.address == right.address
    finally:
        for x in (right, forger, lk):
            x.close()


def test_replayed_signed_packet_is_rejected():
    lk = signed_link()
    c = Client(key=KEY)
    try:
        data = c.send(arm_cmd(c), lk.local_address)
        c.sock.sendto(data, lk.local_address)
        got = poll_until(lk, lambda g: g)
        time.sleep(0.05)
        got += lk.poll(time.monotonic())
        assert len(got) == 1 and lk.stats.signature_rejects == 1
    finally:
        c.close()
        lk.close()


def test_unkeyed_link_accepts_signed_and_unsigned_as_ardusub_does(link):
    a, b = Client(key=KEY), Client()
    try:
        a.send(arm_cmd(a), link.local_address)
        b.send(arm_cmd(b), link.local_address)
        assert len(poll_until(link, lambda g: len(g) == 2)) == 2
    finally:
        a.close()
        b.close()


def test_setup_signing_on_an_unkeyed_link_installs_and_persists_the_key(tmp_path):
    key_file = tmp_path / "signing.key"
    signing = Signing(key_path=key_file)
    lk = GcsLink("udpin:127.0.0.1:0", signing=signing)
    other = GcsLink("udpin:127.0.0.1:0", signing=signing, index=1)
    c = Client()
    try:
        c.send(c.mav.setup_signing_encode(1, 1, list(KEY), 0), lk.local_address)
        got = poll_until(lk, lambda g: g)
        assert isinstance(got[0], SetupSigning) and signing.enabled
        assert read_key_file(key_file) == KEY and Signing(key_path=key_file).enabled
        c.send(arm_cmd(c), other.local_address)  # the key applies to every link
        time.sleep(0.05)
        assert other.poll(time.monotonic()) == [] and other.stats.signature_rejects == 1
        keyed = Client(key=KEY)
        keyed.send(keyed.mav.setup_signing_encode(1, 1, [0] * 32, 0), lk.local_address)
        poll_until(lk, lambda g: g)
        assert not signing.enabled  # zero key + zero timestamp disables, sent by a key holder
        keyed.close()
    finally:
        c.close()
        lk.close()
        other.close()


def test_setup_signing_from_a_stranger_cannot_replace_a_key():
    lk = signed_link()
    c = Client()
    try:
        c.send(c.mav.setup_signing_encode(1, 1, list(WRONG_KEY), 0), lk.local_address)
        time.sleep(0.05)
        assert lk.poll(time.monotonic()) == [] and lk.signing.state.secret_key == KEY
    finally:
        c.close()
        lk.close()


def mutate(rng: random.Random, packet: bytes) -> bytes:
    data = bytearray(packet)
    for _ in range(rng.randint(1, 4)):
        op = rng.random()
        if op < 0.5 and data:
            data[rng.randrange(len(data))] = rng.randrange(256)
        elif op < 0.7 and data:
            del data[rng.randrange(len(data)):]
        elif op < 0.85:
            data[rng.randrange(len(data) + 1):0] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 8)))
        else:
            data += packet
    return bytes(data)


@pytest.mark.parametrize("signed", [False, True])
def test_fuzz_garbage_and_mutated_packets_never_raise_and_a_valid_command_still_parses(signed):
    lk = signed_link() if signed else GcsLink("udpin:127.0.0.1:0")
    c = Client(key=KEY if signed else None)
    rng = random.Random(1234 + signed)
    templates = [
        arm_cmd(c), c.mav.heartbeat_encode(6, 8, 0, 0, 0),
        c.mav.param_set_encode(1, 1, b"UUV_LAMBDA", 2.0, 9),
        c.mav.set_position_target_local_ned_encode(0, 1, 1, 1, 0, 1, 2, 3, 0, 0, 0, 0, 0, 0, 0, 0),
        c.mav.set_attitude_target_encode(0, 1, 1, 0, [1, 0, 0, 0], 0, 0, 0, 0.5),
        c.mav.manual_control_encode(1, 0, 0, 500, 0, 0),
        c.mav.command_int_encode(1, 1, 6, 192, 0, 0, 0, 1, 0, 0, 473977419, 85455938, -2.0),
    ]
    # Strangers (unsigned) also send SETUP_SIGNING; a keyed link must ignore it. (Unkeyed, a valid
    # SETUP_SIGNING would rightly install its key, as in ArduPilot, so only the signed run sends it.)
    stranger = mavlink.MAVLink(None, 250, 1)
    stranger_templates = templates + ([c.mav.setup_signing_encode(1, 1, list(WRONG_KEY), 0)] if signed else [])
    sent, accepted = 0, 0
    try:
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            for _ in range(20):
                if rng.random() < 0.4:
                    data = bytes(rng.randrange(256) for _ in range(rng.randint(1, 300)))
                elif rng.random() < 0.3:
                    raw = rng.choice(stranger_templates).pack(stranger)
                    data = raw if rng.random() < 0.5 else mutate(rng, raw)
                else:
                    raw = rng.choice(templates).pack(c.mav)
                    c.mav.seq = (c.mav.seq + 1) % 256
                    data = mutate(rng, raw)
                c.sock.sendto(data, lk.local_address)
                sent += 1
            accepted += len(lk.poll(time.monotonic()))
        accepted += len(poll_until(lk, lambda g: False, 0.2))
        assert lk.stats.datagrams > 500 and lk.stats.dropped() > 300
        assert lk.signing.state.secret_key == (KEY if signed else None)
        c.send(arm_cmd(c), lk.local_address)
        got = poll_until(lk, lambda g: any(isinstance(m, CommandLong) and m.command == 400
                                           and m.params[0] == 1.0 for m in g))
        assert any(isinstance(m, CommandLong) and m.command == 400 for m in got)
    finally:
        c.close()
        lk.close()


def test_parser_resyncs_inside_a_datagram(link, client):
    good = arm_cmd(client).pack(client.mav)
    junk = bytes([0xFD, 0x20, 0x00]) + bytes(5) + bytes([0xFE, 0xFF]) + good[:-1] + b"\xfd"
    client.sock.sendto(junk + good + b"\x00\xfe", link.local_address)
    got = poll_until(link, lambda g: g)
    assert len(got) == 1 and isinstance(got[0], CommandLong)


def test_poll_work_is_bounded_per_call(client):
    lk = GcsLink("udpin:127.0.0.1:0", max_datagrams_per_poll=10)
    try:
        for _ in range(50):
            client.send(client.mav.heartbeat_encode(6, 8, 0, 0, 0), lk.local_address)
        time.sleep(0.1)
        assert len(lk.poll(time.monotonic())) == 10
        assert len(lk.poll(time.monotonic())) == 10
    finally:
        lk.close()


def test_tlog_records_both_directions_and_mavutil_reads_it(tmp_path, client):
    path = tmp_path / "gcs.tlog"
    tlog = TlogWriter(path)
    lk = GcsLink("udpin:127.0.0.1:0", tlog=tlog)
    try:
        client.send(arm_cmd(client), lk.local_address)
        client.send(client.mav.param_request_list_encode(1, 1), lk.local_address)
        poll_until(lk, lambda g: len(g) == 2)
        Service([lk]).heartbeat()
        lk.send(lk.mav.statustext_encode(6, b"hello", 0, 0))
    finally:
        lk.close()
        tlog.close()
    mavutil.set_dialect("ardupilotmega")
    log = mavutil.mavlink_connection(str(path))
    types, stamps = [], []
    while (m := log.recv_match()) is not None:
        if m.get_type() != "BAD_DATA":
            types.append(m.get_type())
            stamps.append(m._timestamp)
    assert types == ["COMMAND_LONG", "PARAM_REQUEST_LIST", "HEARTBEAT", "STATUSTEXT"]
    assert all(abs(t - time.time()) < 60 for t in stamps) and stamps == sorted(stamps)


def test_heartbeat_from_the_gcs_is_typed(link, client):
    client.send(client.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, 8, 0, 0, 4), link.local_address)
    hb = poll_until(link, lambda g: g)[0]
    assert isinstance(hb, Heartbeat) and hb.type == mavlink.MAV_TYPE_GCS and hb.source.system == 255


def test_close_is_idempotent_and_a_closed_link_is_quiet(client):
    lk = GcsLink("udpin:127.0.0.1:0")
    lk.close()
    lk.close()
    assert lk.poll(0.0) == []
    lk.send(lk.mav.heartbeat_encode(12, 3, 0, 0, 0, 3))
    assert lk.stats.sent == 0


def test_mavutil_ground_station_sees_a_sub_and_fetches_and_sets_parameters():
    mavutil.set_dialect("ardupilotmega")
    gcs = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255)
    lk = GcsLink(f"udpout:127.0.0.1:{gcs.port.getsockname()[1]}")
    svc = Service([lk])
    try:
        svc.heartbeat()
        hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=2)
        assert hb is not None and gcs.flightmode == "MANUAL" and hb.type == mavlink.MAV_TYPE_SUBMARINE
        assert gcs.mode_mapping()["GUIDED"] == 4
        gcs.param_fetch_all()
        end = time.monotonic() + 5.0
        while len(gcs.params) < svc.store.count and time.monotonic() < end:
            svc.step(time.monotonic())
            gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.01)
        assert len(gcs.params) == svc.store.count and gcs.params["SR0_EXTRA1"] == 10.0
        gcs.param_set_send("UUV_C", 2.5)
        end = time.monotonic() + 3.0
        while gcs.params["UUV_C"] != 2.5 and time.monotonic() < end:
            svc.step(time.monotonic())
            gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.01)
        assert gcs.params["UUV_C"] == 2.5 and svc.store.get("UUV_C") == 2.5
    finally:
        lk.close()
        gcs.close()
