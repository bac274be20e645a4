"""Where the simulated vehicle starts: ArduPilot SITL's ``--home LAT,LON,ALT,HEADING``, shared by every process.

uuv-sim passes the one location to both processes: the autopilot takes it as
the global origin of its local NED frame and as home (GPS_GLOBAL_ORIGIN and
HOME_POSITION from boot, so a ground station has the vehicle on its map and a
mission in global coordinates has its reference), the plant as the place and
heading it starts at.

The default is at the surface of the Trondheimsfjord off Munkholmen, by NTNU
where the paper's controller was written: sea level (altitude 0 m AMSL, so
the depth of a point is minus its altitude) and heading north.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

from protocols.errors import ConfigError


@dataclass(frozen=True)
class HomeLocation:
    lat_deg: float
    lon_deg: float
    alt_m: float  # AMSL of the water surface at home
    heading_deg: float  # the vehicle's heading at start, from north, clockwise

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (self.lat_deg, self.lon_deg, self.alt_m, self.heading_deg)):
            raise ConfigError(f"home {self} must be four finite numbers")
        if not (-90.0 <= self.lat_deg <= 90.0 and -180.0 <= self.lon_deg <= 180.0):
            raise ConfigError(f"home latitude {self.lat_deg} / longitude {self.lon_deg} outside -90..90 / -180..180")

    def flag(self) -> str:
        """The --home value that gives this location back."""
        return f"{self.lat_deg!r},{self.lon_deg!r},{self.alt_m!r},{self.heading_deg!r}"


DEFAULT_HOME = HomeLocation(63.4540, 10.3760, 0.0, 0.0)


def parse_home(text: str) -> HomeLocation:
    """LAT,LON,ALT,HEADING (degrees, degrees, metres AMSL, degrees), as ArduPilot SITL's --home; HEADING optional."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) not in (3, 4):
        raise ConfigError(f"--home {text!r}: expected LAT,LON,ALT[,HEADING], e.g. {DEFAULT_HOME.flag()}")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ConfigError(
            f"--home {text!r}: LAT,LON,ALT[,HEADING] must be numbers, e.g. {DEFAULT_HOME.flag()}") from None
    if len(values) == 3:
        values.append(0.0)
    return HomeLocation(*values)


def home_argument(text: str) -> HomeLocation:
    """parse_home for argparse's type=: a bad value is a usage error naming the flag's format."""
    try:
        return parse_home(text)
    except ConfigError as ex:
        raise argparse.ArgumentTypeError(str(ex)) from None
