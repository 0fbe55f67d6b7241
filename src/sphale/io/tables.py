"""Time-series CSV files (history.csv, probes.csv, gauges.csv): written by appending rows,
cut back to a row count when a run resumes, read back as columns.

A file is one header line of column names, then one line per sample, floats written as
``repr`` (the shortest text that reads back to the same double), so that a resumed run's
file is byte for byte the one of the run that never stopped.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np


def format_row(values) -> str:
    """One CSV line: ints as ints, floats as their repr (``nan`` for NaN)."""
    return ",".join(str(v) if isinstance(v, (int, np.integer)) else repr(float(v)) for v in values) + "\n"


def start_table(path: str | Path, columns: list[str]) -> None:
    """A new file holding only the header (an earlier file there is replaced)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(",".join(columns) + "\n")
    os.replace(tmp, path)


def append_rows(path: str | Path, lines: list[str]) -> None:
    """Append formatted lines (:func:`format_row`) and flush them to the disk."""
    if not lines:
        return
    with open(path, "a") as f:
        f.write("".join(lines))
        f.flush()
        os.fsync(f.fileno())


def truncate_rows(path: str | Path, columns: list[str], n_rows: int) -> int:
    """Keep the header and the first ``n_rows`` rows (those a checkpoint has seen): the rows a run
    wrote after its last checkpoint are written again by the resumed run. A file whose header is
    the first of ``columns`` (written by an earlier version, before columns were added at the end)
    keeps its rows, NaN in the new columns; a missing file or one with another header starts
    afresh. Returns the rows kept."""
    path = Path(path)
    header = ",".join(columns)
    try:
        lines = path.read_text().splitlines(keepends=True)
    except FileNotFoundError:
        lines = []
    old = lines[0].rstrip("\n").split(",") if lines else []
    if not old or old != columns[:len(old)]:
        start_table(path, columns)
        return 0
    body = [ln for ln in lines[1: 1 + n_rows] if ln.endswith("\n")]  # a torn last line is dropped
    if len(old) < len(columns):  # a file of an earlier version, without the newer last columns: nan there
        pad = ",nan" * (len(columns) - len(old))
        body = [ln[:-1] + pad + "\n" for ln in body]
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(header + "\n" + "".join(body))
    os.replace(tmp, path)
    return len(body)


def read_table(path: str | Path) -> dict[str, np.ndarray] | None:
    """Column name -> float array (``None`` if the file is absent; empty arrays if it has only
    its header)."""
    path = Path(path)
    if not path.is_file():
        return None
    lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
    if not lines:
        return None
    names = lines[0].split(",")
    rows = [ln.split(",") for ln in lines[1:]]
    rows = [r for r in rows if len(r) == len(names)]  # a torn last line (a run killed mid-write)
    data = np.array([[float(v) for v in r] for r in rows], dtype=float).reshape(len(rows), len(names))
    return {name: data[:, k].copy() for k, name in enumerate(names)}
