"""A small MAVLink 2 ground-station client library (pymavlink), for uuv-gcs, the scenarios, the launcher and tests.

=============  ===================================================================
module         what
=============  ===================================================================
connection     :class:`VehicleConnection`: one UDP socket to one vehicle, signing,
               the ground station's heartbeat, polling, the waits (wall and vehicle
               time); the stack's health monitor is one
tracking       :class:`TelemetryTracker`: the vehicle's last reports, message by message
client         :class:`GcsClient`: a connection plus the command and parameter
               protocols with retries and the GUIDED target messages
motions        :func:`goto`, :func:`hold_attitude` (on vehicle time), :func:`watch`
mission        the mission protocol: :func:`~mission.upload`, :func:`~mission.download`,
               :func:`~mission.clear`, :func:`~mission.set_current`, :func:`~mission.start`,
               :func:`~mission.follow` (each MISSION_ITEM_REACHED and where the vehicle was)
reports        the frozen values all of them hand out (heartbeat, STATUSTEXT,
               COMMAND_ACK, PARAM_VALUE, telemetry, motion results)
session        the background session (``uuv-gcs session``): one process that owns
               the vehicle link, keeps the GCS heartbeat going between one-shot
               commands and relays theirs; its file, start and stop
=============  ===================================================================
"""

from tools.gcs_client import mission
from tools.gcs_client.client import GcsClient
from tools.gcs_client.connection import DEFAULT_CONNECT, GCS_SYSTEM_ID, VehicleConnection
from tools.gcs_client.motions import GOTO_FRAMES, goto, hold_attitude, watch
from tools.gcs_client.reports import (
    CommandAck,
    MotionProgress,
    MotionResult,
    NoVehicleError,
    ParamSetResult,
    ParamValue,
    StatusText,
    Telemetry,
    VehicleHeartbeat,
    WatchTick,
    parse_mode,
)

__all__ = [
    "DEFAULT_CONNECT", "GCS_SYSTEM_ID", "GOTO_FRAMES", "CommandAck", "GcsClient", "MotionProgress", "MotionResult",
    "NoVehicleError", "ParamSetResult", "ParamValue", "StatusText", "Telemetry", "VehicleConnection",
    "VehicleHeartbeat", "WatchTick", "goto", "hold_attitude", "mission", "parse_mode", "watch",
]
