"""The whole stack as child processes: uuv-plant + uuv-autopilot on one CAN bus, with the sim link between them.

:class:`Stack` starts both with chosen ports, bus, clock and log folder, waits
until the autopilot reports itself healthy over MAVLink (as a ground station
would see it), watches them, stops them cleanly and says which one died and
why. ``uuv-sim`` (tools.sim), the end-to-end and fault tests and the bench
use it.

Ports. The autopilot gets one GCS link per entry of ``StackConfig.gcs_links``
(default the user's udpout 127.0.0.1:14550) plus one more, udpout to a free
port of the launcher's own monitor, so the monitor never takes 14550 from a
user's ground station. The sim-link port (ODOMETRY) and the udp_multicast
port of the CAN bus are free ones unless given, so stacks can run side by
side.

Health. The monitor is a :class:`tools.gcs_client.VehicleConnection` on the monitor
link with system id 253, not SYSID_MYGCS (255): its heartbeats never feed
the GCS failsafe. Healthy means a HEARTBEAT from the autopilot and a SYS_STATUS
whose onboard_control_sensors_health has the AHRS bit (fresh sim-link state)
and the MOTOR_OUTPUTS bit (every ESC alive), which is what uuv_autopilot.loop
documents as "ready to arm".

Children. Each runs as ``python -m <module>`` with the repository on
PYTHONPATH, in its own session (a Ctrl-C at the terminal reaches the launcher
only, which then stops the autopilot first, so that it zeroes the thrust,
then the plant), and with PR_SET_PDEATHSIG so it is killed if the launcher
dies. Their stdout and stderr go to files in the log folder.

Sim time. In lockstep the autopilot's telemetry runs on the wall clock, so
the launcher reads simulation time from the last row of the plant's truth
log (flushed at least once per wall second); with a log cap (which may stop
the truth log) it reads the autopilot's time_boot_ms instead.

Logs. ``log_rate_hz`` thins the controller and truth logs out to that many
rows per simulated second (None: every period); ``log_max_mb`` caps the
folder: the autopilot's controller log and tlog stop at
:data:`AUTOPILOT_LOG_SHARE` of it, the truth log at the rest.
:meth:`Stack.log_bytes` is what the folder holds. The monitor keeps the last
"Failsafe: ..." STATUSTEXT it heard (:attr:`StackStatus.last_failsafe`).

Log folder (``StackConfig.log_dir``)::

    truth.csv            plant ground-truth log (truth-2.csv ... after a plant restart)
    controller.csv       autopilot controller log, one row per control period
    nav.csv              autopilot navigation log: estimate, its sigmas and the truth, one row per tick
    autopilot.tlog       telemetry log of the GCS links (MAVProxy format)
    params.parm          the autopilot's parameter file (unless params_path is given)
    mission.txt          the autopilot's stored mission (unless mission_path is given)
    can.log              the CAN bus in candump -L format (record_can=True only)
    plant.stderr, autopilot.stderr, plant.stdout, autopilot.stdout
"""

from __future__ import annotations

import ctypes
import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from protocols.ardusub import Sensor
from protocols.canbus import MULTICAST_GROUP, VCAN_CHANNEL, vcan_present
from protocols.dronecan_mcast import bus_number
from protocols.errors import ConfigError, UuvError
from protocols.home import DEFAULT_HOME, HomeLocation
from uuv_autopilot.gnc.attitude import to_euler

REPO = Path(__file__).resolve().parents[1]
DEFAULT_GCS_LINK = "udpout:127.0.0.1:14550"
MONITOR_SYSTEM_ID = 253
HEALTH_BITS = int(Sensor.AHRS | Sensor.MOTOR_OUTPUTS)
DEFAULT_PHYSICS_RATE_HZ = 400.0
STDERR_TAIL_LINES = 8
_PR_SET_PDEATHSIG = 1
AUTOPILOT_LOG_SHARE = 0.8  # of log_max_mb: at 10 rows/s the controller log and the tlog grow 4x the truth log
FAILSAFE_PREFIX = "Failsafe: "


