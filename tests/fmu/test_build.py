"""The build: a valid, complete model description, documentation, vendoring, cross-check."""

from __future__ import annotations

import ast
import html
import math
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from by_name import assert_same_names
from fmpy import read_model_description, simulate_fmu
from fmpy.util import read_csv
from fmpy.validation import validate_fmu

from torus_fmu.fmu import build
from torus_fmu.fmu.build import FmuSpec, build_all, build_fmu
from torus_fmu.fmu.rolling_torus import DERIVED_OUTPUTS, STATE_OUTPUTS, RollingTorus

ROOT = Path(__file__).resolve().parents[2]


def _xml(fmu):
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def test_every_built_fmu_validates(built_fmus):
    assert "RollingTorus" in built_fmus
    for name, result in built_fmus.items():
        assert validate_fmu(str(result.fmu)) == [], name


def test_fmpy_validate_command_prints_no_problems(torus_fmu):
    out = subprocess.run([sys.executable, "-m", "fmpy.cli", "validate", str(torus_fmu)],
                         capture_output=True, text=True, check=False)
    assert "No problems found" in out.stdout, out.stdout + out.stderr


def test_model_description_is_complete(torus_fmu):
    root = _xml(torus_fmu)
    cs = root.find("CoSimulation")
    for flag in ("canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate",
                 "canSerializeFMUstate"):
        assert cs.get(flag) == "true", flag
    units = {u.get("name"): u for u in root.find("UnitDefinitions")}
    for name in ("rad", "rad/s", "m", "m/s", "N", "N.m", "kg", "kg.m2", "m/s2", "J", "W", "1",
                 "s"):
        assert name in units, name
    deg = units["rad"].find("DisplayUnit")
    assert deg.get("name") == "deg" and float(deg.get("factor")) == pytest.approx(180 / math.pi)
    assert units["rad/s"].find("DisplayUnit").get("name") == "deg/s"
    assert units["N.m"].find("BaseUnit").attrib == {"kg": "1", "m": "2", "s": "-2"}
    de = root.find("DefaultExperiment")
    assert float(de.get("stopTime")) > 0 and float(de.get("stepSize")) > 0
    cats = {c.get("name") for c in root.find("LogCategories")}
    assert {"logEvents", "logStatusError", "logStatusWarning", "logStatusDiscard",
            "logAll"} <= cats

    svs = list(root.find("ModelVariables"))
    specs = {v.name: v for v in RollingTorus.VARIABLES}
    assert_same_names([sv.get("name") for sv in svs], [v.name for v in RollingTorus.VARIABLES],
                      "the model description's variables and RollingTorus.VARIABLES")
    for sv in svs:
        spec = specs[sv.get("name")]
        assert sv.get("description"), spec.name
        if spec.type != "Real":  # Integer, Boolean: no unit
            assert sv.find(spec.type) is not None and sv.find("Real") is None, spec.name
            continue
        real = sv.find("Real")
        assert real.get("unit") == spec.unit and real.get("unit") in units, spec.name
    by_name = {sv.get("name"): sv for sv in svs}
    assert by_name["phi"].find("Real").get("displayUnit") == "deg"
    assert by_name["psi_dot"].find("Real").get("displayUnit") == "deg/s"
    for name in ("phi", "theta", "psi", "phi_dot", "theta_dot", "psi_dot", "x", "y"):
        # the state outputs are calculated; the initial state is the parameter <name>_start
        assert by_name[name].get("causality") == "output"
        assert by_name[name].get("initial") is None
        assert by_name[name].find("Real").get("start") is None
        start = by_name[name + "_start"]
        assert (start.get("causality"), start.get("variability")) == ("parameter", "fixed")
        assert start.find("Real").get("unit") == by_name[name].find("Real").get("unit")
    assert float(by_name["theta_dot_start"].find("Real").get("start")) < 0
    assert float(by_name["phi_start"].find("Real").get("max")) == pytest.approx(math.pi / 2)
    for name in ("tau_drive", "tau_steer"):
        assert by_name[name].get("causality") == "input"
        assert by_name[name].find("Real").get("unit") == "N.m"

    index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}
    outputs = [u for u in root.find("ModelStructure/Outputs")]
    assert [int(u.get("index")) for u in outputs] == [
        index[sv.get("name")] for sv in svs if sv.get("causality") == "output"]
    deps = {int(u.get("index")): u.get("dependencies") for u in outputs}
    assert deps[index["phi"]] == ""
    assert set(deps[index["F_long"]].split()) == {str(index["tau_drive"]),
                                                  str(index["tau_steer"])}
    # the initial unknowns: every calculated output (the state outputs, the derived ones)
    name_of = {i: n for n, i in index.items()}
    initial = [name_of[int(u.get("index"))] for u in root.find("ModelStructure/InitialUnknowns")]
    assert_same_names(initial, [*STATE_OUTPUTS, *DERIVED_OUTPUTS, "no_slip"],
                      "the InitialUnknowns")


def test_integer_and_boolean_variables_are_never_continuous(built_fmus):
    for result in built_fmus.values():
        for v in read_model_description(str(result.fmu)).modelVariables:
            if v.type in ("Integer", "Boolean"):
                assert v.variability != "continuous", (result.fmu.name, v.name)


def test_documentation_inside_the_fmu(torus_fmu):
    with zipfile.ZipFile(torus_fmu) as z:
        page = z.read("documentation/index.html").decode()
    assert "Hauser" in page and "Limits of validity" in page
    for v in RollingTorus.VARIABLES:
        assert f"<td>{v.name}</td>" in page
    assert "<td>N.m</td>" in page and "<td>rad/s</td>" in page


