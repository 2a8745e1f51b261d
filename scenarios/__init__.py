"""The torus_fmu scenarios: each module has ``run(out_dir='results', fmu_dir='dist', ...)``
returning a summary dict and ``main()`` for ``python -m scenarios.<name>``.

``SCENARIOS`` maps each name to its ``run`` function (what ``torus-fmu scenario NAME``
calls); :func:`module` returns a scenario's module; ``FLAGSHIP`` is the closed-loop scenario
``torus-fmu demo`` runs. The modules are imported on first use.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from types import ModuleType
from typing import Any

__all__ = ["FLAGSHIP", "NAMES", "SCENARIOS", "module"]

#: scenario names in the issue's order
NAMES = ("free_rolling", "steady_turns", "stabilized_turn", "lean_manoeuvre", "acceleration")

#: the flagship closed-loop scenario (run by ``torus-fmu demo``)
FLAGSHIP = "stabilized_turn"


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