class StackError(UuvError):
    """The stack did not start or stopped unexpectedly; the message says which process and why."""


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port free on host right now."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def free_multicast_port() -> int:
    """A UDP port free on every IPv6 address (udp_multicast binds [::]:port)."""
    return free_udp_port("::")


@dataclass(frozen=True)
class BusChoice:
    """The CAN bus both processes open (python-can interface, channel, udp_multicast port)."""

    interface: str
    channel: str
    port: int | None = None

    @classmethod
    def parse(cls, text: str = "auto", *, port: int | None = None) -> BusChoice:
        """auto | vcan0 | udp_multicast | udp_multicast:GROUP | dronecan_mcast[:BUS] | socketcan:CHANNEL
        | INTERFACE:CHANNEL.

        auto is socketcan on vcan0 when /sys/class/net/vcan0 exists, else
        dronecan_mcast bus 0, where DroneCAN tools (mcast:0) see the stack. A
        udp_multicast bus without a port gets a free one: a private bus, so that
        two stacks never share it by accident.
        """
        t = text.strip()
        if t == "auto":
            t = VCAN_CHANNEL if vcan_present() else "dronecan_mcast"
        if t == VCAN_CHANNEL or (t.startswith("vcan") and t[4:].isdigit()) or (t.startswith("can") and t[3:].isdigit()):
            choice = cls("socketcan", t)
        elif t == "udp_multicast":
            choice = cls("udp_multicast", MULTICAST_GROUP)
        elif t == "dronecan_mcast":
            choice = cls("dronecan_mcast", "0")
        elif ":" in t:
            interface, _, channel = t.partition(":")
            if not channel:
                raise ConfigError(f"--bus {text}: expected INTERFACE:CHANNEL such as socketcan:can0")
            choice = cls(interface, channel)
        else:
            raise ConfigError(
                f"--bus {text}: expected auto, vcan0, udp_multicast, dronecan_mcast[:BUS], socketcan:CHANNEL or "
                "INTERFACE:CHANNEL"
            )
        if choice.interface == "udp_multicast":
            return replace(choice, port=port if port is not None else free_multicast_port())
        if choice.interface == "dronecan_mcast":
            try:
                bus_number(choice.channel)
            except ValueError as ex:
                raise ConfigError(f"--bus {text}: {ex}") from None
            return replace(choice, port=port)
        if port is not None:
            raise ConfigError(f"--can-port applies to udp_multicast and dronecan_mcast only, not to {choice.interface}")
        return choice

    def flags(self) -> list[str]:
        """The CAN bus flags both uuv-plant and uuv-autopilot take (protocols.canbus)."""
        out = ["--can-interface", self.interface, "--can-channel", self.channel]
        if self.port is not None:
            out += ["--can-port", str(self.port)]
        return out

    def describe(self) -> str:
        return f"{self.interface} {self.channel}" + (f" port {self.port}" if self.port is not None else "")


