"""Run a command inside a small QEMU VM that has a real SocketCAN ``vcan0``.

The CI machine's kernel has no CAN at all, so tests that need SocketCAN run
here instead: QEMU in software emulation (``-accel tcg -cpu max``; never KVM)
boots the host's Debian kernel with a tiny initramfs (busybox-static plus the
virtio, 9p and CAN modules), which loads the modules, raises ``lo`` and
``vcan0``, mounts the host's ``/`` read-only over 9p and switches into it.
The guest has no network device at all (``-nic none``). Inside, ``/tmp``,
``/run`` and ``/dev/shm`` are tmpfs, ``/dev`` is devtmpfs, and any host
directories passed as ``writable_dirs`` are shared writable at the same path,
so files the command writes there (candump logs, results) appear on the host.

The command's exit status, stdout and stderr travel back through a private
writable 9p share; the serial console (kernel and init messages) is kept for
diagnosis. Boot takes about 8 s on the CI machine and Python inside runs
about 20x slower than on the host. The guest PATH has no pyenv shims: run the
host interpreter by its absolute path (``sys.executable``).

Public API::

    vm_available() -> tuple[bool, str]
    run_in_vm(argv, cwd, env=None, timeout_s=180.0, *, writable_dirs=(), ...) -> VmResult
    run_script_in_vm(script, cwd, env=None, timeout_s=180.0, *, args=(), **kwargs) -> VmResult

CLI (console script ``uuv-vm``)::

    uuv-vm --check
    uuv-vm [--cwd DIR] [--writable DIR]... [--env K=V]... [--timeout S] -- CMD [ARG...]

The initramfs is cached under ``$UUV_VM_CACHE`` or
``${XDG_CACHE_HOME:-~/.cache}/uuv-autopilot/vm`` and rebuilt whenever the
kernel, its modules, busybox or the init script change. ``UUV_VM_KERNEL``
selects a kernel image (default: the newest ``/boot/vmlinuz-*`` that has a
``/lib/modules`` directory).
"""

from __future__ import annotations

import argparse
import dataclasses
import gzip
import hashlib
import lzma
import os
import shlex
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from protocols.errors import UuvError

# insmod order; modules.dep adds any dependency a given kernel has beyond these.
MODULES = (
    "virtio_ring", "virtio", "virtio_pci_legacy_dev", "virtio_pci_modern_dev", "virtio_pci",
    "netfs", "fscache", "9pnet", "9pnet_virtio", "9p",
    "can", "can-raw", "can-dev", "vcan",
)
# Without these (as a module file or built in) the guest cannot mount its root or make vcan0.
ESSENTIAL_MODULES = ("virtio_pci", "9pnet_virtio", "9p", "can_raw", "vcan")

QEMU = "qemu-system-x86_64"
BUSYBOX_CANDIDATES = ("/bin/busybox", "/usr/bin/busybox", "/usr/lib/initramfs-tools/bin/busybox")
DEFAULT_ENV = {
    "PATH": "/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin",
    "HOME": "/tmp",
    "TMPDIR": "/tmp",
    "LANG": "C.UTF-8",
    # The host root is read-only in the guest: do not even try to write bytecode.
    "PYTHONDONTWRITEBYTECODE": "1",
}
GUEST_JOB_DIR = "/run/uuv-vm"
# Paths the guest replaces with its own filesystems: host files there are not visible.
GUEST_PRIVATE_DIRS = ("/tmp", "/run", "/dev", "/proc", "/sys")
_MSIZE = 262144
_INITRAMFS_FORMAT = 1


class VmError(UuvError):
    """The VM could not be prepared, did not boot, or ended without an exit status."""


class VmTimeoutError(VmError):
    """The VM did not finish within its hard timeout (QEMU was killed)."""


@dataclasses.dataclass(frozen=True)
class VmResult:
    """Outcome of one command run in the VM.

    returncode: the command's exit status (128 + n when killed by signal n).
    stdout, stderr: the command's output streams, decoded as UTF-8.
    console: the serial console (kernel and init messages).
    boot_s: host wall time from QEMU start until the command started.
    elapsed_s: host wall time from QEMU start until QEMU exited.
    """

    returncode: int
    stdout: str
    stderr: str
    console: str
    boot_s: float
    elapsed_s: float


