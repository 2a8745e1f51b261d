"""Hostile input to the native FMUs (issue 23): one regression test per finding of the
sanitizer fuzzing campaign, driven through fmpy as a host would. Each finding's "before"
is in the test's docstring (measured on main at 65e6f8c).

The wall-clock bounds below are hang guards with a wide margin (a hostile call now takes
milliseconds; before it took seconds or never returned), not performance targets."""

from __future__ import annotations

import ctypes
import math
import os
import shutil
import struct
import time
from ctypes import byref, c_size_t, c_uint8

import pytest
from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated

from torus_fmu.cosim.fmi_driver import extracted
from torus_fmu.fmu.rolling_torus import STATE_OUTPUTS

from .helpers import ERROR, OK, Native

#: layer.c's StateHeader: magic 8, version 4, size 4, token 64, fmi_version 4, ME 4,
#: checksum 8 (the FmuState follows)
HEADER = 96


def _fnv1a(data: bytes) -> int:
    h = 0xcbf29ce484222325
    for b in data:
        h = ((h ^ b) * 0x100000001b3) & 0xFFFFFFFFFFFFFFFF
    return h


def _with_checksum(blob: bytearray) -> bytes:
    blob[HEADER - 8:HEADER] = struct.pack("<Q", _fnv1a(bytes(blob[HEADER:])))
    return bytes(blob)


def _state_calls(f: Native):
    if f.version == 2:
        return "getFMUstate", "setFMUstate", "serializeFMUstate", "deSerializeFMUstate"
    return "getFMUState", "setFMUState", "serializeFMUState", "deserializeFMUState"


def _timed_step(f: Native, t: float, h: float):
    t0 = time.perf_counter()
    st = f.step_status(t, h) if f.version == 2 else f.do_step(t, h)[0]
    return st, time.perf_counter() - t0


# ------------------------------------------------------------------ 1. bounded work
@pytest.mark.parametrize("version", [2, 3])
def test_hostile_torque_is_answered_at_once_with_one_message(native_fmu, version):
    """Before: fmi2SetReal(tau_steer = 1e15) then DoStep(0, 0.05) took 20.7 s here (3.5-10 s
    in the issue) and, with logging on, made 499,995 logger calls (the monitor toggling)."""
    with Native(native_fmu("RollingTorus", version)) as f:
        assert f.initialize() == OK
        n0 = len(f.messages)
        assert f.set(tau_steer=1e15) == OK
        st, seconds = _timed_step(f, 0.0, 0.05)
        assert st == ERROR
        assert seconds < 1.0
        new = f.messages[n0:]
        assert len(new) <= 3  # at most one episode warned (and its end), one error
        assert "too violent to integrate" in new[-1][2]
        assert f.call("reset")[0] == OK  # the instance is usable again


# ------------------------------------------------------------------ 2. forged states
@pytest.mark.parametrize("version", [2, 3])
def test_forged_serialized_states_never_hang_or_corrupt(native_fmu, version):
    """Before: a state whose h_max was NaN made the next DoStep loop forever; mu_road = NaN
    gave a 4.2 s DoStep with 500,003 log calls; a phase of 0 left the instance refusing
    every call, Reset included. Now every double of the state set to NaN (checksum
    repaired) is refused, or harmless; a changed byte without the checksum is refused;
    the instance is unchanged by a refused state and goes on."""
    with Native(native_fmu("RollingTorus", version), logging=False) as f:
        get, set_, ser, deser = _state_calls(f)
        assert f.initialize(phi_start=0.05) == OK
        assert _timed_step(f, 0.0, 0.1)[0] == OK
        blob = bytearray(f.call(ser, f.call(get)[1])[1])
        before = f.get(*STATE_OUTPUTS)
        # a byte changed without the checksum: refused
        bad = bytearray(blob)
        bad[HEADER + 40] ^= 0xFF
        assert f.call(deser, bytes(bad))[0] == ERROR
        assert any("checksum" in m for m in f.texts(ERROR))
        # cut or grown
        assert f.call(deser, bytes(blob[:-1]))[0] == ERROR
        assert f.call(deser, bytes(blob) + b"\0")[0] == ERROR
        # the phase 0 (an integer at the start of the FmuState), checksum repaired
        bad = bytearray(blob)
        bad[HEADER:HEADER + 4] = b"\0\0\0\0"
        assert f.call(deser, _with_checksum(bad))[0] == ERROR
        refused = accepted = 0
        for off in range(HEADER + 8, len(blob) - 7, 8):
            bad = bytearray(blob)
            bad[off:off + 8] = struct.pack("<d", math.nan)
            st, state = f.call(deser, _with_checksum(bad))
            if st != OK:
                refused += 1
                continue
            accepted += 1
            assert f.call(set_, state)[0] in (OK, ERROR)
            st, seconds = _timed_step(f, 0.1, 0.01)
            assert seconds < 1.0, off
            f.call("freeFMUstate" if version == 2 else "freeFMUState", state)
            # back to the saved state for the next round
            assert f.call(set_, f.call(deser, bytes(blob))[1])[0] == OK
        # the calculated outputs are recomputed from the restored state: their bytes are
        # not state; every other double is checked
        assert refused > 150, (refused, accepted)
        assert any("mu_road = nan" in m for m in f.texts(ERROR))
        assert any("integrator's settings" in m for m in f.texts(ERROR))
        assert f.get(*STATE_OUTPUTS) == before
        assert _timed_step(f, 0.1, 0.1)[0] == OK  # goes on


