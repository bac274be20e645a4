"""uuv-gcs: a small command-line ground station (pymavlink, MAVLink 2) for scripting and tests.

One command per run, over :mod:`tools.gcs_client` (its connection module says
how the link, signing and the vehicle's clock work): arm, disarm, mode, goto,
attitude, param, watch, mission (upload, download, clear, current, start: the
protocol is :mod:`tools.gcs_client.mission`, the files :mod:`tools.mission_files`),
run (a scenario of :mod:`tools.scenarios`, or the mission scenario of
:mod:`tools.mission_run`), and ``session start|stop|status``: a background
ground station (:mod:`tools.gcs_client.session`) that keeps the vehicle's GCS
heartbeat alive between commands, which then talk through it (unless
--no-session). This module is the command line only: arguments, what each
command prints, exit codes.

Exit codes: 0 success; 1 refused, failed or not reached (the vehicle's
STATUSTEXT reason is printed); 2 usage; 3 no vehicle (no heartbeat within
--wait, no answer, or its telemetry stopped).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence

from protocols.ardusub import Frame, Mode
from protocols.errors import ConfigError, LinkError, UuvError
from protocols.mavlink_signing import read_key_file
from tools.gcs_client import (
    DEFAULT_CONNECT,
    GCS_SYSTEM_ID,
    GOTO_FRAMES,
    CommandAck,
    GcsClient,
    MotionProgress,
    StatusText,
    Telemetry,
    goto,
    hold_attitude,
    parse_mode,
    watch,
)
from tools.gcs_client import session as sessions
from uuv_autopilot.gnc.attitude import from_euler, normalize

EXIT_OK, EXIT_REFUSED, EXIT_USAGE, EXIT_NO_VEHICLE = 0, 1, 2, 3


def _fmt_vec(v: Sequence[float] | None, fmt: str = "{:7.2f}") -> str:
    return "-" if v is None else " ".join(fmt.format(x) for x in v)


def telemetry_line(tel: Telemetry) -> str:
    """One human-readable status line."""
    hb = tel.heartbeat
    state = f"{hb.mode_name:<9} {'ARMED   ' if hb.armed else 'disarmed'}" if hb else "no heartbeat      "
    t = f"t {tel.vehicle_time_s:9.2f} s" if tel.vehicle_time_s is not None else "t         - s"
    pos = "NED " + _fmt_vec(tel.position_ned_m) + " m"
    att = "rpy " + _fmt_vec(tel.euler_deg, "{:7.1f}") + " deg"
    esc = ("  esc rpm " + " ".join(str(r) for r in tel.esc_rpm)) if tel.esc_rpm else ""
    return f"{t}  {state}  {pos}  {att}{esc}"


def _print_texts(texts: Sequence[StatusText]) -> None:
    for s in texts:
        print(f"  STATUSTEXT {s.severity_name}: {s.text}")


def _report_ack(what: str, ack: CommandAck) -> int:
    print(f"{what}: {ack.command_name} -> {ack.result_name}")
    _print_texts(ack.statustexts)
    if not ack.accepted:
        if not ack.statustexts:
            print("  (the vehicle gave no STATUSTEXT reason)")
        return EXIT_REFUSED
    return EXIT_OK


def _cmd_arm(gcs: GcsClient, args) -> int:
    ack = gcs.arm(force=args.force) if args.command == "arm" else gcs.disarm(force=args.force)
    code = _report_ack(args.command, ack)
    if code == EXIT_OK:
        want = args.command == "arm"
        hb = gcs.wait_state(lambda h: h.armed == want, timeout_s=args.confirm)
        print(f"  heartbeat: {'armed' if want else 'disarmed'}" if hb else
              f"  warning: no heartbeat showed the vehicle {'armed' if want else 'disarmed'} within {args.confirm:g} s")
    return code


def _cmd_mode(gcs: GcsClient, args) -> int:
    mode = parse_mode(args.name)
    code = _report_ack(f"mode {mode.name}", gcs.set_mode(mode))
    if code == EXIT_OK:
        hb = gcs.wait_state(lambda h: h.mode == mode, timeout_s=args.confirm)
        print(f"  heartbeat: mode {mode.name}" if hb else
              f"  warning: no heartbeat showed mode {mode.name} within {args.confirm:g} s")
    return code


def _need_guided_armed(gcs: GcsClient, args) -> int | None:
    hb = gcs.telemetry().heartbeat
    if args.guided and (hb.mode != Mode.GUIDED):
        code = _report_ack("mode GUIDED", gcs.set_mode(Mode.GUIDED))
        if code != EXIT_OK:
            return code
        hb = gcs.wait_state(lambda h: h.mode == Mode.GUIDED, timeout_s=3.0) or hb
    if hb.mode != Mode.GUIDED:
        print(f"error: the vehicle is in {hb.mode_name}; targets are obeyed in GUIDED only: "
              f"run `uuv-gcs mode GUIDED` first or pass --guided", file=sys.stderr)
        return EXIT_REFUSED
    if not hb.armed:
        why = gcs.state_text()
        hint = ""
        if why and "MYGCS" in why and args.session is None:
            hint = " (`uuv-gcs session start` keeps the GCS heartbeat alive between commands)"
        print(f"error: the vehicle is disarmed{f' ({why})' if why else ''} and would not move: "
              f"run `uuv-gcs arm` first{hint}", file=sys.stderr)
        return EXIT_REFUSED
    return None


class _Throttle:
    """Print a progress line at most once per period_s of wall time (and always the last one)."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.last = -math.inf

    def __call__(self, line: str, force: bool = False) -> None:
        now = time.monotonic()
        if force or now - self.last >= self.period_s:
            self.last = now
            print(line, flush=True)


