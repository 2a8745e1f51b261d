"""SteeringController: scheduled LQR roll/speed controller of the rolling torus, FMI 2.0 CS.

The control law is :class:`torus_fmu.core.control_law.SteeringLaw` on the packaged gain
schedule (the data file ``gain_schedule.json`` beside the FMU's copy of ``control_law``,
designed by :mod:`torus_fmu.core.control_design`: LQR on the linearization of the paper's
reduced dynamics (6) at the green-branch steady turns (10) with the reference roll angle
and speed, augmented with roll and speed error integrators, plus a linear feedforward
along the filtered reference path). When the wheel parameters differ from those of the
packaged schedule, initialization redesigns it with
:func:`torus_fmu.core.control_design.design_schedule` (the same design, plain floats).

Inputs are the measured RollingTorus outputs it needs, named as those outputs
(``phi``, ``phi_dot``, ``theta_dot``, ``psi_dot``, ``speed``), and the references
``phi_ref`` and ``speed_ref`` (their start values serve as constant references). The law
measures the pitch rate through the speed (the pitch rate at which the design's wheel has
the measured speed, so that a wheel of other radii is driven to the reference speed);
``theta_dot`` stays an input so that every system connects the controller as before, and
nothing depends on it.
Outputs ``tau_steer`` and ``tau_drive`` have direct feedthrough from the inputs
(a master sets the measurements, reads the torques, then steps). Over a communication
step the inputs are held; ``do_step`` advances the reference filters and integrators.

This file is the slave *source*: the build rewrites its ``torus_fmu.*`` imports to the
FMU's own content-hashed copy (standard library only at run time).
"""

from __future__ import annotations

import math
from typing import ClassVar

from torus_fmu.core.control_design import design_for_wheel
from torus_fmu.core.control_law import GainSchedule, ScheduleError, SteeringLaw, packaged_schedule
from torus_fmu.core.defaults import (
    PAPER_WHEEL,
    ROLL_OMEGA,
    SPEED_OMEGA,
    SPEED_START,
    TAU_DRIVE_MAX,
    TAU_STEER_MAX,
    THETA_DOT_START,
)
from torus_fmu.fmu.base import INITIALIZATION, FmuSlaveBase, Var, non_negative, positive

__all__ = ["SteeringController", "WHEEL_PARAMETERS", "law_arguments"]

#: the wheel parameters the schedule was designed for (names as in RollingTorus)
WHEEL_PARAMETERS = ("r", "rho", "m", "Ix", "Iy", "g", "castor_angle")
#: the law's keyword where it is not the parameter's name (``SteeringLaw(roll_omega=...)``)
_LAW_KEYWORD = {"roll_ref_omega": "roll_omega", "speed_ref_omega": "speed_omega"}

_WHEEL_TEXT = ", ".join(f"{k} = {v!r}" for k, v in PAPER_WHEEL.items())
#: default operating point: RollingTorus's default start (straight running)
_DEFAULT_THETA_DOT = THETA_DOT_START
_DEFAULT_SPEED = SPEED_START


#: inputs, integrator states and step sizes below this, with schedule values, filter poles
#: and torque limits below it too, keep every product of the law below 1e300: the outputs
#: are then finite without being computed after the step (checked only otherwise)
_SCREEN = 1e90
_SCREEN2 = _SCREEN * _SCREEN

_SCHEDULE: list[GainSchedule] = []  # the packaged one, parsed once per process
_REDESIGNED: dict[tuple, GainSchedule] = {}  # wheel parameters -> schedule (per process)


def _schedule() -> GainSchedule:
    if not _SCHEDULE:
        _SCHEDULE.append(GainSchedule(packaged_schedule()))
    return _SCHEDULE[0]


def _castor(value: float) -> str | None:
    return None if abs(value) < 0.5 * math.pi else "must satisfy |castor_angle| < pi/2"


def law_arguments(values) -> dict[str, float]:
    """The keyword arguments of :class:`SteeringLaw` (after the schedule) from the values of
    the controller's parameters (an object with them as attributes, or a mapping): one for
    each parameter the Var table declares ``differentiable`` -- the law's parameters are
    exactly those, so a new one is passed to the law (and drawn by the derivative tests)
    once declared, never by a second list."""
    get = values.__getitem__ if isinstance(values, dict) else values.__getattribute__
    return {_LAW_KEYWORD.get(v.name, v.name): float(get(v.name))
            for v in SteeringController.VARIABLES
            if v.causality == "parameter" and v.differentiable}


