"""Crash-safe replacement of a small file: the parameters, the stored mission, the signing key, mission files.

:func:`atomic_write` writes the new bytes to ``NAME.tmp`` beside the file,
fsyncs it, renames it over the file (``os.replace``, atomic on POSIX) and
fsyncs the directory, so a crash or kill at any moment leaves the old file
or the new one, never a mix, and the new one survives a power cut once the
call returned. A ``.tmp`` left by an interrupted write is simply overwritten
by the next one.

The autopilot's own state files (parameters, stored mission) are ASCII lines
under a header, closed by a ``# crc32 <8 hex digits>`` line over everything
above it (:func:`with_crc_trailer`), so a file damaged outside the atomic
write is recognised (:func:`checked_lines`) instead of half read.
"""

from __future__ import annotations

import os
import zlib
from pathlib import Path

from protocols.errors import ConfigError

_TRAILER = b"# crc32 "


def atomic_write(path: Path | str, data: bytes) -> None:
    """Replace path by data so that a crash at any moment leaves the old or the new file."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def with_crc_trailer(lines: list[str]) -> bytes:
    """The file's bytes: lines (the header first) and the CRC-32 trailer over them."""
    body = ("\n".join(lines) + "\n").encode("ascii")
    return body + _TRAILER + f"{zlib.crc32(body):08x}\n".encode("ascii")


def checked_lines(data: bytes, *, path: Path | str, what: str, header: str, fix: str) -> list[str]:
    """The lines after the header of a file written by with_crc_trailer; ConfigError naming the file, what is
    wrong and ``fix`` if the trailer is missing or wrong or the header is not ``header``."""
    body, sep, trailer = data.rpartition(_TRAILER)
    try:
        crc_ok = bool(sep) and trailer.endswith(b"\n") and int(trailer.strip(), 16) == zlib.crc32(body)
    except ValueError:
        crc_ok = False
    if not crc_ok:
        raise ConfigError(f"{what} {path} is corrupt (CRC trailer missing or wrong): {fix}")
    lines = body.decode("ascii", errors="replace").splitlines()
    if not lines or lines[0] != header:
        raise ConfigError(f"{what} {path} lacks the header {header!r}: {fix}")
    return lines[1:]
