"""fmu-manipulation-toolbox as the matrix reads it (tests/hosts/rebuilt.py): its checker's
verdict fails on a broken model description; ``fmucontainer`` reading the flagship SSP
takes the connections and leaves out the parameter bindings (docs/compatibility.md says
so; the matrix builds its container rows from a JSON description instead). When a release
of the toolbox reads the bindings, that test fails: update the page then."""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest

from . import rebuilt as R


def test_the_fmutool_verdict_fails_on_a_broken_description(fmus, tmp_path):
    if R.why_no_toolbox():
        pytest.skip(R.why_no_toolbox())
    good = fmus("fmi2")
    assert R.fmutool_check(good) == (True, "compliant with FMI-2.0, no semantic error")
    x = tmp_path / "x"
    shutil.unpack_archive(str(good), x, "zip")
    md = x / "modelDescription.xml"
    text = md.read_text()
    i = text.index('name="phi"')
    md.write_text(text[:i] + text[i:].replace('causality="output"', 'causality="outptu"', 1))
    ok, verdict = R.fmutool_check(R.repack(x, tmp_path / "broken.fmu"))
    assert not ok
    assert "Variable 'phi': unknown causality 'outptu'" in verdict


@pytest.fixture(scope="module")
def dumped(fmus, tmp_path_factory):
    if R.why_no_toolbox():
        pytest.skip(R.why_no_toolbox())
    from scenarios.stabilized_turn import write_flagship_ssp

    work = tmp_path_factory.mktemp("ssp_container")
    ssp = write_flagship_ssp(work / "stabilized_turn.ssp", fmus("fmi2").parent, stop_time=2.0)
    res = subprocess.run([str(R.script("fmucontainer")), "-container", ssp.name,
                          "-fmu-directory", str(work), "-dump-json"], capture_output=True,
                         text=True, timeout=600, cwd=work)
    assert res.returncode == 0 and (work / "stabilized_turn.fmu").is_file(), res.stderr[-3000:]
    return (json.loads((work / "stabilized_turn-dump.json").read_text()),
            fmus("fmi2").parent, res.stdout + res.stderr)


def test_fmucontainer_takes_the_ssps_connections_but_not_its_parameter_bindings(dumped):
    description, fmu_dir, log = dumped
    units, connections = R.loop_units(fmu_dir)
    # the SSP's connections, all of them: the closed loop's links
    links = {(a.rsplit("/", 1)[-1], va, b.rsplit("/", 1)[-1], vb)
             for a, va, b, vb in description["link"]}
    files = {u.name: f"{u.fmu.name}" for u in units}
    assert links == {(files[a.split(".")[0]], a.split(".", 1)[1],
                      files[b.split(".")[0]], b.split(".", 1)[1]) for a, b in connections}
    # the SSP binds the initial state and the references (5 values in its .ssv files) and
    # gives a 5 ms step; the container has no start value and no step from the file
    assert sum(len(u.start_values) for u in units) == 5
    assert "start" not in description
    assert "step_size" not in description
    # the step it takes instead: the largest default experiment step of the FMUs (10 ms)
    assert "step_size=0.01" in log
