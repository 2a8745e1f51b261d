"""Every default of torus_fmu, written once (standard library only: the FMUs carry a copy).

The physics core (:mod:`torus_fmu.core.dynamics`), both FMUs' variable tables
(:mod:`torus_fmu.fmu.rolling_torus`, :mod:`torus_fmu.fmu.steering_controller`), the run-time
control law (:mod:`torus_fmu.core.control_law`) and its design
(:mod:`torus_fmu.core.control_design`)
read their defaults from here; nothing else types these numbers. SI units.
"""

from __future__ import annotations

import math
from types import MappingProxyType

# ----------------------------------------------------------------- the paper's wheel
#: The motorcycle wheel of Hauser & Saccon (IFAC 2007): a standard torus of tube-centre
#: radius ``r`` and tube radius ``rho`` (m), mass ``m`` (kg), diametral and axle moments
#: of inertia ``Ix``, ``Iy`` (kg m^2), gravity ``g`` (m/s^2) and a vertical steer axis
#: (``castor_angle`` theta_st = 0 rad). Names as the FMU parameters.
PAPER_WHEEL = MappingProxyType({"r": 0.2, "rho": 0.1, "m": 14.7, "Ix": 0.38, "Iy": 0.64,
                                "g": 9.81, "castor_angle": 0.0})
#: profile coefficients of ``rho(phi) = rho (1 + k2 phi^2 + k4 phi^4)``: 0 = standard torus
K2 = 0.0
K4 = 0.0
#: the largest |phi| (rad) at which the model's geometry is checked (``c4 > 0``, the
#: profile's radius positive: ``TorusParameters.problems``, ``Profile.problems``); the
#: steering law clamps the measured roll angle to it (the native controller takes it
#: through config.h)
PHI_GEOMETRY = 0.5 * math.pi - 1e-6

# ----------------------------------------------------------------- the default start
#: initial pitch rate (rad/s): straight upright rolling forward, well above the upright
#: stability threshold (about 2.95 rad/s for the paper's wheel)
THETA_DOT_START = -10.0
#: the forward speed of that start, ``-theta_dot (r + rho)`` (m/s); also the controller's
#: default speed reference (tests/core/test_defaults.py checks it against the physics)
SPEED_START = 3.0

# ----------------------------------------------------------------- RollingTorus numerics
#: relative tolerance of the integrator (the FMU's absolute tolerance is 1e-2 x it)
TOLERANCE = 1e-8
#: largest internal integration step (s)
MAX_STEP = 0.1
#: the work budget of one DoStep (both FMU kinds): the most right-hand sides of the model
#: it may evaluate, every one counted (steps, rejected steps, event location,
#: extrapolation); a step that needs more fails with a message. The native FMU's worst
#: case is about 20 ms (docs/robustness.md), the pythonfmu FMU's about 3 s.
MAX_RHS_PER_DOSTEP = 100_000
#: a step longer than this many internal steps of max_step is refused up front: a long step
#: is integrated by extrapolation, 50 right-hand sides per internal step (Extrapolation's
#: k^2 + 1), so it could not finish within the budget
MAX_STEPS_PER_DOSTEP = MAX_RHS_PER_DOSTEP // 50
#: roll angle (rad) whose reaching ends the run: the wheel fell over
PHI_MAX = 1.2
#: friction coefficient of the road (a dry road) the validity monitor checks mu_required
#: against
MU_ROAD = 1.0

# ----------------------------------------------------------------- the steering controller
#: torque limits (N m): |tau_steer| and |tau_drive| are saturated there; also the torque
#: scales of the LQR weights (Bryson's rule)
TAU_STEER_MAX = 20.0
TAU_DRIVE_MAX = 20.0
#: poles (rad/s) of the third-order reference filters omega^3 / (s + omega)^3
ROLL_OMEGA = 5.0
SPEED_OMEGA = 2.0
#: the gain schedule's grids: roll -30..30 deg every 2 deg; speed 0.2..4 m/s, geometric
PHI_GRID_DEG = tuple(2.0 * k for k in range(-15, 16))
SPEED_GRID_RANGE = (0.2, 4.0)
SPEED_GRID_POINTS = 17

# ------------------------------------------ linearization (torus_fmu.cosim.linearization)
#: relative step of the central differences where an FMU gives no directional
#: derivatives: h = LINEARIZE_STEP max(1, |z|)
LINEARIZE_STEP = 1e-6

# ----------------------------------------------------- the manoeuvre-tracking controller
#: Bryson's rule of the time-varying LQR along a plan (torus_fmu.analysis.tracking_design):
#: the largest acceptable deviation of each tracked state (rad, rad/s, m) and torque (N m);
#: Q = diag(1 / dev^2) over the tracked states, R = diag(1 / dev^2) over the torques.
#: Roll 0.25 deg and pitch rate 3 deg/s (chosen over 0.5 deg and 5 deg/s, with which 5 % of
#: 20 plants of m, Ix, Iy, r, rho x 0.9..1.1 left the roll-in's roll by over 0.5 deg: none,
#: the worst 0.34 deg; the 1 deg start disturbance then saturates the steer torque briefly)
TRACKING_WEIGHTS = MappingProxyType({
    "phi": 0.00436332313, "phi_dot": 0.0872664626, "theta_dot": 0.0523598776,
    "psi_dot": 0.0872664626, "psi": 0.0174532925, "x": 0.5, "y": 0.02,
    "tau_drive": 5.0, "tau_steer": 5.0})
#: the time grid the tracking plan is resampled on (s): the gains and the planned states
#: at every 5 ms (the communication step of the closed loop)
TRACKING_RESOLUTION = 0.005
#: time constant (s) of the bumpless handover from the tracking law to the steady-turn law:
#: the two laws' torque difference at the plan's end decays as exp(-t / TRACKING_BLEND)
TRACKING_BLEND = 0.05
