"""RollingTorus: the driven rolling torus (Hauser & Saccon, IFAC 2007) as an FMI 2.0 CS slave.

The physics is the project's core: :class:`TorusModel` (reduced dynamics (6),
kinematics (7), contact force, energy) stepped by :class:`DormandPrince45` +
:class:`Stepper` with error control, so the accuracy does not depend on the
communication step. The inputs ``(tau_drive, tau_steer)`` are held constant over
each communication step (they are the right-hand side's ``args``).

Two terminal events end the run with fmi2Discard at the last valid state:
``|phi|`` reaching ``phi_max`` (the wheel falls) and the normal load
``F_normal = m (g + c2 phi_ddot + (rho - c3) phi_dot^2)`` reaching zero (the
wheel leaves the road), ``phi_ddot`` being the derivative the event sees.

The validity monitor watches the model's own assumption, rolling without slipping: an
episode starts where the friction the contact needs, ``mu_required = |F_tangential| /
F_normal``, exceeds the road's ``mu_road``, or the normal load falls below
:data:`LOW_LOAD` x m g (located like the other events, on the dense output). The FMU
then logs a warning with the time (once per episode; the episode ends when
``mu_required`` is back below ``(1 - MONITOR_HYSTERESIS) mu_road`` and the load above
the threshold), or, with ``slip_ends_run``, ends the run there like a fall. The output
``no_slip`` says whether the assumption holds at the current state.

This file is the slave *source*. The build (:mod:`torus_fmu.fmu.build`) rewrites
its ``torus_fmu.*`` imports to the FMU's own content-hashed copy of the core, so
the FMU never imports the host's ``torus_fmu``.
"""

from __future__ import annotations

import math
from typing import ClassVar

from torus_fmu.core.defaults import (
    K2,
    K4,
    MAX_RHS_PER_DOSTEP,
    MAX_STEP,
    MAX_STEPS_PER_DOSTEP,
    MU_ROAD,
    PAPER_WHEEL,
    PHI_MAX,
    SPEED_START,
    THETA_DOT_START,
    TOLERANCE,
)
from torus_fmu.core.dynamics import TorusModel, TorusParameters
from torus_fmu.core.integrator import DormandPrince45, Event, Extrapolation, Stepper
from torus_fmu.core.profiles import profile_from_parameters
from torus_fmu.fmu.base import (
    INITIALIZATION,
    INSTANTIATED,
    STEPPING,
    FmuSlaveBase,
    Var,
    non_negative,
    positive,
)

__all__ = ["RollingTorus", "DERIVED_OUTPUTS", "LOW_LOAD", "MONITOR_HYSTERESIS",
           "PARAMETER_NAMES", "START_PARAMETERS", "STATE_OUTPUTS", "slip_margin"]

_HALF_PI = 0.5 * math.pi
_WHEEL = PAPER_WHEEL  # names as the parameters

#: size of the rates and torques (root of the sum of squares) above which every step's
#: derived outputs are computed and checked for overflow (below it, with a wheel of
#: ordinary size -- parameters within 1e-6..1e6 -- they cannot overflow)
_SCREEN = 1e6
_SCREEN2 = _SCREEN * _SCREEN
#: the validity monitor's "normal load close to zero": F_normal below this fraction of m g
LOW_LOAD = 0.01
#: an episode of the monitor ends when mu_required is below (1 - this) mu_road again (and
#: the load above LOW_LOAD / (1 - this) m g): no warning storm at the threshold
MONITOR_HYSTERESIS = 0.01
_MONITOR_EVENTS = ("slip", "slip_end")
#: why a step fails when it exceeds the work budget (C: model.c)
_OVER_BUDGET = "more than {} right-hand sides in one communication step (the work budget)"
#: why a step fails when the validity monitor switches twice at one time (C: model.c)
_ZERO_EPISODE = ("the validity monitor switched back at once at t = {t!r} s (the contact "
                 "forces jump within a time ulp: the motion is too violent to integrate)")
# (no classes besides the slave here: see the pythonfmu notes in torus_fmu.fmu.base)


