"""Native FMUs, FMI 3.0: valid, the same results as FMI 2.0 (one C core), Model Exchange
through fmpy, early return at a terminal event, statuses, FMU state bit-exact."""

from __future__ import annotations

import math
from ctypes import byref

import fmpy
import numpy as np
import pytest
from by_name import assert_results_close
from fmpy.fmi3 import fmi3Boolean, fmi3Float64
from fmpy.validation import validate_fmu

from torus_fmu.fmu.rolling_torus import STATE_OUTPUTS

from .helpers import DISCARD, ERROR, OK, Native

START = {"phi_start": 0.3, "psi_dot_start": 1.0}
FALL = {"phi_start": 0.3, "theta_dot_start": 0.0}


@pytest.mark.parametrize("name", ["RollingTorus", "SteeringController"])
@pytest.mark.parametrize("version", [2, 3])
def test_fmpy_validate(native_fmu, name, version):
    assert validate_fmu(str(native_fmu(name, version))) == []


def test_fmi3_cs_equals_fmi2_cs(native_fmu):
    kw = dict(stop_time=3.0, output_interval=0.01, start_values=START,
              output=list(STATE_OUTPUTS))
    a = fmpy.simulate_fmu(str(native_fmu("RollingTorus", 3)), **kw)
    b = fmpy.simulate_fmu(str(native_fmu("RollingTorus", 2)), **kw)
    assert_results_close(a, b, STATE_OUTPUTS, rtol=0.0)  # bit for bit


def test_fmi3_model_exchange(native_fmu):
    fmu = str(native_fmu("RollingTorus", 3))
    kw = dict(stop_time=3.0, output_interval=0.01, start_values=START, output=["phi"])
    cs = fmpy.simulate_fmu(fmu, **kw)
    me = fmpy.simulate_fmu(fmu, fmi_type="ModelExchange", relative_tolerance=1e-10, **kw)
    assert np.max(np.abs(cs["phi"] - me["phi"])) < 1e-6
    me = fmpy.simulate_fmu(fmu, fmi_type="ModelExchange", relative_tolerance=1e-10,
                           stop_time=2.0, output_interval=0.01, start_values=FALL)
    cs = fmpy.simulate_fmu(fmu, stop_time=2.0, output_interval=0.01, start_values=FALL,
                           early_return_allowed=True)
    assert abs(me["time"][-1] - cs["time"][-1]) < 1e-6 and cs["time"][-1] < 0.6


def _raw_step(f, t, h):
    """fmi3DoStep through ctypes without fmpy's exception: status and the out arguments."""
    ev, term, early, last = fmi3Boolean(), fmi3Boolean(), fmi3Boolean(), fmi3Float64()
    st = f.f.dll.fmi3DoStep(f.f.component, fmi3Float64(t), fmi3Float64(h), fmi3Boolean(True),
                            byref(ev), byref(term), byref(early), byref(last))
    return st, bool(term.value), bool(early.value), last.value


@pytest.mark.parametrize("early", [True, False])
def test_terminal_event_early_return(native_fmu, early):
    with Native(native_fmu("RollingTorus", 3), early_return=early) as f:
        assert f.initialize(**FALL) == OK
        t = 0.0
        while True:
            st, term, early_ret, last = _raw_step(f, t, 0.2)
            if st != OK or term:
                break
            assert last == pytest.approx(t + 0.2)
            t += 0.2
        assert term
        assert t < last < t + 0.2  # the event time
        if early:
            assert (st, early_ret) == (OK, True)
        else:
            assert (st, early_ret) == (DISCARD, False)
        assert abs(f.get("phi")[0]) == pytest.approx(1.2, abs=1e-9)
        assert _raw_step(f, last, 0.1)[0] == ERROR


def test_fmi3_statuses_and_state(native_fmu):
    with Native(native_fmu("RollingTorus", 3)) as f:
        assert f.set(rho=-1.0) == ERROR
        assert f.set(rho=0.1) == OK  # corrected before initialization
        assert f.initialize(phi_start=0.1) == OK
        assert f.set(tau_steer=math.nan) == ERROR
        assert f.set(Ix=1.0) == ERROR
        assert _raw_step(f, 0.0, -1.0)[0] == ERROR
        assert _raw_step(f, 0.0, 0.1)[0] == ERROR  # tau_steer pending
        assert f.set(tau_steer=0.0) == OK
        assert _raw_step(f, 0.0, 0.1)[0] == OK
        s = f.f.getFMUState()
        blob = f.f.serializeFMUState(s)
        ref = [(_raw_step(f, 0.1 + 0.1 * k, 0.1)[0], f.get(*STATE_OUTPUTS)) for k in range(10)]
        f.f.setFMUState(f.f.deserializeFMUState(blob))
        again = [(_raw_step(f, 0.1 + 0.1 * k, 0.1)[0], f.get(*STATE_OUTPUTS))
                 for k in range(10)]
        assert again == ref


def test_fmi3_sources_and_build_description(native_fmu):
    import zipfile

    with zipfile.ZipFile(native_fmu("RollingTorus", 3)) as z:
        names = set(z.namelist())
    assert "sources/buildDescription.xml" in names
    assert {"sources/fmi3.c", "sources/layer.c", "sources/model.c", "sources/config.h",
            "sources/fmi3Functions.h", "binaries/x86_64-linux/RollingTorus.so"} <= names


def test_fmi3_build_description_is_valid_and_libm_is_external(native_fmu):
    """fmpy validates the build description against fmi3BuildDescription.xsd; libm is a
    system library the importer provides (external="true"), not a file in the FMU."""
    import xml.etree.ElementTree as ET
    import zipfile

    from fmpy.model_description import read_build_description

    fmu = native_fmu("RollingTorus", 3)
    (config,) = read_build_description(str(fmu), validate=True)
    assert config.modelIdentifier == "RollingTorus"
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("sources/buildDescription.xml"))
        names = set(z.namelist())
    libs = root.findall("BuildConfiguration/Library")
    assert [(lib.get("name"), lib.get("external")) for lib in libs] == [("m", "true")]
    assert not any("libm" in n for n in names)
    assert sorted(config.sourceFileSets[0].sourceFiles) == sorted(
        n.removeprefix("sources/") for n in names if n.endswith(".c"))
