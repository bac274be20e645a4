"""The navigation study: the estimator's cost per call, and its errors over a 10-minute lawnmower survey.

``python -m tools.nav_study`` prints both (``--bench`` or ``--survey`` for one; ``--json FILE``).

Survey: a kinematic lawnmower (``tools.nav_truth.lawnmower``: 20 s at rest for the alignment, 80 s
legs at 0.5 m/s joined by 180 deg turns, rocking +-1.7 deg in roll and +-1.1 deg in pitch, 10 m
deep over a flat floor at 25 m), not the plant flown by the controller: the truth is then exact,
its specific force included, and the errors are the estimator's alone. The BlueROV2 Heavy's sensor
file drives the plant's sensor models (``sitl.sensors``, every error of the file on: IMU scale
errors, turn-on biases, bias walks, pressure drift and quantisation...), fed in time order to the
autopilot's ``Navigator`` with its default settings from the same file; the compass calibration is
taken as perfect (the vehicle file's hard iron removed exactly). Three cases, one seed each:

- bottom lock: the DVL locked throughout;
- dropouts: losses of lock starting at 1/30 Hz and lasting 4 s on average (about 12 % of the time);
- DVL lost: no DVL from 5 minutes on (dead reckoning on IMU, depth and heading for the rest).

Errors are sampled at 10 Hz once aligned: horizontal position of the body origin, NED velocity,
attitude (the angle of q_true conj(q^)) and heading (its rotation about the vertical, the twist of
that error quaternion about e_3), as RMS and 99th percentile; the final horizontal error as a
fraction of the distance travelled; and for the lost DVL, the horizontal error growth per minute.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import statistics
import sys
import time
from collections.abc import Sequence

import numpy as np

from sitl.sensors import FaultKind, SensorBank, SensorFault, SensorId
from tools.nav_truth import lawnmower
from uuv_autopilot.gnc.attitude import error_angle, quat_conj, quat_mul, rotate
from uuv_autopilot.gnc.estimator import Fusion, NavigationFilter
from uuv_autopilot.navigation import Navigator, estimator_config
from uuv_autopilot.vehicles import load_vehicle

SURVEY_S = 600.0
LOST_AT_S = 300.0
FLOOR_M = 25.0
CASES = ("bottom lock", "dropouts", "DVL lost")


def heading_error_rad(q_true: Sequence[float], q_est: Sequence[float]) -> float:
    """The rotation about NED's vertical of q_true conj(q_est), in (-pi, pi] (swing-twist, no Euler angles)."""
    e = quat_mul(q_true, quat_conj(q_est))
    return math.remainder(2.0 * math.atan2(e[3], e[0]), 2.0 * math.pi)


def _vehicle(case: str):
    v = load_vehicle("bluerov2_heavy")
    if case != "dropouts":
        return v
    s = v.sensors
    dvl = dataclasses.replace(s.dvl, dropout_rate_hz=1.0 / 30.0, dropout_duration_s=4.0)
    return dataclasses.replace(v, sensors=dataclasses.replace(s, dvl=dvl))