def slip_margin(tangential: float, normal: float, mu_road: float, low: float,
                scale: float = 1.0) -> float:
    """The validity monitor's criterion, in one place: ``min(scale mu_road F_normal -
    |F_tangential|, scale F_normal - low)``: at ``scale = 1`` it is >= 0 where rolling
    without slipping holds (``mu_required <= mu_road`` and ``F_normal >= low``) and an
    episode starts where it stops being > 0; an episode ends where it is > 0 again at
    ``scale = 1 - MONITOR_HYSTERESIS``. The event functions, the
    ``no_slip`` output (and the native C model, ``stepper_slip_margin``) use it."""
    return min(scale * mu_road * normal - tangential, scale * normal - low)


def _castor(value: float) -> str | None:
    return None if abs(value) < _HALF_PI else "must satisfy |castor_angle| < pi/2"


def _phi_max(value: float) -> str | None:
    return None if 0.0 < value < _HALF_PI else "must be in (0, pi/2)"


def _tolerance(value: float) -> str | None:
    return None if 1e-14 <= value < 1.0 else "must be in [1e-14, 1)"


#: order of the integrator state (= torus_fmu.core.dynamics.STATE_NAMES)
STATE_OUTPUTS = ("phi", "theta", "psi", "x", "y", "phi_dot", "theta_dot", "psi_dot")
#: the initial-state parameters, in the same order (Modelica's ``<state>_start``)
START_PARAMETERS = tuple(n + "_start" for n in STATE_OUTPUTS)
_START_OF = dict(zip(STATE_OUTPUTS, START_PARAMETERS))
_STATE_OF = dict(zip(START_PARAMETERS, STATE_OUTPUTS))


def _param(name: str, unit: str, start: float, description: str, check=None,
           min: float | None = None, max: float | None = None, *, vr: int,
           differentiable: bool = False) -> Var:
    """A parameter; ``differentiable``: the native FMU's exact derivatives have its column
    (``jacobian.c``; the trace's arguments must have it: see
    :mod:`torus_fmu.native.exact_derivatives`)."""
    return Var(name, "parameter", unit, description, start, check=check, min=min, max=max,
               vr=vr, differentiable=differentiable)


def _state(name: str, unit: str, start: float, description: str, *, vr: int) -> Var:
    """A state output: calculated; until the first step it equals ``<name>_start``; its
    derivatives are the identity's (``jacobian.c``)."""
    return Var(name, "output", unit, f"{description} (initial value: parameter {name}_start)",
               start, vr=vr, differentiable=True)


def _start(name: str, unit: str, start: float, description: str, check=None,
           min: float | None = None, max: float | None = None, *, vr: int) -> Var:
    """The initial-state parameter ``<name>_start`` of the state output ``name``."""
    return Var(name + "_start", "parameter", unit, f"Initial value of {name}: {description}",
               start, check=check, min=min, max=max, vr=vr)


def _roll_start(value: float) -> str | None:
    return None if abs(value) < _HALF_PI else "must satisfy |phi_start| < pi/2"


def _derived(name: str, unit: str, description: str, feedthrough: bool = False, *,
             vr: int, differentiable: bool = True) -> Var:
    """A derived output: computed on demand by ``TorusModel.outputs`` (the dict key of the
    same name) -- in C by ``torus_outputs`` (``out[OUT_<name>]``). Differentiable by
    default: a row of the native FMU's exact Jacobian, traced from ``TorusModel.outputs``
    (:data:`torus_fmu.native.exact_derivatives.ROWS`)."""
    return Var(name, "output", unit, description, 0.0, lazy=True,
               depends_on_inputs=feedthrough, vr=vr, differentiable=differentiable)


