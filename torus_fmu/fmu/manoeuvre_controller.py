"""ManoeuvreController: tracking of a planned manoeuvre of the rolling torus, FMI 2.0 CS.

The law is :class:`torus_fmu.core.tracking_law.TrackingLaw`: the planned torques plus a
time-varying LQR on the deviation from the planned states, ``u = u_plan(t) - K(t)
(x - x_plan(t))``, with ``K(t)`` from the Riccati differential equation along the plan's
linearization (designed at build time by :mod:`torus_fmu.analysis.tracking_design`);
after the plan's end, a bumpless handover to the SteeringController's steady-turn law
(:class:`torus_fmu.core.control_law.SteeringLaw`) at the plan's final roll and speed.

The plan travels in the FMU: the resource ``tracking_plan.json`` beside the FMU's copy
of ``tracking`` (one FMU per plan: ``torus-fmu track`` and ``torus-fmu plan NAME
--controller-fmu`` build it with :func:`torus_fmu.fmu.build.build_manoeuvre_controller`).
It is read and checked at initialization (a malformed plan fails it with a message).

Inputs are the measured RollingTorus outputs, named as those outputs (the pose and the
rates, and ``speed`` for the handover's speed loop); outputs the torques (direct
feedthrough) and the planned states at the current time (``<state>_plan``).

This file is the slave *source*: the build rewrites its ``torus_fmu.*`` imports to the
FMU's own content-hashed copy (standard library only at run time).
"""

from __future__ import annotations

from typing import ClassVar

from torus_fmu.core.control_design import design_for_wheel
from torus_fmu.core.control_law import GainSchedule, SteeringLaw, packaged_schedule
from torus_fmu.core.defaults import (
    ROLL_OMEGA,
    SPEED_OMEGA,
    TAU_DRIVE_MAX,
    TAU_STEER_MAX,
    TRACKING_BLEND,
)
from torus_fmu.core.tracking_law import STATES, PlanError, TrackingLaw, TrackingPlan, load_plan
from torus_fmu.fmu.base import INITIALIZATION, FmuSlaveBase, Var, positive

__all__ = ["ManoeuvreController"]

_PLANS: dict[str, TrackingPlan] = {}  # the resource, parsed once per process
_SCHEDULES: dict[tuple, GainSchedule] = {}  # wheel -> the handover's schedule


def _plan() -> TrackingPlan:
    if "plan" not in _PLANS:
        _PLANS["plan"] = load_plan()
    return _PLANS["plan"]


def _schedule(wheel: dict[str, float]) -> GainSchedule:
    """The steady-turn schedule of the plan's wheel: the packaged one, or redesigned."""
    key = tuple(sorted(wheel.items()))
    if key not in _SCHEDULES:
        sched = GainSchedule(packaged_schedule())
        if sched.mismatch(wheel):
            sched = GainSchedule(design_for_wheel(
                wheel, sched.phi_grid, sched.speed_grid, sched.weights,
                "redesigned for the plan's wheel (ManoeuvreController)"))
        _SCHEDULES[key] = sched
    return _SCHEDULES[key]


def _meas(name: str, unit: str, description: str, *, vr: int) -> Var:
    return Var(name, "input", unit, "Measured " + description + " (connect the RollingTorus "
               f"output {name})", 0.0, vr=vr)


_UNITS = {"phi": "rad", "theta": "rad", "psi": "rad", "x": "m", "y": "m",
          "phi_dot": "rad/s", "theta_dot": "rad/s", "psi_dot": "rad/s"}


