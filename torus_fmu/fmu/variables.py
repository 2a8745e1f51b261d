"""The declaration of one FMU variable (:class:`Var`) and the value checks it can carry.

A slave declares its interface once, as a tuple of :class:`Var` in its class attribute
``VARIABLES`` (name, causality, unit, description, start, ...): the FMI layer
(:mod:`torus_fmu.fmu.base`) registers them with pythonfmu and validates the values set,
the build (:mod:`torus_fmu.fmu.model_description`) writes units, descriptions and the
model structure from them, and the FMU documentation lists them. ``RollingTorus.VARIABLES``
and ``SteeringController.VARIABLES`` are the readable tables other tools (the native
models' generator, the documentation site's interface tables) use.

Standard library only: the build copies this module into each FMU.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["Var", "finite", "next_free_vr", "non_negative", "positive", "typed",
           "value_references"]


def finite(value: float) -> str | None:
    """``Var.check`` helper: None when finite (non-finite reals are always refused)."""
    return None if math.isfinite(value) else "must be finite"


def positive(value: float) -> str | None:
    """``Var.check`` helper: the value must be > 0."""
    return None if value > 0.0 else "must be > 0"


def non_negative(value: float) -> str | None:
    """``Var.check`` helper: the value must be >= 0."""
    return None if value >= 0.0 else "must be >= 0"


@dataclass(frozen=True)
class Var:
    """One scalar variable of an FMU interface.

    Parameters
    ----------
    name:
        FMI name, also the instance attribute holding the value.
    causality:
        ``"parameter"``, ``"input"``, ``"output"`` or ``"local"``.
    unit:
        unit name of the model description's UnitDefinitions (see
        :data:`torus_fmu.fmu.model_description.UNITS`), e.g. ``"rad"``, ``"N.m"``;
        ``"1"`` for dimensionless; ignored for Integer/Boolean.
    description:
        one line for the model description and the HTML documentation.
    start:
        start value (parameters, inputs, outputs with ``initial="exact"``); for
        calculated outputs the value before the first step.
    variability:
        default: ``"fixed"`` for parameters, ``"continuous"`` for real inputs and
        outputs, ``"discrete"`` for Integer/Boolean inputs and outputs.
    initial:
        ``"exact"`` for outputs whose start value is the initial condition (then
        settable before exit_initialization_mode); default None (pythonfmu /
        FMI default: exact for parameters, calculated for outputs).
    type:
        ``"Real"``, ``"Integer"`` or ``"Boolean"``.
    check:
        optional ``f(value) -> message | None``; a message refuses the value.
    lazy:
        output computed by ``compute_outputs()`` on demand (at most once per step).
    depends_on_inputs:
        output with direct feedthrough from the inputs (model structure).
    min, max:
        optional bounds written into the model description.
    vr:
        the value reference, pinned: a tool's saved configuration (an SSP, a connection
        file) refers to it, so it never changes once released, wherever the variable sits
        in the table. A new variable takes the next free number (:func:`next_free_vr`
        says which; the native FMUs' own variables count too). A table without any ``vr``
        numbers its variables by position (fine for a private test slave only).
    differentiable:
        the native FMU gives this variable's exact directional derivatives: an output
        with a row of the Jacobian (an unknown of ``fmi2GetDirectionalDerivative``), a
        parameter with a column (a known). Every list of the derivative code is read from
        this flag, never written by hand: RollingTorus's Jacobian rows and their value
        references (:data:`torus_fmu.native.exact_derivatives.ROWS`, ``JAC_ROW_VRS`` of
        the generated ``torus_jacobian.h``) and its parameter columns, the controller's
        differentiable parameters (``DPARAM_VRS``, ``N_DPARAMS`` of ``config.h``), and
        the tests' lists of unknowns and knowns.
    """

    name: str
    causality: str
    unit: str = "1"
    description: str = ""
    start: float = 0.0
    variability: str | None = None
    initial: str | None = None
    type: str = "Real"
    check: Callable[[float], str | None] | None = None
    lazy: bool = False
    depends_on_inputs: bool = False
    min: float | None = None
    max: float | None = None
    vr: int | None = None
    differentiable: bool = False

    @property
    def fmi_variability(self) -> str:
        """The variability written to the model description."""
        if self.variability is not None:
            return self.variability
        if self.causality == "parameter":
            return "fixed"
        return "continuous" if self.type == "Real" else "discrete"

    @property
    def settable_before_init_only(self) -> bool:
        """Fixed parameters and exact outputs: settable only before initialization ends."""
        return (self.causality == "parameter" and self.fmi_variability == "fixed") or (
            self.causality == "output" and self.initial == "exact")


#: the native FMUs number their own variables (der(...), event indicators) too
_NATIVE_HINT = (" in this table; with a native twin, the next free in both is "
                "torus_fmu.native.make.next_vr(<model>)")


def value_references(variables: Sequence[Var], reserved: Iterable[int] | None = None
                     ) -> dict[str, int]:
    """Name -> value reference of a table: each Var's pinned ``vr`` or, when no Var of the
    table has one, its position. Raises on a table that pins only some, on a duplicate
    name and on a value reference used twice, saying the next free number (past
    ``reserved`` too: the native FMUs' own variables)."""
    hint = _NATIVE_HINT if reserved is None else ""
    reserved = () if reserved is None else tuple(reserved)
    pinned = [v.vr is not None for v in variables]
    if any(pinned) and not all(pinned):
        missing = [v.name for v in variables if v.vr is None]
        raise ValueError(f"value references: {', '.join(missing)} pin no vr= (every "
                         f"variable of the table must; the next free is "
                         f"{next_free_vr(variables, reserved)}{hint})")
    out: dict[str, int] = {}
    owner: dict[int, str] = {}
    for i, v in enumerate(variables):
        vr = i if v.vr is None else v.vr
        if v.name in out:
            raise ValueError(f"variable {v.name!r} is declared twice")
        if type(vr) is not int or vr < 0:
            raise ValueError(f"{v.name}: value reference {vr!r} must be an int >= 0")
        if vr in owner:
            raise ValueError(f"{v.name}: value reference {vr} is already {owner[vr]!r}'s "
                             f"(the next free is {next_free_vr(variables, reserved)}{hint})")
        out[v.name] = vr
        owner[vr] = v.name
    return out


def next_free_vr(variables: Sequence[Var], reserved: Iterable[int] = ()) -> int:
    """The value reference a new variable of ``variables`` takes: one past the highest
    used, by the table or by ``reserved`` (the native FMUs' own variables)."""
    used = [i if v.vr is None else v.vr for i, v in enumerate(variables)] + list(reserved)
    return max(used, default=-1) + 1


def typed(kind: str, value: Any) -> Any:
    """``value`` as the Python type of an FMI ``kind`` ("Real", "Integer", "Boolean")."""
    if kind == "Real":
        return float(value)
    if kind == "Integer":
        return int(value)
    return bool(value)