# ------------------------------------------------------------------ 3. foreign handles
@pytest.mark.parametrize("version", [2, 3])
def test_a_state_of_another_fmu_or_interface_is_refused(native_fmu, version):
    """Before: a SteeringController state (416 bytes) given to RollingTorus's SetFMUstate,
    GetFMUstate or DeSerializeFMUstate read or wrote 1784 bytes (ASan heap-buffer-overflow
    in layer_set_state/layer_get_state/layer_deserialize); a Co-Simulation state was
    accepted by a Model Exchange instance."""
    with Native(native_fmu("RollingTorus", version)) as rt, \
            Native(native_fmu("SteeringController", version)) as sc, \
            Native(native_fmu("RollingTorus", version), kind="ModelExchange") as me:
        get, set_, ser, deser = _state_calls(rt)
        assert rt.initialize() == OK and sc.initialize() == OK and me.initialize() == OK
        foreign = sc.call(get)[1]
        assert rt.call(set_, foreign)[0] == ERROR
        assert any("not a state of this FMU" in m for m in rt.texts(ERROR))
        assert rt.call(ser, foreign)[0] == ERROR
        cs_state = rt.call(get)[1]
        assert me.call(set_, cs_state)[0] == ERROR
        cs_blob = rt.call(ser, cs_state)[1]
        assert me.call(deser, cs_blob)[0] == ERROR
        assert rt.call(deser, sc.call(ser, foreign)[1])[0] == ERROR
        assert rt.call(set_, cs_state)[0] == OK  # its own still works


# ------------------------------------------------------------------ 4. resources
def _controller_dir(native_fmu, tmp_path, version=2):
    unzip, _ = extracted(native_fmu("SteeringController", version))
    dest = tmp_path / "fmu"
    shutil.copytree(unzip, dest)
    return dest


def _instantiate2(native_fmu, uri: bytes | None):
    """fmi2Instantiate with this resource location; the component or None, and the log."""
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

    unzip, md = extracted(native_fmu("SteeringController", 2))
    log: list[str] = []

    def logger(env, name, status, category, message):
        log.append(message.decode())

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    f = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="res")
    d = f.dll
    d.fmi2Instantiate.restype = ctypes.c_void_p
    c = d.fmi2Instantiate(b"res", 1, md.guid.encode(), uri, byref(cb), 0, 1)
    if c:  # initialize: the schedule is read at ExitInitializationMode
        for name in ("fmi2SetupExperiment", "fmi2EnterInitializationMode",
                     "fmi2ExitInitializationMode", "fmi2FreeInstance"):
            getattr(d, name).argtypes = None
        d.fmi2SetupExperiment(ctypes.c_void_p(c), 0, ctypes.c_double(0.0),
                              ctypes.c_double(0.0), 0, ctypes.c_double(0.0))
        d.fmi2EnterInitializationMode(ctypes.c_void_p(c))
        d.fmi2ExitInitializationMode(ctypes.c_void_p(c))
        d.fmi2FreeInstance(ctypes.c_void_p(c))
    return c, log, cb


@pytest.mark.parametrize("uri", [None, b"http://example.com/resources",
                                 b"file:///tmp/%zz", b"file:///tmp/a%00b"])
def test_a_missing_or_non_file_resource_location_fails_instantiate(native_fmu, uri):
    """Before: a NULL or non-file: URI read gain_schedule.txt from the working directory
    (and a %00 escape cut the path)."""
    c, log, _ = _instantiate2(native_fmu, uri)
    assert not c
    assert any("no usable resource location" in m for m in log)


@pytest.mark.parametrize("kind", ["directory", "fifo", "huge counts", "too large",
                                  "another format"])