class RollingTorus(FmuSlaveBase):
    """The driven rolling torus, FMI 2.0 co-simulation slave (see the module doc)."""

    DESCRIPTION: ClassVar[str] = (
        "Driven rolling torus (Hauser & Saccon, IFAC 2007): a wheel with a toroidal or "
        "general contact profile rolling without slipping on flat ground, driven by an "
        "axle torque and a steer torque")
    DEFAULT_EXPERIMENT: ClassVar[dict] = dict(start_time=0.0, stop_time=10.0, step_size=0.01)
    #: outputs are checked in :meth:`advance`, only when magnitudes make overflow possible
    VALIDATE_OUTPUTS: ClassVar[bool] = False

    VARIABLES: ClassVar[tuple[Var, ...]] = (
        Var("tau_drive", "input", "N.m", "Drive torque about the axle", 0.0, vr=0),
        Var("tau_steer", "input", "N.m", "Steer torque about the steer axis", 0.0, vr=1),
        _param("r", "m", _WHEEL["r"],
               "Tube-centre radius r of the torus (wheel-plane radius r + rho)",
               non_negative, min=0.0, vr=2, differentiable=True),
        _param("rho", "m", _WHEEL["rho"],
               "Tube (crown curvature) radius rho of the tire profile", non_negative, min=0.0,
               vr=3, differentiable=True),
        _param("m", "kg", _WHEEL["m"], "Mass of the wheel", positive, min=0.0, vr=4,
               differentiable=True),
        _param("Ix", "kg.m2", _WHEEL["Ix"],
               "Diametral moment of inertia about the centre of mass", positive, min=0.0, vr=5,
               differentiable=True),
        _param("Iy", "kg.m2", _WHEEL["Iy"], "Moment of inertia about the axle", positive,
               min=0.0, vr=6, differentiable=True),
        _param("g", "m/s2", _WHEEL["g"], "Gravitational acceleration", non_negative, min=0.0, vr=7,
               differentiable=True),
        _param("castor_angle", "rad", _WHEEL["castor_angle"],
               "Castor angle theta_st of the steer axis", _castor, vr=8, differentiable=True),
        _param("k2", "1", K2, "Profile coefficient (per rad^2): "
               "rho(phi) = rho (1 + k2 phi^2 + k4 phi^4)", vr=9),
        _param("k4", "1", K4, "Profile coefficient (per rad^4): "
               "rho(phi) = rho (1 + k2 phi^2 + k4 phi^4)", vr=10),
        _param("phi_max", "rad", PHI_MAX, "Roll angle limit: |phi| reaching it ends "
               "the run (the wheel falls), fmi2Discard", _phi_max, min=0.0, max=_HALF_PI, vr=11),
        _param("tolerance", "1", TOLERANCE, "Relative tolerance of the internal "
               "integrator (absolute = 1e-2 x relative); fmi2SetupExperiment's tolerance "
               "overrides", _tolerance, vr=12),
        _param("max_step", "s", MAX_STEP, "Largest internal integration step "
               "(stretched by up to 5 % to land on a communication point)", positive, min=0.0,
               vr=13),
        _state("phi", "rad", 0.0, "Roll (lean) angle, positive leaned right", vr=14),
        _state("theta", "rad", 0.0, "Pitch (spin) angle about the axle, decreasing forward", vr=15),
        _state("psi", "rad", 0.0, "Heading (yaw) angle, increasing in a right turn", vr=16),
        _state("x", "m", 0.0, "North position of the centre of mass", vr=17),
        _state("y", "m", 0.0, "East position of the centre of mass", vr=18),
        _state("phi_dot", "rad/s", 0.0, "Roll rate", vr=19),
        _state("theta_dot", "rad/s", THETA_DOT_START,
               "Pitch rate (negative = forward rolling)", vr=20),
        _state("psi_dot", "rad/s", 0.0, "Yaw rate", vr=21),
        _derived("z", "m", "Down position of the centre of mass (NED: negative above ground)",
                 vr=22),
        _derived("speed", "m/s", "Forward speed of the centre of mass, positive forward", vr=23),
        _derived("x_contact", "m", "North position of the ground contact point", vr=24),
        _derived("y_contact", "m", "East position of the ground contact point", vr=25),
        _derived("F_long", "N", "Longitudinal force of the tire on the road (heading frame)",
                 True, vr=26),
        _derived("F_lat", "N", "Lateral force of the tire on the road (heading frame)", True,
                 vr=27),
        _derived("F_normal", "N", "Normal (down) force of the tire on the road, > 0 while in "
                 "contact (the road pushes the tire up as hard)", True, vr=28),
        _derived("mu_required", "1", "Friction coefficient the no-slip assumption needs, "
                 "|tangential| / normal force", True, vr=29),
        _derived("energy", "J", "Total mechanical energy (kinetic + potential, zero at ground)",
                 vr=30),
        _derived("power", "W", "Power supplied by the drive and steer torques", True, vr=31),
        # the initial state
        _start("phi", "rad", 0.0, "roll angle at the start time", _roll_start,
               min=-_HALF_PI, max=_HALF_PI, vr=32),
        _start("theta", "rad", 0.0, "pitch (spin) angle at the start time", vr=33),
        _start("psi", "rad", 0.0, "heading angle at the start time", vr=34),
        _start("x", "m", 0.0, "north position of the centre of mass at the start time", vr=35),
        _start("y", "m", 0.0, "east position of the centre of mass at the start time", vr=36),
        _start("phi_dot", "rad/s", 0.0, "roll rate at the start time", vr=37),
        _start("theta_dot", "rad/s", THETA_DOT_START, "pitch rate at the start time "
               "(negative = forward rolling)", vr=38),
        _start("psi_dot", "rad/s", 0.0, "yaw rate at the start time", vr=39),
        _param("mu_road", "1", MU_ROAD, "Friction coefficient of the road: the validity "
               "monitor flags mu_required above it (and a normal load below 1 % of m g)",
               non_negative, min=0.0, vr=40),
        Var("slip_ends_run", "parameter", description="Validity monitor: true ends the run "
            "(fmi2Discard, like a fall) where the no-slip assumption fails; false (default) "
            "only logs a warning with the time, once per episode", start=False,
            type="Boolean", vr=41),
        Var("no_slip", "output", description="Validity monitor: true while rolling without "
            "slipping holds at this state (mu_required <= mu_road and F_normal >= 1 % of "
            "m g)", start=True, type="Boolean", lazy=True, depends_on_inputs=True, vr=42),
    )

    DOC_NOTES: ClassVar[str] = f"""
<h2>Equations</h2>
<p>Source: J. Hauser and A. Saccon, <i>The driven rolling torus</i>, IFAC World
Congress 2007. The FMU integrates the paper's reduced dynamics (6)
<code>Ibar(phi) phi_ddot + Nbar + Gbar = Bbar u</code> for the rates
(phi_dot, theta_dot, psi_dot), the roll angle, and the rolling-without-slipping
kinematics (7) for theta, psi, x, y. The contact point follows the profile equation (1);
the contact force is <code>f_h = m g e3 + m (Jcwh phi_ddot + Jtilde phi_dot)</code>,
the energy <code>E = 1/2 phi_dot' Ibar phi_dot + m g c3</code>, the supplied power
<code>phi_dot' Bbar u</code>. Frame: north-east-down, z down.</p>
<p>Numerics: adaptive Dormand-Prince 5(4) with dense output (relative tolerance
<code>tolerance</code>, absolute 1e-2 x tolerance, steps at most <code>max_step</code>);
while the inputs stay unchanged its steps run past communication points and the outputs
are interpolated. Communication steps of 50 ms or more are integrated by
Gragg-Bulirsch-Stoer extrapolation (order 14) to their end, with the same tolerances;
an event inside such a step is located with Dormand-Prince.
Inputs are held constant over a communication step. The accuracy does not depend on the
communication step (measured: about 3e-9 rad in phi after 5 s of a driven manoeuvre
at communication steps of 1, 10 and 100 ms, against a DOP853 reference at rtol 1e-12).</p>
<h2>Initial state</h2>
<p>The state at the start time is given by the eight parameters <code>phi_start</code>,
<code>theta_start</code>, <code>psi_start</code>, <code>x_start</code>, <code>y_start</code>,
<code>phi_dot_start</code>, <code>theta_dot_start</code>, <code>psi_dot_start</code> (the
Modelica convention; fixed parameters, so every FMI and SSP tool can set them before
initialization). The state outputs <code>phi</code> ... <code>psi_dot</code> are calculated:
until the first step they equal their start parameter. Setting a state output is refused
with an error that names its start parameter, and the FMU then does not initialize (every
fmi2DoStep returns fmi2Discard), so an old-style start value never runs silently.</p>
<h2>Limits of validity</h2>
<ul>
<li>Rigid wheel, point contact, rolling <b>without slipping</b> on flat horizontal ground.
The validity monitor checks <code>mu_required</code> against the road's
<code>mu_road</code> (default {MU_ROAD!r}) and the normal load against
{LOW_LOAD!r} m g: where either fails it logs a warning with the time, once per episode
(<code>logStatusWarning</code>), or with <code>slip_ends_run</code> = true ends the run
there (fmi2Discard, like a fall). The output <code>no_slip</code> says whether the
assumption holds at the current state.</li>
<li>|phi| &lt; pi/2. The run ends with fmi2Discard (FMU terminated, outputs at the last
valid state) when |phi| reaches <code>phi_max</code> (default {PHI_MAX!r} rad) or the
normal load <code>F_normal</code> reaches zero (the wheel would leave the road).</li>
<li>Profile: rho(phi) &gt;= 0 and the contact point on the same side of the axle
(c4 &gt; 0) for |phi| &lt;= phi_max; otherwise initialization fails.</li>
<li>Straight upright rolling is stable above a pitch rate of
<code>theta_dot^2 &gt; m g r Ix / (Iy (Iy + m R^2))</code>, R = r + rho (about 2.95 rad/s
for the default wheel); the default start (theta_dot_start = {THETA_DOT_START!r} rad/s,
{SPEED_START!r} m/s) is stable.</li>
</ul>
"""

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.model: TorusModel | None = None
        self.stepper: Stepper | None = None
        self._model_key: tuple | None = None
        self._work = [0]  # right-hand sides of the current doStep (the work budget)
        self._max_span = MAX_STEPS_PER_DOSTEP * MAX_STEP  # longest step check_step accepts
        self._check_all = False  # wheel parameters of unusual size: check every step
        self._slipping = False  # validity monitor: inside an episode (no-slip fails)
        self._low_load = 0.0  # the monitor's "normal load close to zero" (N), set by _build
        self._monitor: tuple[Event, Event] | None = None  # (episode start, episode end)

    # ------------------------------------------------------------------ set-up
    def _parameter_key(self) -> tuple:
        return tuple(getattr(self, n) for n in PARAMETER_NAMES)

    def _build(self) -> list[str]:
        """Build model and stepper from the parameter attributes (no start state)."""
        problems: list[str] = []
        if self.r + self.rho <= 0.0:
            return ["r + rho must be > 0: the wheel has no size"]
        try:
            profile = profile_from_parameters(self.r, self.rho, self.k2, self.k4)
            params = TorusParameters(m=self.m, Ix=self.Ix, Iy=self.Iy, g=self.g,
                                     castor_angle=self.castor_angle, profile=profile)
            problems = params.problems(self.phi_max)
            if problems:
                return problems
            model = TorusModel(params, phi_max=self.phi_max)
        except Exception as exc:  # noqa: BLE001 - a ProfileError or bad numbers
            return [str(exc)]
        self.model = model
        phi_max = self.phi_max

        def g_fall(y, f):
            return phi_max - abs(y[0])

        force_of = model.contact_force_of
        last = [None, None, None]  # (y, f, contact force at them)

        def force(y, f):
            # the lift-off event and the monitor look at the same point (y, f): one contact
            # force for both (the solver never mutates its lists, so identity is equality)
            if f is not last[1] or y is not last[0]:
                last[0], last[1], last[2] = y, f, force_of(y, f)
            return last[2]

        def g_contact(y, f):
            # F_normal from the state and its derivative (the accelerations f[5:8])
            return force(y, f)[2]

        mu_road, low, keep = self.mu_road, LOW_LOAD * self.m * self.g, 1.0 - MONITOR_HYSTERESIS
        self._low_load = low  # (the no_slip output's threshold too)

        def g_slip(y, f):
            # > 0 while rolling without slipping is plausible: an episode starts at zero
            fl, ft, fn = force(y, f)
            return slip_margin(math.hypot(fl, ft), fn, mu_road, low)

        def g_slip_end(y, f):
            # > 0 during an episode; it ends inside the thresholds by the hysteresis
            fl, ft, fn = force(y, f)
            return -slip_margin(math.hypot(fl, ft), fn, mu_road, low, keep)

        self._monitor = (
            Event("slip", g_slip, f"the no-slip assumption fails: mu_required reached "
                  f"mu_road = {mu_road!r} or F_normal fell to {LOW_LOAD!r} m g"),
            Event("slip_end", g_slip_end, "rolling without slipping holds again"))
        self._events = [
            Event("fall", g_fall, f"the wheel fell over: |phi| reached phi_max = {phi_max!r} rad"),
            Event("lift_off", g_contact, "the wheel leaves the road: the normal load F_normal "
                  "reached zero"),
            self._monitor[0],
        ]
        self._model_key = self._parameter_key()
        self._max_span = MAX_STEPS_PER_DOSTEP * self.max_step
        sizes = (self.r + self.rho, self.m, self.Ix, self.Iy)
        self._check_all = not (all(1e-6 <= v <= 1e6 for v in sizes) and self.g <= 1e6
                               and abs(self.k2) <= 1e6 and abs(self.k4) <= 1e6)
        return problems

    def normal_load(self, y: list, f: list) -> float:
        """The contact event's function: F_normal from the state and its derivative (N)."""
        return self._events[1].g(y, f)

    def _tolerances(self) -> tuple[float, float]:
        rtol = self.experiment_tolerance if self.experiment_tolerance is not None \
            else self.tolerance
        return rtol, rtol * 1e-2

    def setup_model(self, start_time: float, tolerance: float | None) -> list[str]:
        problems = self._build()
        if problems:
            return problems
        y0 = [getattr(self, n) for n in START_PARAMETERS]
        (self.phi, self.theta, self.psi, self.x, self.y, self.phi_dot, self.theta_dot,
         self.psi_dot) = y0
        if not abs(y0[0]) < self.phi_max:
            return [f"initial roll angle |phi_start| = {abs(y0[0])!r} rad is at or beyond "
                    f"phi_max = {self.phi_max!r} rad"]
        args = (self.tau_drive, self.tau_steer)
        rtol, atol = self._tolerances()
        rhs = self.model.make_rhs()
        f0 = rhs(y0, *args)
        fn = self.normal_load(y0, f0)
        if not fn > 0.0:
            return [f"the initial state has no normal load (F_normal = {fn!r} N): the wheel "
                    "would leave the road at once"]
        slipping = not self._monitor[0].g(y0, f0) > 0.0
        if slipping and self.slip_ends_run:
            return ["the no-slip assumption fails at the initial state ("
                    + self._contact_summary(y0) + ") and slip_ends_run is set"]
        try:
            self.stepper = self._make_stepper(rhs, start_time, y0, args)
        except Exception as exc:  # noqa: BLE001
            return [f"the integrator could not start: {exc!r}"]
        self._slipping = False
        if slipping:
            self._monitor_switch(self._monitor[0], start_time, y0)
        self.log_event(f"initialized at t = {start_time!r} s with rtol = {rtol!r}, "
                       f"atol = {atol!r}, max_step = {self.max_step!r} s")
        return []

    def _make_stepper(self, rhs, t0: float, y0: list, args: tuple) -> Stepper:
        """Dormand-Prince 5(4) with dense output for short communication steps and
        look-ahead, extrapolation (GBS, order 14) for long ones (>= 50 ms); events."""
        rtol, atol = self._tolerances()
        work = self._work = [0]
        budget = MAX_RHS_PER_DOSTEP
        plain = rhs

        def rhs(y, tau_drive, tau_steer):
            # every right-hand side of a doStep is counted (steps, rejections, event
            # location, extrapolation): its work budget, so that no call can hang the host
            # (one call and an add per right-hand side of ~15 us: below the noise)
            n = work[0] = work[0] + 1
            if n > budget:
                raise RuntimeError(_OVER_BUDGET.format(budget))
            return plain(y, tau_drive, tau_steer)

        solver = DormandPrince45(rhs, t0, y0, rtol=rtol, atol=atol, h_max=self.max_step,
                                 args=args)
        return Stepper(solver, self._events,
                       extrapolation=Extrapolation(rhs, rtol=rtol, atol=atol,
                                                   h_max=self.max_step))

    def _set_one(self, vr: int, value, kind: str) -> str | None:
        """The initial state is set through ``<state>_start`` only: a set start parameter
        shows at once in its state output (readable in initialization mode); setting a
        state output before initialization is an error that also makes initialization
        fail, so an importer using the old way cannot run with a state it did not ask for."""
        msg = super()._set_one(vr, value, kind)
        spec = self._specs[vr] if 0 <= vr < len(self._specs) else None
        if self.phase not in (INSTANTIATED, INITIALIZATION) or spec is None:
            return msg
        name = spec.name
        if msg is None and name in _STATE_OF:
            setattr(self, _STATE_OF[name], getattr(self, name))
        elif msg is not None and name in _START_OF:
            hint = f"the initial value of the output {name} is the parameter {_START_OF[name]}"
            self._refused[name] = f"cannot be set: {hint}; set {_START_OF[name]} instead"
            msg += f" ({hint}: set {_START_OF[name]} = {value!r} instead)"
        return msg

    # ------------------------------------------------------------------ stepping
    def check_step(self, t0: float, t1: float) -> str | None:
        if t1 - t0 <= self._max_span:  # (False for a non-finite end time too)
            return None
        if not math.isfinite(t1):
            return f"the end time {t1!r} is not finite"
        return (f"it needs more than {MAX_STEPS_PER_DOSTEP} internal steps of at most "
                f"max_step = {self.max_step!r} s (split it into shorter steps)")

    def advance(self, t0: float, t1: float) -> str | None:
        st = self.stepper
        t_prev, y_prev = st.t_comm, st.y_comm
        self._work[0] = 0
        args = (self.tau_drive, self.tau_steer)
        if args != st.solver.args and self._monitor_jump(t0, st.y_comm, args):
            return self._terminal(self._monitor[0], t0, st.y_comm)  # slip_ends_run
        ev = st.advance(t1, args)
        t_switch = None
        while ev is not None and ev.name in _MONITOR_EVENTS and not (
                ev.name == "slip" and self.slip_ends_run):
            if st.t_comm == t_switch:
                # the opposite switch at the very time of the last one: the contact forces
                # jump across both thresholds within a time ulp (no episode to warn about)
                raise FloatingPointError(_ZERO_EPISODE.format(t=st.t_comm))
            t_switch = st.t_comm
            self._monitor_switch(ev, st.t_comm, st.y_comm)  # warn, then go on to t1
            ev = st.advance(t1, args)
        y = st.y_comm
        # the rates and torques decide whether a derived output can overflow; angles and
        # positions only when near the float limit (cheap tests on the hot path)
        a, b, c, u, w = y[5], y[6], y[7], self.tau_drive, self.tau_steer
        big = not (a * a + b * b + c * c + u * u + w * w <= _SCREEN2)
        if not -1e300 < sum(y) < 1e300:
            for v in y:
                if v - v != 0.0:  # NaN or inf (an accepted step can overflow)
                    st.t_comm, st.y_comm = t_prev, y_prev
                    raise FloatingPointError(f"the state became non-finite: {y!r}")
            big = True
        (self.phi, self.theta, self.psi, self.x, self.y, self.phi_dot, self.theta_dot,
         self.psi_dot) = y
        if big or self._check_all:
            # magnitudes where a derived output may overflow: check them now (fmi2OK must
            # never come with a NaN/inf output)
            self.mark_outputs_dirty()
            bad = self.non_finite_outputs()
            if bad and ev is None:
                st.t_comm, st.y_comm = t_prev, y_prev
                raise FloatingPointError("the outputs are not finite: " + ", ".join(bad))
        if ev is None:
            return None
        self.time = st.t_comm
        return self._terminal(ev, st.t_comm, y)

    def _terminal(self, ev: Event, t: float, y: list) -> str:
        """The message of a terminal event at ``t`` (state ``y``)."""
        detail = f"; {self._contact_summary(y)}" if ev.name == "slip" else ""
        return (f"{ev.message} at t = {t!r} s (phi = {y[0]!r} rad{detail}); the FMU "
                "terminated: the outputs hold this last valid state")

    def _monitor_jump(self, t: float, y: list, args: tuple) -> bool:
        """New inputs at ``t`` may start or end an episode at once (no crossing inside a
        step to locate): check there. True when the run must end (slip_ends_run)."""
        # the solver restarts with the new inputs here, so their derivative is its first
        # stage (one right-hand side per changed input instead of two)
        f = self.stepper.set_inputs(args)
        watched = self._monitor[1 if self._slipping else 0]
        if watched.g(y, f) > 0.0:
            return False
        if not self._slipping and self.slip_ends_run:
            return True
        self._monitor_switch(watched, t, y)
        return False

    def _contact_summary(self, y: list) -> str:
        out = self.model.outputs(y, self.tau_drive, self.tau_steer)
        return (f"mu_required = {out['mu_required']:.6g}, mu_road = {self.mu_road!r}, "
                f"F_normal = {out['F_normal']:.6g} N")

    def _monitor_switch(self, ev: Event, t: float, y: list) -> None:
        """An episode of the validity monitor starts or ends at ``t``: say so, and watch
        for the opposite crossing from here on."""
        start = ev.name == "slip"
        self._slipping = start
        if self.stepper is not None:
            self.stepper.events[2] = self._monitor[1 if start else 0]
        if start:
            self.log_warning(f"t = {t!r} s: the no-slip assumption does not hold ("
                             + self._contact_summary(y) + f", threshold {LOW_LOAD!r} m g): "
                             "the motion is not physical while this lasts (warned once per "
                             "episode; slip_ends_run = true ends the run instead)")
        else:
            self.log_event(f"t = {t!r} s: rolling without slipping holds again ("
                           + self._contact_summary(y) + ")")

    def on_failure(self) -> None:
        st = self.stepper
        self._work[0] = 0  # (the restart below evaluates the model: not this step's work)
        # the outputs first: restarting the solver evaluates the model and may fail too
        (self.phi, self.theta, self.psi, self.x, self.y, self.phi_dot, self.theta_dot,
         self.psi_dot) = st.y_comm
        st.reset(st.t_comm, st.y_comm, (self.tau_drive, self.tau_steer))

    def compute_outputs(self) -> None:
        # While stepping the parameters are fixed and the model matches them (a restored
        # FMU state rebuilds it), so the parameter comparison is skipped on the hot path.
        if self.phase != STEPPING and (self.model is None
                                       or self._model_key != self._parameter_key()):
            # before initialization ends: the outputs of the start values, when valid
            if self.stepper is not None or self._build():
                return
        u = (self.tau_drive, self.tau_steer)
        st = self.stepper
        if self.phase == STEPPING and st.y_comm is st.solver.y and st.solver.args == u:
            # the last step ended on this communication point with these inputs: the
            # solver's derivative there is the right-hand side the outputs need (measured:
            # 39.2k -> 26.7k instructions for the outputs)
            self.__dict__.update(self.model.outputs(st.y_comm, *u, st.solver.f))
        else:
            self.__dict__.update(self.model.outputs(
                [self.phi, self.theta, self.psi, self.x, self.y, self.phi_dot, self.theta_dot,
                 self.psi_dot], *u))
        self.no_slip = slip_margin(math.hypot(self.F_long, self.F_lat), self.F_normal,
                                   self.mu_road, self._low_load) >= 0.0

    # ------------------------------------------------------------------ state
    def get_model_state(self) -> dict:
        return {"stepper": None if self.stepper is None else self.stepper.get_state(),
                "slipping": self._slipping}

    def set_model_state(self, state: dict) -> None:
        st = state.get("stepper")
        if st is None:
            if self.phase == STEPPING:
                raise ValueError("the state is stepping but has no integrator state")
            self.stepper = None
            return
        if self.stepper is None or self._model_key != self._parameter_key():
            problems = self._build()
            if problems:
                raise ValueError("the saved parameters are invalid: " + "; ".join(problems))
            self.stepper = self._make_stepper(self.model.make_rhs(), self.time,
                                              [getattr(self, n) for n in STATE_OUTPUTS],
                                              (self.tau_drive, self.tau_steer))
        slipping = state.get("slipping", False)
        solver = st.get("solver") if isinstance(st, dict) else None
        rtol, atol = self._tolerances()
        if not isinstance(slipping, bool) or not isinstance(solver, dict) or (
                solver.get("rtol"), solver.get("atol"), solver.get("h_max")) != (
                rtol, atol, self.max_step):
            raise ValueError("the integrator state does not fit the saved parameters "
                             "(tolerances, max_step) or is malformed")
        self.stepper.set_state(st)
        self._slipping = slipping
        self.stepper.events[2] = self._monitor[1 if self._slipping else 0]


#: the derived outputs: the lazy Real outputs of the table, in its order -- the keys of
#: ``TorusModel.outputs``, in C ``out[OUT_<name>]`` of ``torus_outputs`` (config.h)
DERIVED_OUTPUTS = tuple(v.name for v in RollingTorus.VARIABLES if v.lazy and v.type == "Real")
#: the parameters the model is built from (all but the initial state): a change of one
#: rebuilds it (Python ``_parameter_key``, C ``MODEL_PARAMETER_VRS``)
PARAMETER_NAMES = tuple(v.name for v in RollingTorus.VARIABLES
                        if v.causality == "parameter" and v.name not in START_PARAMETERS)