@dataclass(frozen=True)
class StackConfig:
    """What to start. Ports given as 0 are chosen free at start; log_dir is created."""

    log_dir: Path
    vehicle: str = "bluerov2_heavy"
    clock: str = "lockstep"
    rate_hz: float = 100.0
    physics_rate_hz: float | None = None
    bus: BusChoice | None = None  # None: BusChoice.parse("auto")
    sim_port: int = 0
    gcs_links: tuple[str, ...] = (DEFAULT_GCS_LINK,)
    monitor_port: int = 0
    params_path: Path | None = None
    mission_path: Path | None = None
    home: HomeLocation = DEFAULT_HOME  # both processes start here (the autopilot's origin, the plant's heading)
    seed: int = 0
    duration_s: float | None = None
    max_speed: float | None = None  # lockstep: at most this many times real time (None: as fast as it goes)
    plant_args: tuple[str, ...] = ()
    autopilot_args: tuple[str, ...] = ()
    record_can: bool = False
    env: tuple[tuple[str, str], ...] = ()
    params: tuple[tuple[str, float], ...] = ()  # written into the parameter file before the autopilot starts
    controller_log: bool = True
    tlog: bool = True
    nav_log: bool = True
    state: str | None = None  # what the autopilot flies on (--state estimate|truth); None: its default
    log_rate_hz: float | None = None  # controller and truth log rows per simulated second; None: every period
    log_max_mb: float | None = None  # the log folder's cap; None: none

    def __post_init__(self) -> None:
        if self.clock not in ("lockstep", "realtime"):
            raise ConfigError(f"clock must be lockstep or realtime, got {self.clock!r}")
        if not (self.rate_hz > 0.0 and math.isfinite(self.rate_hz)):
            raise ConfigError(f"control rate must be a finite number of Hz > 0, got {self.rate_hz!r}")
        if self.max_speed is not None:
            if self.clock != "lockstep":
                raise ConfigError("a speed limit applies to the lockstep clock only (real time runs at 1x)")
            if not (self.max_speed > 0.0 and math.isfinite(self.max_speed)):
                raise ConfigError(f"speed limit must be a finite factor > 0, got {self.max_speed!r}")
        for name, value in (("log rate", self.log_rate_hz), ("log cap", self.log_max_mb)):
            if value is not None and not (value > 0.0 and math.isfinite(value)):
                raise ConfigError(f"{name} must be a finite number > 0 (Hz, MB), got {value!r}")

    def physics_rate(self) -> float:
        """The plant's physics rate: given, or the smallest whole multiple of the control rate >= 400 Hz."""
        if self.physics_rate_hz is not None:
            return self.physics_rate_hz
        return self.rate_hz * max(1, math.ceil(DEFAULT_PHYSICS_RATE_HZ / self.rate_hz - 1e-9))


@dataclass(frozen=True)
class ProcessExit:
    """How a child ended: exit code (negative: killed by that signal) and its last stderr lines."""

    name: str
    pid: int
    returncode: int
    stderr_tail: tuple[str, ...]

    def describe(self) -> str:
        if self.returncode < 0:
            try:
                how = f"was killed by {signal.Signals(-self.returncode).name}"
            except ValueError:
                how = f"was killed by signal {-self.returncode}"
        else:
            how = f"exited with code {self.returncode}"
        tail = "".join(f"\n    {line}" for line in self.stderr_tail)
        return f"{self.name} (pid {self.pid}) {how}" + (f"; last stderr lines:{tail}" if tail else "")


@dataclass(frozen=True)
class StackStatus:
    """What the monitor link last heard; None where nothing was heard yet."""

    wall_s: float  # since the stack started
    sim_time_s: float | None  # the running plant's, from its truth log
    real_time_factor: float | None  # simulated s per wall s since the previous status() (or the start)
    mode: str | None
    armed: bool | None
    healthy: bool
    position_ned_m: tuple[float, float, float] | None
    euler_deg: tuple[float, float, float] | None
    tracking_error_m: float | None
    attitude_error_deg: float | None
    loop_hz: float | None
    log_bytes: int | None = None  # what the log folder holds
    last_failsafe: tuple[float | None, str] | None = None  # (vehicle time, what) of the last failsafe announced

    def line(self) -> str:
        """The one-line status uuv-sim prints."""

        def vec(v, fmt):
            return "-" if v is None else ",".join(fmt.format(x) for x in v)

        def num(x, fmt):
            return "-" if x is None or not math.isfinite(x) else fmt.format(x)

        rtf = self.real_time_factor
        return (
            f"t={num(self.sim_time_s, '{:.1f}')}s ({num(rtf, '{:.1f}')}x) {self.mode or '-'} "
            f"{'ARMED' if self.armed else 'disarmed'}{'' if self.healthy else ' UNHEALTHY'} "
            f"pos={vec(self.position_ned_m, '{:.2f}')} m rpy={vec(self.euler_deg, '{:.0f}')} deg "
            f"trk={num(self.tracking_error_m, '{:.3f}')} m att={num(self.attitude_error_deg, '{:.1f}')} deg "
            f"loop={num(self.loop_hz, '{:.0f}')} Hz"
            + ("" if self.log_bytes is None else f" log={self.log_bytes / 1e6:.1f} MB")
            + ("" if self.last_failsafe is None else
               f" last failsafe (t={num(self.last_failsafe[0], '{:.0f}')}s): {self.last_failsafe[1]}")
        )


