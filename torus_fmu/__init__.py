"""torus_fmu: the driven rolling torus of Hauser & Saccon (IFAC 2007) as FMI FMUs.

The package's folders are its layers, lowest first (``docs/architecture.md``; a test
enforces that no import runs back up):

* :mod:`torus_fmu.core` -- what goes inside the FMUs: the model of the paper, the
  integrator, steady turns and the steering law, standard library only;
* :mod:`torus_fmu.analysis` -- numpy/scipy analysis of the model: the paper's matrix form,
  stability and Fig. 3, reference integrations, the controller design's cross-check;
* :mod:`torus_fmu.fmu` and :mod:`torus_fmu.native` -- the FMI layer: the pythonfmu FMUs and
  the native C FMUs, built from one ``Var`` table per model;
* :mod:`torus_fmu.cosim` -- using built FMUs: the FMI driver, the master and SSP, the C
  loop, linearization of any FMU, result files, sweeps;
* :mod:`torus_fmu.apps` -- the ``torus-fmu`` command, benchmarks, the viewer, the scenario
  registry, the documentation build.

The names of the flat layout before 0.2 (``torus_fmu.dynamics``, ``torus_fmu.cli``, ...)
still import, with a :class:`DeprecationWarning` that names the new module; they are
removed in 0.3.0.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

from .core.dynamics import TorusModel, TorusParameters, paper_wheel
from .core.profiles import (
    PolynomialProfile,
    Profile,
    ProfileError,
    StandardTorus,
    TabulatedProfile,
)

__version__ = "0.1.0"

__all__ = [
    "PolynomialProfile",
    "Profile",
    "ProfileError",
    "StandardTorus",
    "TabulatedProfile",
    "TorusModel",
    "TorusParameters",
    "paper_wheel",
    "__version__",
]

#: the version that removes the old module names below
REMOVED_IN = "0.3.0"

#: old module name -> its module in the layered layout (0.2)
MOVED_MODULES = {
    "torus_fmu.defaults": "torus_fmu.core.defaults",
    "torus_fmu.profiles": "torus_fmu.core.profiles",
    "torus_fmu.dynamics": "torus_fmu.core.dynamics",
    "torus_fmu.integrator": "torus_fmu.core.integrator",
    "torus_fmu.steady": "torus_fmu.core.steady",
    "torus_fmu.control_law": "torus_fmu.core.control_law",
    "torus_fmu.control_design": "torus_fmu.core.control_design",
    "torus_fmu.matrix_form": "torus_fmu.analysis.matrix_form",
    "torus_fmu.reference": "torus_fmu.analysis.reference",
    "torus_fmu.control": "torus_fmu.analysis.controller_check",
    "torus_fmu.plotting": "torus_fmu.analysis.plotting",
    "torus_fmu.native.build": "torus_fmu.native.make",
    "torus_fmu.native.derivatives": "torus_fmu.native.exact_derivatives",
    "torus_fmu.native.runner": "torus_fmu.cosim.native_loop",
    "torus_fmu.native.bench": "torus_fmu.apps.bench.native_speed",
    "torus_fmu.fmi_driver": "torus_fmu.cosim.fmi_driver",
    "torus_fmu.systems": "torus_fmu.cosim.systems",
    "torus_fmu.results": "torus_fmu.cosim.results",
    "torus_fmu.messages": "torus_fmu.cosim.messages",
    "torus_fmu.linearize": "torus_fmu.cosim.linearization",
    "torus_fmu.sweep": "torus_fmu.cosim.sweep",
    "torus_fmu.sweep.cases": "torus_fmu.cosim.sweep.cases",
    "torus_fmu.sweep.measure": "torus_fmu.cosim.sweep.measure",
    "torus_fmu.sweep.pictures": "torus_fmu.cosim.sweep.pictures",
    "torus_fmu.sweep.runner": "torus_fmu.cosim.sweep.runner",
    "torus_fmu.sweep.runtime": "torus_fmu.cosim.sweep.runtime",
    "torus_fmu.sweep.stats": "torus_fmu.cosim.sweep.stats",
    "torus_fmu.sweep.store": "torus_fmu.cosim.sweep.store",
    "torus_fmu.sweep.studies": "torus_fmu.cosim.sweep.studies",
    "torus_fmu.sweep.bench": "torus_fmu.apps.bench.sweep_rates",
    "torus_fmu.sweep.command": "torus_fmu.apps.cli.sweep_command",
    "torus_fmu.cli": "torus_fmu.apps.cli.main",
    "torus_fmu.arguments": "torus_fmu.apps.cli.arguments",
    "torus_fmu.linearize_command": "torus_fmu.apps.cli.linearize_command",
    "torus_fmu.docsite": "torus_fmu.apps.docsite",
    "torus_fmu.scenario_registry": "torus_fmu.apps.scenario_registry",
    "torus_fmu.bench": "torus_fmu.apps.bench.suite",
    "torus_fmu.benchkit": "torus_fmu.apps.bench.timing",
    "torus_fmu.stress": "torus_fmu.apps.bench.stress",
    "torus_fmu.viewer": "torus_fmu.apps.viewer",
    "torus_fmu.viewer.browser": "torus_fmu.apps.viewer.browser",
    "torus_fmu.viewer.command": "torus_fmu.apps.cli.animate_command",
    "torus_fmu.viewer.data": "torus_fmu.apps.viewer.data",
    "torus_fmu.viewer.html": "torus_fmu.apps.viewer.html",
    "torus_fmu.viewer.mesh": "torus_fmu.apps.viewer.mesh",
    "torus_fmu.viewer.video": "torus_fmu.apps.viewer.video",
    "torus_fmu.viewer.bench": "torus_fmu.apps.bench.viewer_frames",
}
# ``torus_fmu.analysis`` was the stability module; it is now the analysis package, which
# forwards the stability module's names with the same warning (torus_fmu/analysis/__init__).


def _moved_warning(old: str, new: str, stacklevel: int) -> None:
    warnings.warn(f"{old} is deprecated: it moved to {new} (the old name is removed in "
                  f"torus_fmu {REMOVED_IN})", DeprecationWarning, stacklevel=stacklevel)


class _Alias(importlib.abc.Loader):
    """Loads an old module name as the module it moved to (the same module object)."""

    def __init__(self, new: str) -> None:
        self.new = new

    def create_module(self, spec):
        _moved_warning(spec.name, self.new, stacklevel=3)
        return importlib.import_module(self.new)

    def exec_module(self, module) -> None:  # the new module is executed already
        pass


class _MovedFinder(importlib.abc.MetaPathFinder):
    """Finds the old module names of :data:`MOVED_MODULES`."""

    def find_spec(self, fullname, path=None, target=None):
        new = MOVED_MODULES.get(fullname)
        if new is None:
            return None
        return importlib.util.spec_from_loader(fullname, _Alias(new),
                                               is_package=fullname.count(".") == 1
                                               and new.endswith(("sweep", "viewer")))


if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
    sys.meta_path.insert(0, _MovedFinder())  # before the path finders: see _Alias


def __getattr__(name: str):
    """``from torus_fmu import dynamics`` (an old module name) still works, warning."""
    old = f"{__name__}.{name}"
    if old in MOVED_MODULES:
        return importlib.import_module(old)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
