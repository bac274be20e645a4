"""tools/vcan_setup.sh on this host, and tools/vm.py: a real SocketCAN vcan0 inside a QEMU VM.

All VM checks share one boot (module-scoped fixture): the guest runs one shell script that exercises
vcan_setup.sh, python-can over socketcan and candump, and leaves its evidence in a writable shared dir.
"""

import gzip
import json
import lzma
import os
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest

from tests.vm_support import require_vm
from tools import vm

REPO = Path(__file__).resolve().parents[2]
VCAN_SETUP = REPO / "tools" / "vcan_setup.sh"
CANDUMP = "/usr/bin/candump"

# (arbitration id, extended id, data): 29-bit DroneCAN-like ids, 11-bit ids, empty and full payloads.
FRAMES = [
    (0x1004067F, True, "00200040c0"),
    (0x10040C0A, True, "0102030405060708"),
    (0x00000155, True, ""),
    (0x123, False, "deadbeef"),
    (0x7FF, False, "ff"),
    (0x000, False, "0001020304050607"),
    (0x1FFFFFFF, True, "a5"),
    (0x0C0E5501, True, "1122334455667788"),
]

ROUNDTRIP_PY = """\
import json, sys
import can

frames = json.load(open(sys.argv[1]))
tx = can.Bus(interface="socketcan", channel="vcan0")
rx = can.Bus(interface="socketcan", channel="vcan0")
try:
    for can_id, extended, data in frames:
        tx.send(can.Message(arbitration_id=can_id, is_extended_id=extended, data=bytes.fromhex(data)))
    received = []
    for _ in frames:
        msg = rx.recv(timeout=20.0)
        if msg is None:
            break
        received.append([msg.arbitration_id, msg.is_extended_id, msg.data.hex()])
    heard_own = tx.recv(timeout=0.5) is not None
finally:
    tx.shutdown()
    rx.shutdown()
json.dump({"received": received, "sender_heard_own": heard_own}, open(sys.argv[2], "w"))
"""

GUEST_SCRIPT = """\
set -u
out=$1
check() {{ name=$1; shift; "$@" > "$out/$name.out" 2>&1; echo $? > "$out/$name.rc"; }}
check setup_existing {vcan_setup}
check setup_new {vcan_setup} vcan1
check setup_nobody setpriv --reuid=65534 --regid=65534 --clear-groups {vcan_setup} vcan2
check vcan1_details ip -details link show dev vcan1
ls /sys/class/net > "$out/interfaces.txt"
timeout 120 {candump} -L -n {n} vcan0 > "$out/candump.log" 2> "$out/candump.err" &
dump=$!
i=0
until grep -Eq '^ +vcan0 ' /proc/net/can/rcvlist_all || [ $i -ge 200 ]; do sleep 0.1; i=$((i + 1)); done
check roundtrip {python} "$out/roundtrip.py" "$out/frames.json" "$out/roundtrip.json"
wait $dump
echo $? > "$out/candump.rc"
echo "cwd=$(pwd) mark=$UUV_VM_MARK"
echo "to stderr" >&2
exit 3
"""


def _read(path: Path) -> str:
    return path.read_text() if path.exists() else f"<{path.name} missing>"


def _qemu_children() -> list[str]:
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            comm, rest = stat.read_text().rsplit(")", 1)
        except OSError:
            continue  # the process ended while we looked
        if int(rest.split()[1]) == os.getpid() and "qemu" in comm:
            found.append(stat.parent.name)
    return found


@pytest.fixture(scope="module")
def guest(tmp_path_factory):
    require_vm()
    out = tmp_path_factory.mktemp("vm")
    (out / "roundtrip.py").write_text(ROUNDTRIP_PY)
    (out / "frames.json").write_text(json.dumps(FRAMES))
    script = GUEST_SCRIPT.format(vcan_setup=VCAN_SETUP, candump=CANDUMP, n=len(FRAMES), python=sys.executable)
    result = vm.run_script_in_vm(script, REPO, {"UUV_VM_MARK": "a b'c"}, timeout_s=300,
                                 args=[str(out)], writable_dirs=[out])
    return result, out


def test_vcan_setup_names_the_missing_vcan_module():
    probe = subprocess.run(["/bin/sh", "-c", "modinfo vcan"], capture_output=True)
    if Path("/sys/module/vcan").exists() or probe.returncode == 0:
        pytest.skip("this host has a vcan module, so the missing-module message cannot be provoked here")
    proc = subprocess.run([str(VCAN_SETUP)], capture_output=True, text=True, timeout=10)
    assert proc.returncode == 2, proc
    assert "no vcan kernel module" in proc.stderr and os.uname().release in proc.stderr
    assert "uuv-vm" in proc.stderr  # points at the way out


