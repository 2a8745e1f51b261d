"""The functions a core formula may use, in one place (torus_fmu.core.formula_functions):
a namespace must implement exactly those, and a formula calling another one is refused
with a message that names it and where to add it."""

from __future__ import annotations

import math

import pytest

from torus_fmu.core import dynamics, formula_functions
from torus_fmu.core.formula_functions import NAMES, namespace

IMPL = {n: getattr(math, n) for n in NAMES}


def test_a_namespace_implements_exactly_the_names():
    ns = namespace("floats", **IMPL)
    assert ns.hypot(3.0, 4.0) == 5.0 and ns.pi == math.pi
    with pytest.raises(ValueError, match="no implementation of math.hypot"):
        namespace("a trace", **{n: f for n, f in IMPL.items() if n != "hypot"})
    with pytest.raises(ValueError, match="math.atan2 is not in"):
        namespace("a trace", **IMPL, atan2=math.atan2)


def test_a_function_not_listed_is_refused_by_name():
    ns = namespace("the sympy trace", **IMPL)
    with pytest.raises(AttributeError, match=r"math\.atan2 is not one of the functions a "
                       r"core formula may use .* the sympy trace cannot evaluate it"):
        ns.atan2(1.0, 2.0)  # noqa: B018


def test_the_core_runs_on_the_namespace(monkeypatch):
    """The traced path of the core (the right-hand side and the outputs) uses only the
    listed names: on a namespace of floats it gives what it gives on ``math``."""
    from torus_fmu.core import profiles
    from torus_fmu.core.dynamics import TorusModel, TorusParameters

    model = TorusModel(TorusParameters())  # (its parameter checks are not traced)
    y, tau = [0.3, 0.1, 0.2, 1.0, -2.0, 0.4, -9.0, 0.7], (0.5, -0.2)
    f0, out0 = model.make_rhs()(y, *tau), model.outputs(y, *tau)
    monkeypatch.setattr(dynamics, "math", namespace("floats", **IMPL))
    monkeypatch.setattr(profiles, "math", namespace("floats", **IMPL))
    model.accelerations = TorusModel._make_accelerations(model)  # as the trace does
    assert model.make_rhs()(y, *tau) == f0 and model.outputs(y, *tau) == out0
    assert formula_functions.FUNCTIONS and formula_functions.CONSTANTS
