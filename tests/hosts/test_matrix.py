"""The compatibility matrix (tests/hosts/matrix.py): every FMU kind in every host of this
machine, computed in one run. Every cell that can run here passes; the cells that cannot
are exactly the expected ones, each with its reason; docs/compatibility.md shows this
run's table (``TORUS_FMU_WRITE_MATRIX=1`` rewrites it from the run instead)."""

from __future__ import annotations

import os

import pytest

from . import matrix as M

#: the cells that cannot run here, by design of the host or the FMU
NOT_APPLICABLE = {
    ("native FMI 2.0 ME", c) for c in ("libcosim C library", "libcosimpy", "fmpy.ssp",
                                       "project master", "C host under wine")} | {
    ("native FMI 3.0 ME", c) for c in ("FMU Compliance Checker", "libcosim C library",
                                       "libcosimpy", "fmpy.ssp", "project master",
                                       "C host under wine")} | {
    ("native FMI 3.0 CS", c) for c in ("FMU Compliance Checker", "libcosim C library",
                                       "libcosimpy", "fmpy.ssp", "project master")} | {
    ("flagship SSP", c) for c in ("fmpy", "fmusim", "FMU Compliance Checker",
                                  "C host under wine")} | {
    ("pythonfmu FMI 2.0 CS", "C host under wine")} | {
    (r, "CasADi") for r in ("pythonfmu FMI 2.0 CS", "native FMI 2.0 CS", "native FMI 3.0 CS",
                            "flagship SSP")}


@pytest.fixture(scope="module")
def cells(fmus, tmp_path_factory):
    missing = [t for t in ("fmusim", "fmuCheck.linux64") if M.H.tool(t) is None]
    if missing:
        pytest.skip(M.H.why_no_tool(missing[0]))
    if M.W.why_no_wine():
        pytest.skip(f"the matrix needs every host: {M.W.why_no_wine()}")
    if M.CA.why_no_casadi():
        pytest.skip(f"the matrix needs every host: {M.CA.why_no_casadi()}")
    from scenarios.stabilized_turn import write_flagship_ssp

    work = tmp_path_factory.mktemp("matrix")
    fmu_dir = fmus("pythonfmu").parent
    flagship = write_flagship_ssp(work / "stabilized_turn.ssp", fmu_dir, stop_time=M.SSP_STOP)
    return M.compute(M.Context(fmus, work, flagship))


def test_every_cell_that_can_run_here_passes(cells):
    failed = {k: c.figure for k, c in cells.items() if c.result == "FAIL"}
    assert failed == {}
    assert {k for k, c in cells.items() if c.result == "n/a"} == NOT_APPLICABLE
    assert all(cells[k].figure for k in NOT_APPLICABLE)   # each says why


def test_the_page_shows_this_run(cells):
    if os.environ.get("TORUS_FMU_WRITE_MATRIX") == "1":
        M.write_page(cells)
    assert M.page_table(M.PAGE.read_text()) == M.render(cells), (
        "docs/compatibility.md is not this run's matrix: regenerate it with "
        "TORUS_FMU_WRITE_MATRIX=1 .venv/bin/python -m pytest tests/hosts/test_matrix.py")
