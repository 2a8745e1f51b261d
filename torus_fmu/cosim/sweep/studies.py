"""The built-in sweeps: ``basin``, ``robustness``, ``fig3-by-simulation``.

* ``basin`` -- the closed loop (RollingTorus + SteeringController, Gauss-Seidel, 5 ms)
  at the flagship turn (:data:`torus_fmu.cosim.systems.FLAGSHIP_TURN`: green branch of (10),
  ``phi = 18 deg``, ``|theta_dot| = 135 deg/s``, unstable in open loop) started with a
  roll kick, a roll-rate kick and a speed kick; a case *recovers* when it is inside
  ``18 +- 0.2 deg`` from 5 s on to the end.
* ``robustness`` -- the same closed loop from a +1 deg roll kick with the plant's wheel
  (m, Ix, Iy, rho) scaled by 0.7 .. 1.3 (Latin hypercube) and the controller designed
  for the paper's wheel; a case *holds the turn* when it recovers and ends within 1 % of
  the reference speed.
* ``fig3-by-simulation`` -- every steady turn of the Fig. 3 grid (roll 0..40 deg by 2,
  40 speeds 0..350 deg/s, both branches of (10) where they exist) simulated undriven
  through the RollingTorus FMU from a ``1e-7`` rad roll perturbation; the signed
  natural frequency measured from the roll rate
  (:func:`torus_fmu.cosim.sweep.measure.signed_frequency_from_samples`) beside the
  linearization's (:func:`torus_fmu.analysis.stability.branch_lambda_squared`).

Each has a ``tiny`` size (a handful of short cases, for smoke tests) and a ``full`` one
(the study); ``large`` is the study at the scale of the C loop (``--native``): the
robustness Monte Carlo over 1e5 plants (:data:`LARGE_PLANT_BOUNDS`: m, Ix, Iy, rho, r
each x 0.7..1.3 and the castor angle -10..10 deg, Latin hypercube, seed 25) and the basin
at 4x the resolution in both kicks (0.5 deg by 2.5 deg/s: 12 675 cases); fig3's large is
its full grid. :data:`SWEEPS` maps the name to ``make(size) -> Sweep``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

from .cases import grid, product, sample
from .runner import Sweep

__all__ = ["SIZES", "SWEEPS", "FlagshipTurn", "flagship_turn", "make_sweep", "steady_turn",
           "turn_recovery"]

SIZES = ("tiny", "full", "large")

from .measure import BAND_DEG, HOLD_FROM_S  # noqa: E402 - the recovery criterion

#: the wheel parameters the robustness sweep scales in the plant
PLANT = ("m", "Ix", "Iy", "rho")
#: every wheel parameter a case may scale in the plant (``<name>_scale``)
SCALABLE = (*PLANT, "r")
#: the ``large`` robustness study: the plant's wheel scales and castor angle (the
#: controller is designed for the paper's wheel: scale 1, castor 0) and its sample count
LARGE_PLANT_BOUNDS = {**{f"{p}_scale": (0.7, 1.3) for p in SCALABLE}, "castor_deg": (-10.0, 10.0)}
LARGE_PLANTS = 100_000


class FlagshipTurn(NamedTuple):
    """The flagship steady turn (SI): roll, pitch rate, yaw rate, speed."""

    phi: float
    theta_dot: float
    psi_dot: float
    speed: float


@functools.cache
def flagship_turn() -> FlagshipTurn:
    """The flagship turn of :mod:`torus_fmu.cosim.systems` (``FLAGSHIP_TURN``, green branch of
    (10)): the one the stabilized-turn scenario and the benchmark run."""
    from .. import systems

    phi, thd = systems.FLAGSHIP_TURN
    op = systems.green_turn(phi, thd)
    return FlagshipTurn(phi, thd, op["psi_dot"], op["speed"])


def _units(*models: str) -> list[tuple[str, str]]:
    """``(instance, model)`` pairs with the unit names of :mod:`torus_fmu.cosim.systems`."""
    from .. import systems

    name = {"RollingTorus": systems.TORUS, "SteeringController": systems.CONTROLLER}
    return [(name[m], m) for m in models]


def _check_inputs(case: Mapping[str, Any], allowed: set[str]) -> None:
    unknown = set(case) - allowed
    if unknown:
        raise KeyError(f"unknown case inputs {sorted(unknown)}; this scenario reads "
                       f"{sorted(allowed)}")


TURN_INPUTS = {"roll_kick_deg", "roll_rate_kick_deg_s", "speed_kick_rel", "castor_deg"} | {
    f"{p}_scale" for p in SCALABLE}


def turn_recovery(case: Mapping[str, Any], env: Any, duration: float = 6.0,
                  step_size: float = 0.005) -> dict[str, Any]:
    """One closed-loop run at the flagship turn; metrics of its recovery.

    Inputs (all optional): ``roll_kick_deg`` (added to phi), ``roll_rate_kick_deg_s``
    (phi_dot), ``speed_kick_rel`` (theta_dot and psi_dot scaled by ``1 + k``, so the
    speed too), ``m_scale``, ``Ix_scale``, ``Iy_scale``, ``rho_scale``, ``r_scale`` (the
    plant's wheel relative to the wheel the controller is designed for: its start
    values), ``castor_deg`` (the plant's castor angle; the design's is 0). The
    controller's references are the turn's roll and speed. A fall (Discard) is a result
    (``fell``); an FMU error raises.
    """
    import numpy as np

    _check_inputs(case, TURN_INPUTS)
    op = flagship_turn()
    k = 1.0 + float(case.get("speed_kick_rel", 0.0))
    design = env.start_values("SteeringController")   # the wheel the design is for
    torus = {"phi_start": op.phi + math.radians(float(case.get("roll_kick_deg", 0.0))),
             "phi_dot_start": math.radians(float(case.get("roll_rate_kick_deg_s", 0.0))),
             "theta_dot_start": op.theta_dot * k, "psi_dot_start": op.psi_dot * k}
    for p in SCALABLE:
        if f"{p}_scale" in case:
            torus[p] = float(design[p]) * float(case[f"{p}_scale"])
    if "castor_deg" in case:
        torus["castor_angle"] = math.radians(float(case["castor_deg"]))
    master = env.master(_units("RollingTorus", "SteeringController"), "by_name",
                        step_size)
    res = master.simulate(duration, record=["torus.phi", "torus.speed",
                                            "controller.tau_steer", "controller.tau_drive"],
                          start_values={"torus": torus, "controller": {
                              "phi_ref": op.phi, "speed_ref": op.speed}})
    if res.status == "error":
        raise RuntimeError(res.message)
    t = res.time
    err = np.degrees(np.abs(res["torus.phi"] - op.phi))
    fell = res.status == "discard"
    outside = np.nonzero(err > BAND_DEG)[0]
    if fell or (len(outside) and outside[-1] == len(t) - 1):
        settle = math.inf
    else:
        settle = float(t[outside[-1] + 1]) if len(outside) else 0.0
    late = t >= HOLD_FROM_S - 1e-9
    speed_err = float(abs(res["torus.speed"][-1] - op.speed) / op.speed)
    recovered = (not fell) and settle <= HOLD_FROM_S
    return {
        "fell": fell,
        "t_end_s": float(t[-1]),
        "settling_time_s": settle,
        "recovered": recovered,
        "holds_turn": recovered and speed_err <= 0.01,
        "max_roll_error_after_5s_deg": float(err[late].max()) if late.any() else math.nan,
        "final_roll_error_deg": float(err[-1]),
        "final_speed_error_rel": speed_err,
        "peak_tau_steer_Nm": float(np.abs(res["controller.tau_steer"]).max()),
        "peak_tau_drive_Nm": float(np.abs(res["controller.tau_drive"]).max()),
    }


@functools.cache
def _boundaries_deg(phi_deg: float, branch: str) -> tuple[float, ...]:
    """Speeds |theta_dot| (deg/s) where the branch is born (critical speed) or changes
    stability (:func:`torus_fmu.analysis.stability.stability_boundaries`)."""
    from torus_fmu import paper_wheel
    from torus_fmu.analysis import stability as analysis
    from torus_fmu.core.steady import critical_pitch_rate

    model = paper_wheel()
    phi = math.radians(phi_deg)
    crit = critical_pitch_rate(model, phi)
    found = analysis.stability_boundaries(model, phi, branch)
    return tuple(math.degrees(s) for s in [crit, *found])


def steady_turn(case: Mapping[str, Any], env: Any, duration: float = 4.0,
                step_size: float = 0.005, delta_phi: float = 1e-7,
                linear_limit: float = 1e-4) -> dict[str, Any]:
    """One steady turn of Fig. 3 through the RollingTorus FMU; measured vs linearized.

    Inputs: ``phi_deg``, ``speed_deg_s`` (|theta_dot|, forward), ``branch``
    (``"green"``/``"blue"``). The FMU starts on the turn with roll ``phi + delta_phi``
    (tolerance 1e-10), undriven; the signed frequency is measured from the roll rate
    while ``|phi - phi_turn| <= linear_limit`` (the linear regime).
    """
    import numpy as np

    from torus_fmu import paper_wheel
    from torus_fmu.analysis import stability as analysis

    from .measure import signed_frequency_from_samples

    _check_inputs(case, {"phi_deg", "speed_deg_s", "branch"})
    model = paper_wheel()
    phi_deg, speed_deg, branch = float(case["phi_deg"]), float(case["speed_deg_s"]), \
        str(case["branch"])
    phi, thd = math.radians(phi_deg), -math.radians(speed_deg)
    psid = analysis.branch_yaw_rate(model, phi, thd, branch)
    if not math.isfinite(psid):
        raise ValueError(f"no {branch} steady turn at {phi_deg} deg, {speed_deg} deg/s")
    pred = analysis.signed_frequency(analysis.equilibrium_lambda_squared(model, phi, thd,
                                                                         psid))
    master = env.master(_units("RollingTorus"), [], step_size)
    res = master.simulate(duration, record=["torus.phi", "torus.phi_dot"], start_values={
        "torus": {"phi_start": phi + delta_phi, "theta_dot_start": thd, "psi_dot_start": psid,
                  "tolerance": 1e-10, "max_step": 0.01, "tau_drive": 0.0, "tau_steer": 0.0}})
    if res.status == "error":
        raise RuntimeError(res.message)
    dev = np.abs(res["torus.phi"] - phi)
    over = np.nonzero(dev > linear_limit)[0]
    n = int(over[0]) if len(over) else len(dev)
    meas, lag = signed_frequency_from_samples(res["torus.phi_dot"][:n], step_size)
    bounds = _boundaries_deg(phi_deg, branch)
    return {
        "psi_dot": psid,
        "predicted_signed_frequency": pred,
        "measured_signed_frequency": meas,
        "difference": meas - pred,
        "rel_difference": abs(meas - pred) / abs(pred) if pred != 0.0 else math.nan,
        "boundary_distance_deg_s": min(abs(speed_deg - b) for b in bounds),
        "samples_used": n,
        "lag": lag,
        "fell": res.status == "discard",
        "t_end_s": float(res.time[-1]),
    }


# ------------------------------------------------------------------------- the sweeps
def _basin(size: str) -> Sweep:
    from .pictures import plot_basin, summary_basin

    if size == "tiny":
        cases = grid(speed_kick_rel=[0.0, 0.1], roll_rate_kick_deg_s=[0.0, 40.0],
                     roll_kick_deg=[1.0, 10.0])
        scen = functools.partial(turn_recovery, duration=1.0)
    elif size == "large":  # 4x full's resolution in both kicks: 0.5 deg, 2.5 deg/s
        cases = grid(speed_kick_rel=[-0.2, 0.0, 0.2],
                     roll_rate_kick_deg_s=[-80.0 + 2.5 * i for i in range(65)],
                     roll_kick_deg=[-16.0 + 0.5 * i for i in range(65)])
        scen = turn_recovery
    else:
        cases = grid(speed_kick_rel=[-0.2, 0.0, 0.2],
                     roll_rate_kick_deg_s=[-80.0 + 10.0 * i for i in range(17)],
                     roll_kick_deg=[-16.0 + 2.0 * i for i in range(17)])
        scen = turn_recovery
    by = "the end of the 1 s run" if size == "tiny" else "5 s on"
    return Sweep("basin", cases, scen, plot=plot_basin, summary=summary_basin,
                 description="closed loop at the flagship turn: roll, roll-rate and speed "
                             f"kicks; recovered = inside 18 +- 0.2 deg from {by}")


def _robustness(size: str) -> Sweep:
    from .pictures import plot_robustness, plot_robustness_large, summary_robustness

    if size == "large":
        return Sweep("robustness", product(sample(LARGE_PLANTS, LARGE_PLANT_BOUNDS, seed=25),
                                           [{"roll_kick_deg": 1.0}]), turn_recovery,
                     plot=plot_robustness_large, summary=summary_robustness,
                     description="robustness Monte Carlo: 1e5 plant wheels (m, Ix, Iy, rho, "
                                 "r x 0.7..1.3, castor -10..10 deg), controller for the "
                                 "paper's wheel, +1 deg roll kick at the flagship turn")
    bounds = {f"{p}_scale": (0.7, 1.3) for p in PLANT}
    if size == "tiny":
        cases = sample(4, bounds, seed=15)
        scen = functools.partial(turn_recovery, duration=1.0)
    else:
        cases = sample(400, bounds, seed=15)
        scen = turn_recovery
    cases = product(cases, [{"roll_kick_deg": 1.0}])
    return Sweep("robustness", cases, scen, plot=plot_robustness, summary=summary_robustness,
                 description="plant wheel (m, Ix, Iy, rho) x 0.7..1.3, controller for the "
                             "paper's wheel, +1 deg roll kick at the flagship turn")


def fig3_cases(phis_deg: Any, speeds_deg: Any) -> list[dict[str, Any]]:
    """The existing steady turns on the grid: ``{phi_deg, speed_deg_s, branch}``."""
    from torus_fmu import paper_wheel
    from torus_fmu.analysis import stability as analysis

    model = paper_wheel()
    return [c for c in grid(phi_deg=[float(p) for p in phis_deg],
                            speed_deg_s=[float(s) for s in speeds_deg],
                            branch=["green", "blue"])
            if math.isfinite(analysis.branch_yaw_rate(
                model, math.radians(c["phi_deg"]), -math.radians(c["speed_deg_s"]),
                c["branch"]))]


def _fig3(size: str) -> Sweep:
    import numpy as np

    from .pictures import plot_fig3, summary_fig3

    if size == "tiny":  # (large is the full grid: its cases are not the costly part)
        cases = fig3_cases([18.0], [112.0, 135.0, 200.0])
        scen = functools.partial(steady_turn, duration=1.0)
    else:
        cases = fig3_cases(range(0, 41, 2), np.linspace(0.0, 350.0, 40))
        scen = steady_turn
    return Sweep("fig3-by-simulation", cases, scen, fmus=("RollingTorus",), plot=plot_fig3,
                 summary=summary_fig3,
                 description="the steady turns of Fig. 3 simulated from a 1e-7 rad "
                             "perturbation: measured vs linearized signed frequency")


SWEEPS: dict[str, Callable[[str], Sweep]] = {
    "basin": _basin,
    "robustness": _robustness,
    "fig3-by-simulation": _fig3,
}


def make_sweep(name: str, size: str = "full") -> Sweep:
    """The built-in sweep ``name`` (see :data:`SWEEPS`) at ``size`` (``tiny``/``full``)."""
    if name not in SWEEPS:
        raise KeyError(f"unknown sweep {name!r}; built-in: {', '.join(SWEEPS)}")
    if size not in SIZES:
        raise ValueError(f"size must be one of {SIZES}, got {size!r}")
    return SWEEPS[name](size)