def _param(name: str, unit: str, start: float, description: str, check=None, *,
           vr: int, differentiable: bool = False) -> Var:
    """A parameter; ``differentiable``: a known of the native FMU's exact derivatives (the
    tangent code of ``SteeringController/model.c``; its columns are ``config.h``'s
    ``DPARAM_VRS``) and an argument of :class:`SteeringLaw` (:func:`law_arguments`). Every
    parameter of the law is; the wheel's are not (they select the gain schedule)."""
    return Var(name, "parameter", unit, description, start, check=check, vr=vr,
               differentiable=differentiable)


def _wheel(name: str, unit: str, description: str, check, *, vr: int) -> Var:
    return _param(name, unit, PAPER_WHEEL[name], "Wheel the design is for: "
                  + description, check, vr=vr)


def _meas(name: str, unit: str, start: float, description: str, *, vr: int) -> Var:
    return Var(name, "input", unit, "Measured " + description + " (connect the RollingTorus "
               f"output {name})", start, vr=vr)


def _torque(name: str, description: str, *, vr: int) -> Var:
    return Var(name, "output", "N.m", description, 0.0, lazy=True, depends_on_inputs=True,
               vr=vr, differentiable=True)


class SteeringController(FmuSlaveBase):
    """Roll and speed controller for the RollingTorus FMU (see the module doc)."""

    DESCRIPTION: ClassVar[str] = (
        "Steering/drive controller of the driven rolling torus (Hauser & Saccon, IFAC 2007): "
        "gain-scheduled LQR with integral action on the linearization of the reduced "
        "dynamics (6) at the steady turn (10) of the reference roll angle and speed")
    DEFAULT_EXPERIMENT: ClassVar[dict] = dict(start_time=0.0, stop_time=10.0, step_size=0.005)
    #: outputs are checked in :meth:`advance`, only when magnitudes make overflow possible
    #: (measured together with the written-out sums in control_law: doStep/empty 3.4 -> 1.9)
    VALIDATE_OUTPUTS: ClassVar[bool] = False

    VARIABLES: ClassVar[tuple[Var, ...]] = (
        _meas("phi", "rad", 0.0, "roll angle", vr=0),
        _meas("phi_dot", "rad/s", 0.0, "roll rate", vr=1),
        _meas("theta_dot", "rad/s", _DEFAULT_THETA_DOT, "pitch rate (negative forward); "
              "not read: the law measures it through the speed", vr=2),
        _meas("psi_dot", "rad/s", 0.0, "yaw rate", vr=3),
        _meas("speed", "m/s", _DEFAULT_SPEED, "forward speed of the centre of mass", vr=4),
        Var("phi_ref", "input", "rad", "Roll angle reference (its start value is the constant "
            "reference when not connected); clamped to the scheduled range", 0.0, vr=5),
        Var("speed_ref", "input", "m/s", "Forward speed reference (its start value is the "
            "constant reference when not connected); clamped to the scheduled range",
            _DEFAULT_SPEED, vr=6),
        _torque("tau_steer", "Steer torque command (connect to RollingTorus tau_steer)", vr=7),
        _torque("tau_drive", "Drive torque command (connect to RollingTorus tau_drive)", vr=8),
        Var("phi_ref_filtered", "output", "rad", "Roll reference after the reference filter "
            "and clamping (the set point the law regulates to)", 0.0, lazy=True, vr=9,
            differentiable=True),
        Var("speed_ref_filtered", "output", "m/s", "Speed reference after the reference filter "
            "and clamping", _DEFAULT_SPEED, lazy=True, vr=10, differentiable=True),
        _param("tau_steer_max", "N.m", TAU_STEER_MAX,
               "Steer torque limit (|tau_steer| <= it)", positive, vr=11, differentiable=True),
        _param("tau_drive_max", "N.m", TAU_DRIVE_MAX,
               "Drive torque limit (|tau_drive| <= it)", positive, vr=12, differentiable=True),
        _param("roll_ref_omega", "1/s", ROLL_OMEGA, "Pole of the third-order roll "
               "reference filter omega^3/(s + omega)^3 (2 % settling of the filter alone: "
               "7.5/omega)", positive, vr=13, differentiable=True),
        _param("speed_ref_omega", "1/s", SPEED_OMEGA,
               "Pole of the third-order speed reference filter", positive, vr=14,
               differentiable=True),
        _wheel("r", "m", "tube-centre radius r", non_negative, vr=15),
        _wheel("rho", "m", "tube radius rho", non_negative, vr=16),
        _wheel("m", "kg", "mass", positive, vr=17),
        _wheel("Ix", "kg.m2", "diametral moment of inertia", positive, vr=18),
        _wheel("Iy", "kg.m2", "axle moment of inertia", positive, vr=19),
        _wheel("g", "m/s2", "gravitational acceleration", non_negative, vr=20),
        _wheel("castor_angle", "rad", "castor angle of the steer axis", _castor, vr=21),
    )

    DOC_NOTES: ClassVar[str] = f"""
<h2>Control law</h2>
<p>Design (<code>torus_fmu.core.control_design</code>): for a roll reference phi_ref and a speed
reference v_ref the operating point is the steady turn of the paper's equation (10) on
the usual ("green") branch whose forward speed <code>v = psi_dot c2 - theta_dot c4</code>
(7) is v_ref. The reduced dynamics (6) are linearized there, augmented with the
integrals of the roll error and of the speed error, and a continuous LQR problem
(Bryson weights) is solved; a linear feedforward from the linearization maps the
derivatives of the filtered reference to rate offsets and torques. The gains, the
operating points and the feedforward maps are tabulated on a grid of
phi_ref (-30..30 deg, 2 deg) x v_ref (0.2..4 m/s, 17 values) and interpolated at run
time (the operating point by cubic Hermite polynomials, so that the torques are smooth in
the reference; the gains bilinearly); references outside the grid (or rolls with no
steady turn that slow) are clamped.</p>
<p>Run time (<code>torus_fmu.core.control_law</code>, standard library only): the references
pass through third-order filters; <code>(tau_drive, tau_steer) = sat(u_ff - K e)</code>,
<code>e = (phi - phi_f, phi_dot - phi_dot_f, theta_dot_v - theta_dot*, psi_dot - psi_dot*,
int(phi - phi_f), int(speed - v_f))</code> with <code>theta_dot_v = (psi_dot c2 - speed) /
c4</code>, equation (7) solved for the pitch rate with the design wheel's c2, c4 at the
measured roll angle: on the design's wheel the measured pitch rate, on a wheel of other
radii the one that drives it to the reference speed (not to the design wheel's pitch rate
there, another speed); the integrators are frozen while a torque saturates. The torques
have direct feedthrough from the measured inputs (the pitch rate input is not read).</p>
<h2>Wheel parameters</h2>
<p>The schedule shipped in this FMU (resources, <code>gain_schedule.json</code>) was
designed for the
paper's wheel ({_WHEEL_TEXT}).
With other wheel parameters, fmi2ExitInitializationMode redesigns the whole
schedule (same grids and weights) in plain Python (about 1 s; logged in logEvents).
If no design exists for that wheel (no steady turns, not stabilizable) initialization
fails with a logged error and every step is discarded.</p>
"""

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.law: SteeringLaw | None = None
        self._clamped = False  # references outside the scheduled region (warned once)
        self._check_all = True  # parameters of unusual size: check the outputs every step

    # ------------------------------------------------------------------ set-up
    def _wheel(self) -> dict[str, float]:
        return {n: float(getattr(self, n)) for n in WHEEL_PARAMETERS}

    def _redesign(self, packaged: GainSchedule) -> GainSchedule:
        """The packaged design (grids, weights) redone for this wheel, standard library only."""
        wheel = self._wheel()
        key = tuple(sorted(wheel.items()))
        if key not in _REDESIGNED:
            _REDESIGNED[key] = GainSchedule(design_for_wheel(
                wheel, packaged.phi_grid, packaged.speed_grid, packaged.weights,
                "redesigned at initialization for this wheel (SteeringController)"))
        return _REDESIGNED[key]

    def _build_law(self, quiet: bool = False) -> list[str]:
        try:
            sched = _schedule()
        except ScheduleError as exc:
            return [f"the packaged gain schedule is unusable: {exc}"]
        wrong = sched.mismatch(self._wheel())
        if wrong:
            try:
                sched = self._redesign(sched)
            except Exception as exc:  # noqa: BLE001 - no steady turns, not stabilizable, ...
                return ["no controller design for this wheel (" + ", ".join(wrong)
                        + f"): {exc}"]
            if not quiet:
                self.log_event("wheel parameters differ from the packaged design ("
                               + ", ".join(wrong) + "): gain schedule redesigned at "
                               "initialization")
        try:
            self.law = SteeringLaw(sched, **law_arguments(self))
        except ValueError as exc:
            return [str(exc)]
        self._check_all = not max(sched.magnitude, self.tau_steer_max, self.tau_drive_max,
                                  self.roll_ref_omega ** 3, self.speed_ref_omega ** 3) < _SCREEN
        return []

    def setup_model(self, start_time: float, tolerance: float | None) -> list[str]:
        problems = self._build_law()
        if problems:
            return problems
        law = self.law
        law.reset(self.phi_ref, self.speed_ref)
        phi_r, v_r = law.references(self.phi_ref, self.speed_ref)
        self._clamped = (phi_r, v_r) != (self.phi_ref, self.speed_ref)
        if self._clamped:
            self.log_warning(f"references clamped to the scheduled region: phi_ref "
                             f"{self.phi_ref!r} -> {phi_r!r} rad, speed_ref "
                             f"{self.speed_ref!r} -> {v_r!r} m/s")
        self.log_event(f"initialized at t = {start_time!r} s: phi_ref = {phi_r!r} rad, "
                       f"speed_ref = {v_r!r} m/s")
        return []

    # ------------------------------------------------------------------ stepping
    def advance(self, t0: float, t1: float) -> str | None:
        law = self.law
        phi_ref, speed_ref = self.phi_ref, self.speed_ref
        law.set_references(phi_ref, speed_ref)
        refs = law.targets
        clamped = refs != (phi_ref, speed_ref)
        if clamped and not self._clamped:
            self.log_warning(f"t = {t0!r} s: references outside the scheduled region, clamped "
                             f"(phi_ref {phi_ref!r} -> {refs[0]!r} rad, speed_ref "
                             f"{speed_ref!r} -> {refs[1]!r} m/s)")
        self._clamped = clamped
        dt = t1 - t0
        a, b, d, e = meas = (self.phi, self.phi_dot, self.psi_dot, self.speed)
        f, g = law.z_phi, law.z_v
        if (a * a + b * b + d * d + e * e + f * f + g * g + dt * dt < _SCREEN2
                and not self._check_all):
            law.advance(dt, *meas)
            return None
        # magnitudes where a product of the law may overflow: check the outputs now
        # (fmi2OK must never come with a NaN/inf output), undo the step if they are not finite
        saved = law.get_state()
        law.advance(dt, *meas)
        # finite measurements far outside any motion (speed = 1e308) or a long step can take
        # the law's integrators to inf: undo the step, as the native FMU
        bad = [k for k, v in law.get_state().items() if not math.isfinite(v)]
        if bad:
            law.set_state(saved)
            raise FloatingPointError("the law's state is not finite: " + ", ".join(bad))
        self.mark_outputs_dirty()
        bad = self.non_finite_outputs()
        if bad:
            law.set_state(saved)
            raise FloatingPointError("the outputs are not finite: " + ", ".join(bad))
        return None

    def compute_outputs(self) -> None:
        if self.phase == INITIALIZATION:
            # initial unknowns: the torques the law gives for the current start values
            if self._build_law(quiet=True):
                return  # invalid configuration: exit_initialization_mode reports it
            self.law.reset(self.phi_ref, self.speed_ref)
        law = self.law
        if law is None:
            return
        law.set_references(self.phi_ref, self.speed_ref)
        self.tau_steer, self.tau_drive = law.output(self.phi, self.phi_dot, self.psi_dot,
                                                    self.speed)
        self.phi_ref_filtered, self.speed_ref_filtered = law.set_point

    # ------------------------------------------------------------------ state
    def get_model_state(self) -> dict:
        return {"law": None if self.law is None else self.law.get_state(),
                "clamped": self._clamped}

    def set_model_state(self, state: dict) -> None:
        st = state.get("law")
        self._clamped = bool(state.get("clamped", False))
        if st is None:
            self.law = None
            return
        problems = self._build_law(quiet=True)  # the restored parameters may differ
        if problems:
            raise ValueError("the saved parameters are invalid: " + "; ".join(problems))
        self.law.set_state(st)
        self.mark_outputs_dirty()
