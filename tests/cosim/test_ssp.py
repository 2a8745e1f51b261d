"""SSP archives (torus_fmu.cosim.ssp): layout, schema, round trip."""

from __future__ import annotations

import zipfile

import pytest

from torus_fmu.cosim import write_ssp

from .loop import H, loop


def test_ssp_archive_layout_and_schema(loop_fmus, tmp_path):
    from fmpy.ssp.ssd import read_ssd

    units, conns = loop(loop_fmus)
    ssp = write_ssp(tmp_path / "loop.ssp", units, conns, H, stop_time=1.0)
    names = zipfile.ZipFile(ssp).namelist()
    assert "SystemStructure.ssd" in names
    assert {"resources/Integrator.fmu", "resources/Gain.fmu", "resources/plant.ssv",
            "resources/ctrl.ssv"} <= set(names)
    ssd = read_ssd(str(ssp))  # validates against the SSP 1.0 schema
    assert [e.name for e in ssd.system.elements] == ["plant", "ctrl"]
    assert len(ssd.system.connections) == 2




def test_ssp_is_standard_and_self_contained(loop_fmus, tmp_path):
    """Every file validates against fmpy's SSP 1.0 schemas; the experiment, the FMUs and
    both forms of the parameter sets are inside; reading gives back what was written."""
    from fmpy.ssp.ssd import read_ssv

    from torus_fmu.cosim import fmpy_arguments, read_ssp, validate_ssp

    units, conns = loop(loop_fmus, x0=0.7)
    ssp = write_ssp(tmp_path / "loop.ssp", units, conns, H, stop_time=2.0,
                    system_name="Loop")
    assert validate_ssp(ssp) == []
    c = read_ssp(ssp, tmp_path / "x")
    assert [(u.name, u.start_values) for u in c.units] == [
        ("plant", {"x_start": 0.7}), ("ctrl", {"g": 2.0})]
    assert c.connections == conns and (c.step_size, c.start_time, c.stop_time) == (H, 0.0, 2.0)
    kw = fmpy_arguments(ssp)
    assert (kw["start_time"], kw["stop_time"], kw["step_size"]) == (0.0, 2.0, H)
    ps = read_ssv(str(ssp), "resources/Loop.ssv")
    assert {p.name: float(p.value) for p in ps.parameters} == {"plant.x_start": 0.7, "ctrl.g": 2.0}
    assert {p.name for p in kw["parameter_set"].parameters} == {"plant.x_start", "ctrl.g"}


def test_ssp_validation_and_disagreeing_parameter_sets_are_reported(loop_fmus, tmp_path):
    from torus_fmu.cosim import read_ssp, validate_ssp

    units, conns = loop(loop_fmus)
    ssp = write_ssp(tmp_path / "loop.ssp", units, conns, H, stop_time=1.0, system_name="Loop")
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(ssp) as z, zipfile.ZipFile(bad, "w") as out:
        for n in z.namelist():
            data = z.read(n)
            if n == "resources/plant.ssv":
                data = data.replace(b'value="1.0"', b'value="2.0"')
            out.writestr(n, data)
    assert validate_ssp(bad) == []
    with pytest.raises(ValueError, match="plant.x_start is 1.0 in the system"):
        read_ssp(bad, tmp_path / "b")
    broken = tmp_path / "broken.ssp"
    with zipfile.ZipFile(ssp) as z, zipfile.ZipFile(broken, "w") as out:
        for n in z.namelist():
            data = z.read(n)
            if n == "resources/ctrl.ssv":
                data = data.replace(b"ssv:Real ", b"ssv:Float ")
            out.writestr(n, data)
    problems = validate_ssp(broken)
    assert problems and problems[0].startswith("resources/ctrl.ssv:")


def test_ssp_unconnected_outputs_are_connectors_that_fmpy_ssp_records(loop_fmus, tmp_path):
    """``outputs=`` lists outputs nothing is connected to as connectors: fmpy.ssp records
    connectors only, so a unit alone is recorded; anything but an output is refused."""
    from torus_fmu.cosim import run_ssp_fmpy

    units, _ = loop(loop_fmus, x0=0.7)
    ssp = write_ssp(tmp_path / "alone.ssp", units[:1], [], H, stop_time=0.1,
                    outputs=["plant.x"])
    res = run_ssp_fmpy(ssp)
    assert "plant.x" in res.names and res["plant.x"][0] != 0.0
    with pytest.raises(ValueError, match="plant.u is not an output of plant"):
        write_ssp(tmp_path / "bad.ssp", units[:1], [], H, stop_time=0.1, outputs=["plant.u"])
