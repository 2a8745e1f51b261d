"""The result table of a sweep, written incrementally so that a sweep can resume.

One tidy table, one row per case: ``case`` (its position in the sweep), ``case_key``
(:func:`torus_fmu.cosim.sweep.cases.case_key`), the case's inputs, the scenario's metrics,
``status`` (``"ok"`` or ``"failed"``), ``message`` (why it failed), ``wall_s`` and ``cpu_s``
(the case's own wall-clock and CPU time in its worker) and ``worker`` (``host:pid``).

Layout on disk, for ``DIR/NAME.parquet``:

* while a sweep runs, finished rows are flushed every ``flush_every`` seconds (and at
  every stop, error or interrupt) as small Parquet files in ``DIR/NAME.parquet.parts/``,
  each written to a temporary name and renamed into place, so a part is either whole or
  absent -- a sweep killed at any instant loses at most the rows of its last interval,
  and those cases simply run again on ``--resume``;
* when the sweep stops (finished or interrupted), the parts and the previous table are
  merged into ``DIR/NAME.parquet`` (again through a rename) and the parts removed.

:func:`read_table` reads the table and any parts left by a killed run, one row per case
key (the first one written wins).
"""

from __future__ import annotations

import os
import shutil
import time
import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = ["ResultStore", "read_table", "rows_table"]

#: columns every row has, in this order, before the inputs and metrics
FRONT = ("case", "case_key")
#: columns every row has after the inputs and metrics
BACK = ("status", "message", "wall_s", "cpu_s", "worker")


def _parts_dir(path: Path) -> Path:
    return path.with_name(path.name + ".parts")


def rows_table(rows: list[Mapping[str, Any]]) -> Any:
    """The rows as a table (a pandas DataFrame), its columns in the store's order."""
    import pandas as pd

    df = pd.DataFrame.from_records(list(rows))
    return _ordered(df)


def _ordered(df: Any) -> Any:
    cols = [c for c in FRONT if c in df.columns]
    cols += [c for c in df.columns if c not in FRONT and c not in BACK]
    cols += [c for c in BACK if c in df.columns]
    return df[cols]


def _write_parquet(df: Any, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    df.to_parquet(tmp, index=False)
    os.replace(tmp, path)


def read_table(path: str | os.PathLike) -> Any:
    """The sweep table at ``path`` (``NAME.parquet``) merged with leftover parts.

    Returns a :class:`pandas.DataFrame` sorted by ``case`` with one row per case key;
    an empty frame when nothing has been written yet.
    """
    import pandas as pd

    path = Path(path)
    frames = []
    if path.is_file():
        frames.append(pd.read_parquet(path))
    parts = _parts_dir(path)
    if parts.is_dir():
        for p in sorted(parts.glob("part-*.parquet")):
            frames.append(pd.read_parquet(p))
    frames = [f for f in frames if len(f)]
    if not frames:
        return pd.DataFrame(columns=list(FRONT + BACK))
    df = pd.concat(frames, ignore_index=True, sort=False)
    df = df.drop_duplicates("case_key", keep="first")
    return _ordered(df.sort_values("case", kind="stable").reset_index(drop=True))


class ResultStore:
    """Incremental writer of a sweep table (see the module docstring).

    ``resume=False`` removes an earlier table and its parts; ``resume=True`` keeps them
    and :attr:`done` holds the keys of the cases already recorded.
    """

    def __init__(self, path: str | os.PathLike, resume: bool = False, csv: bool = False,
                 flush_every: float = 2.0) -> None:
        self.path = Path(path)
        self.parts = _parts_dir(self.path)
        self.csv = bool(csv)
        self.flush_every = float(flush_every)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if not resume:
            if self.path.exists():
                self.path.unlink()
            shutil.rmtree(self.parts, ignore_errors=True)
        self.parts.mkdir(exist_ok=True)
        self.done: set[str] = set()
        if resume:  # (a fresh table needs no pandas until its first rows are written)
            previous = read_table(self.path)
            self.done = set(previous["case_key"]) if len(previous) else set()
        self.n_previous = len(self.done)
        self._buffer: list[dict[str, Any]] = []
        self._last_flush = time.monotonic()

    def add(self, row: Mapping[str, Any]) -> bool:
        """Record one finished case; False (and nothing written) if its key is recorded."""
        key = row["case_key"]
        if key in self.done:
            return False
        self.done.add(key)
        self._buffer.append(dict(row))
        if time.monotonic() - self._last_flush >= self.flush_every:
            self.flush()
        return True

    def flush(self) -> None:
        """Write the buffered rows as one new part file."""
        self._last_flush = time.monotonic()
        if not self._buffer:
            return
        rows, self._buffer = self._buffer, []
        _write_parquet(rows_table(rows), self.parts / f"part-{time.time_ns():020d}-"
                       f"{uuid.uuid4().hex[:8]}.parquet")

    def finalize(self) -> Any:
        """Flush, merge everything into ``NAME.parquet`` (and ``NAME.csv`` if asked),
        remove the parts; return the whole table."""
        self.flush()
        df = read_table(self.path)
        _write_parquet(df, self.path)
        if self.csv:
            tmp = self.path.with_name(f".{self.path.stem}.csv.tmp")
            df.to_csv(tmp, index=False)
            os.replace(tmp, self.path.with_suffix(".csv"))
        shutil.rmtree(self.parts, ignore_errors=True)
        return df
