"""Tracking a planned manoeuvre through the FMUs: RollingTorus + ManoeuvreController in
closed loop, and the same plan replayed open loop (its torques alone), through the
:class:`~torus_fmu.cosim.master.Master`; what the runs hold (``torus-fmu track``).

The plant starts at the plan's initial state with the roll offset ``disturbance`` (deg,
as the scenarios take it) and the parameters ``params`` (the plant may differ from the
wheel the plan and its gains were designed for). The closed loop records the controller's
``<state>_plan`` outputs beside the plant's states; the open-loop run gets the same
columns from the plan file (linear between its points, the last value after its end),
with the plan's torques held over its intervals and zero after its end (the steady turn
a plan ends in needs no torque: (6) at ``phi_dot = 0``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from torus_fmu.core.tracking_law import STATES, TrackingPlan, load_plan

from .master import CoSimResult, Master, Unit, connect_by_name, find_fmu

__all__ = ["PLANT_PARAMETERS", "PLANT_TOL_DEG", "TRACK_STEP", "TrackResult", "measure",
           "plant_study", "run_tracking", "start_values", "write_tracking_ssp"]

#: the communication step of the tracking runs (s)
TRACK_STEP = 0.005
#: from this time on (s) the roll must follow the plan (issue 34)
ROLL_FROM = 1.0
#: the plant's recorded states, and its torques
_RECORD = ("phi", "theta", "psi", "x", "y", "phi_dot", "theta_dot", "psi_dot", "speed",
           "tau_drive", "tau_steer", "mu_required")


def start_values(plan: TrackingPlan, disturbance_deg: float = 0.0,
                 params: Mapping[str, float] | None = None) -> dict[str, float]:
    """RollingTorus start values: the plan's initial state, the roll offset by
    ``disturbance_deg``, and ``params``."""
    y0 = list(plan.states[0])
    y0[0] += math.radians(disturbance_deg)
    return {**{f"{s}_start": float(v) for s, v in zip(STATES, y0)},
            **{k: float(v) for k, v in (params or {}).items()}}


@dataclass
class TrackResult:
    """The two runs of a tracking study, as structured arrays with the same columns
    (``time``, the plant's states and torques, ``<state>_plan``)."""

    plan: TrackingPlan
    closed: np.ndarray
    open: np.ndarray
    closed_run: CoSimResult
    open_run: CoSimResult

    def write(self, out_dir: str | os.PathLike, name: str) -> tuple[Path, Path]:
        """``DIR/NAME_closed.csv`` and ``DIR/NAME_open.csv`` with their sidecars."""
        from . import results

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        paths = []
        for kind, data, run in (("closed", self.closed, self.closed_run),
                                ("open", self.open, self.open_run)):
            units = {c: u for c, u in (run.meta.get("units") or {}).items()}
            units = {c.split(".", 1)[-1]: u for c, u in units.items()}
            units.update({f"{s}_plan": units.get(s, "") for s in STATES})
            end = run.end
            paths.append(results.write_result(
                out / f"{name}_{kind}.csv", data, model=f"RollingTorus ({kind} loop)",
                units=units, parameters=run.meta.get("parameters"),
                start_values=run.meta.get("start_values"),
                inputs=run.meta.get("inputs"), status=end.status, message=end.cause,
                end_time=end.end_time, engine=run.engine))
        return paths[0], paths[1]


def _columns(run: CoSimResult, plan_cols: Mapping[str, np.ndarray]) -> np.ndarray:
    names = ["time", *_RECORD, *(f"{s}_plan" for s in STATES)]
    n = len(run.data)
    out = np.zeros(n, dtype=[(c, "f8") for c in names])
    out["time"] = run.time
    for c in _RECORD:
        out[c] = run[f"torus.{c}"]
    for s in STATES:
        out[f"{s}_plan"] = plan_cols[s][:n]
    return out


def run_tracking(plan_file: str | os.PathLike, controller_fmu: str | os.PathLike,
                 fmu_dir: str | os.PathLike, stop_time: float = 6.0,
                 disturbance: float = 0.0, params: Mapping[str, float] | None = None,
                 step_size: float = TRACK_STEP) -> TrackResult:
    """The closed loop (RollingTorus of ``fmu_dir`` + the ManoeuvreController
    ``controller_fmu``, which carries ``plan_file``) and the open-loop replay of the
    plan, both through the master at ``step_size`` to ``stop_time``."""
    plan = load_plan(plan_file)
    torus_path = find_fmu(fmu_dir, "RollingTorus")
    start = start_values(plan, disturbance, params)
    torus = Unit("torus", torus_path, start)
    ctrl = Unit("controller", Path(controller_fmu), {})
    conns = connect_by_name(torus, ctrl)
    record = [f"torus.{c}" for c in _RECORD] + [f"controller.{s}_plan" for s in STATES]
    with Master([torus, ctrl], conns, step_size) as m:
        closed = m.simulate(stop_time, record=record)
    T = plan.horizon

    def torque(i: int):
        return lambda t: plan.torque_at(t)[i] if T - t > 1e-9 * max(1.0, T) else 0.0

    with Master([Unit("torus", torus_path, start)], [], step_size) as m:
        opened = m.simulate(stop_time, inputs={"torus.tau_drive": torque(0),
                                               "torus.tau_steer": torque(1)},
                            record=[f"torus.{c}" for c in _RECORD])
    closed_plan = {s: closed[f"controller.{s}_plan"] for s in STATES}
    t_open = opened.time
    rows = np.array([plan.state_at(float(t)) for t in t_open])
    open_plan = {s: rows[:, i] for i, s in enumerate(STATES)}
    return TrackResult(plan, _columns(closed, closed_plan), _columns(opened, open_plan),
                       closed, opened)


def write_tracking_ssp(path: str | os.PathLike, plan_file: str | os.PathLike,
                       controller_fmu: str | os.PathLike, fmu_dir: str | os.PathLike,
                       stop_time: float = 6.0, disturbance: float = 0.0,
                       params: Mapping[str, float] | None = None,
                       step_size: float = TRACK_STEP) -> Path:
    """The closed loop as a self-contained SSP 1.0 file (both FMUs, the connections by
    name, the plant's start state and parameters, the experiment): it runs unchanged in
    libcosim, fmpy.ssp and the master (:mod:`torus_fmu.cosim.engines`)."""
    from .ssp import write_ssp

    plan = load_plan(plan_file)
    torus = Unit("torus", find_fmu(fmu_dir, "RollingTorus"),
                 start_values(plan, disturbance, params))
    ctrl = Unit("controller", Path(controller_fmu), {})
    return write_ssp(path, [torus, ctrl], connect_by_name(torus, ctrl), step_size,
                     stop_time=stop_time, system_name="TrackedManoeuvre",
                     description=f"RollingTorus + ManoeuvreController: the plan {plan.name!r} "
                     f"tracked, the start {disturbance:g} deg off its roll",
                     outputs=["controller.phi_plan"])


def measure(data: np.ndarray, plan: TrackingPlan, roll_from: float = ROLL_FROM
            ) -> dict[str, Any]:
    """What a run holds: the largest roll deviation from the plan (deg) from
    ``roll_from`` on and over the plan's horizon after ``roll_from``, after the plan
    (the turn held), the lateral and heading deviations at the plan's end, and how far
    the run got."""
    t = data["time"]
    dphi = np.degrees(np.abs(data["phi"] - data["phi_plan"]))
    T = plan.horizon
    at_end = int(np.argmin(np.abs(t - T)))
    late = t >= roll_from - 1e-9
    after = t >= T - 1e-9

    def worst(mask: np.ndarray) -> float | None:
        return float(np.max(dphi[mask])) if np.any(mask) else None

    cos_p, sin_p = np.cos(data["psi_plan"]), np.sin(data["psi_plan"])
    dx, dy = data["x"] - data["x_plan"], data["y"] - data["y_plan"]
    return {
        "end_time": float(t[-1]),
        "roll_error_max_deg": float(np.max(dphi)),
        "roll_error_from_deg": worst(late),
        "roll_from_s": roll_from,
        "roll_error_after_plan_deg": worst(after),
        "roll_error_at_end_deg": float(dphi[-1]),
        "plan_end_s": T,
        "reached_plan_end": bool(t[-1] >= T - 1e-9),
        # lateral: across the planned heading; y: the east position (the lane change's)
        "lateral_error_at_plan_end_m": float(-sin_p[at_end] * dx[at_end]
                                             + cos_p[at_end] * dy[at_end]),
        "y_error_at_plan_end_m": float(dy[at_end]),
        "heading_error_at_plan_end_deg": float(np.degrees(
            data["psi"][at_end] - data["psi_plan"][at_end])),
        "speed_at_end_m_s": float(data["speed"][-1]),
        "tau_max_abs_N_m": float(np.max(np.abs(np.concatenate(
            [data["tau_drive"], data["tau_steer"]])))),
    }


#: the plant parameters a plant study varies (RollingTorus's names)
PLANT_PARAMETERS = ("m", "Ix", "Iy", "r", "rho")
#: a plant study's plant tracks the plan when its roll stays within this of the plan (deg)
PLANT_TOL_DEG = 0.5


def plant_study(plan_file: str | os.PathLike, controller_fmu: str | os.PathLike,
                fmu_dir: str | os.PathLike, n: int, seed: int = 0, spread: float = 0.1,
                stop_time: float = 6.0, step_size: float = TRACK_STEP,
                tol_deg: float = PLANT_TOL_DEG, progress=None) -> dict[str, Any]:
    """The plan tracked on ``n`` plants whose :data:`PLANT_PARAMETERS` each differ by a
    factor in ``1 +- spread`` from the plan's wheel (a Latin hypercube, scipy's, of
    ``seed``), no start disturbance: per plant the largest roll deviation from the plan
    over the whole run (and the lateral deviation at the plan's end); tracked when the run
    reached ``stop_time`` with the roll within ``tol_deg``. Returns ``rows`` (the factors,
    the deviations, how the run ended) and
    the summary (``tracked``, ``p_tracked``, the ``worst`` plant)."""
    import time as _time

    from scipy.stats import qmc

    plan = load_plan(plan_file)
    torus_path = find_fmu(fmu_dir, "RollingTorus")
    start = start_values(plan, 0.0)
    torus = Unit("torus", torus_path, start)
    ctrl = Unit("controller", Path(controller_fmu), {})
    factors = qmc.scale(qmc.LatinHypercube(d=len(PLANT_PARAMETERS), seed=seed).random(n),
                        [1.0 - spread] * len(PLANT_PARAMETERS),
                        [1.0 + spread] * len(PLANT_PARAMETERS))
    rows = []
    wall = _time.perf_counter()
    record = ["torus.phi", "torus.x", "torus.y", "controller.phi_plan",
              "controller.x_plan", "controller.y_plan", "controller.psi_plan"]
    with Master([torus, ctrl], connect_by_name(torus, ctrl), step_size,
                reuse_instances=True) as m:
        for i, f in enumerate(factors):
            params = {p: float(plan.wheel[p] * k) for p, k in zip(PLANT_PARAMETERS, f)}
            run = m.simulate(stop_time, record=record, start_values={"torus": params})
            err = float(np.degrees(np.max(np.abs(run["torus.phi"]
                                                 - run["controller.phi_plan"]))))
            t = run.time
            j = int(np.argmin(np.abs(t - plan.horizon)))
            psi_p = run["controller.psi_plan"][j]
            lateral = float(-np.sin(psi_p) * (run["torus.x"][j] - run["controller.x_plan"][j])
                            + np.cos(psi_p) * (run["torus.y"][j] - run["controller.y_plan"][j]))
            rows.append({**{f"{p}_factor": float(k) for p, k in zip(PLANT_PARAMETERS, f)},
                         "roll_error_max_deg": err, "lateral_error_at_plan_end_m": lateral,
                         "end_time": float(t[-1]),
                         "status": run.status,
                         "tracked": bool(run.ok and err <= tol_deg)})
            if progress is not None:
                progress(i + 1, n)
    worst = max(rows, key=lambda r: (not r["status"] == "ok", r["roll_error_max_deg"]))
    tracked = sum(r["tracked"] for r in rows)
    return {"plants": n, "seed": seed, "spread": spread, "tol_deg": tol_deg,
            "parameters": list(PLANT_PARAMETERS), "tracked": tracked,
            "p_tracked": tracked / n if n else None, "worst": worst,
            "wall_time_s": _time.perf_counter() - wall, "rows": rows}
