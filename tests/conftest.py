"""Set for the whole suite before any test module is imported: pymavlink picks its MAVLink version once, at
the first import of pymavlink.mavutil, so a module that set it at its own import came too late whenever an
earlier module (in any order pytest collects) had imported pymavlink first."""

import os

os.environ["MAVLINK20"] = "1"
