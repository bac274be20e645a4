"""The pure math modules never import I/O, threads, clocks or link libraries (parsed with ast).

Every module of uuv_autopilot/ and sitl/ (subpackages included) is pure
unless it is on the explicit edge list below. A pure module may import
project modules only if they are free of those imports too (followed
transitively through uuv_autopilot, sitl and protocols). Imports anywhere in
a file count, including lazy imports inside functions.
"""

import ast
import fnmatch
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

FORBIDDEN = frozenset({
    "socket", "socketserver", "select", "selectors", "ssl",  # network I/O
    "threading", "_thread", "concurrent", "multiprocessing", "asyncio", "subprocess", "signal",  # concurrency
    "time",  # clocks
    "pymavlink", "can", "dronecan",  # link libraries
})

# Modules allowed to do I/O, by package: (module-name pattern, why).
EDGE = {
    "uuv_autopilot": (
        ("can_link", "CAN bus adapter (python-can)"),
        ("*link*", "links: GCS UDP, sim link, CAN"),
        ("mavlink*", "MAVLink vocabulary and GCS link"),
        ("loop*", "the real-time main loop"),
        ("main*", "entry points"),
        ("__main__", "entry point"),
        ("autopilot*", "the autopilot process"),
        ("interfaces", "the seams: Protocols of the links the loop drives"),
    ),
    "sitl": (
        ("clock", "wall-clock pacing and lockstep gate"),
        ("esc_node", "DroneCAN ESC nodes on the CAN bus"),
        ("bus_tap", "what the ESC nodes hear of the CAN bus, stamped on the wall clock"),
        ("simlink_sender", "ODOMETRY over UDP"),
        ("json_backend", "ArduPilot SITL's JSON physics interface over UDP"),
        ("truth_log", "writes the truth log to disk"),
        ("*link*", "links"),
        ("main*", "entry points"),
        ("__main__", "entry point"),
        ("loop*", "the plant's real-time loop"),
    ),
}
PROJECT_PACKAGES = ("uuv_autopilot", "sitl", "protocols")


def module_name(path: Path) -> str:
    """Dotted name of a file under ROOT: uuv_autopilot/modes/base.py -> uuv_autopilot.modes.base."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def is_edge(module: str) -> bool:
    """An edge module, or inside one: any name below the package matches an EDGE pattern."""
    package, *rest = module.split(".")
    return any(fnmatch.fnmatchcase(part, pattern) for part in rest for pattern, _ in EDGE.get(package, ()))


def imported_modules(source: str, package: str) -> set[str]:
    """Absolute dotted names of every module a source file imports; package is the file's own package."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1])
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module
            names.add(mod)
            names.update(f"{mod}.{alias.name}" for alias in node.names)
    return names


def project_file(name: str) -> Path | None:
    """The project source file an imported dotted name refers to (longest existing prefix), if any."""
    parts = name.split(".")
    if parts[0] not in PROJECT_PACKAGES:
        return None
    for n in range(len(parts), 0, -1):
        base = ROOT.joinpath(*parts[:n])
        if base.with_suffix(".py").is_file():
            return base.with_suffix(".py")
        if (base / "__init__.py").is_file():
            return base / "__init__.py"
    return None


def own_package(path: Path) -> str:
    name = module_name(path)
    return name if path.name == "__init__.py" else name.rpartition(".")[0]


_IN_PROGRESS: set[Path] = set()


@functools.cache
def forbidden_reach(path: Path) -> tuple[str, ...]:
    """Chains 'pkg.mod -> ... -> forbidden' reachable from a project file."""
    if path in _IN_PROGRESS:  # an import cycle: its members are checked on their own
        return ()
    _IN_PROGRESS.add(path)
    try:
        return tuple(violations(path.read_text(encoding="utf-8"), own_package(path), path))
    finally:
        _IN_PROGRESS.discard(path)


def violations(source: str, package: str, this_file: Path | None = None) -> list[str]:
    """Forbidden imports of a source file, directly or through the project modules it imports."""
    found = []
    for name in sorted(imported_modules(source, package)):
        if name.split(".")[0] in FORBIDDEN:
            found.append(name)
            continue
        path = project_file(name)
        if path is not None and path != this_file:
            found.extend(f"{module_name(path)} -> {chain}" for chain in forbidden_reach(path))
    return sorted(set(found))


def pure_modules():
    for package in EDGE:
        for path in sorted((ROOT / package).rglob("*.py")):
            if not is_edge(module_name(path)):
                yield pytest.param(path, id=str(path.relative_to(ROOT)))


@pytest.mark.parametrize("path", list(pure_modules()))
def test_pure_module_imports_no_io(path):
    bad = violations(path.read_text(encoding="utf-8"), own_package(path), path)
    assert not bad, (
        f"{path.relative_to(ROOT)} is a pure module but imports {', '.join(bad)}; move the I/O to an edge "
        f"module, or if this module is an edge module add it to EDGE in tests/test_purity.py"
    )


def test_core_math_modules_are_checked():
    checked = {str(param.values[0].relative_to(ROOT)) for param in pure_modules()}
    for name in ("attitude", "model", "dynamics", "control", "lyapunov_w", "regressor", "adaptation", "vec"):
        assert f"uuv_autopilot/gnc/{name}.py" in checked
    assert "sitl/physics.py" in checked


@pytest.mark.parametrize(
    "module,edge",
    [("uuv_autopilot.can_link", True), ("uuv_autopilot.gcs_link", True), ("sitl.main", True),
     ("uuv_autopilot.gnc.control", False), ("uuv_autopilot.modes.base", False), ("sitl.physics", False)],
)
def test_edge_list_is_what_it_says(module, edge):
    assert is_edge(module) is edge


@pytest.mark.parametrize(
    "source",
    [
        "import socket",
        "import time as t",
        "from time import monotonic",
        "import can.interfaces.virtual",
        "from pymavlink import mavutil",
        "def f():\n    import threading\n",
        "from asyncio import sleep",
        "import subprocess",
        "from concurrent.futures import ThreadPoolExecutor",
        "import multiprocessing",
        "import selectors",
        "import dronecan",
        "from uuv_autopilot import can_link",
        "from . import can_link",
        "from protocols.simlink import encode_odometry",  # pymavlink one module away
    ],
)
def test_checker_flags_forbidden_imports(source):
    assert violations(source, "uuv_autopilot")


@pytest.mark.parametrize(
    "source",
    ["import math", "import numpy as np", "from scipy.linalg import expm", "import canopen_math",
     "from uuv_autopilot.gnc.model import Model", "from dataclasses import dataclass", "import timeit_like",
     "from uuv_autopilot.mavlink_messages import ParamSet", "from .model import Model"],
)
def test_checker_accepts_pure_imports(source):
    assert not violations(source, "uuv_autopilot")