class ManoeuvreController(FmuSlaveBase):
    """Tracking controller of a planned manoeuvre (see the module doc)."""

    DESCRIPTION: ClassVar[str] = (
        "Manoeuvre-tracking controller of the driven rolling torus (Hauser & Saccon, IFAC "
        "2007): the planned torques plus a time-varying LQR along the plan (Riccati "
        "differential equation on the linearization of (6), (7)), then the steady-turn "
        "regulation of the plan's final turn")
    DEFAULT_EXPERIMENT: ClassVar[dict] = dict(start_time=0.0, stop_time=6.0, step_size=0.005)

    VARIABLES: ClassVar[tuple[Var, ...]] = (
        _meas("phi", "rad", "roll angle", vr=0),
        _meas("psi", "rad", "heading", vr=1),
        _meas("x", "m", "north position of the centre of mass", vr=2),
        _meas("y", "m", "east position of the centre of mass", vr=3),
        _meas("phi_dot", "rad/s", "roll rate", vr=4),
        _meas("theta_dot", "rad/s", "pitch rate (negative forward)", vr=5),
        _meas("psi_dot", "rad/s", "yaw rate", vr=6),
        _meas("speed", "m/s", "forward speed of the centre of mass (the handover's speed "
              "loop)", vr=7),
        Var("tau_drive", "output", "N.m", "Drive torque command (connect to RollingTorus "
            "tau_drive)", 0.0, lazy=True, depends_on_inputs=True, vr=8),
        Var("tau_steer", "output", "N.m", "Steer torque command (connect to RollingTorus "
            "tau_steer)", 0.0, lazy=True, depends_on_inputs=True, vr=9),
        *(Var(f"{s}_plan", "output", _UNITS[s], f"The planned {s} at this time (its final "
              "value after the plan's end)", 0.0, lazy=True, vr=10 + i)
          for i, s in enumerate(STATES)),
        Var("plan_active", "output", "1", "1 while the plan is tracked, 0 after the handover "
            "to the steady-turn regulation", 1.0, lazy=True, vr=18),
        Var("tau_steer_max", "parameter", "N.m", "Steer torque limit (|tau_steer| <= it)",
            TAU_STEER_MAX, check=positive, vr=19),
        Var("tau_drive_max", "parameter", "N.m", "Drive torque limit (|tau_drive| <= it)",
            TAU_DRIVE_MAX, check=positive, vr=20),
        Var("roll_ref_omega", "parameter", "1/s", "Pole of the handover law's roll reference "
            "filter (the SteeringController's)", ROLL_OMEGA, check=positive, vr=21),
        Var("speed_ref_omega", "parameter", "1/s", "Pole of the handover law's speed "
            "reference filter", SPEED_OMEGA, check=positive, vr=22),
        Var("handover_blend", "parameter", "s", "Time constant of the bumpless handover: the "
            "difference of the tracking law's and the steady-turn law's torques at the plan's "
            "end decays as exp(-(t - T) / handover_blend)", TRACKING_BLEND, check=positive,
            vr=23),
    )

    DOC_NOTES: ClassVar[str] = """
<h2>Control law</h2>
<p>Over the plan (the resource <code>tracking_plan.json</code>):
<code>(tau_drive, tau_steer) = sat(u_plan(t) - K(t) (x - x_plan(t)))</code>, x the tracked
states (phi, phi_dot, theta_dot, psi_dot, and the pose psi, y where the plan fixes it),
<code>u_plan</code> held over each interval of the plan's grid, <code>x_plan</code> and
<code>K</code> linear between its points. K(t) is the time-varying LQR gain of the
Riccati differential equation on the linearization of the reduced dynamics (6) and the
kinematics (7) along the plan (designed when the FMU was built; the weights are in the
resource). From the plan's end on, the SteeringController's scheduled steady-turn law
holds the plan's final roll angle and speed (its filters at rest there, its integrators
at zero); the difference of the two laws' torques at the plan's end is added and decays
as exp(-(t - T) / handover_blend) (no bump).</p>
<p>The plan is read and checked at fmi2ExitInitializationMode: a missing or malformed
resource fails it with the reason logged, and every step is then refused.</p>
"""

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.law: TrackingLaw | None = None

    def _measured(self) -> list[float]:
        return [self.phi, 0.0, self.psi, self.x, self.y, self.phi_dot, self.theta_dot,
                self.psi_dot]

    def _build_law(self) -> list[str]:
        try:
            plan = _plan()
        except PlanError as exc:
            return [f"the tracking plan is unusable: {exc}"]
        try:
            steady = SteeringLaw(_schedule(plan.wheel), self.tau_steer_max, self.tau_drive_max,
                                 self.roll_ref_omega, self.speed_ref_omega)
            self.law = TrackingLaw(plan, self.tau_drive_max, self.tau_steer_max, steady,
                                   self.handover_blend)
        except Exception as exc:  # noqa: BLE001 - no design for the wheel, bad limits
            return [f"no steady-turn law for the plan's end: {exc}"]
        return []

    def setup_model(self, start_time: float, tolerance: float | None) -> list[str]:
        problems = self._build_law()
        if problems:
            return problems
        plan = self.law.plan
        held = self.law.steady.references(plan.final_phi, plan.final_speed)
        if held != (plan.final_phi, plan.final_speed):
            self.log_warning(f"the plan ends at phi = {plan.final_phi!r} rad, speed = "
                             f"{plan.final_speed!r} m/s, outside the steady-turn law's "
                             f"schedule: after the plan it holds phi = {held[0]!r} rad, "
                             f"speed = {held[1]!r} m/s")
        self.log_event(f"initialized at t = {start_time!r} s: plan {plan.name!r} over "
                       f"{plan.horizon!r} s ({plan.n} points, tracking {', '.join(plan.tracked)}),"
                       f" then the turn at phi = {plan.final_phi!r} rad, speed = "
                       f"{plan.final_speed!r} m/s")
        return []

    def _handover_logged(self, was: bool) -> None:
        law = self.law
        if law.handed_over and not was:
            self.log_event(f"t = {law.handover_time!r} s: the plan ended, handed over to the "
                           "steady-turn regulation (the torques' difference "
                           f"{law.offset[0]:.6g}, {law.offset[1]:.6g} N m decays)")

    def advance(self, t0: float, t1: float) -> str | None:
        law = self.law
        was = law.handed_over
        law.advance(t0, t1 - t0, self._measured(), self.speed)
        self._handover_logged(was)
        self.mark_outputs_dirty()
        return None

    def compute_outputs(self) -> None:
        if self.phase == INITIALIZATION and self._build_law():
            return  # invalid configuration: exit_initialization_mode reports it
        # (rebuilt at each evaluation there: the parameters may have changed since)
        law = self.law
        if law is None:
            return
        t = self.time
        y = self._measured()
        was = law.handed_over
        self.tau_drive, self.tau_steer = law.output(t, y, self.speed)
        self._handover_logged(was)
        for name, value in zip(STATES, law.plan.state_at(t)):
            setattr(self, f"{name}_plan", value)
        self.plan_active = 1.0 if law.on_plan(t) else 0.0

    def get_model_state(self) -> dict:
        return {"law": None if self.law is None else self.law.get_state()}

    def set_model_state(self, state: dict) -> None:
        st = state.get("law")
        if st is None:
            self.law = None
            return
        problems = self._build_law()
        if problems:
            raise ValueError("; ".join(problems))
        self.law.set_state(st)
        self.mark_outputs_dirty()
