"""Analysis of the model with numpy/scipy (never inside an FMU).

* :mod:`.matrix_form` -- the paper's matrices with numpy (an independent cross-check);
* :mod:`.stability` -- steady motions, their linearization and stability, Fig. 3;
* :mod:`.reference` -- reference integrations with scipy;
* :mod:`.controller_check` -- the scipy cross-check of the controller design, the packaged
  schedule file, closed-loop verification;
* :mod:`.plotting` -- the figures' style.

Before 0.2, ``torus_fmu.analysis`` was the stability module: its names still resolve here,
with a :class:`DeprecationWarning` (removed in torus_fmu 0.3.0).
"""

from __future__ import annotations

import importlib


def __getattr__(name: str):
    if name.startswith("__"):
        raise AttributeError(name)
    stability = importlib.import_module(f"{__name__}.stability")
    if name == "linearize":  # renamed: it is the Jacobians of (6), no FMU involved
        name_new = "jacobians"
    else:
        name_new = name
    if hasattr(stability, name_new):
        import warnings

        from torus_fmu import REMOVED_IN

        warnings.warn(f"torus_fmu.analysis.{name} is deprecated: use "
                      f"torus_fmu.analysis.stability.{name_new} (the old name is removed in "
                      f"torus_fmu {REMOVED_IN})", DeprecationWarning, stacklevel=2)
        return getattr(stability, name_new)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