def test_hostile_schedule_files_are_refused_with_a_message(native_fmu, tmp_path, kind):
    """Before: the schedule as a directory gave malloc(2^63) (ftell unchecked), as a FIFO a
    blocking fopen and fread(..., SIZE_MAX); a 158-byte file whose counts promise 10^8
    values requested 7.98 GB before the data was checked. A schedule of another format
    would be misread: its first word is checked."""
    dest = _controller_dir(native_fmu, tmp_path)
    sched = dest / "resources" / "gain_schedule.txt"
    text = sched.read_text()
    sched.unlink()
    if kind == "directory":
        sched.mkdir()
    elif kind == "fifo":
        os.mkfifo(sched)
    elif kind == "huge counts":
        sched.write_text("torus_fmu.gain_schedule/1\nparams 7 1 1 1 1 1 1 1\nphi_grid 9999 0\n"
                         "speed_grid 9999 0\n")
    elif kind == "another format":
        sched.write_text(text.replace("torus_fmu.gain_schedule/1", "torus_fmu.gain_schedule/0"))
    else:
        with open(sched, "wb") as fh:
            fh.truncate(17 << 20)  # sparse: 17 MB of zeros
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.model_description import read_model_description

    log: list[str] = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, st, cat, msg: log.append(msg.decode()))
    md = read_model_description(str(dest / "modelDescription.xml"))
    f = FMU2Slave(guid=md.guid, unzipDirectory=str(dest),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=kind)
    f.instantiate(callbacks=cb)
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    t0 = time.perf_counter()
    with pytest.raises(FMICallException):
        f.exitInitializationMode()
    assert time.perf_counter() - t0 < 1.0
    f.freeInstance()
    expected = {"directory": "not a regular file", "fifo": "not a regular file",
                "huge counts": "promise more values than the file holds",
                "too large": "is larger than",
                "another format": "not a torus_fmu.gain_schedule/1 file"}[kind]
    assert any(expected in m for m in log), log
    assert text  # (the packaged schedule was there)


def test_a_long_resource_path_is_not_cut(native_fmu, tmp_path):
    """Before: a resource path over 4095 bytes was silently cut (onto another path)."""
    long_dir = "/tmp/" + "d" * 5000
    c, log, _ = _instantiate2(native_fmu, ("file://" + long_dir).encode())
    assert c  # instantiated; initialization opens the whole path, which is too long
    assert any("File name too long" in m for m in log), log


# ------------------------------------------------------------------ 5. pointers, Booleans, times
def test_null_out_pointers_are_errors_fmi2(native_fmu):
    """Before: fmi2GetRealStatus(c, kind, NULL), SerializedFMUstateSize(..., NULL),
    SetDebugLogging(c, on, n > 0, NULL), NewDiscreteStates(c, NULL),
    CompletedIntegratorStep(c, ..., NULL, NULL) and GetNominalsOfContinuousStates(c, NULL, n)
    crashed (a NULL write)."""
    with Native(native_fmu("RollingTorus", 2)) as f, \
            Native(native_fmu("RollingTorus", 2), kind="ModelExchange") as me:
        assert f.initialize() == OK and me.initialize() == OK
        assert f.step_status(0.0, 0.01) == OK
        d, c = f.f.dll, f.f.component
        assert d.fmi2GetRealStatus(c, fmi2LastSuccessfulTime, None) == ERROR
        assert d.fmi2GetBooleanStatus(c, fmi2Terminated, None) == ERROR
        assert d.fmi2GetStatus(c, 0, None) == ERROR
        assert d.fmi2SetDebugLogging(c, 1, 2, None) == ERROR
        state = f.f.getFMUstate()
        assert d.fmi2SerializedFMUstateSize(c, state, None) == ERROR
        assert d.fmi2GetFMUstate(c, None) == ERROR
        md, mc = me.f.dll, me.f.component
        assert md.fmi2CompletedIntegratorStep(mc, 1, None, None) == ERROR
        assert md.fmi2GetNominalsOfContinuousStates(mc, None, 8) == ERROR
        md.fmi2EnterEventMode(mc)
        assert md.fmi2NewDiscreteStates(mc, None) == ERROR
        assert all(m for m in f.texts(ERROR))
        assert any("is NULL" in m for m in f.texts(ERROR))


def test_null_out_pointers_and_boolean_bytes_fmi3(native_fmu):
    """Before: the FMI 3.0 count and size getters wrote through NULL; fmi3SetBoolean with a
    byte other than 0/1 was undefined behaviour."""
    with Native(native_fmu("RollingTorus", 3), kind="ModelExchange") as me:
        d, i = me.f.dll, me.f.component
        vr = (ctypes.c_uint32 * 1)(me.vr["slip_ends_run"])
        raw = (c_uint8 * 1)(2)  # a byte other than 0 and 1 (before initialization)
        assert d.fmi3SetBoolean(i, vr, 1, ctypes.cast(raw, ctypes.POINTER(ctypes.c_bool)),
                                1) == OK
        assert list(me.f.getBoolean([me.vr["slip_ends_run"]])) == [True]
        assert me.initialize() == OK
        assert d.fmi3GetNumberOfContinuousStates(i, None) == ERROR
        assert d.fmi3GetNumberOfEventIndicators(i, None) == ERROR
        n = c_size_t()
        assert d.fmi3GetNumberOfContinuousStates(i, byref(n)) == OK and n.value == 8
        assert any("is NULL" in m for m in me.texts(ERROR))


def test_controller_time_stays_finite(native_fmu):
    """Before: SteeringController accepted DoStep(1e308, 1e308): its time became inf."""
    with Native(native_fmu("SteeringController", 2)) as f:
        assert f.initialize(start_time=1e308) == OK
        assert f.step_status(1e308, 1e308) == ERROR
        assert any("not finite" in m for m in f.texts(ERROR))
        assert math.isfinite(f.f.getRealStatus(fmi2LastSuccessfulTime))


