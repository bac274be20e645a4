"""Pieces of uuv-bench's stack section: where a lockstep tick's time goes, and a baseline revision to race.

- Per-tick budget: uuv-plant logs its phases at exit (sitl.tick_budget: wait,
  physics, send, publish); uuv-autopilot logs its task table at exit (runs and
  mean time of every task). Both are read back from the processes' stderr and
  put per control tick.
- ``uuv-bench --against REV``: REV's source tree, checked out by git into a
  temporary worktree, runs the same lockstep stack in the same uuv-bench run,
  alternating with this tree's, so a ratio of the two does not compare two
  states of this shared machine. REV runs on its own default bus (dronecan_mcast
  where it has it, else python-can's udp_multicast, the bus before it existed).
"""

from __future__ import annotations

import re
import subprocess
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

_PLANT = re.compile(r"lockstep tick budget over (\d+) ticks \(us per tick\): (.*) total=(\d+)")
_TASK = re.compile(r"^(\w+)\s+runs=(\d+) mean_us=(\d+) ")


def plant_budget(stderr: str) -> dict[str, float] | None:
    """The plant's last reported budget: phase -> us per tick (and ``total``); None if it reported none."""
    found = _PLANT.findall(stderr)
    if not found:
        return None
    _, phases, total = found[-1]
    out = {name: float(value) for name, _, value in (p.partition("=") for p in phases.split())}
    out["total"] = float(total)
    return out


def autopilot_budget(stderr: str) -> dict[str, float] | None:
    """The autopilot's task table at exit: task -> us per control tick (its total over the controller's runs)."""
    rows = {m.group(1): (int(m.group(2)), float(m.group(3)))
            for m in (_TASK.match(line.split("] ", 1)[-1].strip()) for line in stderr.splitlines()) if m}
    ticks = rows.get("controller", (0, 0.0))[0]
    if not ticks:
        return None
    return {name: runs * mean_us / ticks for name, (runs, mean_us) in rows.items()}


def default_bus(tree: Path) -> str:
    return "dronecan_mcast" if (tree / "protocols" / "dronecan_mcast.py").exists() else "udp_multicast"


@contextmanager
def revision_tree(rev: str) -> Iterator[Path]:
    """A detached git worktree of ``rev`` of this repository, removed afterwards."""
    with tempfile.TemporaryDirectory(prefix="uuv-bench-rev-") as tmp:
        tree = Path(tmp) / "tree"
        try:
            subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(tree), rev],
                           check=True, capture_output=True, text=True)
        except (OSError, subprocess.CalledProcessError) as ex:
            why = getattr(ex, "stderr", None) or str(ex)
            raise SystemExit(f"uuv-bench: --against {rev}: git cannot check it out: {why.strip()}") from None
        try:
            yield tree
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)],
                           check=False, capture_output=True)
