"""Autopilot CanLink and plant EscNodes as two processes on a real SocketCAN vcan0 (QEMU VM).

One VM boot (module fixture): candump -L records vcan0 from before the peers start
until after both have ended; the autopilot peer sends zeros until all 8 ESCs are
alive, then a known RawCommand pattern at 50 Hz; the ESC peer's 8 nodes answer with
Status (rpm proportional to the command they apply) at 20 Hz and NodeStatus at 1 Hz.
On the host, the independent ``dronecan`` package decodes the recording, and the
checks compare it with what each peer says it sent and saw (its JSON summary).
Peers: tests/integration/can_vm_peer.py.

Stalls of the guest. The emulated guest pauses under host load, for seconds at worst
(once: ESCs 4 and 5 taken for lost, a NodeStatus with health WARNING, 10 NodeStatus in
an 18 s run). So timing is judged on the guest's own clock, and a timing check
tolerates exactly the stalls that were measured:

- what the bus carried and when: candump's receive stamps (the guest kernel's clock);
- when a peer could not run: each peer records, of every gap between two passes of its
  loop, the part beyond a normal pass (``can_vm_peer.PASS_S``) (``stalls``, same clock),
  so a crawling guest counts as stalled for exactly the time it lost.

A gap in an ESC's Status or NodeStatus on the bus, a Status rate below 20 Hz or fewer
NodeStatus than seconds are accepted only where the ESC process measured a stall that
covers the gap (all of it but the normal period and ``SLACK_S``); likewise the
autopilot's own NodeStatus and its stalls. An ESC reporting WARNING or a timed-out
(zero) Status, a Status that lags the commands by over ``TIMEOUT_S``, and the
autopilot declaring an ESC lost are accepted only where, over the ``TIMEOUT_S`` before
it, that side had nothing to go on for all but ``SLACK_S``: the bus carried no
RawCommand (no Status of that ESC), or the receiving process was stalled (a poll stamps
what it reads with the time it was called at). Counts that follow from rates (distinct
rpm values, zeros before the pattern) are asked of what was sent, not of the wall clock;
the peers' sockets hold seconds of the bus, so a stall loses no frame. An ESC that
stops sending, a timeout that fires while frames flow, a schedule that runs fast or
stays silent without a stall, still fail.
"""

import importlib.util
import json
import math
import statistics
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from protocols.dronecan import AUTOPILOT_NODE_ID, PRIORITY_RAW_COMMAND, command_from_int14, esc_node_id
from protocols.dronecan_messages import NodeHealth, NodeMode
from tests.vm_support import require_vm
from tools import vm

