"""The SteeringController's gain schedule as data for the native FMU's resources.

The schedule is designed in Python at build time (the packaged one,
:func:`torus_fmu.core.control_law.packaged_schedule`, for the paper's wheel, or
:func:`torus_fmu.core.control_design.design_schedule` with the packaged grids and weights for
another wheel) and written as plain text that the C
run-time law (``c/SteeringController/model.c``) reads at initialization: one line per
array, ``<label> <count> <values...>``, every value with 17 significant digits (read back
exactly by ``strtod``).
"""

from __future__ import annotations

from collections.abc import Mapping

from torus_fmu.core.control_law import SCHEDULE_FORMAT, GainSchedule

__all__ = ["WHEEL_ORDER", "schedule_data", "schedule_resource"]

#: order of the wheel parameters in the resource (names as in RollingTorus)
WHEEL_ORDER = ("r", "rho", "m", "Ix", "Iy", "g", "castor_angle")


def schedule_data(wheel: Mapping[str, float] | None = None) -> dict:
    """The schedule dict for ``wheel`` (None or the packaged wheel: the packaged one)."""
    from torus_fmu.core.control_law import packaged_schedule

    data = packaged_schedule()
    if not wheel:
        return data
    unknown = set(wheel) - set(WHEEL_ORDER)
    if unknown:
        raise ValueError(f"unknown wheel parameters {sorted(unknown)}; use {WHEEL_ORDER}")
    params = {**data["params"], **{k: float(v) for k, v in wheel.items()}}
    packaged = GainSchedule(data)
    if packaged.mismatch(params) == []:
        return data
    from torus_fmu.core.control_design import design_schedule
    from torus_fmu.core.dynamics import TorusModel, TorusParameters
    from torus_fmu.core.profiles import StandardTorus

    model = TorusModel(TorusParameters(
        m=params["m"], Ix=params["Ix"], Iy=params["Iy"], g=params["g"],
        castor_angle=params["castor_angle"], profile=StandardTorus(params["r"], params["rho"])))
    return design_schedule(model, packaged.phi_grid, packaged.speed_grid, packaged.weights,
                           description="designed at build time for the native "
                           "SteeringController (torus_fmu.native.schedule)")


def _line(label: str, values) -> str:
    vals = [float(v) for v in values]
    return f"{label} {len(vals)} " + " ".join(f"{v:.17g}" for v in vals)


def schedule_resource(wheel: Mapping[str, float] | None = None) -> str:
    """The text of ``resources/gain_schedule.txt``."""
    s = GainSchedule(schedule_data(wheel))  # validates shapes and finiteness
    flat = lambda tab: [x for row in tab for x in row]  # noqa: E731
    lines = [
        f"{SCHEDULE_FORMAT} (native text form; K rows tau_drive, tau_steer; F rows "
        "d theta_dot, d psi_dot, tau_drive, tau_steer)",
        _line("params", [s.params[k] for k in WHEEL_ORDER]),
        _line("phi_grid", s.phi_grid),
        _line("speed_grid", s.speed_grid),
        _line("phi_max", s.phi_max),
        _line("theta_dot", flat(s.theta_dot)),
        _line("psi_dot", flat(s.psi_dot)),
        _line("K", [g for row in s.K for k in row for kr in k for g in kr]),
        _line("F", [g for row in s.F for f in row for fr in f for g in fr]),
    ]
    return "\n".join(lines) + "\n"
