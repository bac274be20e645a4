"""Reading the project's commented CSV logs (controller log, scenario log).

Both formats are: a magic first line naming the format, ``# key: value``
metadata lines, one CSV header line, then rows of floats. A short last line
without its newline is a run killed mid-write and is dropped; any other bad
row raises ConfigError naming the file and the line.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass

import numpy as np

from protocols.errors import ConfigError


@dataclass(frozen=True)
class CsvTable:
    """A log read back: its metadata and one float array per column (``log["name"]``)."""

    path: str
    metadata: tuple[tuple[str, str], ...]
    names: tuple[str, ...]
    data: np.ndarray  # rows x columns

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"{self.path} has no column {name!r}; it has {', '.join(self.names)}") from None

    def meta(self, key: str, default: str = "") -> str:
        return dict(self.metadata).get(key, default)


def starts_with(path: str | os.PathLike, magic: str) -> bool:
    """True if the file's first line is ``magic``."""
    with open(path, encoding="utf-8", errors="replace") as f:
        return f.readline().rstrip("\n") == magic


def read_commented_csv(
    path: str, magic: str, kind: str
) -> tuple[tuple[tuple[str, str], ...], tuple[str, ...], np.ndarray]:
    """(metadata, column names, rows x columns) of a log whose first line is ``magic``; ``kind`` names it in errors."""
    metadata = []
    with open(path, encoding="utf-8") as f:
        if f.readline().rstrip("\n") != magic:
            raise ConfigError(f"{path} is not a {kind}: its first line must be {magic!r}")
        line = f.readline()
        while line.startswith("# "):
            key, _, value = line[2:].rstrip("\n").partition(": ")
            metadata.append((key, value))
            line = f.readline()
        names = tuple(next(csv.reader([line])))
        rows = []
        for number, raw in enumerate(f, start=len(metadata) + 3):
            fields = raw.rstrip("\n").split(",")
            if len(fields) != len(names):
                # a run killed mid-write leaves a short last line: keep what is complete
                if not raw.endswith("\n"):
                    break
                raise ConfigError(f"{path}:{number}: {len(fields)} fields, the header has {len(names)}")
            try:
                rows.append([float(v) for v in fields])
            except ValueError as ex:
                raise ConfigError(f"{path}:{number}: {ex}") from None
    return tuple(metadata), names, np.array(rows, dtype=float).reshape(len(rows), len(names))
