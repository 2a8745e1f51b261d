"""The functions (and constants) of :mod:`math` a core formula may use, in one place.

The formulas of the physics core -- what ``TorusModel.make_rhs`` and
``TorusModel.outputs`` (:mod:`torus_fmu.core.dynamics`) and a profile's ``geometry``
(:mod:`torus_fmu.core.profiles`) evaluate -- run on more than floats: the build traces
them with sympy symbols (:mod:`torus_fmu.native.exact_derivatives`, the native
RollingTorus's exact Jacobian) and the tests differentiate them by the complex step
(``tests/native/test_derivatives.py``). Both hand the core a ``math`` of their own, made
by :func:`namespace` from one implementation of each name of :data:`NAMES`:

* a formula that calls a function not listed here fails in both with a message naming it
  (``math.atan2 is not one of the functions a core formula may use ...``), not with a
  bare ``AttributeError`` or, worse, silently on floats;
* a name added here fails both namespaces until each gives its implementation.

So adding a function to a formula is: its name here, its sympy form in the trace, its
complex form in the tests (each says so when it is missing).

Standard library only (the core's rule), imports nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = ["CONSTANTS", "FUNCTIONS", "NAMES", "FormulaMath", "namespace"]

#: the functions of ``math`` the core's formulas call (on the traced and differentiated
#: paths: the right-hand side, the outputs, the profile's geometry)
FUNCTIONS = ("sin", "cos", "hypot")
#: the constants of ``math`` they read
CONSTANTS = ("pi", "inf")
NAMES = FUNCTIONS + CONSTANTS
_HERE = "torus_fmu.core.formula_functions"


class FormulaMath:
    """A ``math`` for the core's formulas: exactly the attributes of :data:`NAMES`; any
    other raises an ``AttributeError`` that names it and where to add it."""

    def __init__(self, what: str, impl: dict[str, Any]) -> None:
        self.__dict__.update(impl)
        self._what = what

    def __getattr__(self, name: str) -> Any:  # only for names not set in __init__
        if name.startswith("__"):
            raise AttributeError(name)
        raise AttributeError(
            f"math.{name} is not one of the functions a core formula may use "
            f"({_HERE}.NAMES = {', '.join(NAMES)}), so {self._what} cannot evaluate it: "
            f"add {name!r} to {_HERE}.FUNCTIONS and give its implementation to every "
            "namespace(...) (the sympy trace of torus_fmu.native.exact_derivatives, the "
            "complex step of tests/native/test_derivatives.py)")


def namespace(what: str, **impl: Callable[..., Any] | float) -> FormulaMath:
    """The ``math`` of one evaluation of the core (``what`` names it in messages) from an
    implementation of every name of :data:`NAMES` -- no more, no fewer (a ``ValueError``
    names the missing or the unknown ones)."""
    missing = [n for n in NAMES if n not in impl]
    extra = sorted(set(impl) - set(NAMES))
    if missing:
        raise ValueError(f"{what}: no implementation of math.{', math.'.join(missing)}, "
                         f"which a core formula may use ({_HERE}.NAMES)")
    if extra:
        raise ValueError(f"{what}: math.{', math.'.join(extra)} is not in {_HERE}.NAMES "
                         "(add it there first: then every evaluation must provide it)")
    return FormulaMath(what, impl)
