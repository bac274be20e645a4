"""MAVLink 2 signing rules both ends of a GCS link share: the key file and the timestamp (stdlib only).

Key file
    The secret key of the link, as ``uuv-autopilot --signing-key FILE`` and
    ``uuv-gcs --signing-key FILE`` read it and SETUP_SIGNING persists it: 32
    raw bytes, or 64 hex digits (either case; surrounding whitespace, such as
    a trailing newline, ignored).
Timestamp
    The signature's 48-bit timestamp counts 10 us units since 2015-01-01
    00:00:00 UTC (:data:`SIGNING_EPOCH_UNIX_S`). A sender keeps its outgoing
    timestamp at least the wall clock's (:func:`signing_timestamp_now`) and
    strictly increasing per packet.
"""

from __future__ import annotations

from pathlib import Path

from protocols.errors import ConfigError

KEY_BYTES = 32
SIGNING_EPOCH_UNIX_S = 1420070400  # 2015-01-01, the MAVLink signing timestamp epoch
TIMESTAMP_UNITS_PER_S = 100_000  # 10 us


def signing_timestamp_now(unix_s: float) -> int:
    """MAVLink signing timestamp (10 us units since 2015-01-01) of a wall-clock time."""
    return max(0, int((unix_s - SIGNING_EPOCH_UNIX_S) * TIMESTAMP_UNITS_PER_S))


def read_key_file(path: Path | str) -> bytes:
    """A signing key file: 32 raw bytes, or 64 hex digits (whitespace ignored); ConfigError otherwise."""
    try:
        data = Path(path).read_bytes()
    except OSError as ex:
        raise ConfigError(f"cannot read signing key file {path}: {ex}") from ex
    if len(data) == KEY_BYTES:
        return data
    text = data.decode("ascii", errors="replace").strip()
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES:
        raise ConfigError(
            f"signing key file {path} must hold 32 raw bytes or 64 hex digits, it holds {len(data)} bytes")
    return key