def _cmd_goto(gcs: GcsClient, args) -> int:
    code = _need_guided_armed(gcs, args)
    if code is not None:
        return code
    throttle = _Throttle(args.print_period)
    frame = Frame[args.frame]
    yaw = math.radians(args.yaw) if args.yaw is not None else None

    def progress(p: MotionProgress) -> None:
        yaw_txt = f"  yaw err {p.attitude_error_deg:5.1f} deg" if p.attitude_error_deg is not None else ""
        throttle(f"  t+{p.elapsed_s:6.1f} s  NED {_fmt_vec(p.position_ned_m)} m"
                 f"  distance {p.distance_m:6.2f} m{yaw_txt}", force=p.reached)

    print(f"goto {args.n:g} {args.e:g} {args.d:g} ({frame.name}"
          f"{f', yaw {args.yaw:g} deg' if yaw is not None else ''}), tolerance {args.tolerance:g} m")
    result = goto(gcs, (args.n, args.e, args.d), yaw_rad=yaw, frame=frame, tolerance_m=args.tolerance,
                  timeout_s=args.timeout, rate_hz=args.rate, progress=progress)
    _print_texts([t for t in result.statustexts if t.text != result.failure])
    if result.reached:
        print(f"reached: the vehicle is at NED {_fmt_vec(result.position_ned_m)} m, {result.distance_m:.2f} m from the "
              f"target NED {_fmt_vec(result.target_ned_m)} m, after {result.elapsed_s:.1f} s (vehicle time)")
        return EXIT_OK
    if result.failure is not None:
        print(f"stopped: {result.failure}", file=sys.stderr)
        return EXIT_REFUSED
    print(f"not reached within {args.timeout:g} s: the vehicle is at NED {_fmt_vec(result.position_ned_m)} m, "
          f"{result.distance_m:.2f} m from the target", file=sys.stderr)
    return EXIT_REFUSED