pytestmark = [pytest.mark.vm, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[2]
PEER_SCRIPT = REPO / "tests" / "integration" / "can_vm_peer.py"
ORACLE_MODULE = REPO / "tests" / "protocols" / "dronecan_oracle.py"
CANDUMP = "/usr/bin/candump"

STEPS = 200  # pattern commands: 4 s at 50 Hz
RATE_HZ = 50.0
# The emulated guest stalls a process for up to most of a second at times (host load): the
# ESC command timeout and the autopilot's Status timeout are widened so such a stall is not
# taken for a dead link. Their behaviour is the unit tests' business; here it is the bus.
TIMEOUT_S = 2.0
# How many RawCommands a Status may lag behind the newest one on the bus: TIMEOUT_S at 50 Hz.
MAX_LAG = 100
# Jitter of the guest's loops and of candump's stamps that no timing check holds against a peer.
SLACK_S = 0.3
STATUS_PERIOD_S = 1.0 / 20.0
NODE_STATUS_PERIOD_S = 1.0
# a RawCommand gap longer than this is time the ESCs had no new command (the autopilot sends at 50 Hz)
COMMAND_GAP_S = 0.1
# Hard limits against a hung run only: a loaded host slows the guest severalfold (a quiet run takes ~60 s).
VM_TIMEOUT_S = 420.0
CANDUMP_TIMEOUT_S = 330  # coreutils timeout around candump, inside the guest
PEER_TIMEOUT_S = 300  # coreutils timeout around each peer, inside the guest
PEER_MAX_S = 240.0  # each peer gives up on its own before that

RAW_COMMAND = "uavcan.equipment.esc.RawCommand"
ESC_STATUS = "uavcan.equipment.esc.Status"
NODE_STATUS = "uavcan.protocol.NodeStatus"
ESC_NODES = tuple(esc_node_id(i) for i in range(8))

GUEST_SCRIPT = """\
set -u
out=$1 python=$2 peer=$3 steps=$4 rate=$5 timeout_s=$6 peer_timeout=$7 peer_max=$8
stop=/tmp/can_vm_stop ready=/tmp/can_vm_esc_ready
# candump writes to the guest's tmpfs, with a large socket buffer: a 9p write that stalls
# candump must not make its socket drop frames (-d reports any drop in the log).
timeout {candump_timeout} {candump} -L -d -r 8388608 vcan0 > /tmp/candump.log 2> "$out/candump.err" &
dump=$!
i=0
until grep -Eq '^ +vcan0 ' /proc/net/can/rcvlist_all || [ $i -ge 300 ]; do sleep 0.1; i=$((i + 1)); done
[ $i -lt 300 ] || echo "candump registered no receiver on vcan0 within 30 s" >> "$out/candump.err"
# Both start at once; the autopilot sends its first RawCommand only once the ESC nodes
# listen (the ready file), so they must see every one.
timeout "$peer_timeout" "$python" "$peer" esc --summary "$out/esc.json" --stop-file "$stop" \\
    --ready-file "$ready" --timeout-s "$timeout_s" --max-s "$peer_max" > "$out/esc.out" 2>&1 &
esc=$!
timeout "$peer_timeout" "$python" "$peer" autopilot --summary "$out/autopilot.json" --stop-file "$stop" \\
    --ready-file "$ready" --steps "$steps" --rate-hz "$rate" --timeout-s "$timeout_s" --max-s "$peer_max" \\
    > "$out/autopilot.out" 2>&1
echo $? > "$out/autopilot.rc"
: > "$stop"
wait $esc
echo $? > "$out/esc.rc"
kill -INT $dump
wait $dump
echo $? > "$out/candump.rc"
cp /tmp/candump.log "$out/candump.log"
"""


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up while the class is built
    spec.loader.exec_module(module)
    return module


peer = _load("can_vm_peer", PEER_SCRIPT)
oracle = _load("dronecan_oracle", ORACLE_MODULE)


def _read(path: Path) -> str:
    return path.read_text() if path.exists() else f"<{path.name} missing>"


@dataclass(frozen=True)
class Run:
    out: Path
    vm: vm.VmResult
    autopilot: dict
    esc: dict
    bus: object  # oracle.OracleResult of the candump recording

    def diagnosis(self) -> str:
        return "\n".join(
            f"--- {name} ---\n{_read(self.out / name)[-3000:]}"
            for name in ("autopilot.out", "esc.out", "candump.err")
        ) + f"\n--- guest stderr ---\n{self.vm.stderr[-2000:]}\n--- console ---\n{self.vm.console[-2000:]}"


def _decode(log: Path):
    """dronecan's reading of the recording, without candump's own DROPCOUNT reports (checked apart)."""
    if not log.exists():
        return None
    frames = log.with_name("frames.log")
    frames.write_text("".join(line for line in log.read_text().splitlines(True) if not line.startswith("DROPCOUNT")))
    return oracle.decode_candump_log(str(frames))


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Run:
    require_vm()
    out = tmp_path_factory.mktemp("can_vm")
    script = GUEST_SCRIPT.format(candump=CANDUMP, candump_timeout=CANDUMP_TIMEOUT_S)
    args = [str(out), sys.executable, str(PEER_SCRIPT), str(STEPS), str(RATE_HZ), str(TIMEOUT_S), str(PEER_TIMEOUT_S),
            str(PEER_MAX_S)]
    result = vm.run_script_in_vm(script, REPO, {"PYTHONPATH": str(REPO)}, timeout_s=VM_TIMEOUT_S,
                                 args=args, writable_dirs=[out])
    summaries = {}
    for name in ("autopilot", "esc"):
        path = out / f"{name}.json"
        summaries[name] = json.loads(path.read_text()) if path.exists() else {"outcome": f"no {path.name}"}
    bus = _decode(out / "candump.log")
    return Run(out, result, summaries["autopilot"], summaries["esc"], bus)


def _sent_commands(run: Run) -> list[list[int]]:
    """Every RawCommand the autopilot says it sent, in order."""
    zeros = [[0] * peer.ESC_COUNT] * run.autopilot["zeros_sent"]
    return zeros + [list(peer.command_pattern(k)) for k in range(run.autopilot["pattern_sent"])]


def _is_subsequence(part: list, whole: list) -> bool:
    items = iter(whole)
    return all(any(x == y for y in items) for x in part)


def _covered_s(intervals, start: float, end: float) -> float:
    """How much of [start, end] the union of ``intervals`` ([a, b] pairs) covers."""
    covered, reach = 0.0, start
    for a, b in sorted((max(a, start), min(b, end)) for a, b in intervals):
        if b > max(a, reach):
            covered += b - max(a, reach)
            reach = b
    return covered


def _stall_at(stalls, t: float) -> float:
    """How long the stall around ``t`` lasted (0 when the process ran then)."""
    return max((b - a for a, b in stalls if a <= t <= b), default=0.0)


def _gaps(times: list[float], longer_than_s: float) -> list[tuple[float, float]]:
    return [(a, b) for a, b in zip(times, times[1:]) if b - a > longer_than_s]


def _unexplained_gaps(times: list[float], period_s: float, stalls) -> list[tuple[float, float]]:
    """Gaps between consecutive ``times`` over period_s + SLACK_S that the stalls do not cover
    (stalled for less than all of the gap but one period and SLACK_S)."""
    return [(round(a, 3), round(b, 3)) for a, b in _gaps(times, period_s + SLACK_S)
            if _covered_s(stalls, a, b) < b - a - period_s - SLACK_S]


def _had_nothing_to_go_on(t: float, since_s: float, quiet, stalls) -> bool:
    """True when, over TIMEOUT_S before ``t`` (from ``since_s`` at the earliest), quiet bus time or a stall
    of the receiving process covers all but SLACK_S: a timeout at ``t`` is then the guest's, not a defect."""
    start = t - TIMEOUT_S
    return start >= since_s - SLACK_S and _covered_s([*quiet, *stalls], start, t) >= TIMEOUT_S - SLACK_S


def _quiet(times: list[float], since_s: float) -> list[tuple[float, float]]:
    """The spans without a frame of ``times``: from ``since_s`` to the first, the gaps over COMMAND_GAP_S,
    and from the last on."""
    if not times:
        return [(since_s, math.inf)]
    return [(since_s, times[0]), *_gaps(times, COMMAND_GAP_S), (times[-1], math.inf)]


def _command_quiet(run: Run) -> list[tuple[float, float]]:
    return _quiet([t.timestamp_s for t in run.bus.of_type(RAW_COMMAND)], run.esc["start_wall"])


def _status_quiet(run: Run, esc_index: int) -> list[tuple[float, float]]:
    times = [t.timestamp_s for t in run.bus.of_type(ESC_STATUS) if t.source_node_id == esc_node_id(esc_index)]
    return _quiet(times, run.autopilot["start_wall"])


def test_both_peers_and_candump_end_cleanly_on_socketcan_vcan0(run):
    assert run.vm.returncode == 0, run.diagnosis()
    for name in ("autopilot", "esc", "candump"):
        assert _read(run.out / f"{name}.rc").strip() == "0", f"{name} failed\n{run.diagnosis()}"
    assert run.autopilot["outcome"] == "ok" and run.esc["outcome"] == "ok", run.diagnosis()
    # the guest ran this checkout's code (it sees the host's whole root, other checkouts too)
    assert run.autopilot["repo"] == run.esc["repo"] == str(REPO)
    # the project's default bus choice finds the guest's vcan0
    assert (run.autopilot["interface"], run.autopilot["channel"]) == ("socketcan", "vcan0")
    assert run.esc["bus"] == run.autopilot["bus"]
    assert run.autopilot["pattern_sent"] == STEPS


def test_candump_dropped_no_frame(run):
    drops = [line for line in _read(run.out / "candump.log").splitlines() if line.startswith("DROPCOUNT")]
    assert not drops


def test_dronecan_decodes_the_whole_recording_without_one_invalid_transfer(run):
    bus = run.bus
    assert bus is not None, run.diagnosis()
    assert bus.invalid == 0, bus.errors[:10]
    assert (bus.incomplete, bus.orphans, bus.skipped) == (0, 0, 0)
    # candump saw every frame both peers sent, and nothing else
    assert bus.frames == run.autopilot["frames_sent"] + run.esc["frames_sent"]
    assert {t.type_name for t in bus.transfers} == {RAW_COMMAND, ESC_STATUS, NODE_STATUS}
    assert {t.source_node_id for t in bus.transfers} == {AUTOPILOT_NODE_ID, *ESC_NODES}
    assert all(t.kind == "message" for t in bus.transfers)


def test_transfer_ids_count_up_by_one_per_node_and_message_type(run):
    sessions: dict[tuple[str, int], list[int]] = {}
    for t in run.bus.transfers:
        sessions.setdefault((t.type_name, t.source_node_id), []).append(t.transfer_id)
    assert len(sessions) == 2 + 2 * len(ESC_NODES)  # RawCommand + NodeStatus of 10, Status + NodeStatus per ESC
    for key, tids in sessions.items():
        assert tids[0] == 0, key
        steps = {(b - a) % 32 for a, b in zip(tids, tids[1:])}
        assert steps <= {1}, f"{key}: transfer ids {tids[:40]}"


def test_raw_commands_on_the_bus_are_the_zeros_then_the_sent_pattern_in_order(run):
    commands = run.bus.of_type(RAW_COMMAND)
    assert {(t.source_node_id, t.priority, t.frame_count) for t in commands} == {(AUTOPILOT_NODE_ID,
                                                                                 PRIORITY_RAW_COMMAND, 3)}
    sent = _sent_commands(run)
    assert run.autopilot["zeros_sent"] >= peer.MIN_ZEROS  # disarmed first: the ESCs are alive before the pattern starts
    assert [list(t.payload.cmd) for t in commands] == sent
    # the pattern reaches full scale both ways, and every thruster is driven both ways
    values = [v for row in sent for v in row]
    assert max(values) == 8191 and min(values) == -8191
    for i in range(peer.ESC_COUNT):
        assert min(row[i] for row in sent) < -4000 and max(row[i] for row in sent) > 4000, i


def test_esc_side_received_every_command_in_order(run):
    received = run.esc["received"]
    sent = _sent_commands(run)
    assert len(received) == len(sent), f"the ESC process saw {len(received)} RawCommands of {len(sent)}"
    assert received == sent
    assert run.esc["raw_command_count"] == len(received)
    assert run.esc["protocol_errors"] == 0, run.esc["last_protocol_error"]


def test_each_esc_node_sends_status_with_its_esc_index_and_node_status(run):
    esc = run.esc
    run_s, start, end, stalls = esc["run_s"], esc["start_wall"], esc["end_wall"], esc["stalls"]
    quiet = _command_quiet(run)
    for i, node in enumerate(ESC_NODES):
        statuses = [t for t in run.bus.of_type(ESC_STATUS) if t.source_node_id == node]
        assert {t.payload.esc_index for t in statuses} == {i}, node
        assert len(statuses) == esc["status_published"][i]
        # 20 Hz, never faster, and never slower but where the ESC process was stalled
        assert len(statuses) <= 20 * run_s + 1, f"node {node}: {len(statuses)} Status in {run_s:.1f} s"
        times = [start, *(t.timestamp_s for t in statuses), end]
        assert not _unexplained_gaps(times, STATUS_PERIOD_S, stalls), f"node {node}: Status gaps; stalls {stalls}"
        for t in statuses:
            assert t.payload.voltage == peer.VOLTAGE_V
            assert t.payload.temperature == pytest.approx(peer.TEMPERATURE_BASE_K + i, abs=0.25)  # float16
        heartbeats = [t for t in run.bus.of_type(NODE_STATUS) if t.source_node_id == node]
        assert len(heartbeats) <= int(run_s) + 1, f"node {node}: {len(heartbeats)} NodeStatus in {run_s:.1f} s"
        times = [start, *(t.timestamp_s for t in heartbeats), end]
        assert not _unexplained_gaps(times, NODE_STATUS_PERIOD_S, stalls), f"node {node}: NodeStatus gaps; {stalls}"
        uptimes = [t.payload.uptime_sec for t in heartbeats]
        assert uptimes == sorted(uptimes)
        for t in heartbeats:
            # uptime on the guest's clock (a stall between reading the clock and sending delays the frame),
            # and WARNING (command timeout) only where the ESC had no command
            behind_s = (t.timestamp_s - start) - t.payload.uptime_sec
            assert -SLACK_S <= behind_s <= 1.0 + SLACK_S + _stall_at(stalls, t.timestamp_s), (node, t.payload)
            assert t.payload.mode == NodeMode.OPERATIONAL
            if t.payload.health != NodeHealth.OK:
                assert t.payload.health == NodeHealth.WARNING
                assert _had_nothing_to_go_on(t.timestamp_s, start, quiet, stalls), (node, t.timestamp_s - start)


def test_status_rpm_follows_the_newest_command_on_the_bus(run):
    commands: list[tuple[int, ...]] = []
    lags: list[int] = []
    mismatches = []
    pattern_rpm: dict[int, list[int]] = {i: [] for i in range(peer.ESC_COUNT)}
    first_pattern = run.autopilot["zeros_sent"]
    quiet = _command_quiet(run)
    for t in run.bus.transfers:
        if t.type_name == RAW_COMMAND:
            commands.append(tuple(t.payload.cmd))
            continue
        if t.type_name != ESC_STATUS:
            continue
        status = t.payload
        i = status.esc_index
        if not commands:
            assert status.rpm == 0 and status.power_rating_pct == 0  # no command yet: thrust zero
            continue
        recent = [row[i] for row in reversed(commands[-1 - MAX_LAG:])]
        lag = next((k for k, v in enumerate(recent) if peer.rpm_for_value(v) == status.rpm), None)
        if lag is None:
            # a timed-out ESC reports thrust zero; a stalled one the command it had
            if not _had_nothing_to_go_on(t.timestamp_s, run.esc["start_wall"], quiet, run.esc["stalls"]):
                mismatches.append((len(commands), i, status.rpm, recent[:5]))
            continue
        lags.append(lag)
        command = command_from_int14(recent[lag])
        assert status.power_rating_pct == round(abs(command) * 100)
        assert status.current == pytest.approx(abs(command) * peer.CURRENT_AT_FULL_COMMAND_A, rel=1e-3, abs=0.02)
        if len(commands) > first_pattern:
            pattern_rpm[i].append(status.rpm)
    assert not mismatches, (f"Status rpm matching none of the last {MAX_LAG + 1} commands, with no stall or "
                            f"command gap to explain it: {mismatches[:10]}")
    assert statistics.median(lags) <= 2, f"Status lags the bus by a median of {statistics.median(lags)} commands"
    for i, rpms in pattern_rpm.items():
        # a fresh rpm in (nearly) every Status: 20 at the least, fewer only if a stalled ESC sent fewer Status
        assert len(set(rpms)) >= min(20, len(rpms) // 2), f"ESC {i} reported only {sorted(set(rpms))} while the " \
            f"command swept its range ({len(rpms)} Status)"


def test_autopilot_saw_all_eight_escs_alive_with_their_rpm(run):
    ap = run.autopilot
    assert ap["polls_during_pattern"] == STEPS
    # lost only where the bus carried no Status of that ESC for TIMEOUT_S, or the autopilot was stalled
    # (a poll stamps all it reads with the time it was called at: stalled inside, it reads fresh frames as old)
    unexplained = [entry for entry in ap["lost_during_pattern"] for i in entry[2]
                   if not _had_nothing_to_go_on(entry[3], ap["start_wall"], _status_quiet(run, i), ap["stalls"])]
    assert unexplained == [], "ESCs lost during the pattern: [step, time, esc indices, wall]"
    assert ap["protocol_errors"] == 0, ap["last_protocol_error"]
    assert ap["foreign_esc_status"] == 0
    last_values = [peer.command_pattern(k) for k in range(STEPS - 1 - MAX_LAG, STEPS)]
    for i, esc in enumerate(ap["escs"]):
        assert (esc["esc_index"], esc["state"], esc["node_id"]) == (i, "alive", esc_node_id(i))
        assert (esc["mode"], esc["voltage_v"]) == ("OPERATIONAL", peer.VOLTAGE_V)
        # the health the ESC's last NodeStatus carried (a WARNING there is judged by the NodeStatus test)
        heard = [NodeHealth(t.payload.health).name for t in run.bus.of_type(NODE_STATUS)
                 if t.source_node_id == esc_node_id(i) and t.timestamp_s <= ap["end_wall"] + SLACK_S]
        assert esc["health"] in heard[-2:], (i, esc["health"], heard[-2:])
        on_bus = [t.payload.rpm for t in run.bus.of_type(ESC_STATUS) if t.source_node_id == esc_node_id(i)]
        observed = ap["observed_rpm"][i]
        # Status after Status in bus order, missing only those that arrived two per poll
        assert _is_subsequence(observed, on_bus), i
        assert len(set(observed)) >= min(20, len(observed) // 2), \
            f"the autopilot saw ESC {i} report only {sorted(set(observed))} in {len(observed)} Status"
        assert esc["rpm"] == observed[-1]
        recent = esc["rpm"] in {peer.rpm_for_value(row[i]) for row in last_values}
        assert recent or _had_nothing_to_go_on(ap["end_wall"], run.esc["start_wall"], _command_quiet(run),
                                               run.esc["stalls"]), i


def test_the_autopilot_announces_offline_last(run):
    ap = run.autopilot
    own = [t for t in run.bus.of_type(NODE_STATUS) if t.source_node_id == AUTOPILOT_NODE_ID]
    assert [t.payload.mode for t in own[:-1]] == [NodeMode.OPERATIONAL] * (len(own) - 1)
    assert own[-1].payload.mode == NodeMode.OFFLINE
    # 1 Hz from the link's start to its close, but where the autopilot process was stalled
    times = [ap["start_wall"], *(t.timestamp_s for t in own), ap["end_wall"]]
    assert not _unexplained_gaps(times, NODE_STATUS_PERIOD_S, ap["stalls"]), ap["stalls"]
