"""Sweeps: many co-simulations of the FMUs, on dask.distributed, into one tidy table.

A sweep is a list of cases (:func:`grid`, :func:`sample` -- seeded random, Latin
hypercube or Sobol' --, :func:`product`; any parameters, initial conditions,
disturbances, controller settings), a scenario function that runs one case through the
FMUs and returns a flat record of metrics, and :func:`run_sweep`, which runs the cases
on an embedded ``LocalCluster`` (default), an existing dask cluster (``scheduler=`` or
``DASK_SCHEDULER_ADDRESS``) or serially, writing ``DIR/NAME.parquet`` as it goes so an
interrupted sweep resumes. The built-in sweeps (``basin``, ``robustness``,
``fig3-by-simulation``) are in :mod:`torus_fmu.cosim.sweep.studies`; ``torus-fmu sweep NAME``
runs them.

Example::

    from torus_fmu.cosim.sweep import Sweep, grid, run_sweep
    from torus_fmu.cosim.sweep.studies import turn_recovery

    sweep = Sweep("kicks", grid(roll_kick_deg=[-5, 5], roll_rate_kick_deg_s=[0, 30]),
                  turn_recovery)
    run = run_sweep(sweep, "results", workers=2)
    print(run.table[["roll_kick_deg", "roll_rate_kick_deg_s", "recovered"]])

Modules: :mod:`.cases`, :mod:`.runtime` (worker side: FMUs loaded once per process),
:mod:`.store` (incremental Parquet), :mod:`.runner`, :mod:`.measure`, :mod:`.studies`,
:mod:`.pictures`, :mod:`.command` (the ``torus-fmu sweep`` subcommand).
"""

from .cases import case_key, grid, product, sample
from .runner import Sweep, SweepRun, native_fmu_dir, run_sweep
from .runtime import CaseEnv, FMUSet
from .store import ResultStore, read_table

__all__ = ["CaseEnv", "FMUSet", "ResultStore", "Sweep", "SweepRun", "case_key", "grid",
           "native_fmu_dir", "product", "read_table", "run_sweep", "sample"]
