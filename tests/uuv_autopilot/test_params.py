"""Parameter definitions, store, persistence (incl. kill during write) and the MAVLink protocol."""

import math
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocols.errors import ConfigError
from tests.uuv_autopilot.gcs_harness import Client, Service
from uuv_autopilot.gcs_link import GcsLink
from uuv_autopilot.gnc.lyapunov_w import WKind
from uuv_autopilot.mavlink_messages import ParamRequestRead, ParamSet, Source
from uuv_autopilot.params import (
    PARAM_DEFS,
    W_KINDS,
    ParamProtocol,
    ParamStore,
    ParamType,
    to_float32,
)

REPO = Path(__file__).resolve().parents[2]
SRC = Source(0, ("127.0.0.1", 1), 255, 190, False)

# (name, MAVLink type, units) of the ArduSub parameters we carry, as ArduSub declares them.
ARDUSUB = [
    ("SYSID_THISMAV", ParamType.INT16, ""), ("SYSID_MYGCS", ParamType.INT16, ""),
    ("FS_GCS_ENABLE", ParamType.INT8, ""), ("FS_GCS_TIMEOUT", ParamType.REAL32, "s"),
    ("FS_PILOT_INPUT", ParamType.INT8, ""), ("FS_PILOT_TIMEOUT", ParamType.REAL32, "s"),
    ("WPNAV_SPEED", ParamType.REAL32, "cm/s"), ("WPNAV_SPEED_UP", ParamType.REAL32, "cm/s"),
    ("WPNAV_SPEED_DN", ParamType.REAL32, "cm/s"), ("WPNAV_ACCEL", ParamType.REAL32, "cm/s/s"),
    ("SURFACE_DEPTH", ParamType.REAL32, "cm"), ("ARMING_CHECK", ParamType.INT32, ""),
    ("PILOT_SPEED_UP", ParamType.INT16, "cm/s"), ("SR0_EXTRA1", ParamType.INT16, "Hz"),
    ("SR1_POSITION", ParamType.INT16, "Hz"), ("SR0_RAW_CTRL", ParamType.INT16, "Hz"),
]


def test_definitions_are_unique_short_and_valid():
    names = [d.name for d in PARAM_DEFS]
    assert len(names) == len(set(names)) and names == sorted(names)
    for d in PARAM_DEFS:
        assert 0 < len(d.name) <= 16 and d.check(d.default) is None and d.description
        assert d.min <= d.max


@pytest.mark.parametrize("name, ptype, units", ARDUSUB)
def test_ardusub_parameters_keep_ardusub_name_type_and_units(name, ptype, units):
    d = ParamStore().definition(name)
    assert (d.type, d.units) == (ptype, units)


def test_fs_gcs_enable_uses_ardusub_values():
    d = ParamStore().definition("FS_GCS_ENABLE")
    assert (d.min, d.max) == (0, 4)
    for text in ("0:Disabled", "1:Warn Only", "2:Disarm", "3:Depth Hold", "4:Surface"):
        assert text in d.description


def test_stream_rate_defaults_are_ardusubs():
    s = ParamStore()
    assert [s.get(f"SR0_{g}") for g in ("RAW_SENS", "EXT_STAT", "RC_CHAN", "POSITION", "EXTRA1", "EXTRA2", "EXTRA3")] \
        == [2, 2, 2, 3, 10, 10, 3]


def test_w_choice_indexes_the_table_1_rows():
    assert W_KINDS == tuple(WKind)
    assert ParamStore().definition("UUV_W").max == len(WKind) - 1


def test_set_accepts_valid_values_and_rounds_floats_to_float32():
    s = ParamStore()
    r = s.set("UUV_LAMBDA", 0.1)
    assert r.accepted and s.get("UUV_LAMBDA") == to_float32(0.1) != 0.1
    assert s.set("SR0_EXTRA1", 4.0).accepted and s.get("SR0_EXTRA1") == 4 and isinstance(s.get("SR0_EXTRA1"), int)


@pytest.mark.parametrize("name, value, words", [
    ("SR0_EXTRA1", 2.5, "give an integer"),
    ("FS_GCS_ENABLE", 5, "outside 0..4"),
    ("UUV_LAMBDA", math.nan, "finite"),
    ("UUV_LAMBDA", math.inf, "finite"),
    ("SYSID_THISMAV", 0, "outside 1..255"),
    ("ARMING_CHECK", 2.0**40, "INT32"),
    ("NO_SUCH_PARAM", 1.0, "No parameter"),
])
def test_set_refuses_bad_values_and_keeps_the_old_one(name, value, words):
    s = ParamStore()
    before = s.get(name) if s.index_of(name) is not None else None
    r = s.set(name, value)
    assert not r.accepted and words in r.reason and len(r.reason) <= 50
    if before is not None:
        assert s.get(name) == before == r.value