def test_vcan_setup_names_the_missing_ip_command(tmp_path):
    proc = subprocess.run(["/bin/sh", str(VCAN_SETUP)], capture_output=True, text=True, timeout=10,
                          env={"PATH": str(tmp_path)})
    assert proc.returncode == 3, proc
    assert "no 'ip' command" in proc.stderr and "iproute2" in proc.stderr


def test_vcan_setup_rejects_a_bad_interface_name():
    proc = subprocess.run([str(VCAN_SETUP), "vcan0;reboot"], capture_output=True, text=True, timeout=10)
    assert proc.returncode == 1 and "bad interface name" in proc.stderr


def test_vm_available_names_missing_qemu(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))
    ok, reason = vm.vm_available()
    assert not ok and "qemu-system-x86_64" in reason and "qemu-system-x86" in reason


def test_run_in_vm_rejects_a_cwd_the_guest_hides():
    with pytest.raises(ValueError, match="replaces with its own filesystem"):
        vm.run_in_vm(["/bin/true"], "/proc/self")


def test_a_checkout_under_tmp_is_shared_into_the_guest_once(tmp_path):
    inner = tmp_path / "venv"
    inner.mkdir()
    shared = vm._shared_dirs(tmp_path, [inner, tmp_path])
    assert tmp_path in shared and inner not in shared
    assert Path("/work") not in vm._shared_dirs(Path("/work"), [])  # visible through the root share already


def test_modules_are_ordered_dependencies_first():
    require_vm()
    parts = vm._host_parts()
    moddir = Path("/lib/modules", parts.release)
    deps = {}
    for line in (moddir / "modules.dep").read_text().splitlines():
        target, _, rest = line.partition(":")
        deps[vm._module_name(target)] = [vm._module_name(d) for d in rest.split()]
    names = [vm._module_name(str(p)) for p in parts.modules]
    assert "vcan" in names or "vcan" not in deps
    for i, name in enumerate(names):
        assert set(deps[name]) <= set(names[:i]), f"{name} loads before one of {deps[name]}"


def _cpio_members(path: Path) -> dict[str, bytes]:
    """Parse a 'newc' cpio archive (what the kernel unpacks) into name -> data."""
    blob, pos, members = path.read_bytes(), 0, {}
    while True:
        assert blob[pos:pos + 6] == b"070701"
        fields = [int(blob[pos + 6 + 8 * i:pos + 14 + 8 * i], 16) for i in range(13)]
        size, namesize = fields[6], fields[11]
        name = blob[pos + 110:pos + 110 + namesize - 1].decode()
        pos = (pos + 110 + namesize + 3) & ~3
        if name == "TRAILER!!!":
            return members
        members[name] = blob[pos:pos + size]
        pos = (pos + size + 3) & ~3


def _fake_parts(tmp_path: Path) -> "vm._HostParts":
    kernel = tmp_path / "vmlinuz-9.9.9-test"
    kernel.write_bytes(b"kernel v1")
    busybox = tmp_path / "busybox"
    busybox.write_bytes(b"\x7fELF busybox")
    plain = tmp_path / "virtio.ko"
    plain.write_bytes(b"plain module")
    packed = tmp_path / "vcan.ko.xz"
    packed.write_bytes(lzma.compress(b"xz module"))
    zipped = tmp_path / "can-dev.ko.gz"
    zipped.write_bytes(gzip.compress(b"gz module"))
    return vm._HostParts("qemu", kernel, "9.9.9-test", busybox, (plain, zipped, packed))


def test_initramfs_holds_init_busybox_and_unpacked_modules(tmp_path, monkeypatch):
    monkeypatch.setenv("UUV_VM_CACHE", str(tmp_path / "cache"))
    image = vm._initramfs(_fake_parts(tmp_path))
    members = _cpio_members(image)
    assert members["modules/virtio.ko"] == b"plain module"
    assert members["modules/can_dev.ko"] == b"gz module"
    assert members["modules/vcan.ko"] == b"xz module"
    assert members["bin/busybox"] == b"\x7fELF busybox"
    init = members["init"].decode()
    assert "for m in virtio can_dev vcan; do insmod" in init
    assert "ip link add dev vcan0 type vcan" in init and "ip link set lo up" in init


