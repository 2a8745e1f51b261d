"""A result CSV as the viewer sees it: the wheel's parameters and its pose over time.

The CSV is any the project writes (``torus-fmu simulate``, every scenario, a co-simulation
run), read with :func:`torus_fmu.cosim.results.read_result`: a ``time`` column, then variable
columns, bare (``phi``) or qualified by the unit in multi-FMU runs (``torus.phi``). The
wheel's parameters come from the result sidecar ``NAME.meta.json`` beside it, else from
the physics core's defaults (the paper's wheel), and ``--param NAME=VALUE`` overrides either.

Everything drawn comes from the physics core: the profile (:mod:`torus_fmu.core.profiles`), the
centre height ``z = -c3(phi)`` and the contact point ``x + Rz(psi) c_h(phi)``
(:class:`torus_fmu.core.dynamics.TorusModel`), the attitude ``R = Rz(psi) Rx(phi) Ry(theta)``
(:func:`torus_fmu.analysis.reference.rotation_matrix`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from torus_fmu.core.dynamics import TorusModel, TorusParameters
from torus_fmu.core.profiles import profile_from_parameters
from torus_fmu.cosim.results import read_result

__all__ = ["POSE", "ResultError", "Run", "default_labels", "load_run", "read_table", "span",
           "wheel_units"]

#: the columns the viewer needs for the pose (per unit)
POSE = ("phi", "theta", "psi", "x", "y")
#: wheel parameters the viewer reads from the sidecar (the rest keep their defaults)
_MODEL_PARAMS = ("r", "rho", "k2", "k4", "m", "Ix", "Iy", "g", "castor_angle")


class ResultError(ValueError):
    """A CSV the viewer cannot draw (missing columns, unknown unit, bad parameters)."""


def read_table(csv: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any] | None]:
    """The CSV's columns by name and its sidecar (``None`` when there is none), read by
    the project's one result reader, :func:`torus_fmu.cosim.results.read_result`."""
    csv = Path(csv)
    if not csv.exists():
        raise ResultError(f"{csv} does not exist")
    try:
        data, meta = read_result(csv)
    except UnicodeDecodeError as err:
        raise ResultError(f"{csv}: not a readable CSV text file ({err})") from None
    except (OSError, ValueError) as err:  # bad header, rows, or sidecar (JSON, format)
        raise ResultError(f"{csv}: cannot read the result: {err}") from None
    if len(data) < 1:
        raise ResultError(f"{csv}: no rows")
    cols = {n: np.asarray(data[n]) for n in data.dtype.names}
    return cols, (meta if meta.get("format") is not None else None)


def wheel_units(names: list[str] | tuple[str, ...]) -> list[str]:
    """The units whose pose columns are all present: ``""`` for bare columns, else the
    prefixes of qualified ``unit.variable`` columns (in column order)."""
    have = set(names)
    found = []
    if all(p in have for p in POSE):
        found.append("")
    for n in names:
        unit, dot, var = n.rpartition(".")
        if dot and var == POSE[0] and unit not in found and all(
                f"{unit}.{p}" in have for p in POSE):
            found.append(unit)
    return found


@dataclass
class Run:
    """The pose history of one wheel: SI arrays on the CSV's own time grid."""

    source: Path
    unit: str
    model: TorusModel
    params: dict[str, float]
    t: np.ndarray
    phi: np.ndarray
    theta: np.ndarray
    psi: np.ndarray
    x: np.ndarray
    y: np.ndarray
    #: further columns of this unit by bare name (speed, F_long, x_contact, ...)
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict[str, Any] | None = None
    param_source: str = "defaults"
    #: the name drawn beside the wheel (``--label``); by default the file's stem and unit
    name: str = ""

    @property
    def label(self) -> str:
        return self.name or (self.source.stem + (f" [{self.unit}]" if self.unit else ""))

    @property
    def status(self) -> str:
        """The sidecar's status (``completed``, ``ended_early``, ``failed``) or ``""``."""
        return str((self.meta or {}).get("status", ""))

    @property
    def message(self) -> str:
        return str((self.meta or {}).get("message", ""))

    def has(self, *names: str) -> bool:
        return all(n in self.extra for n in names)

    def speed(self) -> np.ndarray | None:
        """Forward speed (m/s): the CSV's column, else (7) from the rates, else ``None``."""
        if self.has("speed"):
            return self.extra["speed"]
        if self.has("theta_dot", "psi_dot"):
            return np.array([self.model.speed(p, td, pd) for p, td, pd in
                             zip(self.phi, self.extra["theta_dot"], self.extra["psi_dot"])])
        return None

    def at(self, times: np.ndarray) -> dict[str, np.ndarray]:
        """The pose (and the extra columns) linearly interpolated at ``times``."""
        out = {}
        for name in POSE:
            out[name] = np.interp(times, self.t, getattr(self, name))
        for name, col in self.extra.items():
            out[name] = np.interp(times, self.t, col)
        return out

    def centre(self, phi: float, x: float, y: float) -> np.ndarray:
        """Centre of mass ``(x, y, z = -c3(phi))`` (m, NED) -- the holonomic height."""
        return np.array([x, y, self.model.height(phi)])

    def contact(self, phi: float, psi: float, x: float, y: float) -> np.ndarray:
        """Ground contact point ``x + Rz(psi) c_h(phi)`` (m, NED; z = 0)."""
        xc, yc = self.model.contact_point(x, y, psi, phi)
        return np.array([xc, yc, 0.0])