def _cmd_attitude(gcs: GcsClient, args) -> int:
    if args.quat is not None:
        if args.angles:
            print("error: give ROLL PITCH YAW or --quat W X Y Z, not both", file=sys.stderr)
            return EXIT_USAGE
        q = normalize(args.quat)
    elif len(args.angles) == 3:
        q = from_euler(*(math.radians(a) for a in args.angles))
    else:
        print("error: attitude needs ROLL PITCH YAW in degrees, or --quat W X Y Z", file=sys.stderr)
        return EXIT_USAGE
    code = _need_guided_armed(gcs, args)
    if code is not None:
        return code
    throttle = _Throttle(args.print_period)
    rates = tuple(math.radians(r) for r in args.rates) if args.rates is not None else None

    def progress(p: MotionProgress) -> None:
        throttle(f"  t+{p.elapsed_s:6.1f} s  attitude error {p.attitude_error_deg:6.1f} deg", force=False)

    print(f"attitude q = [{' '.join(f'{c:.4f}' for c in q)}], tolerance {args.tolerance:g} deg"
          f"{f', hold {args.hold:g} s' if args.hold else ''}")
    result = hold_attitude(gcs, q, body_rates_rads=rates, tolerance_deg=args.tolerance, timeout_s=args.timeout,
                           hold_s=args.hold, rate_hz=args.rate, progress=progress)
    _print_texts([t for t in result.statustexts if t.text != result.failure])
    reached_at = result.reached_after_s
    held = f", then held {result.elapsed_s - reached_at:.1f} s" if reached_at is not None else ""
    if result.reached:
        print(f"attitude within {args.tolerance:g} deg after {reached_at:.1f} s{held} "
              f"(error at the end {result.attitude_error_deg:.2f} deg; vehicle time)")
        return EXIT_OK
    if result.failure is not None:
        print(f"stopped: {result.failure}", file=sys.stderr)
        return EXIT_REFUSED
    print(f"attitude not held within {args.tolerance:g} deg: error {result.attitude_error_deg:.1f} deg "
          f"after {result.elapsed_s:.1f} s{held}", file=sys.stderr)
    return EXIT_REFUSED


def _parse_number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _cmd_param(gcs: GcsClient, args) -> int:
    if args.action == "list":
        values = gcs.param_list()
        for pv in values:
            print(f"{pv.name:<16} {pv.display}")
        print(f"{len(values)} parameters")
        return EXIT_OK
    if not args.name:
        print(f"error: param {args.action} needs a NAME", file=sys.stderr)
        return EXIT_USAGE
    if args.action == "get":
        if args.value is not None:
            print("error: param get takes only NAME", file=sys.stderr)
            return EXIT_USAGE
        pv = gcs.param_get(args.name)
        if pv is None:
            print(f"error: no PARAM_VALUE for {args.name}: the vehicle has no such parameter "
                  f"(`uuv-gcs param list` shows them)", file=sys.stderr)
            return EXIT_REFUSED
        print(f"{pv.name} {pv.display}")
        return EXIT_OK
    if args.value is None:
        print("error: param set needs NAME VALUE", file=sys.stderr)
        return EXIT_USAGE
    try:
        value = _parse_number(args.value)
    except argparse.ArgumentTypeError:
        print(f"error: parameter value must be a finite number, got {args.value!r}", file=sys.stderr)
        return EXIT_USAGE
    result = gcs.param_set(args.name, value)
    if result.accepted:
        print(f"{result.name} {result.value.display}")
        return EXIT_OK
    print(f"refused: {result.name} is still {result.value.display} (asked {args.value})"
          f"{': ' + result.reason if result.reason else ''}", file=sys.stderr)
    return EXIT_REFUSED


def _cmd_watch(gcs: GcsClient, args) -> int:
    for tick in watch(gcs, interval_s=args.interval, seconds=args.seconds, count=args.count):
        _print_texts(tick.statustexts)
        if tick.telemetry is not None:
            print(telemetry_line(tick.telemetry), flush=True)
    return EXIT_OK


def _mission_summary(count: int) -> str:
    return f"{count} items (home + {count - 1})" if count else "no items"


def _print_mission(mission) -> None:
    from tools.gcs_client.mission import item_line

    for item in mission.items:
        print(f"  {item_line(item)}{'  (home)' if item.seq == 0 else ''}")


def _transfer_line(transfer) -> str:
    again = f", {transfer.repeats} again" if transfer.repeats else ""
    return f"in {transfer.elapsed_s:.2f} s ({transfer.answered} answered{again})"


