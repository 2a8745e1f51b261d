"""The registry of scenarios: what ``torus-fmu scenario`` and ``torus-fmu demo`` run.

The library knows no scenario by name and imports no scenario code. Scenario packages
register themselves through the entry-point group ``torus_fmu.scenarios`` of their
distribution (this project's ``pyproject.toml`` declares ``builtin = "scenarios"``):
loading the entry point imports the package, whose ``__init__`` calls :func:`register`
once per scenario with its module name and a one-line description. A scenario module is
imported only when it is run (``--list`` imports none). Another distribution can add
scenarios the same way.

Why a registry and not ``scenarios`` moved under ``torus_fmu``: the scenarios are
applications of the library (they drive the built FMUs through ``torus_fmu.cosim``),
not part of it; with the registry the dependency points one way (scenarios -> library),
the ``python -m scenarios.NAME`` scripts and the files' paths stay as they are, and the
command line can run scenarios it was not written for.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from dataclasses import dataclass
from importlib.metadata import entry_points
from types import ModuleType
from typing import Any

__all__ = ["GROUP", "Scenario", "UnknownScenario", "flagship", "get", "register", "registered",
           "written_paths"]

#: the entry-point group scenario packages register under
GROUP = "torus_fmu.scenarios"


class UnknownScenario(KeyError):
    """No scenario of that name is registered."""

    def __str__(self) -> str:  # KeyError's str() would quote the whole sentence
        return str(self.args[0])


@dataclass(frozen=True)
class Scenario:
    """A registered scenario: ``module`` has ``run(out_dir, fmu_dir, ...) -> summary dict``
    and ``main(argv, prog) -> exit status``."""

    name: str
    module: str
    description: str
    flagship: bool = False

    def load(self) -> ModuleType:
        """Import the scenario's module."""
        return importlib.import_module(self.module)

    def run(self, **kwargs: Any) -> dict[str, Any]:
        """``module.run(**kwargs)``: the summary dict."""
        return self.load().run(**kwargs)

    def main(self, argv: Sequence[str] | None = None, prog: str | None = None) -> int:
        """``module.main(argv, prog=prog)``: the scenario's command line; its exit status."""
        return int(self.load().main(list(argv) if argv is not None else None, prog=prog) or 0)


_REGISTRY: dict[str, Scenario] = {}
_LOADED = [False]


def register(name: str, module: str, description: str, flagship: bool = False) -> Scenario:
    """Register (or replace) the scenario ``name``; ``description`` is one line."""
    if not name.isidentifier():
        raise ValueError(f"scenario name {name!r} must be an identifier")
    if "\n" in description.strip():
        raise ValueError(f"scenario {name}: the description must be one line")
    sc = Scenario(name, module, description.strip(), flagship)
    _REGISTRY[name] = sc
    return sc


def _load_entry_points() -> None:
    if _LOADED[0]:
        return
    _LOADED[0] = True
    for ep in entry_points(group=GROUP):
        ep.load()


def registered() -> dict[str, Scenario]:
    """Every registered scenario, in registration order (entry points loaded on first use)."""
    _load_entry_points()
    return dict(_REGISTRY)


def get(name: str) -> Scenario:
    """The scenario ``name``; :class:`UnknownScenario` names the registered ones."""
    reg = registered()
    if name not in reg:
        if not reg:
            raise UnknownScenario(
                f"no scenarios are registered (entry-point group {GROUP!r} is empty: "
                "reinstall the project, e.g. pip install -e .)")
        raise UnknownScenario(f"unknown scenario {name!r}; choose one of: {', '.join(reg)}")
    return reg[name]


def flagship() -> Scenario:
    """The scenario registered as the flagship (what ``torus-fmu demo`` runs)."""
    reg = registered()
    for sc in reg.values():
        if sc.flagship:
            return sc
    raise UnknownScenario("no flagship scenario is registered")


def written_paths(summary: Any) -> list[str]:
    """The files a scenario's summary says it wrote (its ``csv``, ``png`` and ``ssp``
    entries, each a path or a list of paths), in that order."""
    out: list[str] = []
    if isinstance(summary, dict):
        for key in ("csv", "png", "ssp"):
            value = summary.get(key)
            out += [str(p) for p in (value if isinstance(value, (list, tuple)) else [value])
                    if p]
    return out
