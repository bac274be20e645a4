"""Mission files: QGC WPL 110 against pymavlink's own mavwp, QGroundControl .plan as QGroundControl writes it."""

import dataclasses
import json
import math

import pytest  # noqa: E402
from pymavlink import mavutil, mavwp  # noqa: E402

from protocols.errors import ConfigError  # noqa: E402
from protocols.mission import LOCATION_COMMANDS  # noqa: E402
from tools.mission_files import format_plan, format_wpl, parse_plan, parse_wpl, read_mission, write_mission  # noqa
from uuv_autopilot.mission.items import Mission, MissionItem  # noqa: E402

MISSION = Mission((
    MissionItem(0, 0, 16, current=1, x=470000000, y=80000000, z=400.0),
    MissionItem(1, 3, 16, param1=2.0, param4=math.nan, x=470001234, y=80004321, z=-5.0),
    MissionItem(2, 2, 178, param1=1.0, param2=0.5),
    MissionItem(3, 1, 19, param1=3.0, x=125000, y=-32500, z=8.0),  # LOCAL_NED: 12.5 m N, -3.25 m E
    MissionItem(4, 2, 177, param1=1.0, param2=2.0),
    MissionItem(5, 6, 21, autocontinue=0),
))


def same(a, b):
    def key(it):
        return tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in vars(it).values())
    return [key(i) for i in a.items] == [key(i) for i in b.items]


def test_wpl_reads_back_what_it_writes(tmp_path):
    path = tmp_path / "m.waypoints"
    write_mission(path, MISSION)
    assert path.read_text().splitlines()[0] == "QGC WPL 110"
    assert same(read_mission(path), MISSION)


def test_a_file_saved_by_pymavlink_mavwp_reads_as_its_items(tmp_path):
    loader = mavwp.MAVWPLoader()
    for it in MISSION.items:
        # as MAVProxy keeps items: degrees (metres in LOCAL_NED) for a location, the raw number otherwise
        scale = (1e4 if it.frame == 1 else 1e7) if it.command in LOCATION_COMMANDS else 1.0
        loader.add(mavutil.mavlink.MAVLink_mission_item_message(
            1, 1, it.seq, it.frame, it.command, it.current, it.autocontinue, *it.params, it.x / scale, it.y / scale,
            it.z))
    path = tmp_path / "saved.txt"
    loader.save(str(path))
    got = read_mission(path)
    # mavwp writes %f (6 decimals): 1e-6 deg, 10 units of 1e7
    for a, b in zip(got.items, MISSION.items):
        assert (a.seq, a.frame, a.command, a.autocontinue) == (b.seq, b.frame, b.command, b.autocontinue)
        assert abs(a.x - b.x) <= 10 and abs(a.y - b.y) <= 10 and a.z == pytest.approx(b.z)


def test_pymavlink_mavwp_loads_the_file_we_write(tmp_path):
    path = tmp_path / "ours.txt"
    write_mission(path, MISSION)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == MISSION.count
    w = loader.wp(1)
    assert (w.frame, w.command, w.param1, w.x, w.y, w.z) == pytest.approx((3, 16, 2.0, 47.0001234, 8.0004321, -5.0))
    assert loader.wp(3).x == pytest.approx(12.5) and loader.wp(5).autocontinue == 0