def _follow_line(event) -> str:
    from tools.gcs_client import mission as gm

    if isinstance(event, gm.ItemReached):
        where = f"NED {_fmt_vec(event.position_ned_m)} m" if event.position_ned_m is not None else "no position yet"
        heading = f", heading {event.heading_deg:.1f} deg" if event.heading_deg is not None else ""
        t = f"t {event.vehicle_time_s:.1f} s: " if event.vehicle_time_s is not None else ""
        return f"  MISSION_ITEM_REACHED {event.seq}: {t}{where}{heading}"
    if isinstance(event, gm.CurrentChanged):
        return f"  MISSION_CURRENT {event.seq} ({gm.MissionState(event.state).name.lower()})"
    return f"  STATUSTEXT {event.severity_name}: {event.text}"


def _cmd_mission(gcs: GcsClient, args) -> int:
    from tools import mission_files
    from tools.gcs_client import mission as gm

    try:
        if args.action == "upload":
            mission = args.mission
            transfer = gm.upload(gcs, mission)
            print(f"uploaded {_mission_summary(mission.count)} {_transfer_line(transfer)}")
            _print_texts(transfer.statustexts)
        elif args.action == "download":
            mission, transfer = gm.download(gcs)
            print(f"downloaded {_mission_summary(mission.count)} {_transfer_line(transfer)}")
            _print_mission(mission)
            mission_files.write_mission(args.file, mission)
            kind = "QGroundControl plan" if args.file.endswith(".plan") else mission_files.WPL_HEADER
            print(f"wrote {args.file} ({kind})")
        elif args.action == "clear":
            transfer = gm.clear(gcs)
            print(f"cleared the mission {_transfer_line(transfer)}")
            _print_texts(transfer.statustexts)
        elif args.action == "current":
            print(f"current item: {gm.set_current(gcs, args.seq)} (MISSION_CURRENT)")
        else:
            return _mission_start(gcs, args)
    except gm.MissionRefused as ex:
        print(f"error: {ex}", file=sys.stderr)
        return EXIT_REFUSED
    return EXIT_OK


def _mission_start(gcs: GcsClient, args) -> int:
    from tools.gcs_client import mission as gm

    started = gm.start(gcs, args.first, arm=not args.no_arm, by_mode=args.by_mode)
    for what, ack in started.acks:
        code = _report_ack(what, ack)
        if code != EXIT_OK:
            return code
    if not started.running:
        print(f"error: {started.how} was accepted but no heartbeat showed AUTO, armed within 3 s", file=sys.stderr)
        return EXIT_REFUSED
    print(f"mission running: AUTO, armed (started with {started.how})", flush=True)
    if not args.follow:
        return EXIT_OK
    flight = gm.follow(gcs, after=started, timeout_s=args.timeout,
                       on_event=lambda event: print(_follow_line(event), flush=True))
    if flight.completed:
        print(f"mission complete: {len(flight.reached)} items reached in {flight.vehicle_duration_s:.1f} s "
              f"(vehicle time, {flight.wall_duration_s:.1f} s wall)")
        return EXIT_OK
    print(f"mission not complete: {flight.reason}", file=sys.stderr)
    return EXIT_REFUSED


def _cmd_run(gcs: GcsClient, args) -> int:
    from tools import mission_run, scenarios

    if args.scenario in mission_run.SCENARIOS:
        return _run_mission(gcs, args)

    try:
        scenario = scenarios.build(args.scenario, args.rate, args.duration, args.option or [])
    except ValueError as ex:
        print(f"error: {ex}", file=sys.stderr)
        return EXIT_USAGE
    throttle = _Throttle(args.print_period)

    def progress(line: str) -> None:
        throttle(line)

    result = scenarios.run(gcs, scenario, depth_m=args.depth, csv_path=args.csv, arm=not args.no_arm,
                           set_parameters=not args.no_params, prepare_timeout_s=args.prepare_timeout,
                           progress=progress)
    print(scenarios.summary(result))
    return EXIT_OK if result.completed else EXIT_REFUSED