def test_listeners_see_changes_only():
    s = ParamStore()
    seen = []
    s.add_listener(lambda n, v: seen.append((n, v)))
    s.set("UUV_C", 2.0)
    s.set("UUV_C", 2.0)
    s.set("UUV_C", -1.0)
    assert seen == [("UUV_C", 2.0)]


def test_snapshot_is_frozen_in_time():
    s = ParamStore()
    snap = s.snapshot()
    s.set("UUV_C", 3.0)
    assert snap.get("UUV_C") == 1.0 and s.snapshot().get("UUV_C") == 3.0
    with pytest.raises(KeyError):
        snap.get("NOPE")


def test_values_persist_across_a_restart(tmp_path):
    path = tmp_path / "params.txt"
    s = ParamStore(path=path)
    s.set("UUV_KD_N", 12.5)
    s.set("SR1_EXTRA1", 25)
    s.set("SR0_EXTRA2", 5, persist=False)
    assert s.flush() and not s.flush()
    s.set("SR0_EXTRA2", 6, persist=False)
    assert not s.flush()
    again = ParamStore(path=path)
    assert again.get("UUV_KD_N") == 12.5 and again.get("SR1_EXTRA1") == 25
    assert s.get("SR0_EXTRA2") == 6 and again.get("SR0_EXTRA2") == 10  # live-only change not persisted
    again.set("SR0_EXTRA2", 6, persist=False)
    assert again.snapshot() == s.snapshot()
    text = path.read_text()
    assert "UUV_LAMBDA" not in text  # only values that differ from their defaults


def test_unknown_names_in_the_file_are_kept(tmp_path):
    path = tmp_path / "params.txt"
    s = ParamStore(path=path)
    s.set("UUV_C", 2.0)
    s.save()
    body = path.read_bytes().split(b"# crc32 ")[0] + b"FUTURE_PARAM,7\n"
    import zlib
    path.write_bytes(body + f"# crc32 {zlib.crc32(body):08x}\n".encode())
    again = ParamStore(path=path)
    assert again.unknown_in_file == ("FUTURE_PARAM",)
    again.set("UUV_C", 3.0)
    again.save()
    assert "FUTURE_PARAM,7" in path.read_text()


@pytest.mark.parametrize("damage", ["flip", "truncate", "no_trailer", "bad_value", "bad_header"])
def test_damaged_file_raises_config_error_naming_the_file(tmp_path, damage):
    import zlib
    path = tmp_path / "params.txt"
    s = ParamStore(path=path)
    s.set("UUV_C", 2.0)
    s.save()
    data = path.read_bytes()
    if damage == "flip":
        data = data.replace(b"UUV_C,2.0", b"UUV_C,3.0")
    elif damage == "truncate":
        data = data[:-5]
    elif damage == "no_trailer":
        data = data.split(b"# crc32")[0]
    else:
        body = data.split(b"# crc32 ")[0]
        body = body.replace(b"UUV_C,2.0", b"UUV_C,-4") if damage == "bad_value" else body.replace(b"v1", b"v9")
        data = body + f"# crc32 {zlib.crc32(body):08x}\n".encode()
    path.write_bytes(data)
    with pytest.raises(ConfigError, match="params.txt"):
        ParamStore(path=path)


WRITER = """
import sys
from uuv_autopilot.params import ParamStore
store = ParamStore(path=sys.argv[1])
k = 0
print("ready", flush=True)
while True:
    k += 1
    for axis in "XYZKMN":
        store.set("UUV_KD_" + axis, float(k))
    store.flush()
"""


def test_kill_during_write_always_leaves_a_complete_version(tmp_path):
    path = tmp_path / "params.txt"
    rng = random.Random(5)
    versions = []
    for _ in range(12):
        proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], cwd=REPO, stdout=subprocess.PIPE)
        try:
            assert proc.stdout.readline().strip() == b"ready"
            time.sleep(rng.uniform(0.005, 0.12))
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)
            proc.stdout.close()
        if path.exists():
            store = ParamStore(path=path)
            values = {store.get("UUV_KD_" + a) for a in "XYZKMN"}
            assert len(values) == 1, f"half-written parameter file: {values}"
            versions.append(values.pop())
    assert len(versions) >= 10 and max(versions) > 1.0