def survey(case: str, *, seed: int = 1, duration_s: float = SURVEY_S, lost_at_s: float = LOST_AT_S,
           compass_error_ut: Sequence[float] = (0.0, 0.0, 0.0)) -> dict:
    """Fly one case (see the module docstring) and return its error metrics.

    compass_error_ut: a hard-iron calibration error, body frame (0: the file's hard iron removed exactly).
    """
    if case not in CASES:
        raise ValueError(f"unknown survey case {case!r}; expected one of {', '.join(CASES)}")
    vehicle = _vehicle(case)
    faults = [SensorFault(SensorId.DVL, FaultKind.DROPOUT, lost_at_s)] if case == "DVL lost" else []
    bank = SensorBank(vehicle, floor_depth_m=FLOOR_M, seed=seed, faults=faults)
    hard_iron = vehicle.sensors.magnetometer.hard_iron_ut
    nav = Navigator(vehicle, mag_offsets_ut=tuple(h - e for h, e in zip(hard_iron, compass_error_ut)))
    rate = vehicle.sensors.imu.rate_hz
    every = int(round(rate / 10.0))
    times, horiz, vel, att, head = [], [], [], [], []
    distance, locked = 0.0, 0
    first: dict[str, float] = {}  # health -> first time
    for k, motion in enumerate(lawnmower().run(rate_hz=rate, duration_s=duration_s)):
        r = bank.update(motion)
        for sample in (r.imu, r.pressure, r.magnetometer, r.dvl, r.gps):
            if sample is not None:
                nav.feed(sample)
        if r.dvl is not None:
            locked += r.dvl.locked
        s = motion.state
        distance += math.sqrt(s[7] ** 2 + s[8] ** 2 + s[9] ** 2) / rate
        if k % every or not nav.filter.aligned:
            continue
        sol = nav.solution()
        first.setdefault(nav.status().health.value, motion.time_s)
        times.append(motion.time_s)
        horiz.append(math.hypot(sol.position_ned_m[0] - s[0], sol.position_ned_m[1] - s[1]))
        v_true = rotate(s[3:7], s[7:10])
        v_est = rotate(sol.q, sol.velocity_body_ms)
        vel.append(math.sqrt(sum((a - b) ** 2 for a, b in zip(v_true, v_est))))
        att.append(error_angle(quat_mul(quat_conj(sol.q), s[3:7])))
        head.append(abs(heading_error_rad(s[3:7], sol.q)))
    status = nav.status()
    out = {
        "case": case, "seed": seed, "duration_s": duration_s, "distance_m": distance,
        "dvl_lock_fraction": locked / (math.floor(duration_s * vehicle.sensors.dvl.rate_hz) + 1),
        "first_health_s": first,
        "horizontal_m": _stats(horiz), "velocity_ms": _stats(vel),
        "attitude_deg": _stats(np.degrees(att)), "heading_deg": _stats(np.degrees(head)),
        "final_horizontal_m": horiz[-1], "final_fraction_of_distance": horiz[-1] / distance,
        "health": status.health.value, "rejected": {a.aid.value: a.rejected for a in status.aids},
    }
    if case == "DVL lost":
        t = np.array(times)
        h = np.array(horiz)
        at_loss = float(np.interp(lost_at_s, t, h))
        minutes = [float(np.interp(lost_at_s + 60.0 * m, t, h)) - at_loss
                   for m in range(1, int((duration_s - lost_at_s) // 60.0) + 1)]
        out["growth_after_loss_m"] = minutes
        out["drift_m_per_min"] = minutes[-1] / len(minutes) if minutes else math.nan
        out["before_loss_horizontal_m"] = _stats(h[t < lost_at_s])
    return out


def _stats(values) -> dict:
    a = np.asarray(values, dtype=float)
    return {"rms": float(np.sqrt(np.mean(a * a))), "p99": float(np.percentile(a, 99.0)), "max": float(a.max())}


def benchmark(*, calls: int = 2000, repeats: int = 7) -> dict:
    """Median over repeats of the mean cost (us) of one propagation, each update, status() and solution()."""
    vehicle = load_vehicle("bluerov2_heavy")
    f = NavigationFilter(estimator_config(vehicle))
    g = vehicle.gravity_ms2
    site = vehicle.sensors.site
    field = site.field_ned_ut
    f.update_heading(time_s=0.0, field_ut=field)
    f.update_depth(time_s=0.0, depth_m=10.0)
    n = int(f.config.alignment_s * f.config.imu_rate_hz) + 1
    for k in range(n):
        f.propagate(time_s=k / f.config.imu_rate_hz, accel_ms2=(0.0, 0.0, -g), gyro_rads=(0.0, 0.0, 0.0))
    clock = [f.time_s]

    def propagate():
        clock[0] += 1.0 / f.config.imu_rate_hz
        f.propagate(time_s=clock[0], accel_ms2=(0.01, 0.02, -g), gyro_rads=(0.001, 0.002, 0.01))

    def readings():
        """A depth, field and antenna position that agree with the state now, so that each update fuses."""
        sol = f.solution()
        s = vehicle.sensors
        port = sol.position_ned_m[2] + rotate(f.q, s.pressure.position_m)[2]
        antenna = tuple(a + b for a, b in zip(sol.position_ned_m, rotate(f.q, s.gps.position_m)))
        return port, rotate(quat_conj(f.q), field), antenna

    cases = {
        "propagate (IMU)": lambda: propagate,
        "update depth": lambda: (lambda d=readings()[0]: f.update_depth(time_s=f.time_s, depth_m=d)),
        "update DVL": lambda: (lambda v=rotate(quat_conj(f.q), f.v): f.update_dvl(
            time_s=f.time_s, velocity_ms=v, sigma_ms=(0.01,) * 3)),
        "update heading": lambda: (lambda m=readings()[1]: f.update_heading(time_s=f.time_s, field_ut=m)),
        "update GPS": lambda: (lambda x=readings()[2]: f.update_gps(time_s=f.time_s, position_ned_m=x)),
        "status()": lambda: f.status,
        "solution()": lambda: f.solution,
    }
    out = {}
    for name, make in cases.items():
        fn = make()
        outcome = fn()
        if isinstance(outcome, Fusion) and outcome is not Fusion.FUSED:
            raise RuntimeError(f"benchmark {name}: the update was {outcome.value}, not fused")
        samples = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            for _ in range(calls):
                fn()
            samples.append((time.perf_counter() - t0) / calls * 1e6)
        out[name] = statistics.median(samples)
    return out


def _row(r: dict) -> str:
    h, v, a, d = r["horizontal_m"], r["velocity_ms"], r["attitude_deg"], r["heading_deg"]
    return (f"| {r['case']} | {r['dvl_lock_fraction']:.0%} | {h['rms']:.3f} / {h['p99']:.3f} | "
            f"{v['rms'] * 100:.2f} / {v['p99'] * 100:.2f} | {a['rms']:.3f} / {a['p99']:.3f} | "
            f"{d['rms']:.3f} / {d['p99']:.3f} | {r['final_horizontal_m']:.2f} m = "
            f"{r['final_fraction_of_distance']:.2%} of {r['distance_m']:.0f} m |")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bench", action="store_true", help="only the cost per call")
    parser.add_argument("--survey", action="store_true", help="only the survey")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--duration", type=float, default=SURVEY_S, help="survey length in s (default 600)")
    parser.add_argument("--compass-error", type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar="UT",
                        help="hard-iron calibration error x y z in uT, body frame (default 0 0 0)")
    parser.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = parser.parse_args(argv)
    both = not (args.bench or args.survey)
    result: dict = {}
    if args.bench or both:
        result["cost_us"] = benchmark()
        print("estimator cost per call (median of 7 x 2000 calls):")
        for name, us in result["cost_us"].items():
            print(f"  {name:18s} {us:7.1f} us")
    if args.survey or both:
        rows = []
        for case in CASES:
            rows.append(survey(case, seed=args.seed, duration_s=args.duration, compass_error_ut=args.compass_error))
            print(f"  flew {case}", file=sys.stderr)
        result["survey"] = rows
        print(f"\n{args.duration / 60.0:.0f}-minute lawnmower, seed {args.seed}: RMS / p99")
        print("| case | DVL lock | horizontal (m) | velocity (cm/s) | attitude (deg) | heading (deg) | final |")
        print("|---|---|---|---|---|---|---|")
        for r in rows:
            print(_row(r))
        lost = rows[-1]
        growth = ", ".join(f"{x:.2f}" for x in lost["growth_after_loss_m"])
        print(f"DVL lost at {LOST_AT_S:.0f} s: horizontal error growth after 1, 2, ... min: {growth} m "
              f"({lost['drift_m_per_min']:.2f} m/min on average); health first "
              + ", ".join(f"{h} at {t:.1f} s" for h, t in lost["first_health_s"].items()))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(result, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