def _set_pdeathsig() -> None:
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        pass  # not Linux: the launcher's finally still stops the child


def last_lines(
    path: Path, n: int = STDERR_TAIL_LINES, *, skip_prefix: str = "uuv-autopilot status "
) -> tuple[str, ...]:
    """The last n lines of a text file, without the autopilot's periodic status lines."""
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - 64 * 1024))
            text = f.read().decode("utf-8", errors="replace")
    except OSError:
        return ()
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith(skip_prefix)]
    return tuple(lines[-n:])


def last_truth_time_s(path: Path) -> float | None:
    """time_s of the last complete row of a truth log being written (None before the first row)."""
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - 8192))
            tail = f.read()
    except OSError:
        return None
    for line in reversed(tail.split(b"\n")[:-1]):  # the text after the last newline may be half a row
        head = line.split(b",", 1)[0]
        try:
            return float(head)
        except ValueError:
            continue
    return None


class _Child:
    """One child process with its output files."""

    def __init__(self, name: str, module: str, args: Sequence[str], log_dir: Path, env: dict[str, str],
                 suffix: str = "") -> None:
        self.name = name
        self.argv = [sys.executable, "-m", module, *args]
        self.stdout_path = log_dir / f"{name.removeprefix('uuv-')}{suffix}.stdout"
        self.stderr_path = log_dir / f"{name.removeprefix('uuv-')}{suffix}.stderr"
        with open(self.stdout_path, "wb") as out, open(self.stderr_path, "wb") as err:
            self.proc = subprocess.Popen(
                self.argv, stdin=subprocess.DEVNULL, stdout=out, stderr=err, cwd=str(log_dir), env=env,
                start_new_session=True, preexec_fn=_set_pdeathsig,
            )
        self.started_wall_s = time.monotonic()

    @property
    def pid(self) -> int:
        return self.proc.pid

    def poll(self) -> int | None:
        return self.proc.poll()

    def exit(self) -> ProcessExit:
        return ProcessExit(self.name, self.proc.pid, self.proc.returncode, last_lines(self.stderr_path))

    def signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(sig)
            except ProcessLookupError:
                pass

    def stop(self, timeout_s: float) -> ProcessExit:
        """SIGINT (the clean stop), then SIGKILL after timeout_s."""
        self.signal(signal.SIGINT)
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5.0)
        return self.exit()


