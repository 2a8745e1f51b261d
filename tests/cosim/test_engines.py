"""One SSP in three engines (torus_fmu.cosim.engines): master, OSP libcosim, fmpy.ssp."""

from __future__ import annotations

import numpy as np

from torus_fmu.cosim import (
    compare_engines,
    compare_results,
    run_ssp_fmpy,
    run_ssp_libcosim,
    run_ssp_master,
    write_ssp,
)

from .loop import X0, H, jacobi_reference, loop


def test_ssp_runs_identically_in_master_and_libcosim(loop_fmus, tmp_path):
    units, conns = loop(loop_fmus)
    ssp = write_ssp(tmp_path / "loop.ssp", units, conns, H, stop_time=2.0)
    master = run_ssp_master(ssp, ordering="jacobi")
    cosim = run_ssp_libcosim(ssp)
    assert master.ok and cosim.ok and cosim.steps == 20
    np.testing.assert_allclose(master["plant.x"], jacobi_reference(20), rtol=1e-12)
    diff = compare_results(master, cosim)
    assert diff["_rows"] == 20
    assert max(v for k, v in diff.items() if not k.startswith("_")) < 1e-12


def test_compare_engines_on_one_ssp(loop_fmus, tmp_path):
    units, conns = loop(loop_fmus)
    ssp = write_ssp(tmp_path / "loop.ssp", units, conns, H, stop_time=1.0)
    out = compare_engines(ssp)
    assert out["reference"] == "master"
    assert set(out["results"]) == {"master", "libcosim", "fmpy.ssp"}
    assert out["max_diff"]["libcosim"] < 1e-12
    assert out["max_diff"]["fmpy.ssp"] > 0.1  # its zero-started connectors (see below)


def test_fmpy_ssp_starts_connectors_at_zero(loop_fmus, tmp_path):
    """fmpy.ssp.simulate_ssp's documented start transient: every connector starts at 0, so
    in the first step the plant sees u = 0 and the gain x = 0 (its y = 0 then reaches the
    plant in the second step): the trajectory is the master's, delayed by two steps."""
    units, conns = loop(loop_fmus)
    ssp = write_ssp(tmp_path / "loop.ssp", units, conns, H, stop_time=2.0)
    fm = run_ssp_fmpy(ssp)
    assert fm.steps == 20
    np.testing.assert_allclose(fm.time, H * np.arange(1, 21), atol=1e-12)
    assert fm["plant.x"][0] == X0
    np.testing.assert_allclose(fm["plant.x"][1:], jacobi_reference(20)[:19], rtol=1e-12)


def test_a_discard_stops_both_engines_at_the_same_step(loop_fmus, tmp_path):
    units, conns = loop(loop_fmus, x0=0.2, g=-2.0, x_max=0.3)
    ssp = write_ssp(tmp_path / "discard.ssp", units, conns, H, stop_time=1.0)
    master = run_ssp_master(ssp, ordering="jacobi")
    cosim = run_ssp_libcosim(ssp)
    # Jacobi: x = 0.2, 0.24, 0.28, 0.328 > 0.3 -> the 3rd step is discarded
    assert master.status == "discard" and master.steps == 2
    # libcosim reports the FMU's Discard as "Step not complete": a discard too
    assert cosim.status == "discard" and cosim.steps == 2 and "plant" in cosim.message
    assert cosim.end.status == master.end.status == "ended_early"
    np.testing.assert_allclose(cosim["plant.x"], master["plant.x"][1:], rtol=1e-14)