@pytest.mark.parametrize("text,words", [
    ("QGC WPL 100\n", "m.txt:1: expected the header 'QGC WPL 110', got 'QGC WPL 100'"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t400\n", "m.txt:2: expected 12 values"),
    ("QGC WPL 110\n# home\n0\t1\tzero\t16\t0\t0\t0\t0\t47\t8\t400\t1\n",
     "m.txt:3: frame is 'zero', expected an integer"),
    ("QGC WPL 110\n1\t0\t3\t16\t0\t0\t0\t0\t47\t8\t-2\t1\n", "m.txt:2: seq 1 out of order, expected 0"),
    ("QGC WPL 110\n0\t0\t300\t16\t0\t0\t0\t0\t47\t8\t-2\t1\n",
     "m.txt:2: mission item frame must be an integer in 0..255"),
    ("QGC WPL 110\n0\t0\t3\t16\t0\t0\t0\t0\tinf\t8\t-2\t1\n", "m.txt:2: x is inf; give a finite number"),
])
def test_wpl_errors_name_the_file_the_line_and_what_would_be_right(text, words):
    with pytest.raises(ConfigError) as err:
        parse_wpl(text, "m.txt")
    assert words in str(err.value)


def test_blank_and_comment_lines_are_skipped_and_any_whitespace_separates():
    text = "QGC WPL 110\n\n# a comment\n0 1 0 16 0 0 0 0 47.0 8.0 400.0 1\n   \n"
    assert parse_wpl(text).items == (MissionItem(0, 0, 16, current=1, x=470000000, y=80000000, z=400.0),)


QGC_PLAN = {
    "fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
    "geoFence": {"circles": [], "polygons": [], "version": 2}, "rallyPoints": {"points": [], "version": 2},
    "mission": {
        "cruiseSpeed": 15, "firmwareType": 3, "hoverSpeed": 5, "vehicleType": 12, "version": 2,
        "plannedHomePosition": [47.0, 8.0, 400.0],
        "items": [
            {"AMSLAltAboveTerrain": None, "Altitude": -5, "AltitudeMode": 1, "autoContinue": True, "command": 16,
             "doJumpId": 1, "frame": 3, "params": [2, 0, 0, None, 47.0001234, 8.0004321, -5], "type": "SimpleItem"},
            {"autoContinue": True, "command": 178, "doJumpId": 2, "frame": 2, "params": [1, 0.5, -1, 0, 0, 0, 0],
             "type": "SimpleItem"},
            {"autoContinue": True, "command": 177, "doJumpId": 3, "frame": 2, "params": [1, 2, 0, 0, 0, 0, 0],
             "type": "SimpleItem"},
        ],
    },
}


def test_a_plan_as_qgroundcontrol_writes_it_reads_with_home_at_seq_0(tmp_path):
    path = tmp_path / "survey.plan"
    path.write_text(json.dumps(QGC_PLAN))
    m = read_mission(path)
    assert m.count == 4 and m.items[0] == MissionItem(0, 0, 16, x=470000000, y=80000000, z=400.0)
    wp = m.items[1]
    assert (wp.frame, wp.command, wp.param1, wp.x, wp.y, wp.z) == (3, 16, 2.0, 470001234, 80004321, -5.0)
    assert math.isnan(wp.param4)  # null is NaN
    assert m.items[2].param3 == -1.0 and m.items[3].param1 == 1.0  # DO_JUMP to doJumpId 1: seq 1


def test_a_jump_to_a_doJumpId_maps_to_the_seq_of_that_item():
    plan = json.loads(json.dumps(QGC_PLAN))
    for i, entry in enumerate(plan["mission"]["items"]):
        entry["doJumpId"] = 10 + i
    plan["mission"]["items"][2]["params"][0] = 10
    assert parse_plan(json.dumps(plan)).items[3].param1 == 1.0


def test_a_plan_reads_back_what_it_writes(tmp_path):
    path = tmp_path / "m.plan"
    write_mission(path, MISSION)
    assert json.loads(path.read_text())["fileType"] == "Plan"
    home = dataclasses.replace(MISSION.items[0], current=0)  # a plan's home has no current flag
    assert same(read_mission(path), Mission((home,) + MISSION.items[1:]))


def test_a_plan_has_null_for_nan_and_the_jump_id_of_each_item():
    plan = json.loads(format_plan(MISSION))
    items = plan["mission"]["items"]
    assert items[0]["params"][3] is None and [i["doJumpId"] for i in items] == [1, 2, 3, 4, 5]
    assert plan["mission"]["plannedHomePosition"] == [47.0, 8.0, 400.0]


def _plan_with(**changes):
    plan = json.loads(json.dumps(QGC_PLAN))
    for key, value in changes.items():
        if key == "item":
            plan["mission"]["items"][1] = value
        else:
            plan["mission"][key] = value
    return json.dumps(plan)


@pytest.mark.parametrize("text,words", [
    ("{not json", "p.plan:1: not JSON"),
    (json.dumps({"fileType": "Fence"}), '"fileType": "Plan"'),
    (_plan_with(plannedHomePosition=[47.0, 8.0]), "plannedHomePosition must be [lat deg, lon deg, alt m]"),
    (_plan_with(item={"type": "ComplexItem", "complexItemType": "survey"}),
     "mission item 1: a 'survey' item; only SimpleItem is supported"),
    (_plan_with(item={"type": "SimpleItem", "command": 16, "frame": 3, "params": [0, 0, 0]}),
     "mission item 1: params must be a list of 7 numbers"),
    (_plan_with(item={"type": "SimpleItem", "command": "WP", "frame": 3, "params": [0] * 7}),
     "mission item 1: 'command' is 'WP', expected an integer"),
    (_plan_with(item={"type": "SimpleItem", "command": 177, "frame": 2, "params": [9, 1, 0, 0, 0, 0, 0]}),
     "mission item 1: DO_JUMP to doJumpId 9, which no item of the plan has"),
])
def test_plan_errors_name_the_file_the_item_and_what_would_be_right(text, words):
    with pytest.raises(ConfigError) as err:
        parse_plan(text, "p.plan")
    assert words in str(err.value)


def test_a_file_that_is_neither_format_is_refused_saying_what_each_looks_like(tmp_path):
    path = tmp_path / "notes.txt"
    path.write_text("waypoints: 3\n")
    with pytest.raises(ConfigError, match="notes.txt: neither a QGroundControl .plan"):
        read_mission(path)


def test_an_empty_mission_cannot_be_written_as_a_plan():
    with pytest.raises(ConfigError, match="no home"):
        format_plan(Mission())
    assert format_wpl(Mission()) == "QGC WPL 110\n"


def test_the_mission_file_the_autopilot_keeps_reads_as_its_items(tmp_path):
    from uuv_autopilot.mission.store import encode_mission

    path = tmp_path / "mission.txt"
    path.write_bytes(encode_mission(MISSION))
    assert same(read_mission(path), MISSION)


def test_a_file_named_plan_is_read_as_a_plan_so_its_error_is_the_json_one(tmp_path):
    path = tmp_path / "survey.plan"
    path.write_text("fileType: Plan\n")
    with pytest.raises(ConfigError, match="survey.plan:1: not JSON"):
        read_mission(path)
