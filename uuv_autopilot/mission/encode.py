"""MAVLink encoders of the mission protocol's outbound messages, in the style of telemetry's encode_* functions.

Each function turns one outbound datum of :mod:`uuv_autopilot.mission.protocol`
(or an AUTO event) into a pymavlink message object through the link's MAVLink
object ``mav`` (anything with the dialect's ``*_encode`` methods), ready for
the GCS link to send; this module imports no pymavlink. The MAVLink 2
extension fields MISSION_COUNT.opaque_id, MISSION_ACK.opaque_id and
MISSION_CURRENT.mission_id are filled where the dialect in use defines them
(pymavlink 2.4.50's ardupilotmega and common do not, so they are left out).
"""

from __future__ import annotations

import inspect
from functools import cache
from typing import Any

from uuv_autopilot.mission.protocol import AckOut, CountOut, CurrentOut, ItemOut, Outbound, RequestOut

MISSION_MODE_IN_MISSION = 1
MISSION_MODE_SUSPENDED = 2


@cache
def _takes(encoder_type: type, method: str, parameter: str) -> bool:
    return parameter in inspect.signature(getattr(encoder_type, method)).parameters


def _extension(mav: Any, method: str, parameter: str, value: int) -> dict[str, int]:
    return {parameter: value} if _takes(type(mav), method, parameter) else {}


def encode_mission_count(mav: Any, out: CountOut) -> Any:
    return mav.mission_count_encode(out.to.system, out.to.component, out.count, out.mission_type,
                                    **_extension(mav, "mission_count_encode", "opaque_id", out.opaque_id))


def encode_mission_item_int(mav: Any, out: ItemOut) -> Any:
    it = out.item
    return mav.mission_item_int_encode(out.to.system, out.to.component, it.seq, it.frame, it.command, it.current,
                                       it.autocontinue, it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z,
                                       it.mission_type)


def encode_mission_request(mav: Any, out: RequestOut) -> Any:
    """MISSION_REQUEST_INT, or MISSION_REQUEST when out.legacy."""
    encoder = mav.mission_request_encode if out.legacy else mav.mission_request_int_encode
    return encoder(out.to.system, out.to.component, out.seq, out.mission_type)


def encode_mission_ack(mav: Any, out: AckOut) -> Any:
    return mav.mission_ack_encode(out.to.system, out.to.component, int(out.result), out.mission_type,
                                  **_extension(mav, "mission_ack_encode", "opaque_id", out.opaque_id))


def encode_mission_current(mav: Any, out: CurrentOut) -> Any:
    mode = MISSION_MODE_IN_MISSION if out.in_auto else MISSION_MODE_SUSPENDED
    return mav.mission_current_encode(out.seq, out.total, int(out.state), mode,
                                      **_extension(mav, "mission_current_encode", "mission_id", out.mission_id))


def encode_mission_item_reached(mav: Any, seq: int) -> Any:
    return mav.mission_item_reached_encode(seq)


_ENCODERS = {
    CountOut: encode_mission_count,
    ItemOut: encode_mission_item_int,
    RequestOut: encode_mission_request,
    AckOut: encode_mission_ack,
    CurrentOut: encode_mission_current,
}


def encode(mav: Any, out: Outbound) -> Any:
    """The pymavlink message of any outbound protocol datum."""
    return _ENCODERS[type(out)](mav, out)