def _cmd_session(args) -> int:
    """session start | stop | status (module docstring); no vehicle link of its own but start's check."""
    running = sessions.find_session(args.connect)
    if args.action == "status":
        if running is None:
            print(f"no uuv-gcs session for {args.connect}")
            return EXIT_REFUSED
        up = time.time() - running.started_unix_s
        print(f"session pid {running.pid}: vehicle link {running.connect}, commands through 127.0.0.1:"
              f"{running.relay_port}, system id {running.system_id}, up {up:.0f} s, log {running.log_path}")
        return EXIT_OK
    if args.action == "stop":
        if running is None:
            print(f"no uuv-gcs session for {args.connect}")
            return EXIT_OK
        sessions.stop_session(running)
        print(f"session pid {running.pid} stopped: the vehicle's GCS failsafe counts from now")
        return EXIT_OK
    if running is not None:
        print(f"session pid {running.pid} already runs for {running.connect}")
        return EXIT_OK
    info = sessions.start_session(args.connect, system_id=args.sysid, signing_key_path=args.signing_key)
    try:
        key = read_key_file(args.signing_key) if args.signing_key else None
        with GcsClient(info.relay, system_id=args.sysid, signing_key=key) as gcs:
            hb = gcs.wait_heartbeat(args.wait)
    except BaseException:
        sessions.stop_session(info)
        raise
    print(f"session pid {info.pid} started: vehicle {hb.system_id}/{hb.component_id} "
          f"({hb.mode_name}, {'armed' if hb.armed else 'disarmed'}) on {info.connect}, heartbeat as system "
          f"{info.system_id} every second until `uuv-gcs session stop`; later uuv-gcs commands talk through it")
    return EXIT_OK


def _run_mission(gcs: GcsClient, args) -> int:
    from tools import mission_run

    if args.csv or args.rate is not None:
        print("error: run mission takes no --csv or --rate: it streams no targets; the stack's log folder holds "
              "the track (truth.csv) and the mission (mission.txt), which `uuv-plot truth.csv` draws together",
              file=sys.stderr)
        return EXIT_USAGE
    try:
        scenario = mission_run.build(args.scenario, args.option or [])
    except ValueError as ex:
        print(f"error: {ex}", file=sys.stderr)
        return EXIT_USAGE
    result = mission_run.run(gcs, scenario, depth_m=args.depth, arm=not args.no_arm, timeout_s=args.duration,
                             progress=lambda line: print(line, flush=True))
    print(mission_run.summary(result))
    return EXIT_OK if result.completed else EXIT_REFUSED


def _scenario_list() -> str:
    from tools import mission_run, scenarios

    return scenarios.describe_all() + "\n" + mission_run.describe_all()