@dataclasses.dataclass(frozen=True)
class _HostParts:
    qemu: str
    kernel: Path
    release: str
    busybox: Path
    modules: tuple[Path, ...]


def _module_name(path: str) -> str:
    name = path.rsplit("/", 1)[-1]
    for suffix in (".xz", ".gz", ".zst"):
        name = name.removesuffix(suffix)
    return name.removesuffix(".ko").replace("-", "_")


def _version_key(release: str) -> tuple:
    parts = []
    for chunk in release.replace("-", ".").split("."):
        parts.append((0, int(chunk), "") if chunk.isdigit() else (1, 0, chunk))
    return tuple(parts)


def _find_kernel() -> tuple[Path, str]:
    override = os.environ.get("UUV_VM_KERNEL")
    if override:
        kernel = Path(override)
        if not kernel.is_file():
            raise VmError(f"UUV_VM_KERNEL={override} is not a file; point it at a vmlinuz image")
        release = kernel.name.removeprefix("vmlinuz-")
        if not Path("/lib/modules", release).is_dir():
            raise VmError(f"kernel {kernel} has no /lib/modules/{release}; its name must be vmlinuz-<release>")
        return kernel, release
    found = []
    for kernel in Path("/boot").glob("vmlinuz-*"):
        release = kernel.name.removeprefix("vmlinuz-")
        if Path("/lib/modules", release).is_dir():
            found.append((_version_key(release), kernel, release))
    if not found:
        raise VmError("no kernel: no /boot/vmlinuz-<release> with a matching /lib/modules/<release> "
                      "(Debian: apt-get install linux-image-amd64)")
    _, kernel, release = max(found)
    if not os.access(kernel, os.R_OK):
        raise VmError(f"kernel {kernel} is not readable by this user (run as root or chmod a+r it)")
    return kernel, release


def _is_static_elf(path: Path) -> bool:
    with open(path, "rb") as f:
        header = f.read(64)
        if header[:5] != b"\x7fELF\x02" or header[5] != 1:
            return False  # not a little-endian 64-bit ELF
        phoff, = struct.unpack_from("<Q", header, 0x20)
        phentsize, phnum = struct.unpack_from("<HH", header, 0x36)
        f.seek(phoff)
        table = f.read(phentsize * phnum)
    pt_interp = 3
    return all(struct.unpack_from("<I", table, i * phentsize)[0] != pt_interp for i in range(phnum))


def _find_busybox() -> Path:
    candidates = [c for c in BUSYBOX_CANDIDATES if Path(c).is_file()]
    on_path = shutil.which("busybox")
    if on_path and on_path not in candidates:
        candidates.append(on_path)
    for candidate in candidates:
        if _is_static_elf(Path(candidate)):
            return Path(candidate)
    if candidates:
        raise VmError(f"busybox at {', '.join(candidates)} is dynamically linked; the initramfs needs "
                      "a static one (Debian: apt-get install busybox-static)")
    raise VmError("no busybox (Debian: apt-get install busybox-static)")


def _resolve_modules(release: str) -> tuple[Path, ...]:
    """Module files to insmod, dependencies first, in MODULES order."""
    moddir = Path("/lib/modules", release)
    deps: dict[str, tuple[str, list[str]]] = {}
    try:
        for line in (moddir / "modules.dep").read_text().splitlines():
            target, _, rest = line.partition(":")
            deps[_module_name(target)] = (target, [_module_name(d) for d in rest.split()])
        builtin_text = (moddir / "modules.builtin").read_text() if (moddir / "modules.builtin").exists() else ""
    except OSError as ex:
        raise VmError(f"cannot read the module index of kernel {release} in {moddir}: {ex}") from ex
    builtin = {_module_name(line) for line in builtin_text.split()}
    missing = [m for m in ESSENTIAL_MODULES if m not in deps and m not in builtin]
    if missing:
        raise VmError(f"kernel {release} has neither a module file nor a built-in for: {', '.join(missing)}")
    ordered: list[str] = []

    def visit(name: str) -> None:
        if name in ordered or name not in deps:
            return  # built in, absent from this kernel, or already queued
        for dep in deps[name][1]:
            visit(dep)
        ordered.append(name)

    for module in MODULES:
        visit(module.replace("-", "_"))
    files = tuple(moddir / deps[name][0] for name in ordered)
    for path in files:
        if not path.is_file():
            raise VmError(f"modules.dep lists {path} but the file is missing; reinstall the kernel package")
        if path.suffix == ".zst" and not shutil.which("zstd"):
            raise VmError(f"{path} is zstd-compressed and there is no zstd command to unpack it (apt-get install zstd)")
    return files


