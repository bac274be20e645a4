"""Inside the QEMU VM of tools.vm: the whole stack on SocketCAN vcan0, flown by a ground station.

Run by tests/integration/test_stack_vm.py (never by pytest directly). The
guest runs Python about 16x slower than the host, so the stack runs in
lockstep at a low control rate with the paper vehicle (its large inertia is
at ease with 20 Hz), and the wall-clock health limits are widened so a stall
of the emulated guest is not taken for a dead link. Lockstep makes everything
else independent of the wall clock; these limits are what a stall can still
trip, so the run tolerates a stated stall: up to 10 s, the largest
UUV_SIM_TIMEOUT (a stale state disarms, which would end the flight), with
UUV_ESC_TIMEOUT 10 s, FS_GCS_TIMEOUT 120 s and the plant's ESC/lockstep timeout
10 s. (Under a loaded host the guest has been seen to stall for seconds: the
5 s used before was too close.) An ESC silent for over 3 s is still taken for
lost (DroneCAN's offline timeout, which the autopilot does not widen): its
thruster is re-allocated around and comes back with the ESC, which the flight's
checks (errors at the end of each 25 s hold) absorb. A longer stall fails the
run, as a dead link would.

The flight: arm, GUIDED, a position step, then an attitude step; the logs
the host checks and a JSON summary go to --out.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
import traceback
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
from stack_harness import Flight, attitude_errors_deg  # noqa: E402

from tools.stack import BusChoice  # noqa: E402

TARGET = (1.0, 0.0, 2.0)
ROLL_90 = (math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0)
GUEST_PARAMS = (("UUV_SIM_TIMEOUT", 10.0), ("UUV_ESC_TIMEOUT", 10.0), ("FS_GCS_TIMEOUT", 120.0))


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--out", required=True)
    p.add_argument("--rate", type=float, default=20.0)
    p.add_argument("--hold-s", type=float, default=25.0)
    p.add_argument("--wall-limit-s", type=float, default=400.0)
    args = p.parse_args()
    out = Path(args.out)
    summary: dict = {"outcome": "started", "rate_hz": args.rate, "hold_s": args.hold_s}
    flight = Flight(Path("/tmp/stack_vm"), vehicle="paper", rate_hz=args.rate,
                    bus=BusChoice("socketcan", "vcan0"), params=GUEST_PARAMS,
                    plant_args=("--initial-depth", "1", "--esc-timeout", "10"), health_timeout_s=240.0)
    wall0 = time.monotonic()
    try:
        with flight as f:
            summary["healthy_after_s"] = time.monotonic() - wall0
            f.arm_guided()
            t0 = f.send_position(TARGET)
            f.run_until(t0 + args.hold_s, wall_timeout_s=args.wall_limit_s)
            t1 = f.send_attitude(ROLL_90)
            f.run_until(t1 + args.hold_s, wall_timeout_s=args.wall_limit_s)
            hb = f.gcs.telemetry().heartbeat
            log = f.truth()
            summary.update(t_position_step=t0, t_attitude_step=t1, armed=hb.armed, mode=hb.mode_name,
                           texts=f.texts())
            summary["final_position_error_m"] = float(np.linalg.norm(log.position_ned_m[-1] - np.asarray(TARGET)))
            summary["final_attitude_error_deg"] = float(attitude_errors_deg(ROLL_90, log.q[-1:])[0])
            summary["periods"] = int(len(log.time_s))
        summary["exits"] = [[e.name, e.returncode] for e in flight.stack.stop()]
        summary["outcome"] = "ok"
    except Exception as ex:  # reported to the host in the summary
        summary["outcome"] = f"error: {ex}"
        summary["traceback"] = traceback.format_exc()
    finally:
        summary["wall_s"] = time.monotonic() - wall0
        for path in flight.stack.log_dir.glob("*"):
            if path.suffix in (".csv", ".stderr", ".stdout"):
                shutil.copy(path, out / path.name)
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return 0 if summary["outcome"] == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
