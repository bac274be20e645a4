"""Which mission command comes next, DO_JUMP included (AP_Mission::get_next_cmd, pure).

From a start index, the next command is the first item that is not a DO_JUMP,
following jumps: a DO_JUMP to seq `param1` repeats `param2` times (-1 for
ever), then the search passes on. Only the navigation slot counts a jump as
run (``count_jumps``): the do slot looks ahead through the same jumps without
using them up. As in AP_Mission, a jump to seq 0 (home) or past the end ends
the mission, at most 64 jumps are followed in one search, and a search that
meets the same jump twice without counting ends too (it could never finish).
"""

from __future__ import annotations

from protocols.mission import MissionCmd
from uuv_autopilot.mission.items import MissionItem

MAX_JUMPS_PER_SEARCH = 64
REPEAT_FOREVER = -1


class Sequencer:
    """The command order of one mission, with the run count of each DO_JUMP."""

    def __init__(self, items: tuple[MissionItem, ...]) -> None:
        self.items = items
        self._jumps_run: dict[int, int] = {}

    def reset_jumps(self) -> None:
        """Every DO_JUMP unused again (a mission restarted from its first item)."""
        self._jumps_run.clear()

    def jumps_run(self, seq: int) -> int:
        return self._jumps_run.get(seq, 0)

    def next_command(self, start: int, *, count_jumps: bool) -> MissionItem | None:
        """The first command at or after seq start, jumps followed; None at the end of the mission."""
        index = start
        first_jump: int | None = None
        jumps_left = MAX_JUMPS_PER_SEARCH
        while index < len(self.items):
            item = self.items[index]
            if item.command != MissionCmd.DO_JUMP:
                return item
            jumps_left -= 1
            target, repeat = int(item.param1), int(item.param2)
            if jumps_left < 0 or target <= 0 or target >= len(self.items):
                return None
            if not count_jumps and first_jump == index:
                return None
            if first_jump is None:
                first_jump = index
            if repeat == REPEAT_FOREVER:
                index = target
            elif self.jumps_run(index) < repeat:
                if count_jumps:
                    self._jumps_run[index] = self.jumps_run(index) + 1
                index = target
            else:
                index += 1
        return None
