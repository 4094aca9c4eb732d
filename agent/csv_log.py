"""A training run's per-episode CSV files (``episodes.csv``, ``values.csv``): one header, one row per
record, line-buffered so a crash loses at most the row being written.

A log is reopened on resume with the rows that the checkpoint still vouches for; :func:`read_rows` reads one
back with the file's own columns checked, and names the file and line of a malformed row.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Iterable
from dataclasses import astuple
from pathlib import Path
from typing import TypeVar

Row = TypeVar("Row")


def cell(value: object) -> str:
    """A CSV cell: floats to 6 significant digits, NaN (e.g. no loss yet) as an empty cell."""
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.6g}"
    return str(value)


class CsvLog:
    """Writes ``columns`` and then ``kept`` (dataclass records) to ``path``, replacing what was there."""

    def __init__(self, path: Path, columns: list[str], kept: Iterable = ()) -> None:
        self.path = Path(path)
        self._file = open(self.path, "w", newline="", buffering=1)
        self._writer = csv.writer(self._file)
        self._writer.writerow(columns)
        for record in kept:
            self.write(record)
        self._file.flush()

    def write(self, record) -> None:
        self._writer.writerow([cell(v) for v in astuple(record)])

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def read_rows(path: Path, columns: list[str], parse: Callable[[dict[str, str]], Row], kind: str) -> list[Row]:
    """Each row of ``path`` through ``parse``; ValueError naming the file if its columns are not ``columns``
    (it is not ``kind``) or a row does not parse."""
    path = Path(path)
    out = []
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames != columns:
            raise ValueError(f"{path}: not {kind} (columns {reader.fieldnames})")
        for line, row in enumerate(reader, start=2):
            try:
                out.append(parse(row))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{path}:{line}: malformed row of {kind} ({exc})") from None
    return out
