"""The FMI 2.0 co-simulation call sequence as one table (FMI 2.0 section 4.2.4).

:data:`ALLOWED` says, for every call that depends on the state of an instance, in which
states (:data:`PHASES`) it is allowed and why it is refused elsewhere; :func:`refusal`
is the one check every such call of :class:`torus_fmu.fmu.base.FmuSlaveBase` makes
first (the habit of the Modelica Reference-FMUs: a state mask per call and one
assertion). A refused call changes nothing and logs an fmi2Error; what status the host
sees is in :mod:`torus_fmu.fmu.status`.

Transitions: instantiated -> (fmi2EnterInitializationMode) initialization ->
(fmi2ExitInitializationMode) stepping, or invalid when the configuration is refused;
fmi2Terminate, a terminal event or a failed step -> terminated (invalid stays invalid);
fmi2Reset makes pythonfmu create a fresh instance (instantiated); fmi2SetFMUstate
restores the state saved with the FMU state.

Standard library only: the build copies this module into each FMU.
"""

from __future__ import annotations

__all__ = [
    "ALLOWED",
    "INITIALIZATION",
    "INSTANTIATED",
    "INVALID",
    "PHASES",
    "SET_FIXED",
    "STEPPING",
    "TERMINATED",
    "refusal",
]

INSTANTIATED, INITIALIZATION, STEPPING, TERMINATED, INVALID = (
    "instantiated", "initialization", "stepping", "terminated", "invalid")
#: the states of an instance; INVALID: initialization was exited with an invalid
#: configuration (the FMU never steps; only fmi2Reset, the state calls and free help)
PHASES = (INSTANTIATED, INITIALIZATION, STEPPING, TERMINATED, INVALID)

#: pseudo-call: setting a fixed parameter or an output whose start value is exact
SET_FIXED = "set a fixed parameter or exact start value"

#: call -> (states in which it is allowed, the rule said when it is refused)
ALLOWED: dict[str, tuple[frozenset[str], str]] = {
    "fmi2SetupExperiment": (frozenset({INSTANTIATED}),
                            "only allowed before fmi2EnterInitializationMode"),
    "fmi2EnterInitializationMode": (frozenset({INSTANTIATED}),
                                    "only allowed once after instantiation or fmi2Reset"),
    "fmi2ExitInitializationMode": (frozenset({INITIALIZATION}),
                                   "not in initialization mode (call "
                                   "fmi2EnterInitializationMode first)"),
    "fmi2DoStep": (frozenset({STEPPING}),
                   "only allowed after fmi2ExitInitializationMode and before the FMU "
                   "terminates"),
    SET_FIXED: (frozenset({INSTANTIATED, INITIALIZATION}),
                "can only be set before fmi2ExitInitializationMode"),
    "fmi2Terminate": (frozenset(PHASES), ""),
}

#: why a call needing another state is refused in a state (said in the message)
_MEANING = {
    INSTANTIATED: "initialization mode has not been exited",
    INITIALIZATION: "initialization mode has not been exited",
    STEPPING: "the FMU is stepping",
    TERMINATED: "the FMU has terminated",
    INVALID: "the configuration is invalid (see the error at initialization)",
}

def refusal(call: str, phase: str, detail: str = "") -> str | None:
    """None when ``call`` is allowed in ``phase``, else why it is refused (the tail of the
    logged message: ``"<rule> (now <phase>: <what that means><detail>)"``)."""
    allowed, rule = ALLOWED[call]
    if phase in allowed:
        return None
    return f"{rule} (now {phase}: {_MEANING[phase]}{detail})"