def _host_parts() -> _HostParts:
    if not sys.platform.startswith("linux"):
        raise VmError(f"the VM runner needs a Linux host, not {sys.platform}")
    qemu = shutil.which(QEMU)
    if qemu is None:
        raise VmError(f"no {QEMU} on PATH (Debian: apt-get install qemu-system-x86)")
    kernel, release = _find_kernel()
    busybox = _find_busybox()
    return _HostParts(qemu, kernel, release, busybox, _resolve_modules(release))


def vm_available() -> tuple[bool, str]:
    """(True, what will be used) when a VM can boot here, else (False, what is missing). Never boots."""
    try:
        parts = _host_parts()
    except VmError as ex:
        return False, str(ex)
    return True, f"{parts.qemu}, kernel {parts.kernel}, {parts.busybox}, {len(parts.modules)} modules"


# --- initramfs -------------------------------------------------------------------------------------------

def _init_script(busybox: Path, module_names: Sequence[str]) -> str:
    mods = " ".join(module_names)
    opts = f"trans=virtio,version=9p2000.L,msize={_MSIZE}"
    return f"""#!/bin/busybox sh
/bin/busybox --install -s /bin
export PATH=/bin
fail() {{ echo "uuv-vm init: $*"; reboot -f; }}
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
for m in {mods}; do insmod /modules/$m.ko || echo "uuv-vm init: insmod $m failed"; done
ip link set lo up || fail "cannot raise lo"
ip link add dev vcan0 type vcan || fail "cannot create vcan0"
ip link set up vcan0 || fail "cannot raise vcan0"
mount -t 9p -o ro,cache=loose,{opts} hostroot /newroot || fail "cannot mount the host root over 9p"
mount -t tmpfs -o mode=1777 tmp /newroot/tmp || fail "cannot mount tmpfs on /tmp"
mount -t tmpfs -o mode=755 run /newroot/run || fail "cannot mount tmpfs on /run"
mkdir -p /newroot{GUEST_JOB_DIR}
mount -t 9p -o {opts} uuvjob /newroot{GUEST_JOB_DIR} || fail "cannot mount the job share"
for d in dev proc sys; do mount --move /$d /newroot/$d || fail "cannot move /$d"; done
exec switch_root /newroot {busybox} sh {GUEST_JOB_DIR}/job.sh
fail "switch_root failed"
"""


def _cpio_entry(name: str, mode: int, data: bytes = b"", rdev: tuple[int, int] = (0, 0)) -> bytes:
    """One 'newc' cpio record (the format the kernel unpacks an initramfs from)."""
    encoded = name.encode() + b"\0"
    fields = (0, mode, 0, 0, 1, 0, len(data), 0, 0, rdev[0], rdev[1], len(encoded), 0)
    header = b"070701" + b"".join(b"%08X" % f for f in fields)
    record = header + encoded
    record += b"\0" * (-len(record) % 4) + data
    return record + b"\0" * (-len(record) % 4)


def _module_bytes(path: Path) -> bytes:
    raw = path.read_bytes()
    if path.suffix == ".xz":
        return lzma.decompress(raw)
    if path.suffix == ".gz":
        return gzip.decompress(raw)
    if path.suffix == ".zst":
        return subprocess.run(["zstd", "-dc", str(path)], check=True, capture_output=True).stdout
    return raw


