"""The torus_fmu scenarios: each module has ``run(out_dir='results', fmu_dir='dist', ...)``
returning a summary dict and ``main(argv)`` for ``python -m scenarios.<name>`` (and for
``torus-fmu scenario NAME ...``), which returns the exit status.

Importing this package registers every scenario in :mod:`torus_fmu.apps.scenario_registry`
(the project's ``pyproject.toml`` points the entry-point group ``torus_fmu.scenarios``
here, which is how the command line finds them without importing this package by name).
``SCENARIOS`` maps each name to its ``run`` function; :func:`module` returns a scenario's
module; ``FLAGSHIP`` is the closed-loop scenario ``torus-fmu demo`` runs. The modules are
imported on first use.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from types import ModuleType
from typing import Any

from torus_fmu.apps import scenario_registry

__all__ = ["DESCRIPTIONS", "FLAGSHIP", "NAMES", "SCENARIOS", "module"]

#: name -> one-line description (``torus-fmu scenario --list``), in the documented order
DESCRIPTIONS = {
    "free_rolling": "undriven wheel released leaned: periodic roll, wavy track, energy flat",
    "steady_turns": "the paper's Fig. 3 turns at 18 deg (112, 135, 200 deg/s): "
                    "stable, diverging, stable, against the linearization",
    "stabilized_turn": "flagship: the unstable 18 deg / 135 deg/s turn after a +-1 deg roll "
                       "kick: open loop swings away (+) or falls (-), the SteeringController "
                       "holds it (and the same system as SSP)",
    "lean_manoeuvre": "closed-loop roll-reference steps 0 -> 15 -> -15 -> 0 deg "
                      "(or a slalom) with the ground track",
    "acceleration": "closed-loop speed ramp through the unstable window 118-152 deg/s "
                    "at 18 deg roll; the same drive without steering leaves the turn "
                    "(its roll swings to about -60 deg)",
}
NAMES = tuple(DESCRIPTIONS)

#: the flagship closed-loop scenario (run by ``torus-fmu demo``)
FLAGSHIP = "stabilized_turn"

for _name, _text in DESCRIPTIONS.items():
    scenario_registry.register(_name, f"{__name__}.{_name}", _text, flagship=_name == FLAGSHIP)


def module(name: str) -> ModuleType:
    """The module ``scenarios.<name>`` (``KeyError`` for an unknown name)."""
    if name not in NAMES:
        raise KeyError(f"unknown scenario {name!r}; choose one of {', '.join(NAMES)}")
    return importlib.import_module(f"{__name__}.{name}")


def _runner(name: str) -> Callable[..., dict[str, Any]]:
    def run(**kwargs: Any) -> dict[str, Any]:
        return module(name).run(**kwargs)

    run.__name__ = f"run_{name}"
    run.__doc__ = f"Run the scenario {name!r} (see ``scenarios.{name}.run``)."
    return run


#: name -> run function (``run(out_dir='results', fmu_dir='dist', ...) -> summary dict``)
SCENARIOS: dict[str, Callable[..., dict[str, Any]]] = {n: _runner(n) for n in NAMES}
