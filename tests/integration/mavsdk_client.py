"""A MAVSDK ground station as its users write one (MissionRaw, Action), run as a process by test_mission_clients.

    python mavsdk_client.py URL PLAN.json

PLAN.json is a list of MISSION_ITEM_INT field dicts (seq 0 = home). The
client connects, uploads the plan, downloads it, sets item 2 current, puts
the vehicle in AUTO, arms and starts the mission, then prints ``running``
and waits for a line on stdin; it then clears the mission in AUTO, waits for
another line, disarms, and clears it again. Each step prints one JSON line:
``{"step": NAME, "result": MAVSDK's result name, ...}``.

MissionRaw.start_mission switches the vehicle to MAVSDK's Mission flight
mode first, which MAVSDK 4 cannot translate for MAV_TYPE_SUBMARINE
(SystemImpl::make_command_ardupilot_mode knows rovers, planes and copters),
so it fails on ArduSub as on this vehicle. What an ArduSub user of MAVSDK
does instead, and this client then does: MAV_CMD_DO_SET_MODE (AUTO is
custom mode 3) through MavlinkDirect, which sends a COMMAND_LONG with
MAVSDK's retries and returns its COMMAND_ACK. The result of start_mission is
printed as it came, so a MAVSDK that learns ArduSub's modes shows up here.
"""

from __future__ import annotations

import json
import sys
import time

from mavsdk.component_type import ComponentType
from mavsdk.mavsdk import Configuration, Mavsdk
from mavsdk.plugins.action.action import Action, ActionError
from mavsdk.plugins.mavlink_direct.mavlink_direct import MavlinkDirect, MavlinkDirectError, MavlinkMessage
from mavsdk.plugins.mission_raw.mission_raw import MissionItem, MissionRaw, MissionRawError

FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3", "param4", "x", "y", "z",
          "mission_type")
MAV_CMD_DO_SET_MODE = 176
CUSTOM_MODE_ENABLED = 1
AUTO = 3


def say(step: str, **fields) -> None:
    print(json.dumps({"step": step, **fields}), flush=True)


def call(step: str, fn, *args, **extra):
    """Run one MAVSDK call; print its result name (the error's on failure) and return what it returned."""
    t0 = time.monotonic()
    try:
        value = fn(*args)
    except (MissionRawError, ActionError) as ex:
        say(step, result=ex.result.name, seconds=time.monotonic() - t0, **extra)
        return None
    say(step, result="SUCCESS", seconds=time.monotonic() - t0, **extra)
    return value


def item_dict(it: MissionItem) -> dict:
    return {f: getattr(it, f) for f in FIELDS}


def main() -> int:
    url, plan_path = sys.argv[1], sys.argv[2]
    with open(plan_path, encoding="utf-8") as f:
        plan = [MissionItem(**d) for d in json.load(f)]
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        mavsdk.add_any_connection(url)
        system = mavsdk.first_autopilot(30.0)
        if system is None:
            say("connect", result="NO_SYSTEM")
            return 1
        say("connect", result="SUCCESS", system_id=system.get_system_id())
        mission = MissionRaw(system)
        action = Action(system)
        direct = MavlinkDirect(system)

        call("upload", mission.upload_mission, plan)
        got = call("download", mission.download_mission)
        say("downloaded", items=[item_dict(it) for it in got or []])
        call("set_current", mission.set_current_mission_item, 2)
        call("start_mission_disarmed", mission.start_mission)
        set_mode = MavlinkMessage(message_name="COMMAND_LONG", fields_json=json.dumps({
            "target_system": system.get_system_id(), "target_component": 1, "command": MAV_CMD_DO_SET_MODE,
            "confirmation": 0, "param1": CUSTOM_MODE_ENABLED, "param2": AUTO, "param3": 0, "param4": 0, "param5": 0,
            "param6": 0, "param7": 0}))
        try:
            ack = direct.send_command(set_mode)
            say("set_mode_auto", result="SUCCESS", ack=json.loads(ack.fields_json))
        except MavlinkDirectError as ex:
            say("set_mode_auto", result=ex.result.name)
        call("arm", action.arm)
        say("running")
        sys.stdin.readline()
        call("clear_in_auto", mission.clear_mission)
        sys.stdin.readline()
        call("disarm", action.disarm)
        call("clear", mission.clear_mission)
        return 0
    finally:
        mavsdk.destroy()


if __name__ == "__main__":
    sys.exit(main())
