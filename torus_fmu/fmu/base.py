"""The shared FMI 2.0 co-simulation layer of the project's pythonfmu slaves.

Every FMU of the project (``RollingTorus``, ``SteeringController``) derives from
:class:`FmuSlaveBase` and declares its interface once, as a tuple of
:class:`~torus_fmu.fmu.variables.Var` in the class attribute ``VARIABLES``. This module
does everything FMI-specific that is not physics, from four smaller ones:

* :mod:`torus_fmu.fmu.variables` -- the ``Var`` declaration and value checks;
* :mod:`torus_fmu.fmu.lifecycle` -- the call-state table and its one check;
* :mod:`torus_fmu.fmu.status` -- the status each failure gives, written once (the FMU
  documentation and the documentation site are made from or checked against it);
* :mod:`torus_fmu.fmu.pythonfmu_compat` -- every work-around for pythonfmu 0.7.0's C
  wrapper (the ``<0.8`` pin has that one file to revisit).

Here: registration of the variables with pythonfmu (values live in plain instance
attributes ``self.<name>``, with fast list-based ``get_real``/``set_real``); validation
at the call that brings a bad value; no Python exception ever escapes into the C wrapper
(that would be fmi2Fatal and leaves the instance in a state where freeing it can crash
the host); logging in the categories FMI tools expect (:data:`LOG_CATEGORIES`); the FMU
state (get/set/serialize) as a JSON-safe dict: all variables, the lifecycle, and the
model's own internals from :meth:`FmuSlaveBase.get_model_state`.

A subclass implements (all optional except :meth:`advance`):

``setup_model(start_time, tolerance) -> list[str]``
    called by exit_initialization_mode: build the model from the parameter and
    start-value attributes; return the list of problems (empty = valid).
``advance(t0, t1) -> str | None``
    integrate over ``[t0, t1]`` with the current inputs and write the outputs'
    attributes; return None, or a message when a terminal event stopped it
    (state/outputs then at the event). May raise: the base catches and logs.
``compute_outputs()``
    set the attributes of the ``lazy`` outputs (computed at most once per step,
    only when a host reads one of them).
``get_model_state() -> dict`` / ``set_model_state(dict)``
    JSON-safe internals (e.g. ``Stepper.get_state()``) for FMU state save/restore.
``on_failure()``
    restore the model to the last communication point after an exception.
``check_step(t0, t1) -> str | None``
    a message refuses the step before it starts (state kept, not terminated),
    e.g. when it could not finish in reasonable time.

With ``VALIDATE_OUTPUTS = True`` (the default) every completed step computes the lazy
outputs and checks that all Real outputs are finite, the model state being saved before
each step and restored when they are not (a model may switch it off and check cheaper
itself); exit_initialization_mode always checks them.

This module imports only the standard library, pythonfmu and its sibling modules: the
build copies them into each FMU (under a content-hashed package name) next to the
physics core.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from operator import attrgetter
from typing import Any, ClassVar

from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

from .lifecycle import (
    INITIALIZATION,
    INSTANTIATED,
    INVALID,
    PHASES,
    SET_FIXED,
    STEPPING,
    TERMINATED,
    refusal,
)
from .pythonfmu_compat import CompatSlave
from .variables import Var, finite, non_negative, positive, typed, value_references

__all__ = [
    "INITIALIZATION",
    "INSTANTIATED",
    "INVALID",
    "LOG_CATEGORIES",
    "STEPPING",
    "TERMINATED",
    "FmuSlaveBase",
    "Var",
    "finite",
    "positive",
    "non_negative",
]

#: Log categories of every FMU of the project (name -> description).
LOG_CATEGORIES: dict[str, str] = {
    "logEvents": "Terminal events (falling over, losing contact) and lifecycle changes.",
    "logStatusWarning": "Messages with status fmi2Warning.",
    "logStatusDiscard": "Messages with status fmi2Discard (a step that was not completed).",
    "logStatusError": "Messages with status fmi2Error (refused values, invalid parameters).",
    "logStatusFatal": "Messages with status fmi2Fatal.",
    "logAll": "All messages.",
}

#: version of the FMU state layout (``_get_fmu_state``); a state of another layout is refused
STATE_FORMAT = 1
#: serialized FMU states longer than this are refused unread (a state has a few kB)
MAX_STATE_BYTES = 1 << 20

_CAUSALITY = {c.name: c for c in Fmi2Causality}
_VARIABILITY = {v.name: v for v in Fmi2Variability}
_INITIAL = {i.name: i for i in Fmi2Initial}


class FmuSlaveBase(CompatSlave):
    """Base of the project's pythonfmu co-simulation slaves (see the module doc).

    Subclasses set ``VARIABLES`` (tuple of :class:`Var`) and optionally
    ``DESCRIPTION``, ``AUTHOR``, ``VERSION``, ``LICENSE``, ``DEFAULT_EXPERIMENT``
    (``dict(start_time=, stop_time=, step_size=, tolerance=)``) and implement
    :meth:`advance`. Values live in ``self.<name>``; a subclass writes its outputs
    there. ``self.time`` is the last communication point.
    """

    VARIABLES: ClassVar[tuple[Var, ...]] = ()
    DESCRIPTION: ClassVar[str] = ""
    AUTHOR: ClassVar[str] = "torus_fmu developers"
    VERSION: ClassVar[str] = "0.1.0"
    LICENSE: ClassVar[str] = "MIT"
    DEFAULT_EXPERIMENT: ClassVar[dict[str, float] | None] = None
    #: relative tolerance on ``current_time`` matching the last communication point
    TIME_RTOL: ClassVar[float] = 1e-9
    #: after each completed step: compute the lazy outputs, fail the step when a Real
    #: output is not finite (never report fmi2OK with NaN/inf outputs)
    VALIDATE_OUTPUTS: ClassVar[bool] = True

    log_categories = dict(LOG_CATEGORIES)

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        cls = type(self)
        self.author = cls.AUTHOR
        self.version = cls.VERSION
        self.license = cls.LICENSE
        if cls.DESCRIPTION:
            self.description = cls.DESCRIPTION
        if cls.DEFAULT_EXPERIMENT:
            from pythonfmu.default_experiment import DefaultExperiment

            self.default_experiment = DefaultExperiment(**cls.DEFAULT_EXPERIMENT)
        # indexed by value reference (pinned, see Var.vr): a number no variable has is a
        # hole (None), refused by every get/set like an unknown one
        vrs = value_references(cls.VARIABLES)
        n = max(vrs.values(), default=-1) + 1
        self._specs: list[Var | None] = [None] * n
        self._attr: list[str | None] = [None] * n
        self._kind: list[str | None] = [None] * n
        self._lazy_vr: set[int] = set()
        for spec in cls.VARIABLES:
            vr = vrs[spec.name]
            setattr(self, spec.name, typed(spec.type, spec.start))
            kwargs_v = dict(causality=_CAUSALITY[spec.causality],
                            variability=_VARIABILITY[spec.fmi_variability],
                            description=spec.description or None)
            if spec.initial is not None:
                kwargs_v["initial"] = _INITIAL[spec.initial]
            var_cls = {"Real": Real, "Integer": Integer, "Boolean": Boolean}[spec.type]
            self._register_pinned(var_cls(spec.name, **kwargs_v), vr)
            self._specs[vr] = spec
            self._attr[vr] = spec.name
            self._kind[vr] = spec.type
            if spec.lazy:
                self._lazy_vr.add(vr)
        self._by_name = vrs
        self._fast_inputs = {vrs[s.name]: s.name for s in cls.VARIABLES
                             if s.causality == "input" and s.type == "Real" and s.check is None}
        #: value-reference tuple -> (getter of those attributes, reads a lazy output)
        self._real_getters: dict[tuple, tuple[Callable[[Any], tuple], bool]] = {}
        self._real_outputs = [s.name for s in cls.VARIABLES
                              if s.causality == "output" and s.type == "Real"]
        self.phase = INSTANTIATED
        self.time = 0.0
        self.start_time = 0.0
        self.stop_time: float | None = None
        self.experiment_tolerance: float | None = None
        self._outputs_dirty = bool(self._lazy_vr)
        #: names refused at a set call and not corrected since -> message
        self._refused: dict[str, str] = {}

    def _register_pinned(self, var: Any, vr: int) -> None:
        """pythonfmu's ``register_variable`` (0.7.0) with the pinned value reference: it
        numbers by registration order, which would renumber every variable after a new
        one. (Its own get/set, keyed by that number, are all overridden here; its XML
        writes this one.) The attribute holding the value is the variable's name."""
        self.vars[vr] = var
        var.value_reference = vr
        var.getter = lambda: getattr(self, var.local_name)
        if var.variability != Fmi2Variability.constant:
            var.setter = lambda v: setattr(self, var.local_name, v)

    # ------------------------------------------------------------------ logging
    def log_error(self, msg: str) -> None:
        """Log with status fmi2Error in logStatusError."""
        self.log(msg, Fmi2Status.error, "logStatusError")

    def log_warning(self, msg: str) -> None:
        """Log with status fmi2Warning in logStatusWarning."""
        self.log(msg, Fmi2Status.warning, "logStatusWarning")

    def log_event(self, msg: str, status: Fmi2Status = Fmi2Status.ok) -> None:
        """Log in logEvents; a discard-status event is also logged in logStatusDiscard."""
        self.log(msg, status, "logEvents")
        if status == Fmi2Status.discard:
            self.log(msg, status, "logStatusDiscard")

    # ------------------------------------------------------------------ hooks
    def setup_model(self, start_time: float, tolerance: float | None) -> list[str]:
        """Build the model from the current attribute values; return problems."""
        return []

    def advance(self, t0: float, t1: float) -> str | None:  # pragma: no cover - abstract
        """Integrate over ``[t0, t1]``; None, or the message of a terminal event."""
        raise NotImplementedError

    def compute_outputs(self) -> None:
        """Set the attributes of the lazy outputs from the current state and inputs."""

    def get_model_state(self) -> dict:
        """JSON-safe internals beyond the registered variables."""
        return {}

    def set_model_state(self, state: dict) -> None:
        """Restore what :meth:`get_model_state` returned."""

    def on_failure(self) -> None:
        """Called after :meth:`advance` raised: return to the last communication point."""

    def check_step(self, t0: float, t1: float) -> str | None:
        """A message refuses the step ``[t0, t1]`` before it starts (state kept)."""
        return None

    # ------------------------------------------------------------------ helpers
    def mark_outputs_dirty(self) -> None:
        """The lazy outputs must be recomputed before the next read."""
        self._outputs_dirty = True

    def _safe_compute_outputs(self) -> None:
        self._outputs_dirty = False
        try:
            self.compute_outputs()
        except Exception as exc:  # noqa: BLE001 - never escape into the C wrapper
            self.log_error(f"computing the outputs failed: {exc!r}")

    def non_finite_outputs(self) -> list[str]:
        """Names of the Real outputs that are not finite (lazy ones computed first)."""
        if self._outputs_dirty:
            self._safe_compute_outputs()
        bad = []
        for name in self._real_outputs:
            v = getattr(self, name)
            if not (isinstance(v, float) and v - v == 0.0):
                bad.append(f"{name} = {v!r}")
        return bad

    # ------------------------------------------------------------------ lifecycle
    def _refused_call(self, call: str, args: str = "") -> bool:
        """The one call-state check (:data:`~torus_fmu.fmu.lifecycle.ALLOWED`): log and
        return True when ``call`` is not allowed now (``args``: said after its name)."""
        phase = self.phase
        why = refusal(call, phase, f" at t = {self.time!r}" if phase == TERMINATED else "")
        if why is None:
            return False
        self.log_error(f"{call}{args}: refused, {why}; nothing changed")
        return True

    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        try:
            if self._refused_call("fmi2SetupExperiment", f"(startTime = {start_time!r})"):
                return
            if not math.isfinite(start_time):
                self.log_error(f"fmi2SetupExperiment: start time {start_time!r} is not finite;"
                               " keeping 0")
                self._refused["startTime"] = "start time not finite"
                return
            self.start_time = float(start_time)
            self.time = float(start_time)
            self.stop_time = stop_time
            if tolerance is not None:
                if math.isfinite(tolerance) and 0.0 < tolerance < 1.0:
                    self.experiment_tolerance = float(tolerance)
                else:
                    self.log_warning(f"fmi2SetupExperiment: tolerance {tolerance!r} ignored"
                                     " (must be in (0, 1)); using the tolerance parameter")
        except Exception as exc:  # noqa: BLE001
            self.log_error(f"fmi2SetupExperiment failed: {exc!r}")

    def enter_initialization_mode(self) -> None:
        if self._refused_call("fmi2EnterInitializationMode"):
            return
        self.phase = INITIALIZATION

    def exit_initialization_mode(self) -> None:
        if self._refused_call("fmi2ExitInitializationMode"):
            return
        try:
            problems = [f"{name}: {msg}" for name, msg in self._refused.items()]
            if not problems:
                problems = list(self.setup_model(self.start_time, self.experiment_tolerance))
            if not problems:
                self._outputs_dirty = bool(self._lazy_vr)
                bad = self.non_finite_outputs()
                if bad:
                    problems = ["the outputs at the initial state are not finite: "
                                + ", ".join(bad)]
        except Exception as exc:  # noqa: BLE001
            problems = [f"setting up the model failed: {exc!r}"]
        if problems:
            self.phase = INVALID
            self.log_error("fmi2ExitInitializationMode: invalid configuration, the FMU will "
                           "not step: " + "; ".join(problems))
            return
        self.phase = STEPPING
        self._outputs_dirty = bool(self._lazy_vr)

    def terminate(self) -> None:
        if self.phase != INVALID:
            self.phase = TERMINATED

    # ------------------------------------------------------------------ stepping
    def do_step(self, current_time: float, step_size: float) -> bool:
        """One communication step; False = fmi2Discard (see the module doc table)."""
        if self.phase != STEPPING and self._refused_call("fmi2DoStep",
                                                          f" at t = {current_time!r}"):
            return False
        t_last = self.time
        if not (step_size > 0.0 and step_size < math.inf):
            self.log_error(f"fmi2DoStep at t = {current_time!r}: step size {step_size!r} must be"
                           " finite and > 0; step refused, state kept")
            return False
        if current_time != t_last and not (
                abs(current_time - t_last) <= self.TIME_RTOL * max(1.0, abs(t_last))):
            self.log_error(f"fmi2DoStep: current time {current_time!r} is not the last "
                           f"communication point {t_last!r}; step refused, state kept")
            return False
        if self._refused:
            self.log_error(f"fmi2DoStep at t = {t_last!r}: refused, invalid input(s) "
                           + "; ".join(f"{k}: {v}" for k, v in self._refused.items())
                           + "; state kept, set valid values to continue")
            return False
        t_end = current_time + step_size
        if not math.isfinite(t_end):  # (the native FMUs' layer_do_step refuses it the same)
            self.log_error(f"fmi2DoStep at t = {current_time!r}: the end time t + h = "
                           f"{t_end!r} is not finite; step refused, state kept")
            return False
        if not t_end > t_last:  # h below the resolution of t: time would not advance
            self.log_error(f"fmi2DoStep at t = {current_time!r}: step size {step_size!r} does "
                           f"not advance the time (t + h = {t_end!r} s in floating point, not "
                           f"after the last communication point {t_last!r} s); step refused, "
                           "state kept")
            return False
        try:
            problem = self.check_step(t_last, t_end)
        except Exception as exc:  # noqa: BLE001
            problem = f"checking the step failed: {exc!r}"
        if problem:
            self.log_error(f"fmi2DoStep from t = {t_last!r} with step size {step_size!r}: "
                           f"refused, {problem}; state kept")
            return False
        snapshot = None
        try:
            if self.VALIDATE_OUTPUTS:  # to undo a step whose outputs are not finite
                snapshot = self.get_model_state()
            event = self.advance(t_last, t_end)
            if event is None and self.VALIDATE_OUTPUTS:
                self._outputs_dirty = bool(self._lazy_vr)
                bad = self.non_finite_outputs()
                if bad:
                    raise FloatingPointError("the outputs are not finite: " + ", ".join(bad))
        except Exception as exc:  # noqa: BLE001 - never escape into the C wrapper
            try:
                if snapshot is not None:
                    self.set_model_state(snapshot)
                self.on_failure()
            except Exception as exc2:  # noqa: BLE001
                self.log_error(f"restoring after a failure failed: {exc2!r}")
            self.phase = TERMINATED
            self._outputs_dirty = bool(self._lazy_vr)
            self.log_error(f"fmi2DoStep from t = {t_last!r} to {t_end!r} failed: {exc!r}; "
                           "outputs kept at the last communication point, FMU terminated")
            return False
        if self._lazy_vr and not (event is None and self.VALIDATE_OUTPUTS):
            self._outputs_dirty = True
        if event is not None:
            self.phase = TERMINATED
            self.log_event(event, Fmi2Status.discard)
            return False
        self.time = t_end
        return True

    # ------------------------------------------------------------------ get / set
    def get_real(self, vrs: list[int]) -> list[float]:
        # a master reads the same value references every step: one attrgetter per list
        # (measured with callgrind, RollingTorus's 18 outputs: 21.8k -> 12.6k instructions a call)
        key = tuple(vrs)
        hit = self._real_getters.get(key)
        if hit is None:
            hit = self._real_getter(key)
        if hit is not None:
            getter, lazy = hit
            if lazy and self._outputs_dirty:
                self._safe_compute_outputs()
            return list(getter(self))
        if self._outputs_dirty and not self._lazy_vr.isdisjoint(vrs):
            self._safe_compute_outputs()
        attr = self._attr
        try:
            if vrs and min(vrs) < 0:
                raise IndexError
            return [getattr(self, attr[vr]) for vr in vrs]
        except (IndexError, AttributeError, TypeError, ValueError):
            out = []
            for vr in vrs:
                if 0 <= vr < len(attr) and self._kind[vr] == "Real":
                    out.append(float(getattr(self, attr[vr])))
                else:
                    self.log_error(f"fmi2GetReal: no Real variable with value reference {vr!r}")
                    out.append(math.nan)
            return out

    def _real_getter(self, key: tuple) -> tuple[Callable[[Any], tuple], bool] | None:
        """The cached getter of a list of Real value references (None: not all valid)."""
        n = len(self._attr)
        if not key or len(self._real_getters) >= 64 or not all(
                type(vr) is int and 0 <= vr < n and self._kind[vr] == "Real" for vr in key):
            return None
        names = [self._attr[vr] for vr in key]
        getter = attrgetter(*names) if len(names) > 1 else (
            lambda obj, name=names[0]: (getattr(obj, name),))
        hit = self._real_getters[key] = (getter, not self._lazy_vr.isdisjoint(key))
        return hit

    def get_integer(self, vrs: list[int]) -> list[int]:
        return [int(v) for v in self._get_typed(vrs, "Integer", 0)]

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        return [bool(v) for v in self._get_typed(vrs, "Boolean", False)]

    def get_string(self, vrs: list[int]) -> list[str]:
        for vr in vrs:
            self.log_error(f"fmi2GetString: no String variable with value reference {vr!r}")
        return ["" for _ in vrs]

    def _get_typed(self, vrs: list[int], kind: str, dummy: Any) -> list:
        if self._outputs_dirty and not self._lazy_vr.isdisjoint(vrs):
            self._safe_compute_outputs()
        out = []
        for vr in vrs:
            if 0 <= vr < len(self._attr) and self._kind[vr] == kind:
                out.append(getattr(self, self._attr[vr]))
            else:
                self.log_error(f"fmi2Get{kind}: no {kind} variable with value reference {vr!r}")
                out.append(dummy)
        return out

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        # fast path (every step of a co-simulation): finite values for Real inputs
        # without a check, nothing refused pending
        fast = self._fast_inputs
        if not self._refused:
            for vr, v in zip(vrs, values):
                if vr not in fast or v - v != 0.0:  # v - v is NaN for NaN and +-inf
                    break
            else:
                for vr, v in zip(vrs, values):
                    setattr(self, fast[vr], v)
                if self._lazy_vr:
                    self._outputs_dirty = True
                return
        self._set_typed(vrs, values, "Real")

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        self._set_typed(vrs, values, "Integer")

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        self._set_typed(vrs, values, "Boolean")

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        for vr in vrs:
            self.log_error(f"fmi2SetString: no String variable with value reference {vr!r}")

    def _set_typed(self, vrs: list[int], values: list, kind: str) -> None:
        try:
            for vr, value in zip(vrs, values):
                msg = self._set_one(vr, value, kind)
                if msg is not None:
                    self.log_error(msg)
        except Exception as exc:  # noqa: BLE001
            self.log_error(f"fmi2Set{kind} failed: {exc!r}")

    def _set_one(self, vr: int, value: Any, kind: str) -> str | None:
        """Set one value; return the error message when refused (old value kept)."""
        if not (0 <= vr < len(self._attr)) or self._kind[vr] != kind:
            return f"fmi2Set{kind}: no {kind} variable with value reference {vr!r}"
        spec = self._specs[vr]
        name = spec.name
        phase = self.phase
        if spec.causality == "output" and spec.initial != "exact" or spec.causality == "local":
            return f"fmi2Set{kind}: {name} is a calculated {spec.causality} and cannot be set"
        if spec.settable_before_init_only:
            why = refusal(SET_FIXED, phase)
            if why is not None:
                return f"fmi2Set{kind}: {name} {why}; value {value!r} refused"
        if kind == "Real":
            value = float(value)
            if not math.isfinite(value):
                self._refused[name] = f"value {value!r} is not finite"
                return (f"fmi2SetReal: {name} = {value!r} refused: must be finite; keeping "
                        f"{getattr(self, name)!r}")
        elif kind == "Integer":
            value = int(value)
        else:
            value = bool(value)
        if spec.check is not None:
            problem = spec.check(value)
            if problem:
                self._refused[name] = f"value {value!r} {problem}"
                return (f"fmi2Set{kind}: {name} = {value!r} refused: {problem}; keeping "
                        f"{getattr(self, name)!r}")
        self._refused.pop(name, None)
        setattr(self, name, value)
        if self._lazy_vr:  # inputs (feedthrough), or start values/parameters before init
            self._outputs_dirty = True
        return None

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self) -> dict[str, Any]:
        try:
            return {
                "fmu": type(self).__name__, "format": STATE_FORMAT,
                "vars": {name: getattr(self, name) for name in self._by_name},
                "phase": self.phase, "time": self.time, "start_time": self.start_time,
                "stop_time": self.stop_time, "experiment_tolerance": self.experiment_tolerance,
                "outputs_dirty": self._outputs_dirty, "refused": dict(self._refused),
                "model": self.get_model_state(),
            }
        except Exception as exc:  # noqa: BLE001
            self.log_error(f"fmi2GetFMUstate failed: {exc!r}")
            return {}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        if not isinstance(state, dict) or not state:
            self.log_error("fmi2SetFMUstate: empty or unreadable state (its get or "
                           "deserialization had failed); ignored, state kept")
            return
        backup = self._get_fmu_state()
        try:
            self._apply_fmu_state(state)
        except Exception as exc:  # noqa: BLE001
            self.log_error(f"fmi2SetFMUstate failed: {exc!r}; previous state kept")
            try:
                self._apply_fmu_state(backup)
            except Exception as exc2:  # noqa: BLE001
                self.log_error(f"restoring the previous state failed too: {exc2!r}")

    def _apply_fmu_state(self, state: dict[str, Any]) -> None:
        # validate everything before changing anything: the bytes may come from another
        # FMU, another version or a tampered file (a wrong type here would surface as an
        # exception inside a later C-wrapper call)
        fmu = state.get("fmu")
        if fmu != type(self).__name__ or state.get("format") != STATE_FORMAT:
            raise ValueError(f"the state is of FMU {fmu!r} (format {state.get('format')!r}), "
                             f"not of {type(self).__name__} (format {STATE_FORMAT})")
        values = {}
        for name, value in dict(state["vars"]).items():
            if name not in self._by_name:
                raise ValueError(f"the state has an unknown variable {name!r}")
            kind = self._kind[self._by_name[name]]
            if kind == "Real":
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise TypeError(f"{name} = {value!r} in the state is not a number")
                values[name] = float(value)
            elif kind == "Integer":
                if isinstance(value, bool) or not isinstance(value, int):
                    raise TypeError(f"{name} = {value!r} in the state is not an integer")
                values[name] = value
            else:
                if not isinstance(value, bool):
                    raise TypeError(f"{name} = {value!r} in the state is not a boolean")
                values[name] = value
            spec = self._specs[self._by_name[name]]
            # a settable variable holds only values its set call accepts (finite, its
            # check; a refused value is never stored): anything else is a forged or
            # damaged state
            problem = None
            if spec.causality in ("parameter", "input"):
                if kind == "Real" and not math.isfinite(values[name]):
                    problem = "is not finite"
                elif spec.check is not None:
                    problem = spec.check(values[name])
            if problem:
                raise ValueError(f"{name} = {value!r} in the state {problem}")
        phase = state["phase"]
        if phase not in PHASES:
            raise ValueError(f"unknown lifecycle phase {phase!r} in the state")
        times = [_finite_float(state[k], k) for k in ("time", "start_time")]
        stop = state["stop_time"]
        stop = None if stop is None else _finite_float(stop, "stop_time")
        if not isinstance(state["outputs_dirty"], bool):
            raise TypeError("outputs_dirty in the state is not a boolean")
        if not isinstance(state["refused"], dict):
            raise TypeError("the refused values of the state are not a dict")
        tol = state["experiment_tolerance"]
        tol = None if tol is None else _finite_float(tol, "experiment_tolerance")
        refused = {str(k): str(v) for k, v in dict(state["refused"]).items()}
        model = state["model"]
        if not isinstance(model, dict):
            raise TypeError("the model part of the state is not a dict")
        for name, value in values.items():
            setattr(self, name, value)
        self.phase = phase
        self.time, self.start_time = times
        self.stop_time = stop
        self.experiment_tolerance = tol
        self._outputs_dirty = bool(state["outputs_dirty"])
        self._refused = refused
        self.set_model_state(model)

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        try:
            return json.dumps(state).encode("utf-8")
        except Exception:  # noqa: BLE001 - an exception here would be fmi2Fatal
            return b"{}"

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        try:
            if len(state) > MAX_STATE_BYTES:  # never parse a huge buffer: refused as unreadable
                return {}
            out = json.loads(bytes(state).decode("utf-8"))
            return out if isinstance(out, dict) else {}
        except Exception:  # noqa: BLE001 - unreadable bytes: fmi2SetFMUstate logs it
            return {}


def _finite_float(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{what} = {value!r} in the state is not a finite number")
    return float(value)

