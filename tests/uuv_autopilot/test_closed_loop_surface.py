"""SURFACE flown in a closed loop on the BlueROV2 Heavy plant (in process): it rises to SURFACE_DEPTH, read as
ArduSub reads it (-10 cm: 10 cm deep), and holds there without winding its thrust up."""

import math

from protocols.ardusub import Mode
from tests.uuv_autopilot.mission_flight import Flight, Track
from uuv_autopilot.modes import create_mode


def surfaced_track(seconds: float) -> Track:
    flight = Flight({}, start_ned_m=(0.0, 0.0, 3.0))
    mode = create_mode(Mode.SURFACE, flight.mode_settings)
    mode.enter(flight.pose())
    track = Track()
    flight.fly(mode, seconds, track)
    return track


def test_surface_rises_to_ten_centimetres_deep_and_holds_there_at_a_steady_thrust():
    track = surfaced_track(90.0)
    i30 = track.time_s.index(min(track.time_s, key=lambda t: abs(t - 30.0)))
    depths = [p[2] for p in track.position_m[i30:]]
    # measured 0.105-0.106 m: the hull's top is out of the water, its lost buoyancy adapted in by then
    assert all(abs(d - 0.1) < 0.02 for d in depths)
    # held 10 cm above the water line instead, the vertical force grew by about 0.5 N every second
    forces = track.force_down_n[i30:]
    assert max(forces) - min(forces) < 2.0
    assert all(math.isfinite(f) for f in forces)