def _cache_dir() -> Path:
    if os.environ.get("UUV_VM_CACHE"):
        return Path(os.environ["UUV_VM_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base, "uuv-autopilot", "vm")


def _initramfs(parts: _HostParts) -> Path:
    """The cached initramfs for these host parts, built if missing or stale."""
    names = [_module_name(str(p)) for p in parts.modules]
    init = _init_script(parts.busybox, names)
    key = hashlib.sha256(f"{_INITRAMFS_FORMAT}\n{init}".encode())
    for path in (parts.kernel, parts.busybox, *parts.modules):
        st = path.stat()
        key.update(f"{path}:{st.st_size}:{st.st_mtime_ns}\n".encode())
    cache = _cache_dir()
    target = cache / f"initramfs-{parts.release}-{key.hexdigest()[:16]}.cpio"
    if target.exists():
        return target
    cache.mkdir(parents=True, exist_ok=True)
    dir_mode, file_mode, exe_mode = 0o040755, 0o100644, 0o100755
    records = [_cpio_entry(d, dir_mode) for d in ("bin", "dev", "proc", "sys", "newroot", "modules")]
    records.append(_cpio_entry("dev/console", 0o020600, rdev=(5, 1)))
    records.append(_cpio_entry("bin/busybox", exe_mode, parts.busybox.read_bytes()))
    records.append(_cpio_entry("init", exe_mode, init.encode()))
    for name, path in zip(names, parts.modules):
        records.append(_cpio_entry(f"modules/{name}.ko", file_mode, _module_bytes(path)))
    records.append(_cpio_entry("TRAILER!!!", 0))
    fd, tmp = tempfile.mkstemp(dir=cache, prefix=".initramfs-")
    with os.fdopen(fd, "wb") as f:
        f.write(b"".join(records))
    os.replace(tmp, target)  # atomic: concurrent runs never see a partial file
    for stale in cache.glob(f"initramfs-{parts.release}-*.cpio"):
        if stale != target:
            stale.unlink(missing_ok=True)
    return target


# --- running ---------------------------------------------------------------------------------------------

def _under(path: Path, parent: str | Path) -> bool:
    return path == Path(parent) or Path(parent) in path.parents


def _shared_dirs(cwd: Path, writable_dirs: Sequence[str | os.PathLike]) -> list[Path]:
    """writable_dirs, plus cwd and this Python's prefix when they sit under /tmp or /run.

    The guest mounts its own filesystems there, so a checkout or a virtual environment under
    /tmp (CI may clone the project there) would vanish; sharing it keeps it at the same path.
    A directory inside another shared one is dropped (the outer share covers it).
    """
    wanted = {Path(d).resolve() for d in writable_dirs}
    for path in (cwd, Path(sys.prefix).resolve()):
        if any(_under(path, d) for d in ("/tmp", "/run")) and not _under(path, GUEST_JOB_DIR):
            wanted.add(path)
    ordered = sorted(wanted, key=lambda p: len(p.parts))
    kept: list[Path] = []
    for d in ordered:
        if not any(_under(d, k) for k in kept):
            kept.append(d)
    return kept


def _check_paths(cwd: Path, writable: Sequence[Path]) -> None:
    for d in writable:
        if not d.is_absolute() or not d.is_dir():
            raise ValueError(f"writable dir {d} must be an existing absolute directory on the host")
        if d == Path("/") or any(_under(d, p) for p in ("/dev", "/proc", "/sys", GUEST_JOB_DIR)):
            raise ValueError(
                f"writable dir {d} cannot be shared: the guest owns that path; use a dir under /tmp or the repo")
    if not cwd.is_absolute() or not cwd.is_dir():
        raise ValueError(f"cwd {cwd} must be an existing absolute directory on the host")
    hidden = next((p for p in GUEST_PRIVATE_DIRS if _under(cwd, p)), None)
    if hidden and not any(_under(cwd, d) for d in writable):
        raise ValueError(f"cwd {cwd} is under {hidden}, which the guest replaces with its own filesystem; "
                         "use a directory outside it or pass it (or a parent) in writable_dirs")


def _job_script(parts: _HostParts, argv: Sequence[str], cwd: Path, env: Mapping[str, str],
                writable: Sequence[Path]) -> str:
    bb = shlex.quote(str(parts.busybox))
    j = GUEST_JOB_DIR
    lines = [
        f"BB={bb}",
        f"$BB cat /proc/uptime > {j}/started",
        "$BB mkdir -p /dev/shm /dev/pts",
        "$BB mount -t tmpfs -o mode=1777 shm /dev/shm",
        "$BB mount -t devpts devpts /dev/pts",
    ]
    for i, d in enumerate(writable):
        q = shlex.quote(str(d))
        lines.append(f"$BB mkdir -p {q} && $BB mount -t 9p -o trans=virtio,version=9p2000.L,msize={_MSIZE} w{i} {q}"
                     f" || echo 'uuv-vm: cannot mount writable dir {d}' > /dev/console")
    assignments = " ".join(shlex.quote(f"{k}={v}") for k, v in env.items())
    command = " ".join(shlex.quote(a) for a in argv)
    lines += [
        f"if cd {shlex.quote(str(cwd))}; then",
        f"  $BB env -i {assignments} {command} > {j}/stdout 2> {j}/stderr < /dev/null",
        f"  echo $? > {j}/rc.tmp",
        "else",
        f"  echo 'uuv-vm: cannot enter {cwd} in the guest' > {j}/stderr; echo 126 > {j}/rc.tmp",
        "fi",
        f"$BB mv {j}/rc.tmp {j}/rc",
        "$BB sync",
        *(f"$BB umount {shlex.quote(str(d))}" for d in reversed(writable)),
        "$BB reboot -f",
    ]
    return "\n".join(lines) + "\n"


def _escape(value: str | Path) -> str:
    return str(value).replace(",", ",,")  # QEMU option syntax doubles literal commas


def _tail(text: str, lines: int = 40) -> str:
    return "\n".join(text.splitlines()[-lines:])


def run_in_vm(argv: Sequence[str], cwd: str | os.PathLike, env: Mapping[str, str] | None = None,
              timeout_s: float = 180.0, *, writable_dirs: Sequence[str | os.PathLike] = (),
              memory_mib: int = 1024, cpus: int = 2) -> VmResult:
    """Boot the VM, run ``argv`` in ``cwd`` with ``env`` and a real vcan0, and return its outcome.

    ``env`` is merged over DEFAULT_ENV (PATH without pyenv shims, HOME=TMPDIR=/tmp). ``cwd`` must be
    visible in the guest: outside /tmp, /run, /dev, /proc and /sys, or inside one of ``writable_dirs``,
    host directories shared writable at the same path. QEMU is killed after ``timeout_s`` in every case
    (VmTimeoutError). Raises VmError when the VM cannot start or ends without the command's exit status.
    """
    argv = list(argv)
    if not argv or not all(isinstance(a, str) for a in argv):
        raise ValueError(f"argv must be a non-empty list of strings, got {argv!r}")
    if "=" in argv[0]:
        raise ValueError(f"argv[0] {argv[0]!r} contains '=', which env(1) would take for a variable")
    if timeout_s <= 0 or memory_mib < 256 or cpus < 1:
        raise ValueError(f"need timeout_s > 0, memory_mib >= 256, cpus >= 1; got {timeout_s}, {memory_mib}, {cpus}")
    cwd_path = Path(cwd).resolve()
    writable = _shared_dirs(cwd_path, writable_dirs)
    _check_paths(cwd_path, writable)
    parts = _host_parts()
    initramfs = _initramfs(parts)
    merged_env = {**DEFAULT_ENV, **(env or {})}

    with tempfile.TemporaryDirectory(prefix="uuv-vm-") as tmp:
        job = Path(tmp, "job")
        job.mkdir()
        (job / "job.sh").write_text(_job_script(parts, argv, cwd_path, merged_env, writable))
        console_path = Path(tmp, "console.log")
        cmd = [
            parts.qemu, "-accel", "tcg", "-cpu", "max", "-m", str(memory_mib), "-smp", str(cpus),
            "-nodefaults", "-no-user-config", "-display", "none", "-monitor", "none", "-nic", "none",
            "-no-reboot",
            "-chardev", f"file,id=console,path={_escape(console_path)}", "-serial", "chardev:console",
            "-kernel", str(parts.kernel), "-initrd", str(initramfs),
            "-append", "console=ttyS0 quiet loglevel=4 panic=-1 rdinit=/init",
            "-virtfs", "local,path=/,mount_tag=hostroot,security_model=none,readonly=on,multidevs=remap",
            "-virtfs", f"local,path={_escape(job)},mount_tag=uuvjob,security_model=none,multidevs=remap",
        ]
        for i, d in enumerate(writable):
            cmd += ["-virtfs", f"local,path={_escape(d)},mount_tag=w{i},security_model=none,multidevs=remap"]
        qemu_log = Path(tmp, "qemu.log")
        start = time.monotonic()
        boot_s = None
        with open(qemu_log, "wb") as log:
            proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
        try:
            while proc.poll() is None:
                if boot_s is None and (job / "started").exists():
                    boot_s = time.monotonic() - start
                if time.monotonic() - start > timeout_s:
                    raise VmTimeoutError(
                        f"VM did not finish within {timeout_s:.0f} s (QEMU killed) running {shlex.join(argv)}\n"
                        f"--- stdout tail ---\n{_tail(_read(job / 'stdout'))}\n"
                        f"--- stderr tail ---\n{_tail(_read(job / 'stderr'))}\n"
                        f"--- console tail ---\n{_tail(_read(console_path))}")
                time.sleep(0.05)
        finally:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
        elapsed_s = time.monotonic() - start
        console = _read(console_path)
        rc_text = _read(job / "rc").strip()
        if not rc_text.isdigit():
            raise VmError(f"VM ended (QEMU status {proc.returncode}) without the command's exit status\n"
                          f"--- qemu ---\n{_tail(_read(qemu_log))}\n--- console tail ---\n{_tail(console)}")
        return VmResult(int(rc_text), _read(job / "stdout"), _read(job / "stderr"), console,
                        boot_s if boot_s is not None else elapsed_s, elapsed_s)


def run_script_in_vm(script: str, cwd: str | os.PathLike, env: Mapping[str, str] | None = None,
                     timeout_s: float = 180.0, *, args: Sequence[str] = (), **kwargs) -> VmResult:
    """run_in_vm of a POSIX shell script with positional ``args`` ($1...): several commands in one boot."""
    return run_in_vm(["/bin/sh", "-c", script, "uuv-vm-script", *args], cwd, env, timeout_s, **kwargs)


def _read(path: Path) -> str:
    try:
        return path.read_bytes().decode("utf-8", errors="replace")
    except FileNotFoundError:
        return ""


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="uuv-vm", description="Run a command in a QEMU VM with a real SocketCAN vcan0 (no network).")
    parser.add_argument("--check", action="store_true", help="report whether the VM can run here, then exit")
    parser.add_argument("--cwd", default=os.getcwd(), help="working directory in the guest (default: current)")
    parser.add_argument("--writable", action="append", default=[], metavar="DIR",
                        help="host directory shared writable at the same path (repeatable)")
    parser.add_argument("--env", action="append", default=[], metavar="K=V", help="environment variable (repeatable)")
    parser.add_argument("--timeout", type=float, default=180.0, help="hard timeout in seconds (default 180)")
    parser.add_argument("--memory", type=int, default=1024, help="guest memory in MiB (default 1024)")
    parser.add_argument("--cpus", type=int, default=2, help="guest CPUs (default 2)")
    parser.add_argument("--console", action="store_true", help="print the serial console to stderr afterwards")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="command and arguments (after --)")
    args = parser.parse_args(argv)
    if args.check:
        ok, reason = vm_available()
        print(("available: " if ok else "unavailable: ") + reason)
        return 0 if ok else 1
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        parser.error("give a command after --, e.g. uuv-vm -- /sbin/ip -details link show vcan0")
    env = {}
    for item in args.env:
        key, sep, value = item.partition("=")
        if not sep or not key:
            parser.error(f"--env wants K=V, got {item!r}")
        env[key] = value
    try:
        result = run_in_vm(command, args.cwd, env, args.timeout, writable_dirs=args.writable,
                           memory_mib=args.memory, cpus=args.cpus)
    except (VmError, ValueError) as ex:
        print(f"uuv-vm: {ex}", file=sys.stderr)
        return 125
    sys.stdout.write(result.stdout)
    sys.stderr.write(result.stderr)
    if args.console:
        sys.stderr.write(result.console)
    print(f"uuv-vm: exit {result.returncode}, boot {result.boot_s:.1f} s, total {result.elapsed_s:.1f} s",
          file=sys.stderr)
    return result.returncode


if __name__ == "__main__":
    sys.exit(main())