def _unit_parameters(meta: Mapping[str, Any] | None, unit: str) -> dict[str, float]:
    """The wheel parameters the sidecar records for ``unit`` (flat for one-FMU runs,
    ``{unit: {...}}`` for multi-FMU runs)."""
    if not meta:
        return {}
    params = meta.get("parameters") or {}
    if unit and isinstance(params.get(unit), Mapping):
        params = params[unit]
    elif not unit and any(isinstance(v, Mapping) for v in params.values()):
        nested = [v for v in params.values() if isinstance(v, Mapping) and "r" in v]
        params = nested[0] if len(nested) == 1 else {}
    return {k: float(v) for k, v in params.items()
            if k in _MODEL_PARAMS and isinstance(v, (int, float)) and not isinstance(v, bool)}


def build_model(params: Mapping[str, float]) -> TorusModel:
    """The wheel the parameters describe; missing ones are the physics core's defaults."""
    default = TorusParameters()
    prof = default.profile
    try:
        profile = profile_from_parameters(params.get("r", prof.r), params.get("rho", prof.rho),
                                          params.get("k2", 0.0), params.get("k4", 0.0))
        kw = {k: params[k] for k in ("m", "Ix", "Iy", "g", "castor_angle") if k in params}
        return TorusModel(TorusParameters(profile=profile, **kw))
    except ValueError as err:
        raise ResultError(f"the wheel's parameters are not valid: {err}") from None


def load_run(csv: str | Path, unit: str | None = None,
             params: Mapping[str, float] | None = None) -> Run:
    """Read ``csv`` (and its sidecar) and return the pose history of one wheel.

    ``unit`` picks the wheel in a multi-FMU CSV (``torus`` for ``torus.phi``); by default
    the only one there is. ``params`` (``r``, ``rho``, ``k2``, ``k4``, ``m``, ``g``, ...)
    override the sidecar's. Rows after the first non-finite pose (a shorter run padded
    with NaN beside longer ones) are dropped.
    """
    csv = Path(csv)
    cols, meta = read_table(csv)
    names = list(cols)
    units = wheel_units(names)
    if unit is None:
        if not units:
            missing = ", ".join(POSE)
            raise ResultError(
                f"{csv}: no wheel pose in it: the viewer needs the columns {missing} (bare, "
                f"or qualified like torus.phi); found {', '.join(names[1:9])}"
                + (" ..." if len(names) > 9 else ""))
        if len(units) > 1:
            raise ResultError(f"{csv} holds {len(units)} wheels ({', '.join(units)}): "
                              "choose one with --unit")
        unit = units[0]
    elif unit not in units:
        if unit == "" or any(n.startswith(unit + ".") for n in names):
            need = [f"{unit}.{p}" if unit else p for p in POSE]
            miss = [n for n in need if n not in cols]
            raise ResultError(f"{csv}: unit '{unit}' lacks the pose columns {', '.join(miss)}")
        raise ResultError(f"{csv}: no unit '{unit}' (wheels in it: "
                          f"{', '.join(units) or 'none'})")
    pre = f"{unit}." if unit else ""
    t = cols["time"]
    pose = np.column_stack([cols[pre + p] for p in POSE])
    bad = np.nonzero(~np.all(np.isfinite(pose), axis=1) | ~np.isfinite(t))[0]
    n = int(bad[0]) if len(bad) else len(t)
    if n < 1:
        raise ResultError(f"{csv}: the pose of '{unit or 'the wheel'}' has no finite row")
    if n > 1 and np.any(np.diff(t[:n]) < 0):
        raise ResultError(f"{csv}: time must not decrease")
    extra = {}
    for name, col in cols.items():
        if name != "time" and name.startswith(pre) and "." not in name[len(pre):]:
            bare = name[len(pre):]
            if bare not in POSE:
                extra[bare] = col[:n]
    merged = _unit_parameters(meta, unit)
    source = "sidecar" if merged else "defaults (paper's wheel)"
    if params:
        merged.update(params)
        source += " + --param"
    model = build_model(merged)
    return Run(csv, unit, model, merged, t[:n].copy(),
               *(np.unwrap(pose[:n, i]) if POSE[i] in ("theta", "psi") else pose[:n, i].copy()
                 for i in range(len(POSE))),
               extra=extra, meta=meta, param_source=source)


def frame_times(t0: float, t1: float, fps: float, speed: float) -> np.ndarray:
    """Simulated times of the frames: ``t0 + k speed / fps`` up to ``t1`` (inclusive)."""
    if not (fps > 0 and speed > 0 and math.isfinite(fps) and math.isfinite(speed)):
        raise ResultError("fps and speed must be positive")
    n = int(math.floor((t1 - t0) * fps / speed + 1e-9)) + 1
    return t0 + np.arange(n) * (speed / fps)


def span(runs: Sequence[Run]) -> tuple[float, float]:
    """The one time axis of several runs drawn together: from the earliest first sample
    to the latest last one (a run that ended earlier holds its last pose after it)."""
    return min(float(r.t[0]) for r in runs), max(float(r.t[-1]) for r in runs)


def default_labels(runs: Sequence[Run]) -> list[str]:
    """Each run's label (file stem and unit), with its folder when two would read the
    same (``a/track_closed`` beside ``b/track_closed``)."""
    labels = [r.label for r in runs]
    if len(set(labels)) < len(labels):
        labels = [f"{r.source.parent.name}/{lab}" if labels.count(lab) > 1 else lab
                  for r, lab in zip(runs, labels)]
    return labels