def test_param_protocol_lists_every_index_once_at_a_bounded_rate():
    proto = ParamProtocol(ParamStore(), rate_hz=100.0, burst=10)
    proto.request_list(0)
    got, t = [], 0.0
    first = proto.pending(0, t)
    assert len(first) == 10
    got += first
    while proto.listing(0):
        t += 0.01
        batch = proto.pending(0, t)
        assert len(batch) <= 2  # 1 per 10 ms, float rounding may carry one over
        got += batch
    assert [p.index for p in got] == list(range(proto.store.count))
    assert {p.count for p in got} == {proto.store.count}
    assert t == pytest.approx((proto.store.count - 10) * 0.01, abs=0.02)
    assert proto.pending(0, t + 1.0) == []


def test_param_protocol_streams_per_link_independently():
    proto = ParamProtocol(ParamStore(), rate_hz=1000.0, burst=5)
    proto.request_list(0)
    proto.request_list(1)
    assert [p.index for p in proto.pending(1, 0.0)] == [0, 1, 2, 3, 4]
    assert [p.index for p in proto.pending(0, 0.0)] == [0, 1, 2, 3, 4]


def test_param_read_by_name_and_by_index():
    proto = ParamProtocol(ParamStore())
    by_name = proto.request_read(ParamRequestRead(SRC, 0.0, 1, 1, "UUV_LAMBDA", -1))
    assert by_name.name == "UUV_LAMBDA" and by_name.index == proto.store.index_of("UUV_LAMBDA")
    by_index = proto.request_read(ParamRequestRead(SRC, 0.0, 1, 1, "ignored", by_name.index))
    assert by_index == by_name
    assert proto.request_read(ParamRequestRead(SRC, 0.0, 1, 1, "NOPE", -1)) is None
    assert proto.request_read(ParamRequestRead(SRC, 0.0, 1, 1, "", proto.store.count)) is None


def test_param_set_refused_is_answered_with_the_unchanged_value():
    proto = ParamProtocol(ParamStore())
    value, reason = proto.set(ParamSet(SRC, 0.0, 1, 1, "FS_GCS_ENABLE", 9.0, mavlink.MAV_PARAM_TYPE_INT8))
    assert value.value == 2.0 and value.param_type == mavlink.MAV_PARAM_TYPE_INT8 and "outside" in reason
    value, reason = proto.set(ParamSet(SRC, 0.0, 1, 1, "FS_GCS_ENABLE", 4.0, mavlink.MAV_PARAM_TYPE_REAL32))
    assert value.value == 4.0 and reason is None
    assert proto.set(ParamSet(SRC, 0.0, 1, 1, "NOPE", 1.0, 9)) == (None, "No parameter NOPE")


@pytest.fixture
def service():
    link = GcsLink("udpin:127.0.0.1:0")
    svc = Service([link])
    client = Client()
    try:
        yield svc, client, link.local_address
    finally:
        client.close()
        link.close()


def test_param_list_over_udp_is_complete_and_consistent(service):
    svc, client, addr = service
    client.send(client.mav.param_request_list_encode(1, 1), addr)
    count = svc.store.count
    got = svc.run_until(client, lambda g: len({m.param_index for m in g if m.get_type() == "PARAM_VALUE"}) >= count)
    values = [m for m in got if m.get_type() == "PARAM_VALUE"]
    assert sorted({m.param_index for m in values}) == list(range(count))
    assert {m.param_count for m in values} == {count}
    by_index = {m.param_index: m for m in values}
    for i, d in enumerate(PARAM_DEFS):
        assert by_index[i].param_id == d.name and by_index[i].param_type == int(d.type)
        assert by_index[i].param_value == pytest.approx(float(d.default), rel=1e-6)


def test_param_set_over_udp_reads_back_and_refusal_is_answered(service):
    svc, client, addr = service
    client.send(client.mav.param_set_encode(1, 1, b"UUV_KD_X", 42.5, mavlink.MAV_PARAM_TYPE_REAL32), addr)
    got = svc.run_until(client, lambda g: any(m.get_type() == "PARAM_VALUE" for m in g))
    assert [(m.param_id, m.param_value) for m in got if m.get_type() == "PARAM_VALUE"] == [("UUV_KD_X", 42.5)]
    client.send(client.mav.param_request_read_encode(1, 1, b"UUV_KD_X", -1), addr)
    got = svc.run_until(client, lambda g: any(m.get_type() == "PARAM_VALUE" for m in g))
    assert got[0].param_value == 42.5
    client.send(client.mav.param_set_encode(1, 1, b"SR0_EXTRA1", 99.0, mavlink.MAV_PARAM_TYPE_INT16), addr)
    got = svc.run_until(client, lambda g: any(m.get_type() == "PARAM_VALUE" for m in g))
    refused = [m for m in got if m.get_type() == "PARAM_VALUE"]
    assert [(m.param_id, m.param_value) for m in refused] == [("SR0_EXTRA1", 10.0)]
    assert svc.refusals == ["SR0_EXTRA1 99 outside 0..50"]