def test_initramfs_is_rebuilt_when_the_kernel_changes(tmp_path, monkeypatch):
    monkeypatch.setenv("UUV_VM_CACHE", str(tmp_path / "cache"))
    parts = _fake_parts(tmp_path)
    first = vm._initramfs(parts)
    assert vm._initramfs(parts) == first  # cached
    parts.kernel.write_bytes(b"kernel v2, a different size")
    second = vm._initramfs(parts)
    assert second != first and second.exists() and not first.exists()


def _stub_ci_tools(bin_dir: Path, pip_status: int, pytest_status: int) -> Path:
    """Stand-ins for dpkg-query (all installed), pip and python that log their arguments."""
    log = bin_dir / "calls.log"
    bin_dir.mkdir()
    stubs = {
        "dpkg-query": "printf 'install ok installed'",
        "pip": f'echo "pip $*" >> {log}; exit {pip_status}',
        "python": f'echo "python $*" >> {log}; exit {pytest_status}',
    }
    for name, body in stubs.items():
        (bin_dir / name).write_text(f"#!/bin/sh\n{body}\n")
        (bin_dir / name).chmod(0o755)
    return log


@pytest.mark.parametrize("pip_status, pytest_status, ci_status, calls", [
    (0, 0, 0, ["pip install -e .[test]", "python -m pytest"]),
    (0, 5, 1, ["pip install -e .[test]", "python -m pytest"]),
    (0, 2, 2, ["pip install -e .[test]", "python -m pytest"]),
    (1, 0, 1, ["pip install -e .[test]"]),
])
def test_ci_run_runs_the_readme_command_and_fails_on_no_tests(tmp_path, pip_status, pytest_status, ci_status, calls):
    log = _stub_ci_tools(tmp_path / "bin", pip_status, pytest_status)
    proc = subprocess.run([str(REPO / ".ci" / "run")], capture_output=True, text=True, timeout=30,
                          env={"PATH": f"{tmp_path / 'bin'}:/usr/bin:/bin", "CI": "true"})
    assert proc.returncode == ci_status, proc
    assert log.read_text().splitlines() == calls
    assert ("collected no tests" in proc.stderr) == (pytest_status == 5 and pip_status == 0)


@pytest.mark.vm
def test_hard_timeout_kills_qemu():
    require_vm()
    start = time.monotonic()
    with pytest.raises(vm.VmTimeoutError, match="did not finish within"):
        vm.run_in_vm(["/bin/sleep", "600"], REPO, timeout_s=1.5)
    assert time.monotonic() - start < 10
    assert _qemu_children() == []


@pytest.mark.vm
def test_exit_status_streams_cwd_and_env_return_to_host(guest):
    result, _ = guest
    assert result.returncode == 3, result
    assert f"cwd={REPO} mark=a b'c" in result.stdout
    assert "to stderr" in result.stderr
    assert 0 < result.boot_s < result.elapsed_s


@pytest.mark.vm
def test_guest_has_no_network_only_lo_and_vcan(guest):
    _, out = guest
    assert set(_read(out / "interfaces.txt").split()) == {"lo", "vcan0", "vcan1"}


@pytest.mark.vm
def test_vcan_setup_raises_vcan_where_the_module_exists(guest):
    _, out = guest
    assert _read(out / "setup_existing.rc").strip() == "0", _read(out / "setup_existing.out")
    assert "vcan0 is already up" in _read(out / "setup_existing.out")
    assert _read(out / "setup_new.rc").strip() == "0", _read(out / "setup_new.out")
    details = _read(out / "vcan1_details.out")
    assert "vcan" in details.split() and "UP" in details, details
    assert _read(out / "setup_nobody.rc").strip() == "4"
    assert "must run as root" in _read(out / "setup_nobody.out")


@pytest.mark.vm
def test_python_can_frames_cross_vcan0_between_two_sockets(guest):
    _, out = guest
    assert _read(out / "roundtrip.rc").strip() == "0", _read(out / "roundtrip.out")
    report = json.loads(_read(out / "roundtrip.json"))
    assert report["received"] == [list(f) for f in FRAMES]
    assert report["sender_heard_own"] is False


@pytest.mark.vm
def test_candump_log_from_the_guest_holds_every_frame(guest):
    _, out = guest
    assert _read(out / "candump.rc").strip() == "0", _read(out / "candump.err")
    logged = list(can.CanutilsLogReader(out / "candump.log"))
    assert [m.channel for m in logged] == ["vcan0"] * len(FRAMES)
    assert [[m.arbitration_id, m.is_extended_id, m.data.hex()] for m in logged] == [list(f) for f in FRAMES]