def test_the_fmu_carries_its_own_hashed_core_and_no_torus_fmu_import(torus_build):
    with zipfile.ZipFile(torus_build.fmu) as z:
        names = z.namelist()
        module = z.read("resources/slavemodule.txt").decode().strip()
        slave_src = z.read(f"resources/{module}.py").decode()
        sources = {n: z.read(n).decode() for n in names
                   if n.startswith(f"resources/{torus_build.package}/") and n.endswith(".py")}
    assert module == torus_build.module and module.startswith("rolling_torus_")
    assert torus_build.package.startswith("_tfcore_")
    layer = ("base", "lifecycle", "pythonfmu_compat", "variables")
    assert {f"resources/{torus_build.package}/core/{m}.py" for m in
            ("defaults", "profiles", "dynamics", "integrator")} | {
        f"resources/{torus_build.package}/fmu/{m}.py" for m in layer} <= set(sources)
    # the build derives the list from the slave's import closure: exactly these
    assert torus_build.spec.vendored_modules == (
        "core.defaults", "core.dynamics", "core.integrator", "core.profiles",
        *(f"fmu.{m}" for m in layer))
    for src in [slave_src, *sources.values()]:
        for node in ast.walk(ast.parse(src)):
            if isinstance(node, ast.ImportFrom) and node.module:
                assert not node.module.startswith("torus_fmu")
            if isinstance(node, ast.Import):
                assert not any(a.name.startswith("torus_fmu") for a in node.names)
    # the vendored core is the repository's core, byte for byte
    for m in ("profiles", "dynamics", "integrator"):
        assert sources[f"resources/{torus_build.package}/core/{m}.py"] == (
            ROOT / "torus_fmu" / "core" / f"{m}.py").read_text()


def test_cross_check_files_reproduce_with_their_inputs(torus_build):
    cc = torus_build.cross_check_dir
    assert cc is not None and cc.name == "RollingTorus"
    opt = dict(line.split(",") for line in (cc / "RollingTorus_ref.opt").read_text().splitlines())
    opt = {k.strip(): float(v) for k, v in opt.items()}
    assert set(opt) == {"StartTime", "StopTime", "StepSize", "RelTol"}
    assert (cc / "RollingTorus.fmu").is_file() and (cc / "ReadMe.txt").is_file()
    inputs = read_csv(str(cc / "RollingTorus_in.csv"))
    ref = read_csv(str(cc / "RollingTorus_ref.csv"))
    assert inputs.dtype.names == ("time", "tau_drive", "tau_steer")
    assert ref["time"][0] == opt["StartTime"] and ref["time"][-1] == pytest.approx(opt["StopTime"])
    outputs = [n for n in ref.dtype.names if n != "time"]
    assert "phi" in outputs
    res = simulate_fmu(str(torus_build.fmu), start_time=opt["StartTime"],
                       stop_time=opt["StopTime"], output_interval=opt["StepSize"],
                       input=inputs, output=outputs)
    for name in outputs:
        assert np.allclose(res[name], ref[name], rtol=1e-9, atol=1e-9), name
    assert np.ptp(ref["psi"]) > 0.05  # the manoeuvre really steers


def test_build_fmu_py_builds_into_a_directory(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--dest", str(tmp_path),
                          "--no-cross-check", "RollingTorus"],
                         capture_output=True, text=True, check=False, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "RollingTorus.fmu").is_file()
    assert validate_fmu(str(tmp_path / "RollingTorus.fmu")) == []


def test_build_all_skips_missing_slaves_and_refuses_unvendored_imports(tmp_path, monkeypatch):
    missing = FmuSpec("Nothing", "torus_fmu.fmu.does_not_exist")
    monkeypatch.setattr(build, "REGISTRY", [missing])
    assert build_all(tmp_path) == []
    bad_src = tmp_path / "bad_slave.py"
    bad_src.write_text((ROOT / "torus_fmu/fmu/rolling_torus.py").read_text().replace(
        "from torus_fmu.core.profiles import profile_from_parameters",
        "from torus_fmu.core.profiles import profile_from_parameters\n"
        "from torus_fmu.analysis.stability import jacobians  # noqa: F401"))
    with pytest.raises(ValueError, match="torus_fmu.analysis.stability"):
        build_fmu(FmuSpec("RollingTorus", "torus_fmu.fmu.rolling_torus", source=bad_src),
                  tmp_path, cross_check=False)
    assert not (tmp_path / "RollingTorus.fmu").exists()


def test_the_status_table_is_written_once(built_fmus):
    """torus_fmu.fmu.status.STATUS_TABLE is the one description of the FMI statuses: the
    documentation site (docs/behaviour.md) carries it verbatim, once, every FMU's
    documentation has it, and no slave describes statuses on its own."""
    from torus_fmu.fmu.status import STATUS_TABLE, markdown_table

    text = (ROOT / "docs" / "behaviour.md").read_text()
    assert text.count("<!-- status-table -->\n") == 1
    block = text.split("<!-- status-table -->\n", 1)[1].split("<!-- /status-table -->")[0]
    assert block == markdown_table()
    for result in built_fmus.values():
        with zipfile.ZipFile(result.fmu) as z:
            page = z.read("documentation/index.html").decode()
        assert page.count("<h2>Status codes</h2>") == 1, result.fmu
        for case, outcome in STATUS_TABLE:
            assert html.escape(case) in page and html.escape(outcome) in page
