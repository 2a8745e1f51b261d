"""Co-simulation of the project's FMUs: a master, SSP files and three engines.

* :mod:`torus_fmu.cosim.master` -- :class:`Master`, a small fixed-step master over
  fmpy's ``FMU2Slave`` and ``FMU3Slave`` (FMI 2.0 and 3.0 Co-Simulation; Gauss-Seidel or
  Jacobi, outputs exchanged at initialization, connections by name), its :class:`Unit`
  and :class:`CoSimResult`;
* :mod:`torus_fmu.cosim.ssp` -- standard SSP 1.0 archives written and read with
  ElementTree (:func:`write_ssp`, :func:`read_ssp`, :func:`validate_ssp`);
* :mod:`torus_fmu.cosim.engines` -- the same SSP in the master, OSP libcosim and
  ``fmpy.ssp``, and their comparison;
* ``python -m torus_fmu.cosim FILE.ssp`` (:mod:`torus_fmu.cosim.__main__`).
"""

from .engines import (
    compare_engines,
    compare_results,
    run_ssp_fmpy,
    run_ssp_libcosim,
    run_ssp_master,
)
from .master import (
    ORDERINGS,
    CoSimResult,
    FMUNotFoundError,
    Master,
    UnconnectedInputWarning,
    Unit,
    UnknownVariableError,
    connect_by_name,
    find_fmu,
    run_metadata,
)
from .ssp import SSPContents, fmpy_arguments, read_ssp, validate_ssp, write_ssp

__all__ = [
    "ORDERINGS",
    "CoSimResult",
    "FMUNotFoundError",
    "Master",
    "SSPContents",
    "UnconnectedInputWarning",
    "Unit",
    "UnknownVariableError",
    "compare_engines",
    "compare_results",
    "connect_by_name",
    "find_fmu",
    "fmpy_arguments",
    "read_ssp",
    "run_ssp_fmpy",
    "run_ssp_libcosim",
    "run_metadata",
    "run_ssp_master",
    "validate_ssp",
    "write_ssp",
]
