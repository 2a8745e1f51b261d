"""Result files: ``NAME.csv`` (fmpy's CSV layout) and its sidecar ``NAME.meta.json``.

Every CSV the project writes (``torus-fmu simulate``, the scenarios, the co-simulation
runs) goes through :func:`write_result`, and every reader uses :func:`read_result`.

The CSV is what ``fmpy.util.write_csv`` writes and ``fmpy.util.read_csv`` reads: a header
of double-quoted plain column names, ``time`` first, then one row per sample; numbers as
the shortest literal that reads back to the same float. In multi-FMU runs the columns are
qualified ``unit.variable`` (``torus.phi``). Units never go in the header (fmpy's reader
would keep them in the names): they go in the sidecar, a JSON object::

    {"format": "torus_fmu.result/1",
     "model": "RollingTorus",                      # or the system's name
     "parameters": {"r": 0.2, ...},                # multi-FMU: {"torus": {...}, ...}
     "units": {"time": "s", "phi": "rad", ...},    # one entry per CSV column
     "start_values": {...}, "inputs": {...},
     "status": "completed" | "ended_early" | "failed",
     "message": "...",                             # why it ended early or failed
     "end_time": 3.0}                              # the time of the last row

The last row carries the time its values belong to, once: :func:`write_result` refuses a
result whose time column decreases or whose last two rows have the same time (the
signature of a run that ended inside a step and was relabelled with the step start);
:func:`end_row_at` is how a producer fixes that at the source.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "FORMAT",
    "STATUSES",
    "end_row_at",
    "fmu_parameters",
    "fmu_units",
    "jsonable",
    "read_result",
    "sidecar_path",
    "status_of",
    "write_csv",
    "write_result",
]

#: the sidecar's format tag
FORMAT = "torus_fmu.result/1"
#: how a run ended: reached its stop time / stopped early by an event (a fall, a lift-off,
#: a refused step) / could not run (invalid set-up, an FMU error)
STATUSES = ("completed", "ended_early", "failed")

#: co-simulation (``CoSimResult.status``) and FMI words -> sidecar status
_STATUS_WORDS = {"ok": "completed", "completed": "completed", "discard": "ended_early",
                 "ended_early": "ended_early", "error": "failed", "fatal": "failed",
                 "failed": "failed"}


def sidecar_path(csv_path: str | os.PathLike) -> Path:
    """``NAME.meta.json`` beside ``NAME.csv``."""
    p = Path(csv_path)
    return p.with_name(p.stem + ".meta.json") if p.suffix == ".csv" else \
        p.with_name(p.name + ".meta.json")


def status_of(word: str) -> str:
    """A status word of a producer (``"ok"``, ``"discard"``, ``"error"``, ...) as a
    sidecar status (one of :data:`STATUSES`)."""
    try:
        return _STATUS_WORDS[word]
    except KeyError:
        raise ValueError(f"unknown run status {word!r}; expected one of "
                         f"{sorted(_STATUS_WORDS)}") from None


def _literal(x: float) -> str:
    return repr(float(x))


def write_csv(path: str | os.PathLike, data: np.ndarray) -> Path:
    """Write a structured array (``time`` first) in the layout of ``fmpy.util.write_csv``.

    Header of double-quoted column names, then one row per sample with the shortest
    round-trip float literals; ``fmpy.util.read_csv`` reads it back. No sidecar: use
    :func:`write_result` for a result file.
    """
    path = Path(path)
    names = data.dtype.names or ()
    if not names or names[0] != "time":
        raise ValueError(f"the first column must be 'time', got {names[:1]}")
    path.parent.mkdir(parents=True, exist_ok=True)
    table = np.column_stack([np.asarray(data[n], dtype=float) for n in names]) \
        if len(data) else np.empty((0, len(names)))
    with open(path, "w") as f:
        f.write(",".join(f'"{n}"' for n in names) + "\n")
        for row in table.tolist():
            f.write(",".join(map(_literal, row)) + "\n")
    return path


def _check_time(t: np.ndarray) -> None:
    if len(t) and not np.all(np.isfinite(t)):
        raise ValueError("the time column holds a non-finite value")
    if len(t) > 1 and np.any(np.diff(t) < 0.0):
        raise ValueError("the time column decreases")
    if len(t) > 1 and t[-1] == t[-2]:
        raise ValueError(f"the last two rows are both labelled t = {t[-1]!r} s: the last row "
                         "must carry the time its values belong to (see end_row_at)")


def _jsonable(x: Any) -> Any:
    """Plain JSON values: numpy scalars to Python, non-finite floats to strings."""
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return [_jsonable(v) for v in x.tolist()]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else repr(v)
    if x is None or isinstance(x, str):
        return x
    return str(x)


#: plain JSON values of numpy scalars, arrays and non-finite floats (the sidecar's rule)
jsonable = _jsonable


def write_result(csv_path: str | os.PathLike, data: np.ndarray, *, model: str,
                 units: Mapping[str, str] | None = None,
                 parameters: Mapping[str, Any] | None = None,
                 start_values: Mapping[str, Any] | None = None,
                 inputs: Mapping[str, Any] | None = None,
                 status: str = "completed", message: str = "",
                 end_time: float | None = None, **extra: Any) -> Path:
    """Write ``data`` as ``csv_path`` and its sidecar ``NAME.meta.json``; return the CSV path.

    ``units`` maps column names to unit strings (``time`` is ``s``; a column without a
    known unit gets ``""``); ``status`` is one of :data:`STATUSES` or a producer's word
    (``"ok"``, ``"discard"``, ``"error"``); ``end_time`` defaults to the last row's time.
    ``inputs`` describes the inputs (constants, or a text such as ``"table in.csv"``).
    Extra keyword arguments are added to the sidecar as they are (JSON values).
    """
    names = data.dtype.names or ()
    if not names or names[0] != "time":
        raise ValueError(f"the first column must be 'time', got {names[:1]}")
    t = np.asarray(data["time"], dtype=float)
    _check_time(t)
    st = status_of(status)
    if end_time is None:
        end_time = float(t[-1]) if len(t) else None
    unit_of = dict(units or {})
    meta = {
        "format": FORMAT,
        "model": model,
        "parameters": _jsonable(dict(parameters or {})),
        "units": {n: ("s" if n == "time" else str(unit_of.get(n, ""))) for n in names},
        "start_values": _jsonable(dict(start_values or {})),
        "inputs": _jsonable(dict(inputs or {})),
        "status": st,
        "message": message,
        "end_time": _jsonable(end_time),
    }
    meta.update(_jsonable(extra))
    path = write_csv(csv_path, data)
    sidecar_path(path).write_text(json.dumps(meta, indent=1) + "\n")
    return path


def read_result(csv_path: str | os.PathLike) -> tuple[np.ndarray, dict[str, Any]]:
    """``(data, meta)``: the CSV as a structured float array (``time`` first) and its sidecar.

    A CSV without a sidecar (written by another tool) reads with
    ``meta = {"format": None, "units": {}, "status": None, ...}``.
    """
    path = Path(csv_path)
    with open(path) as f:
        header = f.readline().rstrip("\r\n")
    names = [n.strip().strip('"') for n in header.split(",")] if header else []
    if not names or names[0] != "time":
        raise ValueError(f"{path}: the first column must be 'time'")
    rows = np.loadtxt(path, delimiter=",", skiprows=1, dtype=float, ndmin=2)
    if rows.size and rows.shape[1] != len(names):
        raise ValueError(f"{path}: {rows.shape[1]} values per row for {len(names)} columns")
    data = np.empty(rows.shape[0], dtype=[(n, np.float64) for n in names])
    for j, n in enumerate(names):
        data[n] = rows[:, j] if rows.size else []
    side = sidecar_path(path)
    if side.is_file():
        meta = json.loads(side.read_text())
        if meta.get("format") != FORMAT:
            raise ValueError(f"{side}: format {meta.get('format')!r}, expected {FORMAT!r}")
    else:
        meta = {"format": None, "model": None, "parameters": {}, "units": {},
                "start_values": {}, "inputs": {}, "status": None, "message": "",
                "end_time": float(data["time"][-1]) if len(data) else None}
    return data, meta


def end_row_at(data: np.ndarray, end_time: float | None) -> np.ndarray:
    """Fix the last row of a run that ended inside a communication step.

    An importer that stops at an fmi2Discard records the FMU's outputs once more, labelled
    with ``fmi2LastSuccessfulTime`` (fmpy does; pythonfmu 0.7 reports the step's *start*
    there), so the last two rows share a time while the last holds the state at the event.
    With the event time known (``end_time``, from the FMU's message) that row is relabelled
    with it; without it the row is dropped (its time is unknown). Any other array is
    returned unchanged.
    """
    t = data["time"]
    if len(t) < 2 or t[-1] != t[-2]:
        return data
    if end_time is not None and math.isfinite(end_time) and end_time > t[-2]:
        out = data.copy()
        out["time"][-1] = end_time
        return out
    return data[:-1].copy()


# --------------------------------------------------------------- from an FMU's description
def _variables(md: Any) -> Iterable[Any]:
    return md.modelVariables


def fmu_units(md: Any, prefix: str = "") -> dict[str, str]:
    """Variable name (``prefix + name``) -> unit, from an fmpy ``ModelDescription``."""
    out = {}
    for v in _variables(md):
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
        out[prefix + v.name] = unit or ""
    return out


def fmu_parameters(md: Any, start_values: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Every parameter's value for a run: its start value, overridden by ``start_values``."""
    given = dict(start_values or {})
    out: dict[str, Any] = {}
    for v in _variables(md):
        if v.causality != "parameter":
            continue
        value = given.get(v.name, v.start)
        if v.type == "Real" and value is not None:
            value = float(value)
        out[v.name] = value
    return out