class _ListScenarios(argparse.Action):
    def __call__(self, parser, namespace, values, option_string=None):
        print(_scenario_list())
        parser.exit(0)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="uuv-gcs", description=__doc__.split("\n\n")[0],
                                epilog="Exit codes: 0 ok, 1 refused/not reached, 2 usage, 3 no vehicle.")
    p.add_argument("--connect", default=DEFAULT_CONNECT,
                   help=f"udpin:HOST:PORT to listen (default {DEFAULT_CONNECT}) or udpout:HOST:PORT to send to")
    p.add_argument("--wait", type=float, default=5.0, help="seconds to wait for the vehicle's heartbeat (default 5)")
    p.add_argument("--sysid", type=int, default=GCS_SYSTEM_ID, help="this ground station's system id (default 255)")
    p.add_argument("--reply-timeout", type=float, default=1.0,
                   help="seconds to wait for each COMMAND_ACK / PARAM_VALUE before a retry (default 1)")
    p.add_argument("--retries", type=int, default=3, help="retries of a command or parameter request (default 3)")
    p.add_argument("--signing-key", default=None, metavar="FILE",
                   help="MAVLink 2 signing key file (32 bytes or 64 hex digits), as uuv-autopilot --signing-key")
    p.add_argument("--no-session", action="store_true",
                   help="talk to the vehicle directly even when a `uuv-gcs session` runs for --connect")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    se = sub.add_parser("session", help="start | stop | status: a background ground station that keeps the "
                        "vehicle's GCS heartbeat alive between commands (they talk through it)")
    se.add_argument("action", choices=("start", "stop", "status"))

    for name, text in (("arm", "arm the vehicle"), ("disarm", "disarm the vehicle")):
        a = sub.add_parser(name, help=text)
        a.add_argument("--force", action="store_true",
                       help="skip the pre-arm checks / disarm even in motion (force magic 21196)")
        a.add_argument("--confirm", type=float, default=3.0, help="seconds to wait for the heartbeat to confirm")

    m = sub.add_parser("mode", help="set the flight mode (ArduSub names)")
    m.add_argument("name", help=", ".join(md.name for md in Mode))
    m.add_argument("--confirm", type=float, default=3.0, help="seconds to wait for the heartbeat to confirm")

    def motion_options(sp, tolerance: float, tol_help: str, rate: float) -> None:
        sp.add_argument("--tolerance", type=float, default=tolerance, help=tol_help)
        sp.add_argument("--timeout", type=float, default=60.0, help="give up after this vehicle time, s (default 60)")
        sp.add_argument("--rate", type=float, default=rate, help=f"target stream rate, Hz (default {rate:g})")
        sp.add_argument("--guided", action="store_true", help="switch to GUIDED first")
        sp.add_argument("--print-period", type=float, default=1.0, help="progress line period, wall s (default 1)")

    g = sub.add_parser("goto", help="fly to a local position (SET_POSITION_TARGET_LOCAL_NED)")
    for axis in ("n", "e", "d"):
        g.add_argument(axis, type=_parse_number, metavar=axis.upper(), help=f"{axis.upper()} (m; D = depth, down)")
    g.add_argument("--yaw", type=_parse_number, default=None, help="heading, deg (default: keep the attitude target)")
    g.add_argument("--frame", choices=tuple(f.name for f in GOTO_FRAMES),
                   default="LOCAL_NED", help="MAV_FRAME of N E D (ArduSub semantics; default LOCAL_NED)")
    motion_options(g, 0.3, "reached within this distance, m (default 0.3)", 4.0)

    at = sub.add_parser("attitude", help="hold an attitude (SET_ATTITUDE_TARGET), any quaternion incl. upside down")
    at.add_argument("angles", type=_parse_number, nargs="*", metavar="ANGLE", help="ROLL PITCH YAW, deg (ZYX Euler)")
    at.add_argument("--quat", type=_parse_number, nargs=4, metavar=("W", "X", "Y", "Z"), help="quaternion body->NED")
    at.add_argument("--rates", type=_parse_number, nargs=3, metavar=("P", "Q", "R"), default=None,
                    help="body-rate feed-forward, deg/s (default: masked)")
    at.add_argument("--hold", type=float, default=0.0, help="keep streaming this long after reaching it, s")
    motion_options(at, 5.0, "reached within this error angle, deg (default 5)", 10.0)

    pa = sub.add_parser("param", help="parameters: list | get NAME | set NAME VALUE")
    pa.add_argument("action", choices=("list", "get", "set"))
    pa.add_argument("name", nargs="?")
    pa.add_argument("value", nargs="?")

    w = sub.add_parser("watch", help="live telemetry lines and STATUSTEXTs")
    w.add_argument("--count", type=int, default=None, help="stop after N lines")
    w.add_argument("--seconds", type=float, default=None, help="stop after S wall seconds")
    w.add_argument("--interval", type=float, default=1.0, help="seconds between lines (default 1)")

    mi = sub.add_parser("mission", help="missions: upload FILE | download FILE | clear | current SEQ | start")
    msub = mi.add_subparsers(dest="action", required=True, metavar="ACTION")
    up = msub.add_parser("upload", help="upload a QGroundControl .plan or QGC WPL 110 file (seq 0 = home)")
    up.add_argument("file", metavar="FILE")
    down = msub.add_parser("download", help="download the vehicle's mission to FILE (.plan: QGroundControl "
                                            "plan, else QGC WPL 110)")
    down.add_argument("file", metavar="FILE")
    msub.add_parser("clear", help="clear the vehicle's mission (MISSION_CLEAR_ALL)")
    cur = msub.add_parser("current", help="fly item SEQ next (MISSION_SET_CURRENT)")
    cur.add_argument("seq", type=int, metavar="SEQ")
    st = msub.add_parser("start", help="arm if disarmed, then MISSION_START (ArduSub: AUTO, armed)")
    st.add_argument("--first", type=int, default=0, help="item to start from (default 0: where the mission stands)")
    st.add_argument("--by-mode", action="store_true", help="switch to mode AUTO instead of sending MISSION_START")
    st.add_argument("--no-arm", action="store_true", help="do not arm (fail if disarmed)")
    st.add_argument("--follow", action="store_true",
                    help="then report each MISSION_ITEM_REACHED and where the vehicle was, until the mission ends")
    st.add_argument("--timeout", type=float, default=3600.0, help="--follow gives up after this vehicle time, s")

    r = sub.add_parser("run", help="fly a scripted scenario in GUIDED, or a mission in AUTO (see --list)")
    r.add_argument("--list", action=_ListScenarios, nargs=0, help="list the scenarios and their options, then exit")
    r.add_argument("scenario", help="paper, steps, roll180, lawnmower or mission")
    r.add_argument("--depth", type=float, default=3.0, help="start depth, m (default 3; must stay below the surface)")
    r.add_argument("--rate", type=float, default=None, help="target stream rate, Hz (default: the scenario's)")
    r.add_argument("--duration", type=float, default=None,
                   help="vehicle seconds (default: the scenario's; mission: the most it may take)")
    r.add_argument("--option", action="append", metavar="KEY=VALUE", help="a scenario option (see --list)")
    r.add_argument("--csv", default=None,
                   help="record sent targets and vehicle reports to this CSV (uuv-plot reads it)")
    r.add_argument("--no-arm", action="store_true", help="do not arm (fail if disarmed)")
    r.add_argument("--no-params", action="store_true",
                   help="do not set the scenario's parameters (paper: lifts the reference-model limits)")
    r.add_argument("--prepare-timeout", type=float, default=60.0,
                   help="vehicle seconds allowed to reach the start pose (default 60)")
    r.add_argument("--print-period", type=float, default=2.0, help="progress line period, wall s (default 2)")
    return p


