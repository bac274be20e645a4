"""uuv-bench: the project's speed figures, printed as one table (and as JSON with --json FILE).

Each figure is the median of repeated measurements after warm-up, so one
pause of this shared machine does not move it. Sections (``--only NAME``):

- gnc: one full controller step (reference + tracking law + adaptation +
  allocation) and one RK4 rigid-body step, BlueROV2 Heavy.
- plant: one plant physics step (RK4 + 8 thrusters with rotor lag and
  surface check) and the physics rate that cost leaves room for.
- can: encode/decode of RawCommand (8 thrusters) and esc.Status, bus load,
  and the one-way latency of a RawCommand from one process to another over
  udp_multicast (CLOCK_MONOTONIC is shared by the processes of one host).
- stack: the whole stack (uuv-plant + uuv-autopilot, tools.stack) in lockstep,
  armed in GUIDED holding a pose, as uuv-sim runs it by default (its log rate):
  simulated seconds per wall second at 100 Hz and 400 Hz control (the plant's
  sensors on, the controller on the truth, the EKF in the shadow), the CPU per
  tick of each process and where a tick goes (tools.lockstep_bench); at 100 Hz
  also with a log row every period, on python-can's udp_multicast, without
  sensors (ODOMETRY only) and flying on the estimate, in the same run; with
  ``--against REV`` also git revision REV's stack, in turn with this tree's.
- realtime: the whole stack in real time at 100 Hz and 400 Hz, with the
  machine otherwise idle and with a busy-loop process competing for a core:
  the achieved rate and the error of each control period against the
  nominal one, measured at the CAN bus (the RawCommand of every tick, stamped
  on arrival); CPU per process at 100 Hz (utime + stime from /proc/PID/stat).
- latency: a SET_POSITION_TARGET_LOCAL_NED from a ground station, sent at a
  random phase of the control period, to the first RawCommand on the bus whose
  values change (paper vehicle at rest in GUIDED: zero thrust, so the first
  tick that acts on the target changes them); with the rate of machine stalls
  a probe process saw meanwhile, and the p99 of the targets no stall overlapped.
- loop: one whole autopilot loop iteration (tools.autopilot_bench), without
  and with the sensor readings of the period (decoding them and the navigation
  task feeding the EKF), the navigation tasks' own time per tick, and the work
  per control tick the autopilot reports itself (LOOP_US) in a running stack
  at 100 Hz and 400 Hz.
- mission: mission upload time for 100 and 1000 items against the running
  stack in real time, by a pymavlink script and by MAVProxy's ``wp load``
  (tools.mission_bench).
- vehicles: 1, 2 and 3 vehicles as ``uuv-sim --count N`` runs them, at 100 Hz
  real time: CPU seconds per simulated second per vehicle, whether every one
  kept real time, and how many vehicles the machine's cores hold
  (tools.fleet_bench).
- campaign: uuv-campaign's runs per second (the paper scenario, 20 s) on 1 and
  2 workers of its process pool and on a 2-worker Dask LocalCluster, the
  scaling efficiency, and one run in process against the same run through
  the two-process lockstep stack (tools.campaign.bench).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path


@dataclass(frozen=True)
class Figure:
    section: str
    name: str
    value: float
    unit: str
    target: str = ""


QUICK = False  # --quick: a smoke run with few repetitions (tests); figures are then rough
AGAINST: str | None = None  # --against REV: the stack section races that git revision's stack


def per_call_us(fn: Callable[[], object], *, calls: int = 2000, repeats: int = 15) -> float:
    """Median over repeats of the mean cost of one call, in microseconds, after a warm-up."""
    if QUICK:
        calls, repeats = 50, 3
    for _ in range(min(calls, 200)):
        fn()
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - t0) / calls * 1e6)
    return statistics.median(samples)


def benchmark_plant(vehicle):
    """A plant in a representative state for timing ``Plant.step()`` (uuv-bench).

    Every thruster commanded (none in its deadband), the vehicle moving and
    rotating at depth, so each step runs the full thruster, wrench and RK4 path.
    """
    from sitl.physics import Plant, PlantParameters

    plant = Plant(PlantParameters.from_vehicle(vehicle), vehicle.thrusters)
    plant.reset((1.0, -2.0, 10.0, 0.9, 0.1, -0.2, 0.3, 0.4, -0.1, 0.05, 0.1, -0.2, 0.3))
    n = len(vehicle.thrusters)
    plant.bank.set_commands([(-1.0) ** i * (0.3 + 0.05 * ((i * 37) % 10)) for i in range(n)])
    plant.advance(200)
    return plant


def gnc_figures() -> list[Figure]:
    from uuv_autopilot.gnc.controller import Setpoint
    from uuv_autopilot.gnc.dynamics import make_rk4
    from uuv_autopilot.gnc.reference_attitude import AttitudeTarget
    from uuv_autopilot.gnc.reference_position import PositionTarget
    from uuv_autopilot.params import ParamStore
    from uuv_autopilot.settings import VehicleContext, build_controller, param_defs_for
    from uuv_autopilot.vehicles import load_vehicle

    ctx = VehicleContext.of(load_vehicle("bluerov2_heavy"))
    model = ctx.model
    setpoint = Setpoint(PositionTarget((1.0, 0.5, 2.0)), AttitudeTarget((0.9, 0.1, 0.2, 0.3)))
    measured = dict(position_m=(0.1, 0.02, 1.9), q=(0.999, 0.01, 0.02, 0.03), nu=(0.1, 0.01, -0.02, 0.01, 0.02, 0.05))
    out = []
    for label, adapt in (
        ("controller step, the autopilot's defaults: reference + law + adaptation (12 parameters, bounds, "
         "dead zone) + allocation + rotor-lag compensation", 1),
        ("controller step, model-based law (eq. 24), otherwise the same", 0),
    ):
        store = ParamStore(param_defs_for(ctx))
        store.set("UUV_ADAPT", adapt)
        c = build_controller(store.snapshot(), ctx, 0.01)
        state = c.initial_state(position_m=(0.0, 0.0, 2.0), q=(1.0, 0.0, 0.0, 0.0))
        probe = c.update(state, setpoint=setpoint, **measured)[1]
        if any(probe.saturated_axes) or probe.lag_limited:
            raise RuntimeError("the bench's controller step saturates: it would time the saturated allocator")
        cost = per_call_us(lambda: c.update(state, setpoint=setpoint, **measured))
        out.append(Figure("gnc", label, cost, "us", "<= 50 us"))
    step = make_rk4(model)
    x = (0.0, 0.0, 2.0, 0.999, 0.01, 0.02, 0.03, 0.1, 0.01, -0.02, 0.01, 0.02, 0.05)
    tau = (5.0, 1.0, -2.0, 0.1, 0.2, 0.3)
    out.append(Figure("gnc", "RK4 rigid-body step (6-DOF)", per_call_us(lambda: step(x, tau, 0.0025)), "us"))
    return out


def plant_figures() -> list[Figure]:
    from uuv_autopilot.vehicles import load_vehicle

    plant = benchmark_plant(load_vehicle("bluerov2_heavy"))
    cost = per_call_us(plant.step, calls=2000)
    return [
        Figure("plant", "physics step (RK4 + 8 thrusters)", cost, "us", "<= 30 us"),
        Figure("plant", "physics rate one core could sustain (1 / step cost)", 1e6 / cost, "Hz"),
        Figure("plant", "largest physics rate held in real time (2 s each: no lag beyond 0.5 s, on time at the end)",
               _largest_real_time_rate(plant), "Hz"),
    ]


def _largest_real_time_rate(plant, rates_hz=(400, 1000, 2000, 4000, 8000, 16000, 24000, 32000)) -> float:
    """Step the plant on the plant process's own absolute-deadline clock at rising rates.

    A rate is held when the clock never fell 0.5 s behind (it would resync and
    drop time) and the run ended within 2 % of its length: single late steps
    from this machine's pauses are caught up and do not count.
    """
    from sitl.clock import RealTimeClock

    best = 0.0
    seconds = 0.3 if QUICK else 2.0
    for rate in rates_hz:
        clock = RealTimeClock(1.0 / rate, max_lag_s=0.5)
        t0 = time.monotonic()
        clock.start()
        for _ in range(int(rate * seconds)):
            plant.step()
            clock.sleep_until_next()
        if clock.resyncs or time.monotonic() - t0 > 1.02 * seconds:
            break
        best = float(rate)
    return best


_LATENCY_RECEIVER = textwrap.dedent(
    """
    import json, sys, time, can
    from protocols.canbus import BusConfig, open_bus
    from protocols.dronecan import Decoder
    from protocols.dronecan_messages import RawCommand
    cfg = BusConfig(interface="udp_multicast", channel=sys.argv[1], port=int(sys.argv[4]))
    bus = open_bus(cfg).bus
    dec = Decoder(local_node_ids=(99,))
    arrivals = []
    print("ready", flush=True)
    deadline = time.monotonic() + float(sys.argv[2])
    while len(arrivals) < int(sys.argv[3]) and time.monotonic() < deadline:
        msg = bus.recv(timeout=0.2)
        if msg is None:
            continue
        got = dec.push(msg.arbitration_id, bytes(msg.data), time.monotonic())
        if got is not None and isinstance(got.message, RawCommand):
            arrivals.append((got.message.values[0], time.monotonic_ns()))
    print(json.dumps(arrivals), flush=True)
    bus.shutdown()
    """
)


def can_figures(*, latency_samples: int = 400) -> list[Figure]:
    from protocols.canbus import MULTICAST_GROUP, BusConfig, open_bus
    from protocols.dronecan import Decoder, bus_load_percent, raw_command_frames
    from protocols.dronecan_messages import EscStatus, decode_esc_status, encode_esc_status

    values = (1200, -800, 4000, -8191, 8191, 0, 17, -3)
    frames = raw_command_frames(values, source_node_id=10, transfer_id=3)
    out = [Figure("can", "RawCommand encode (8 thrusters, 3 frames)",
                  per_call_us(lambda: raw_command_frames(values, source_node_id=10, transfer_id=3)), "us")]

    def decode_raw():
        d = Decoder(local_node_ids=(20,))
        for fr in frames:
            d.push(fr.can_id, fr.data, 0.0)

    out.append(Figure("can", "RawCommand decode (reassembly + payload)", per_call_us(decode_raw), "us"))
    status = EscStatus(error_count=3, voltage_v=15.9, current_a=4.2, temperature_k=300.0, rpm=2100,
                       power_rating_pct=40, esc_index=2)
    payload = encode_esc_status(status)
    out.append(Figure("can", "esc.Status encode", per_call_us(lambda: encode_esc_status(status)), "us"))
    out.append(Figure("can", "esc.Status decode", per_call_us(lambda: decode_esc_status(payload)), "us"))
    for rate in (100.0, 400.0):
        out.append(Figure("can", f"bus load, 8 thrusters, RawCommand at {rate:.0f} Hz (worst-case stuffing)",
                          bus_load_percent(8, rate), "% of 1 Mbit/s"))
    lat = _multicast_latency_us(MULTICAST_GROUP, 40 if QUICK else latency_samples, open_bus, BusConfig)
    if lat is not None:
        p50, p99 = lat
        out.append(Figure("can", "RawCommand one-way latency, process to process, udp_multicast p50", p50, "us"))
        out.append(Figure("can", "RawCommand one-way latency, process to process, udp_multicast p99", p99, "us"))
    return out


def _multicast_latency_us(group, samples, open_bus, BusConfig) -> tuple[float, float] | None:
    from protocols.dronecan import raw_command_frames

    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.getcwd()] + sys.path))
    port = 40000 + os.getpid() % 20000  # a port of its own, so a running stack is not disturbed
    child = subprocess.Popen([sys.executable, "-c", _LATENCY_RECEIVER, group, "30", str(samples), str(port)],
                             stdout=subprocess.PIPE, text=True, env=env)
    try:
        if child.stdout.readline().strip() != "ready":
            return None
        bus = open_bus(BusConfig(interface="udp_multicast", channel=group, port=port)).bus
        import can

        sent = {}
        try:
            for k in range(samples):
                frames = raw_command_frames((k,) + (0,) * 7, source_node_id=10, transfer_id=k & 31)
                sent[k] = time.monotonic_ns()
                for fr in frames:
                    bus.send(can.Message(arbitration_id=fr.can_id, data=fr.data, is_extended_id=True))
                time.sleep(0.005)
        finally:
            bus.shutdown()
        arrivals = json.loads(child.communicate(timeout=40)[0].strip().splitlines()[-1])
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    lat = sorted((t - sent[k]) / 1000.0 for k, t in arrivals if k in sent)
    if len(lat) < samples // 2:
        return None
    return statistics.median(lat), lat[min(len(lat) - 1, int(0.99 * len(lat)))]


class _StackSession:
    """A whole stack for a benchmark: armed in GUIDED holding a pose, with a ground station and a bus listener."""

    def __init__(self, *, clock: str, rate_hz: float, vehicle: str = "bluerov2_heavy", listen: bool = False,
                 plant_args: tuple[str, ...] = (), state: str | None = None, bus: str = "dronecan_mcast",
                 repo: Path | None = None, log_rate_hz: float | None = None) -> None:
        """bus: the interface, on a private port; repo: run the processes of that source tree instead of this one;
        log_rate_hz: controller, navigation and truth log rows per simulated second (None: every period)."""
        import tempfile

        from tools.stack import BusChoice, Stack, StackConfig, free_udp_port

        self._tmp = tempfile.TemporaryDirectory(prefix="uuv-bench-")
        self.gcs_port = free_udp_port()
        self.bus_choice = BusChoice.parse(bus, port=free_udp_port("0.0.0.0") if bus == "dronecan_mcast" else None)
        env = () if repo is None else (("PYTHONPATH", str(repo)),)
        self.stack = Stack(StackConfig(log_dir=Path(self._tmp.name), vehicle=vehicle, clock=clock, rate_hz=rate_hz,
                                       bus=self.bus_choice, gcs_links=(f"udpout:127.0.0.1:{self.gcs_port}",),
                                       plant_args=("--initial-depth", "2", *plant_args), state=state, env=env,
                                       log_rate_hz=log_rate_hz))
        self.listen = listen
        self.gcs = None
        self.bus = None
        self._decoder = None
        self.stderr: dict[str, str] = {}  # each process's stderr, kept after the stack stopped

    def __enter__(self) -> _StackSession:
        from protocols.canbus import BusConfig, open_bus
        from protocols.dronecan import Decoder
        from tools.gcs_client import GcsClient

        try:
            self.gcs = GcsClient(f"udpin:127.0.0.1:{self.gcs_port}")
            if self.listen:
                choice = self.bus_choice
                self.bus = open_bus(BusConfig(choice.interface, choice.channel, port=choice.port)).bus
                self._decoder = Decoder(local_node_ids=(99,))
            self.stack.start()
            self.stack.wait_healthy(60.0)
            self.gcs.wait_heartbeat(10.0)
            for ack in (self.gcs.set_mode("GUIDED"), self.gcs.arm()):
                if not ack.accepted:
                    raise RuntimeError(f"bench stack refused {ack.command_name}: {ack.reason}")
            self.gcs.send_position_target((0.0, 0.0, 2.0), yaw_rad=0.0)
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc) -> None:
        try:
            if self.gcs is not None:
                self.gcs.close()
            if self.bus is not None:
                self.bus.shutdown()
            self.stack.stop()
            for child in self.stack.children():
                self.stderr[child.name] = child.stderr_path.read_text(errors="replace")
        finally:
            self._tmp.cleanup()

    def sim_time(self) -> float:
        from tools.stack import last_truth_time_s

        return last_truth_time_s(self.stack.truth_log_path()) or 0.0

    def serve(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.gcs.poll(min(0.05, max(0.0, end - time.monotonic())))

    def raw_commands(self, seconds: float) -> list[tuple[float, tuple[int, ...]]]:
        """(arrival, values) of every RawCommand of the autopilot for seconds.

        The arrival is the kernel's receive stamp of the transfer's last frame
        (SO_TIMESTAMPNS, which python-can's udp_multicast asks for), moved from
        CLOCK_REALTIME to CLOCK_MONOTONIC, so this process's own scheduling
        delays do not enter the figures (the sessions that listen run on that bus).
        """
        from protocols.dronecan import AUTOPILOT_NODE_ID
        from protocols.dronecan_messages import RawCommand

        out = []
        to_monotonic = time.monotonic() - time.time()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            msg = self.bus.recv(0.005)
            if msg is not None and msg.is_extended_id and (msg.arbitration_id & 0x7F) == AUTOPILOT_NODE_ID:
                arrival = msg.timestamp + to_monotonic if msg.timestamp else time.monotonic()
                got = self._decoder.push(msg.arbitration_id, bytes(msg.data), arrival)
                if got is not None and isinstance(got.message, RawCommand):
                    out.append((arrival, tuple(got.message.values)))
            self.gcs.poll(0.0)
        return out


def _windows() -> int:
    return 2 if QUICK else 4


def _rates() -> tuple[float, ...]:
    return (100.0,) if QUICK else (100.0, 400.0)


@dataclass(frozen=True)
class LockstepRun:
    speeds: tuple[float, ...]  # simulated s per wall s, per window
    cpu_us_per_tick: dict[str, float]  # per process, utime + stime over the windows
    stderr: dict[str, str]  # each process's, after the stack stopped


def _lockstep_run(rate: float, **session) -> LockstepRun:
    s = _StackSession(clock="lockstep", rate_hz=rate, **session)
    with s:
        s.serve(1.0)
        pids = {c.name: c.pid for c in s.stack.children()}
        speeds = []
        c0, t0 = {n: _cpu_s(p) for n, p in pids.items()}, s.sim_time()
        for _ in range(_windows()):
            s0, w0 = s.sim_time(), time.monotonic()
            s.serve(1.0 if QUICK else 3.0)
            speeds.append((s.sim_time() - s0) / (time.monotonic() - w0))
        ticks = max((s.sim_time() - t0) * rate, 1.0)
        cpu = {n: 1e6 * (_cpu_s(p) - c0[n]) / ticks for n, p in pids.items()}
    return LockstepRun(tuple(speeds), cpu, s.stderr)


def _lockstep_speed(rate: float, **session) -> float:
    return statistics.median(_lockstep_run(rate, **session).speeds)


def _budget_figures(stderr: dict[str, str]) -> list[Figure]:
    from tools.lockstep_bench import autopilot_budget, plant_budget

    out = []
    plant = plant_budget(stderr.get("uuv-plant", ""))
    autopilot = autopilot_budget(stderr.get("uuv-autopilot", ""))
    if plant is None or autopilot is None:
        raise RuntimeError("the lockstep stack reported no per-tick budget at exit")
    for phase, us in plant.items():
        out.append(Figure("stack", f"  where a tick goes, uuv-plant: {phase}", us, "us"))
    for task, us in autopilot.items():
        if us >= 1.0:
            out.append(Figure("stack", f"  where a tick goes, uuv-autopilot task: {task}", us, "us"))
    return out


def stack_figures() -> list[Figure]:
    """The lockstep stack as uuv-sim runs it by default (its log rate), and variants of it, one at a time."""
    from tools.sim import DEFAULT_LOG_RATE_HZ

    defaults = {"log_rate_hz": DEFAULT_LOG_RATE_HZ}
    runs = [_lockstep_run(100.0, **defaults)]
    baseline: list[LockstepRun] = []
    if AGAINST is not None:
        runs, baseline = _race(AGAINST, runs, defaults)
    out = [Figure("stack", "lockstep whole stack, 100 Hz control, armed GUIDED hold (BlueROV2 Heavy), uuv-sim's "
                           "defaults", _median_speed(runs), "sim s/wall s", ">= 20 at 100 Hz")]
    out += _cpu_figures(runs, "")
    if baseline:
        out.append(Figure("stack", f"  the same at {AGAINST} (its default bus), in turn with this tree",
                          _median_speed(baseline), "sim s/wall s"))
        out += _cpu_figures(baseline, f" at {AGAINST}")
        out.append(Figure("stack", f"  speed-up against {AGAINST}", _median_speed(runs) / _median_speed(baseline), "x",
                          ">= 2"))
    out.extend(_budget_figures(runs[0].stderr))
    out.append(Figure("stack", "  the same with a log row every control period (as uuv-sim --scenario logs)",
                      _lockstep_speed(100.0), "sim s/wall s"))
    out.append(Figure("stack", "  the same on python-can's udp_multicast bus (the default before dronecan_mcast)",
                      _lockstep_speed(100.0, bus="udp_multicast", **defaults), "sim s/wall s"))
    for rate in _rates()[1:]:
        out.append(Figure("stack", f"  the same at {rate:.0f} Hz control", _lockstep_speed(rate, **defaults),
                          "sim s/wall s"))
    out.append(Figure("stack", "  the same at 100 Hz, ODOMETRY only (plant --no-sensors, no EKF)",
                      _lockstep_speed(100.0, plant_args=("--no-sensors",), **defaults), "sim s/wall s"))
    out.append(Figure("stack", "  the same at 100 Hz, flying the estimate (--state estimate, floor at 20 m)",
                      _lockstep_speed(100.0, plant_args=("--floor-depth", "20"), state="estimate", **defaults),
                      "sim s/wall s"))
    return out


def _median_speed(runs: list[LockstepRun]) -> float:
    return statistics.median(v for r in runs for v in r.speeds)


def _cpu_figures(runs: list[LockstepRun], where: str) -> list[Figure]:
    return [Figure("stack", f"  CPU per tick{where}, {name} (utime + stime)",
                   statistics.median(r.cpu_us_per_tick[name] for r in runs), "us")
            for name in sorted(runs[0].cpu_us_per_tick)]


def _race(rev: str, runs: list[LockstepRun], session: dict) -> tuple[list[LockstepRun], list[LockstepRun]]:
    """This tree's sessions and rev's, taken in turn (this tree's first one already run)."""
    from tools.lockstep_bench import default_bus, revision_tree

    baseline: list[LockstepRun] = []
    with revision_tree(rev) as tree:
        turns = 1 if QUICK else 3
        for turn in range(turns):
            baseline.append(_lockstep_run(100.0, repo=tree, bus=default_bus(tree), **session))
            if turn < turns - 1:
                runs = [*runs, _lockstep_run(100.0, **session)]
    return runs, baseline


def _busy_loop(seconds: float) -> subprocess.Popen:
    """A process spinning on the last core for at most seconds (it ends by itself; the caller also kills it)."""
    code = ("import os, time\n"
            "os.sched_setaffinity(0, {max(os.sched_getaffinity(0))})\n"
            f"end = time.monotonic() + {seconds!r}\n"
            "while time.monotonic() < end:\n    pass\n")
    return subprocess.Popen([sys.executable, "-c", code])


def _cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat", encoding="ascii") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _period_errors_ms(arrivals: list[float], period_s: float) -> list[float]:
    return sorted(abs((b - a) - period_s) * 1e3 for a, b in zip(arrivals, arrivals[1:]))


def _p(values: list[float], q: float) -> float:
    return values[min(len(values) - 1, int(q * len(values)))]


def realtime_figures() -> list[Figure]:
    out = []
    window_s = 1.0 if QUICK else 2.5
    for rate in _rates():
        for load in ("idle", "busy"):
            busy = None
            with _StackSession(clock="realtime", rate_hz=rate, listen=True, bus="udp_multicast") as session:
                try:
                    session.serve(1.0)
                    if load == "busy":
                        busy = _busy_loop(window_s * _windows() + 5.0)
                        session.serve(0.5)
                    rows: dict[str, list[float]] = {"rate": [], "p50": [], "p99": [], "max": []}
                    cpu: dict[str, list[float]] = {"plant": [], "autopilot": []}
                    for _ in range(_windows()):
                        pids = {"plant": session.stack.plant.pid, "autopilot": session.stack.autopilot.pid}
                        c0 = {k: _cpu_s(p) for k, p in pids.items()}
                        w0 = time.monotonic()
                        arrivals = [t for t, _ in session.raw_commands(window_s)]
                        wall = time.monotonic() - w0
                        for k, p in pids.items():
                            cpu[k].append(100.0 * (_cpu_s(p) - c0[k]) / wall)
                        if len(arrivals) < 3:
                            raise RuntimeError(f"only {len(arrivals)} RawCommands in {window_s:g} s at {rate:g} Hz")
                        errors = _period_errors_ms(arrivals, 1.0 / rate)
                        rows["rate"].append((len(arrivals) - 1) / (arrivals[-1] - arrivals[0]))
                        rows["p50"].append(_p(errors, 0.5))
                        rows["p99"].append(_p(errors, 0.99))
                        rows["max"].append(errors[-1])
                finally:
                    if busy is not None:
                        busy.kill()
                        busy.wait()
            label = f"real time {rate:.0f} Hz, other core {load}"
            out.append(Figure("realtime", f"{label}: achieved control rate (RawCommands on the bus)",
                              statistics.median(rows["rate"]), "Hz", f"{rate:.0f}"))
            for key in ("p50", "p99", "max"):
                out.append(Figure("realtime", f"{label}: control period error {key}",
                                  statistics.median(rows[key]), "ms"))
            if rate == 100.0 and load == "idle":
                for k in ("plant", "autopilot"):
                    out.append(Figure("realtime", f"real time 100 Hz: CPU of uuv-{k} (utime + stime)",
                                      statistics.median(cpu[k]), "% of a core"))
    return out


def latency_figures(*, samples: int = 50) -> list[Figure]:
    """Target sent -> first RawCommand whose values differ from the steady ones before it (CLOCK_MONOTONIC).

    Each target goes out at a random phase of the control period (a ground
    station is not synchronised with the autopilot), so the figures spread over
    one period plus the work of a tick. A stall probe runs alongside: the
    targets that no machine stall overlapped get a p99 of their own, which
    tells the software's tail from this VM's pauses.
    """
    import random

    from tools.stall_probe import StallProbe, overlaps

    n = 5 if QUICK else samples
    phase = random.Random(0)
    lat_ms: list[float] = []
    clean_ms: list[float] = []
    unsteady = 0
    session = _StackSession(clock="realtime", rate_hz=100.0, vehicle="paper", listen=True, bus="udp_multicast")
    with StallProbe(threshold_s=0.002) as probe, session:
        session.serve(6.0 if QUICK else 12.0)
        windows = []
        for k in range(n + 1):
            before = session.raw_commands(0.1)
            if len(before) < 3:
                raise RuntimeError("fewer than 3 RawCommands in 100 ms while holding at 100 Hz")
            steady = before[-1][1]
            time.sleep(phase.uniform(0.0, 0.01))
            t_send = time.monotonic()
            session.gcs.send_position_target((0.3 * (k % 2), 0.0, 2.0), yaw_rad=0.0)
            after = session.raw_commands(0.1)
            changed = next((t for t, values in after if values != steady), None)
            if k == 0:
                pass  # the first target is the pose already held
            elif any(v != steady for _, v in before[-3:]):
                unsteady += 1  # the thrust was still moving: a change would not be the target's
            elif changed is not None:
                lat_ms.append((changed - t_send) * 1e3)
                windows.append((t_send, changed))
            session.serve(2.0)
        run_s = time.monotonic() - windows[0][0] if windows else 0.0
    for (t_send, changed), ms in zip(windows, lat_ms):
        if not overlaps(probe.stalls, t_send - 0.001, changed):
            clean_ms.append(ms)
    lat_ms.sort()
    clean_ms.sort()
    if len(lat_ms) < (1 if QUICK else max(3, n // 2)):
        raise RuntimeError(f"only {len(lat_ms)} of {n} targets measured ({unsteady} with the thrust still moving)")
    out = [
        Figure("latency",
               f"GCS target -> first RawCommand reflecting it, 100 Hz real time, p50 ({len(lat_ms)} targets)",
               _p(lat_ms, 0.5), "ms"),
        Figure("latency", "GCS target -> first RawCommand reflecting it, 100 Hz real time, p99",
               _p(lat_ms, 0.99), "ms", "<= 11 ms (one period + 1 ms)"),
        Figure("latency", "  the same, max", lat_ms[-1], "ms"),
        Figure("latency", "stalls > 2 ms a probe process saw meanwhile (VM pauses, both cores busy)",
               len(probe.stalls) / run_s if run_s > 0 else 0.0, "per s"),
    ]
    if clean_ms:
        out.append(Figure("latency", f"  p99 of the {len(clean_ms)} targets no stall overlapped",
                          _p(clean_ms, 0.99), "ms", "<= 11 ms (one period + 1 ms)"))
    return out


def autopilot_figures() -> list[Figure]:
    """One whole autopilot loop iteration (tools.autopilot_bench), and the autopilot's own LOOP_US in a running
    stack."""
    from tools.autopilot_bench import loop_iteration_cost

    out = []
    for adaptive in (True, False):
        costs = [loop_iteration_cost(adaptive=adaptive, iterations=200 if QUICK else 2000)["p50_us"]
                 for _ in range(1 if QUICK else 3)]
        label = "adaptive" if adaptive else "model-based"
        out.append(Figure("loop", f"autopilot loop iteration, armed GUIDED, {label} (tools.autopilot_bench) p50",
                          statistics.median(costs), "us"))
    runs = [loop_iteration_cost(sensors=True, iterations=200 if QUICK else 2000) for _ in range(1 if QUICK else 3)]
    out.append(Figure("loop", "  adaptive, with the period's sensor readings (decoded, fed to the EKF) p50",
                      statistics.median(r["p50_us"] for r in runs), "us"))
    out.append(Figure("loop", "  of which the navigation tasks (4 IMU propagations + aids at their rates) p50",
                      statistics.median(r["nav_p50_us"] for r in runs), "us"))
    out.append(Figure("loop", "  the navigation tasks p99", statistics.median(r["nav_p99_us"] for r in runs), "us"))
    for rate in () if QUICK else _rates():  # --quick: the stack sections start stacks already
        values = []
        with _StackSession(clock="realtime", rate_hz=rate) as session:
            for _ in range(_windows()):
                session.serve(1.5)
                named = dict(session.gcs.telemetry().named_values)
                if "LOOP_US" in named:
                    values.append(named["LOOP_US"])
        if values:
            out.append(Figure("loop", f"autopilot work per control tick in the running stack at {rate:.0f} Hz "
                                      "(its LOOP_US)", statistics.median(values), "us"))
    return out


def mission_figures() -> list[Figure]:
    from tools.mission_bench import mission_figures as figures

    return figures(quick=QUICK)


def campaign_figures() -> list[Figure]:
    """uuv-campaign's runs per second on 1 and 2 pool workers and a 2-worker LocalCluster, and one run in process
    against the two-process stack (tools.campaign.bench)."""
    from tools.campaign.bench import figures

    return figures(quick=QUICK)


def vehicles_figures() -> list[Figure]:
    from tools.fleet_bench import vehicles_figures as figures  # it imports this module

    return figures()


SECTIONS: dict[str, Callable[[], list[Figure]]] = {
    "gnc": gnc_figures,
    "plant": plant_figures,
    "can": can_figures,
    "stack": stack_figures,
    "realtime": realtime_figures,
    "latency": latency_figures,
    "loop": autopilot_figures,
    "mission": mission_figures,
    "vehicles": vehicles_figures,
    "campaign": campaign_figures,
}


def machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, {platform.platform()}"


def reference_ms(additions: int = 1_000_000, repeats: int = 7) -> float:
    """Median time of a plain Python loop of integer additions: this shared VM's speed moves by 1.6x within
    seconds to minutes, so the table carries it at its start and end to set the other figures against."""
    samples = []
    for _ in range(3 if QUICK else repeats):
        t0 = time.perf_counter()
        total = 0
        for i in range(additions):
            total += i
        samples.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(samples)


def _print_reference(reference: dict[str, float], when: str) -> None:
    print(f"reference: 1M Python integer additions take {reference[when]:.1f} ms (median) at the {when}", flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="uuv-bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--only", action="append", choices=sorted(SECTIONS), help="run only this section (repeatable)")
    p.add_argument("--json", dest="json_path", help="also write the figures to this JSON file")
    p.add_argument("--quick", action="store_true", help="few repetitions: checks that every figure runs")
    p.add_argument("--against", metavar="REV",
                   help="stack section: also run git revision REV's lockstep stack, in turn with this tree's, "
                        "and print the speed-up (tools.lockstep_bench)")
    args = p.parse_args(argv)
    global QUICK, AGAINST
    QUICK = args.quick
    AGAINST = args.against
    figures: list[Figure] = []
    print(f"machine: {machine()}")
    reference = {"start": reference_ms()}
    _print_reference(reference, "start")
    print(f"{'section':8s}  {'figure':72s}  {'median':>10s}  unit         target")
    for name in args.only or SECTIONS:
        for f in SECTIONS[name]():
            figures.append(f)
            print(f"{f.section:8s}  {f.name:72s}  {f.value:10.2f}  {f.unit:12s} {f.target}", flush=True)
    reference["end"] = reference_ms()
    _print_reference(reference, "end")
    if args.json_path:
        with open(args.json_path, "w", encoding="utf-8") as fh:
            json.dump({"machine": machine(), "reference_ms": reference, "figures": [asdict(f) for f in figures]},
                      fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