class Stack:
    """uuv-plant and uuv-autopilot as child processes (module docstring).

    Use as a context manager, or call :meth:`stop` in a ``finally``: every
    child is stopped (and killed if it does not stop) in all cases.
    """

    def __init__(self, config: StackConfig) -> None:
        log_dir = Path(config.log_dir)
        log_dir.mkdir(parents=True, exist_ok=True)
        bus = config.bus if config.bus is not None else BusChoice.parse("auto")
        self.config = replace(
            config,
            log_dir=log_dir.resolve(),
            bus=bus,
            sim_port=config.sim_port or free_udp_port(),
            monitor_port=config.monitor_port or free_udp_port(),
        )
        self.plant: _Child | None = None
        self.autopilot: _Child | None = None
        self.monitor = None  # tools.gcs_client.VehicleConnection, opened by start()
        self.plant_starts = 0
        self.started_wall_s: float | None = None
        self.last_failsafe: tuple[float | None, str] | None = None
        self._last_text: object | None = None  # the newest monitor STATUSTEXT poll_monitor has looked at
        self._rtf_mark: tuple[float, float | None] = (0.0, None)

    # -- paths and command lines

    @property
    def log_dir(self) -> Path:
        return self.config.log_dir

    def truth_log_path(self, start: int | None = None) -> Path:
        """The plant's truth log of its start-th start (1 = first; default the latest)."""
        k = self.plant_starts if start is None else start
        return self.log_dir / ("truth.csv" if k <= 1 else f"truth-{k}.csv")

    @property
    def controller_log_path(self) -> Path:
        return self.log_dir / "controller.csv"

    @property
    def nav_log_path(self) -> Path:
        return self.log_dir / "nav.csv"

    @property
    def tlog_path(self) -> Path:
        return self.log_dir / "autopilot.tlog"

    @property
    def can_log_path(self) -> Path:
        return self.log_dir / "can.log"

    @property
    def params_path(self) -> Path:
        return Path(self.config.params_path) if self.config.params_path else self.log_dir / "params.parm"

    @property
    def mission_path(self) -> Path:
        return Path(self.config.mission_path) if self.config.mission_path else self.log_dir / "mission.txt"

    def _env(self) -> dict[str, str]:
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
        env["MAVLINK20"] = "1"
        env.update(dict(self.config.env))
        return env

    def plant_argv(self, start: int, extra: Sequence[str] = ()) -> list[str]:
        c = self.config
        args = [
            "--vehicle", c.vehicle, "--clock", c.clock, "--physics-rate", f"{c.physics_rate():g}",
            "--odometry-rate", f"{c.rate_hz:g}", "--sim-port", str(c.sim_port), "--seed", str(c.seed),
            "--log", str(self.truth_log_path(start)), "--home", c.home.flag(), "-v", *c.bus.flags(),
        ]
        if c.duration_s is not None:
            args += ["--duration", f"{c.duration_s:g}"]
        if c.log_rate_hz is not None:
            args += ["--log-rate", repr(c.log_rate_hz)]
        if c.log_max_mb is not None:
            args += ["--log-max-mb", repr(c.log_max_mb * (1.0 - AUTOPILOT_LOG_SHARE))]
        if c.max_speed is not None:
            args += ["--max-speed", repr(c.max_speed)]
        return args + list(c.plant_args) + list(extra)

    def autopilot_argv(self) -> list[str]:
        c = self.config
        args = ["--vehicle", c.vehicle, "--clock", c.clock, "--rate", f"{c.rate_hz:g}", "--sim-port", str(c.sim_port)]
        for link in c.gcs_links:
            args += ["--gcs", link]
        args += ["--gcs", f"udpout:127.0.0.1:{c.monitor_port}", "--params", str(self.params_path),
                 "--mission", str(self.mission_path), "--home", c.home.flag(), *c.bus.flags()]
        if c.tlog:
            args += ["--tlog", str(self.tlog_path)]
        if c.controller_log:
            args += ["--log", str(self.controller_log_path)]
        if c.nav_log:
            args += ["--nav-log", str(self.nav_log_path)]
        if c.state is not None:
            args += ["--state", c.state]
        if c.record_can:
            args += ["--can-log", str(self.can_log_path)]
        if c.log_rate_hz is not None:
            args += ["--log-rate", repr(c.log_rate_hz)]
        if c.log_max_mb is not None:
            args += ["--log-max-mb", repr(c.log_max_mb * AUTOPILOT_LOG_SHARE)]
        return args + list(c.autopilot_args)

    # -- life cycle

    def start(self) -> None:
        """Open the monitor link, start the plant, then the autopilot."""
        from tools.gcs_client import VehicleConnection

        if self.plant is not None or self.autopilot is not None:
            raise StackError("this stack was already started; make a new Stack for a new run")
        self.monitor = VehicleConnection(f"udpin:127.0.0.1:{self.config.monitor_port}", system_id=MONITOR_SYSTEM_ID,
                                         heartbeat_period_s=5.0, stale_after_s=10.0)
        self.started_wall_s = time.monotonic()
        self._write_params()
        try:
            self.start_plant()
            self.autopilot = _Child("uuv-autopilot", "uuv_autopilot.main", self.autopilot_argv(), self.log_dir,
                                    self._env())
        except OSError as ex:
            self.stop()
            raise StackError(f"could not start the stack: {ex}") from ex

    def _write_params(self) -> None:
        if not self.config.params:
            return
        from uuv_autopilot.params import ParamStore
        from uuv_autopilot.settings import VehicleContext, param_defs_for
        from uuv_autopilot.vehicles import load_vehicle

        store = ParamStore(param_defs_for(VehicleContext.of(load_vehicle(self.config.vehicle))), path=self.params_path)
        for name, value in self.config.params:
            result = store.set(name, value)
            if not result.accepted:
                raise ConfigError(f"parameter {name} = {value!r}: {result.reason}")
        store.save()

    def start_plant(self, extra_args: Sequence[str] = ()) -> None:
        """(Re)start the plant, with extra_args after the configured ones; a restart writes a new truth log."""
        if self.plant is not None and self.plant.poll() is None:
            raise StackError(f"the plant (pid {self.plant.pid}) is still running")
        self.plant_starts += 1
        suffix = "" if self.plant_starts == 1 else f"-{self.plant_starts}"
        self.plant = _Child("uuv-plant", "sitl.main", self.plant_argv(self.plant_starts, extra_args), self.log_dir,
                            self._env(), suffix=suffix)

    def kill_plant(self, sig: int = signal.SIGKILL) -> ProcessExit:
        """Kill the plant now (a fault); returns how it ended."""
        return self._kill(self.plant, sig)

    def kill_autopilot(self, sig: int = signal.SIGKILL) -> ProcessExit:
        return self._kill(self.autopilot, sig)

    @staticmethod
    def _kill(child: _Child | None, sig: int) -> ProcessExit:
        if child is None:
            raise StackError("the stack was not started")
        child.signal(sig)
        child.proc.wait(timeout=10.0)
        return child.exit()

    def children(self) -> tuple[_Child, ...]:
        return tuple(c for c in (self.autopilot, self.plant) if c is not None)

    def check(self) -> ProcessExit | None:
        """The first child found exited (None while both run)."""
        for child in self.children():
            if child.poll() is not None:
                return child.exit()
        return None

    def poll_monitor(self, timeout_s: float = 0.0) -> None:
        """Take in what the monitor link received; the last "Failsafe: ..." text is kept (the monitor's
        STATUSTEXTs stay for whoever takes them)."""
        if self.monitor is None:
            return
        self.monitor.poll(timeout_s)
        texts = self.monitor.telemetry().statustexts
        new = texts
        for k in range(len(texts) - 1, -1, -1):
            if texts[k] is self._last_text:
                new = texts[k + 1:]
                break
        for text in new:
            if text.text.startswith(FAILSAFE_PREFIX):
                self.last_failsafe = (self.monitor.vehicle_time_s, text.text.removeprefix(FAILSAFE_PREFIX))
        if texts:
            self._last_text = texts[-1]

    def log_bytes(self) -> int:
        """What the log folder holds now (its files, not its subfolders)."""
        total = 0
        with os.scandir(self.log_dir) as entries:
            for entry in entries:
                try:
                    if entry.is_file():
                        total += entry.stat().st_size
                except OSError:
                    continue  # removed while we looked
        return total

    def healthy(self) -> bool:
        """The autopilot's last SYS_STATUS says: sim-link state fresh and every ESC alive."""
        if self.monitor is None:
            return False
        tel = self.monitor.telemetry()
        return tel.heartbeat is not None and tel.sensors_health is not None and (
            tel.sensors_health & HEALTH_BITS) == HEALTH_BITS

    def wait_healthy(self, timeout_s: float = 30.0) -> StackStatus:
        """Block until healthy; StackError if a child dies or timeout_s (wall) passes first."""
        deadline = time.monotonic() + timeout_s
        while True:
            dead = self.check()
            if dead is not None:
                raise StackError(f"the stack did not become healthy: {dead.describe()}")
            self.poll_monitor(0.05)
            if self.healthy():
                return self.status()
            if time.monotonic() > deadline:
                raise StackError(self.not_healthy_reason(timeout_s))

    def not_healthy_reason(self, timeout_s: float) -> str:
        tel = self.monitor.telemetry()
        if tel.heartbeat is None:
            why = f"no HEARTBEAT from the autopilot on the monitor link UDP {self.config.monitor_port}"
        elif tel.sensors_health is None:
            why = "no SYS_STATUS from the autopilot"
        else:
            missing = []
            if not tel.sensors_health & Sensor.AHRS:
                missing.append("sim-link state not fresh (is the plant sending ODOMETRY? on the estimate: is the EKF "
                               "aligned?)")
            if not tel.sensors_health & Sensor.MOTOR_OUTPUTS:
                missing.append(f"not every ESC alive (is the CAN bus {self.config.bus.describe()} shared?)")
            why = "; ".join(missing)
        return (f"the stack did not become healthy within {timeout_s:g} s: {why}; see "
                f"{self.log_dir}/autopilot.stderr and plant.stderr")

    def status(self) -> StackStatus:
        """The monitor's view now (call poll_monitor to take in what arrived)."""
        wall = 0.0 if self.started_wall_s is None else time.monotonic() - self.started_wall_s
        tel = self.monitor.telemetry() if self.monitor is not None else None
        hb = tel.heartbeat if tel is not None else None
        named: dict[str, float] = dict(tel.named_values) if tel is not None else {}
        if self.config.log_max_mb is not None:  # the truth log may have stopped at its cap
            sim_t = tel.vehicle_time_s if tel is not None else None
        else:
            sim_t = last_truth_time_s(self.truth_log_path()) if self.plant_starts else None
        rtf = None
        if sim_t is not None:
            w0, s0 = self._rtf_mark
            if s0 is not None and wall - w0 > 0.0 and sim_t >= s0:
                rtf = (sim_t - s0) / (wall - w0)
            self._rtf_mark = (wall, sim_t)
        return StackStatus(
            wall_s=wall,
            sim_time_s=sim_t,
            real_time_factor=rtf,
            mode=hb.mode_name if hb is not None else None,
            armed=hb.armed if hb is not None else None,
            healthy=self.healthy(),
            position_ned_m=tel.position_ned_m if tel is not None else None,
            euler_deg=tuple(math.degrees(a) for a in to_euler(tel.q)) if tel is not None and tel.q else None,
            tracking_error_m=named.get("TRK_ERR"),
            attitude_error_deg=named.get("ATT_ERR"),
            loop_hz=named.get("LOOP_HZ"),
            log_bytes=self.log_bytes(),
            last_failsafe=self.last_failsafe,
        )

    def stop(self, timeout_s: float = 5.0) -> tuple[ProcessExit, ...]:
        """Stop the autopilot (it zeroes the thrust), then the plant; kill what does not stop. Idempotent."""
        exits = []
        try:
            for child in self.children():
                exits.append(child.stop(timeout_s))
        finally:
            for child in self.children():
                if child.poll() is None:
                    child.proc.kill()
                    child.proc.wait(timeout=5.0)
            if self.monitor is not None:
                self.monitor.close()
        return tuple(exits)

    def __enter__(self) -> Stack:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