_HANDLERS = {"arm": _cmd_arm, "disarm": _cmd_arm, "mode": _cmd_mode, "goto": _cmd_goto, "attitude": _cmd_attitude,
             "param": _cmd_param, "watch": _cmd_watch, "mission": _cmd_mission, "run": _cmd_run}


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "mode":
        try:
            parse_mode(args.name)
        except ValueError as ex:
            parser.error(str(ex))
    if args.command == "mission" and args.action == "upload":
        from tools.mission_files import read_mission

        try:
            args.mission = read_mission(args.file)  # a bad file is said before any vehicle is looked for
        except ConfigError as ex:
            parser.error(str(ex))
    args.session = None
    try:
        if args.command == "session":
            return _cmd_session(args)
        if not args.no_session:
            args.session = sessions.find_session(args.connect)
        connect = args.session.relay if args.session is not None else args.connect
        key = read_key_file(args.signing_key) if args.signing_key else None
        gcs = GcsClient(connect, system_id=args.sysid, reply_timeout_s=args.reply_timeout,
                        retries=args.retries, signing_key=key)
    except (ValueError, ConfigError) as ex:
        parser.error(str(ex))
    except LinkError as ex:
        print(f"error: {ex}", file=sys.stderr)
        return EXIT_NO_VEHICLE
    try:
        hb = gcs.wait_heartbeat(args.wait)
        via = f" (through uuv-gcs session pid {args.session.pid})" if args.session is not None else ""
        print(f"vehicle {hb.system_id}/{hb.component_id}: {hb.mode_name}, {'armed' if hb.armed else 'disarmed'}{via}",
              flush=True)
        return _HANDLERS[args.command](gcs, args)
    except LinkError as ex:  # NoVehicleError among them
        print(f"error: {ex}", file=sys.stderr)
        return EXIT_NO_VEHICLE
    except (UuvError, ValueError) as ex:
        print(f"error: {ex}", file=sys.stderr)
        return EXIT_REFUSED
    except KeyboardInterrupt:
        return 130
    finally:
        gcs.close()


if __name__ == "__main__":
    sys.exit(main())
