"""The sim link: the plant's vehicle state to the autopilot as MAVLink 2 ODOMETRY (#331).

Contract
========
- Transport: UDP, from uuv-plant to the autopilot's sim-link port (default
  127.0.0.1:14560), never on the GCS link. Each sim-link period is one batch of
  MAVLink 2 messages: the period's sensor readings (protocols.simlink_sensors), in
  the order they were taken, then its ODOMETRY, last; packed by :func:`batch` into
  as few datagrams as MAX_DATAGRAM_BYTES allows (one, at the shipped rates), a
  message never cut in two. ODOMETRY is the ground truth: marked MOCAP (an
  external, truth-like source), from component
  MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY (197), system 1; the decoder accepts any
  source.
- Fields:

  =====================  ===============================================  ======  ==========
  field                  meaning                                          unit    frame
  =====================  ===============================================  ======  ==========
  time_usec              simulation time (not wall time)                  us      -
  frame_id               MAV_FRAME_LOCAL_NED (1)                          -       -
  child_frame_id         MAV_FRAME_BODY_FRD (12)                          -       -
  x, y, z                position of the body origin: north, east, down   m       NED
  q                      attitude body -> NED, [w x y z] (eq. 2)          -       -
  vx, vy, vz             linear velocity [u v w]                          m/s     body FRD
  rollspeed..yawspeed    angular velocity [p q r]                         rad/s   body FRD
  pose/velocity_cov.     NaN in the first element: unknown (MAVLink rule) -       -
  reset_counter          +1 (mod 256) at every plant (re)start            -       -
  estimator_type         MAV_ESTIMATOR_TYPE_MOCAP (external, truth-like)  -       -
  quality                100                                              %       -
  =====================  ===============================================  ======  ==========

  The wire carries float32: positions keep about 7 significant digits.
- Restarts: a new plant process starts its reset_counter from a value of its
  own choosing (uuv-plant: from the wall clock unless given); the autopilot
  treats a changed reset_counter, or time_usec going backwards, as a restart.

Lockstep rules
==============
1. The plant sends ODOMETRY(k) with time_usec = t_k, then simulates nothing
   until the RawCommand answering it arrives on the CAN bus: the first complete
   uavcan.equipment.esc.RawCommand transfer received after ODOMETRY(k) was sent.
2. The autopilot answers every ODOMETRY with exactly one RawCommand (zeros while
   disarmed). Its control rate therefore equals the sim-link (ODOMETRY) rate.
3. The plant applies that command at t_k, advances one sim-link period (several
   physics steps) to t_{k+1} and sends ODOMETRY(k+1); only then the esc.Status
   and NodeStatus due at t_{k+1}, so they are off the answer's critical path
   (the autopilot likewise reads the bus after it has answered). The batch
   of ODOMETRY(k+1) carries the sensor readings of those physics steps (each
   sensor at its own rate, stamped with its step's time, so the last IMU
   reading is at t_{k+1}); the autopilot fuses them, in order, before the
   tick they close.
4. Until the first answer the plant holds t = 0 and re-sends ODOMETRY(0)
   once a second (the autopilot may start later), each time with the
   readings at t = 0; the autopilot drops a reading that is not newer than
   the last of its sensor, so it uses them once. After that, if no answer
   comes within the ESC command timeout in wall time, the plant reports it,
   zeroes the thrust and runs in real time, still sending ODOMETRY every
   period. A RawCommand received then ends the stall at the end of that
   period; the plant sends the next ODOMETRY and waits for its answer again.
5. After the first answer and after a stall the plant hears the bus out for
   20 ms (wall) with time held: RawCommands arriving then reach the ESCs but
   answer nothing, so a late answer to a re-sent ODOMETRY cannot shift every
   later pairing by one.
The same seed and the same autopilot give the same run, bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocols import mavlink_fast
from protocols.errors import ProtocolError

DEFAULT_SIM_HOST = "127.0.0.1"
DEFAULT_SIM_PORT = 14560
#: largest sim-link datagram the plant sends (loopback carries it unfragmented); receivers read this much
MAX_DATAGRAM_BYTES = 8192
PLANT_SYSTEM_ID = 1
PLANT_COMPONENT_ID = mavlink.MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY
FRAME_ID = mavlink.MAV_FRAME_LOCAL_NED
CHILD_FRAME_ID = mavlink.MAV_FRAME_BODY_FRD
ESTIMATOR_TYPE = mavlink.MAV_ESTIMATOR_TYPE_MOCAP
QUALITY_PCT = 100
ODOMETRY_ID = mavlink.MAVLINK_MSG_ID_ODOMETRY

_UNKNOWN_COVARIANCE = [math.nan] * 21


@dataclass(frozen=True, slots=True)
class SimState:
    """The vehicle state as the sim link carries it (one ODOMETRY)."""

    time_usec: int
    position_ned_m: tuple[float, float, float]
    q: tuple[float, float, float, float]
    velocity_body_ms: tuple[float, float, float]
    rates_body_rads: tuple[float, float, float]
    reset_counter: int = 0

    @property
    def time_s(self) -> float:
        return self.time_usec * 1e-6


def time_usec_from_s(time_s: float) -> int:
    """Simulation time in whole microseconds, rounded to nearest (exact for lockstep periods)."""
    if not time_s >= 0.0 or not math.isfinite(time_s):
        raise ValueError(f"simulation time must be a finite number >= 0 s, got {time_s!r}")
    return int(round(time_s * 1e6))


class OdometryEncoder:
    """Packs SimState into MAVLink 2 ODOMETRY datagrams, counting the sequence number."""

    def __init__(self, system_id: int = PLANT_SYSTEM_ID, component_id: int = PLANT_COMPONENT_ID) -> None:
        if not 1 <= system_id <= 255 or not 0 <= component_id <= 255:
            raise ValueError(
                f"MAVLink system id must be 1..255 and component id 0..255, got {system_id!r}, {component_id!r}"
            )
        self._packer = mavlink_fast.Packer(system_id, component_id)

    def encode(self, state: SimState) -> bytes:
        p, v, w = state.position_ned_m, state.velocity_body_ms, state.rates_body_rads
        return self._packer.pack(
            ODOMETRY_ID,
            state.time_usec,
            FRAME_ID,
            CHILD_FRAME_ID,
            p[0], p[1], p[2],
            list(state.q),
            v[0], v[1], v[2],
            w[0], w[1], w[2],
            _UNKNOWN_COVARIANCE,
            _UNKNOWN_COVARIANCE,
            state.reset_counter & 0xFF,
            ESTIMATOR_TYPE,
            QUALITY_PCT,
        )


def batch(messages: Sequence[bytes], limit: int = MAX_DATAGRAM_BYTES) -> list[bytes]:
    """Consecutive encoded messages joined into datagrams of at most limit bytes, in order.

    Each element stays whole (a DVL reading's message pair is one element); one longer
    than limit is refused (ValueError), since the receiver reads at most that much.
    """
    out: list[bytes] = []
    current = bytearray()
    for m in messages:
        if len(m) > limit:
            raise ValueError(f"a sim-link message of {len(m)} bytes does not fit a datagram of {limit}")
        if len(current) + len(m) > limit:
            out.append(bytes(current))
            current = bytearray()
        current += m
    if current:
        out.append(bytes(current))
    return out


def state_from_message(msg) -> SimState | None:
    """SimState of a decoded pymavlink message: None if it is not ODOMETRY.

    Raises ProtocolError for an ODOMETRY that breaks the contract (frames, non-finite
    numbers, a quaternion far from unit norm).
    """
    if msg.get_msgId() != ODOMETRY_ID:
        return None
    if msg.frame_id != FRAME_ID or msg.child_frame_id != CHILD_FRAME_ID:
        raise ProtocolError(
            f"ODOMETRY has frame_id {msg.frame_id}, child_frame_id {msg.child_frame_id}; the sim link uses "
            f"MAV_FRAME_LOCAL_NED ({FRAME_ID}) and MAV_FRAME_BODY_FRD ({CHILD_FRAME_ID})"
        )
    values = (msg.x, msg.y, msg.z, *msg.q, msg.vx, msg.vy, msg.vz, msg.rollspeed, msg.pitchspeed, msg.yawspeed)
    if not all(math.isfinite(x) for x in values):
        raise ProtocolError(f"ODOMETRY at time_usec {msg.time_usec} carries non-finite state values {values}")
    q = tuple(float(x) for x in msg.q)
    n = math.sqrt(sum(x * x for x in q))
    # float32 on the wire: allow its rounding, reject anything that is not a rotation
    if abs(n - 1.0) > 1e-3:
        raise ProtocolError(f"ODOMETRY quaternion {q} has norm {n:.6f}; expected a unit quaternion [w x y z]")
    return SimState(
        time_usec=int(msg.time_usec),
        position_ned_m=(float(msg.x), float(msg.y), float(msg.z)),
        q=(q[0] / n, q[1] / n, q[2] / n, q[3] / n),
        velocity_body_ms=(float(msg.vx), float(msg.vy), float(msg.vz)),
        rates_body_rads=(float(msg.rollspeed), float(msg.pitchspeed), float(msg.yawspeed)),
        reset_counter=int(msg.reset_counter),
    )


class OdometryDecoder:
    """Turns received datagrams into SimStates; other messages and corrupt bytes are skipped (counted)."""

    def __init__(self) -> None:
        self._mav = mavlink.MAVLink(None)
        self._mav.robust_parsing = True
        self.skipped = 0

    def decode(self, data: bytes) -> list[SimState]:
        """All ODOMETRY states in ``data``; raises ProtocolError for one that breaks the contract."""
        try:
            messages = self._mav.parse_buffer(data) or []
        except mavlink.MAVError as ex:
            raise ProtocolError(f"sim-link datagram could not be parsed as MAVLink 2: {ex}") from ex
        out = []
        for msg in messages:
            if msg.get_type() == "BAD_DATA":
                self.skipped += 1
                continue
            state = state_from_message(msg)
            if state is None:
                self.skipped += 1
            else:
                out.append(state)
        return out
