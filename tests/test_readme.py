"""The README's reference tables against the code they describe."""

import re
from pathlib import Path

from uuv_autopilot.params import PARAM_DEFS

README = Path(__file__).resolve().parents[1] / "README.md"
ROW = re.compile(r"^\| `([A-Z0-9_]+)` \| (.*?) \| (.*?) \| (.*?) \| (.*) \|$")
OPEN_ENDED = 1e9  # an integer bitmask's range is shown as "lo .."


def _readme_parameter_rows() -> dict[str, tuple[str, ...]]:
    rows = {}
    for line in README.read_text(encoding="utf-8").splitlines():
        m = ROW.match(line)
        if m:
            rows[m[1]] = m.groups()[1:]
    return rows


def _expected_row(d) -> tuple[str, ...]:
    span = f"{d.min:g} .." if d.max >= OPEN_ENDED else f"{d.min:g} .. {d.max:g}"
    return f"{d.default:g}", span, d.units, d.description.replace("|", "\\|")


def test_readme_parameter_table_matches_the_definitions_row_by_row():
    rows = _readme_parameter_rows()
    expected = {d.name: _expected_row(d) for d in PARAM_DEFS if d.name in rows}
    stale = {name: (rows[name], row) for name, row in expected.items() if rows[name] != row}
    assert not stale, f"README rows (as written, as defined): {stale}"


def test_readme_lists_every_parameter_with_the_stream_groups_of_link_0_only():
    rows = _readme_parameter_rows()
    defined = {d.name for d in PARAM_DEFS}
    assert set(rows) <= defined, f"README names parameters that do not exist: {sorted(set(rows) - defined)}"
    missing = sorted(n for n in defined - set(rows) if not re.match(r"SR[1-9]_", n))
    assert not missing, f"parameters missing from the README table: {missing}"
