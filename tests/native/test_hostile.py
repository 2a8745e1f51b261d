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

from .helpers import ERROR, OK, WARNING, Native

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




# ------------------------------------------------------------------ 6. issue 32
@pytest.fixture(scope="module")
def state_layouts(native_fmu, tmp_path_factory):
    """``layout(model, version)``: where the fields of a serialized state sit, printed by
    the fuzz harness's FUZZ_LAYOUT program built with this machine's C compiler."""
    from torus_fmu.native.fuzz import state_layout

    native_fmu("RollingTorus")  # (skips without a C compiler)
    dest, cache = tmp_path_factory.mktemp("layout"), {}

    def layout(model: str, version: int):
        if (model, version) not in cache:
            cache[model, version] = state_layout(model, version, dest)
        return cache[model, version]

    return layout


def _read(blob: bytes, layout, name: str) -> int:
    at, size = layout.offset(name), layout.fields[name][1]
    return int.from_bytes(blob[at:at + size], "little", signed=True)


def _forged(blob: bytes, layout, name: str, value: int) -> bytes:
    """``blob`` with the integer field ``name`` set to ``value``, its checksum recomputed."""
    bad = bytearray(blob)
    at, size = layout.offset(name), layout.fields[name][1]
    bad[at:at + size] = value.to_bytes(size, "little", signed=True)
    return _with_checksum(bad)


def _own_state(f: Native) -> tuple[int, bytes | None]:
    """Get the instance's state, set it back as a handle and through its serialized bytes:
    (the worst status, the bytes)."""
    get, set_, ser, deser = _state_calls(f)
    st, state = f.call(get)
    if st != OK:
        return st, None
    blob = f.call(ser, state)[1]
    restored = f.call(deser, blob)[1] if blob is not None else None
    return max(st, f.call(set_, state)[0],
               f.call(set_, restored)[0] if restored is not None else ERROR), blob


COUNTERS = [f"m.st.{s}.{c}" for s in ("sv", "ex") for c in ("n_steps", "n_rejected", "n_evals")]


@pytest.mark.parametrize("version", [2, 3])
def test_forged_step_counters_at_their_limit_never_overflow(native_fmu, state_layouts,
                                                            version):
    """Issue 32 (before, at 81f8422): the RollingTorus stepper's counters (n_steps,
    n_rejected, n_evals of the Dormand-Prince stepper and of the extrapolation integrator)
    were checked only for < 0, so a forged state with a valid checksum could set them to
    LONG_MAX; the next DoStep overflowed them (undefined behaviour; in the shipped binary
    they wrapped negative, DoStep said OK) and then SetFMUstate refused the instance's own
    fresh state: no rollback. Now they saturate: every value in [0, LONG_MAX] is one a run
    reaches; negative ones and a work counter beyond the work budget are refused."""
    layout = state_layouts("RollingTorus", version)
    with Native(native_fmu("RollingTorus", version)) as f:
        get, set_, ser, deser = _state_calls(f)
        assert f.initialize() == OK
        assert _timed_step(f, 0.0, 0.1)[0] == OK
        blob = f.call(ser, f.call(get)[1])[1]
        assert len(blob) == layout.serialized
        assert _read(blob, layout, "m.st.budget") > 0  # (the layout reads this state)
        # the two steps each forged state takes: a short one (Dormand-Prince) and a long
        # one (the extrapolation integrator: its counters move)
        assert _timed_step(f, 0.1, 0.01)[0] == OK and _timed_step(f, 0.11, 0.5)[0] == OK
        after = _own_state(f)[1]
        assert all(_read(after, layout, c) > _read(blob, layout, c)
                   for c in ("m.st.sv.n_steps", "m.st.sv.n_evals", "m.st.ex.n_steps",
                             "m.st.ex.n_evals")), "the steps do not reach both integrators"
        top = 2 ** (8 * layout.fields["m.st.sv.n_steps"][1] - 1) - 1  # LONG_MAX
        for name in COUNTERS:
            for value in (top, top - 1):
                st, state = f.call(deser, _forged(blob, layout, name, value))
                assert st == OK, (name, value, f.texts(ERROR)[-1:])
                assert f.call(set_, state)[0] == OK
                assert _timed_step(f, 0.1, 0.01)[0] == OK
                assert _timed_step(f, 0.11, 0.5)[0] == OK
                st, own = _own_state(f)
                assert st == OK, (name, value, f.texts(ERROR)[-1:])  # the rollback holds
                assert _read(own, layout, name) >= value  # saturated, not wrapped
            st, _ = f.call(deser, _forged(blob, layout, name, -1))
            assert st == ERROR
            assert "a step counter of the integrator's state is negative" in f.texts(ERROR)[-1]
        budget = _read(blob, layout, "m.st.budget")
        for value in (budget + 1, top, -1):
            assert f.call(deser, _forged(blob, layout, "m.st.work", value))[0] == ERROR
            assert "the work counter of the integrator's state is out of" in f.texts(ERROR)[-1]
        assert f.call(deser, _forged(blob, layout, "m.st.budget", top))[0] == ERROR
        assert f.call(set_, f.call(deser, blob)[1])[0] == OK
        assert _timed_step(f, 0.1, 0.1)[0] == OK  # goes on


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("model", ["RollingTorus", "SteeringController"])
def test_a_step_that_cannot_advance_time_is_refused(native_fmu, model, version):
    """Issue 32 (before, at 81f8422): DoStep(1e308, 0.1) answered OK though t + h == t in
    floating point, so time did not advance (both models). Now refused with an error that
    says why, the instance kept; at an ordinary time a step below the time's resolution is
    refused the same and a corrected one goes on."""
    with Native(native_fmu(model, version)) as f:
        assert f.initialize(start_time=1e308) == OK
        assert _timed_step(f, 1e308, 0.1)[0] == ERROR
        assert ("step size 0.1 does not advance the time (t + h = 1e+308 s"
                in f.texts(ERROR)[-1])
        assert f.call("reset")[0] == OK
        assert f.initialize(start_time=1.0) == OK
        assert _timed_step(f, 1.0, 1e-17)[0] == ERROR
        assert "does not advance the time" in f.texts(ERROR)[-1]
        assert _timed_step(f, 1.0, 0.01)[0] == OK


@pytest.mark.parametrize("version", [2, 3])
def test_messages_name_the_functions_of_their_fmi_version(native_fmu, state_layouts,
                                                          version):
    """Issue 32 (before, at 81f8422): an FMI 3.0 FMU's refused start value said
    `fmi3SetFloat64 ... (or fmi2Reset)`. Every message of a session of mistakes names
    only functions of the FMI version in use."""
    other = "fmi3" if version == 2 else "fmi2"
    layout = state_layouts("RollingTorus", version)
    with Native(native_fmu("RollingTorus", version)) as f:
        get, set_, ser, deser = _state_calls(f)
        assert f.set(r=-0.2) == ERROR
        assert f"initialization fails until a valid value is set (or fmi{version}Reset)" \
            in f.texts(ERROR)[-1]
        assert f.initialize() == ERROR
        assert f.call("reset")[0] == OK
        assert f.initialize() == OK
        assert f.set(tau_steer=math.nan) == ERROR
        assert _timed_step(f, 0.0, 0.1)[0] == ERROR  # the refused input blocks it
        assert f.set(tau_steer=0.0) == OK
        for t, h in ((0.0, 0.0), (0.5, 0.1), (0.0, math.inf)):
            assert _timed_step(f, t, h)[0] == ERROR
        blob = f.call(ser, f.call(get)[1])[1]
        assert f.call(deser, _forged(blob, layout, "m.st.sv.n_steps", -1))[0] == ERROR
        assert f.call(set_, None)[0] == ERROR
        assert f.call("enterInitializationMode")[0] == ERROR
        f.call("terminate")
        assert _timed_step(f, 0.0, 0.1)[0] == ERROR
        texts = [m for _, _, m in f.messages]
        assert len(f.texts(ERROR)) >= 10
        assert not [m for m in texts if other in m]


@pytest.mark.parametrize("kind", ["CoSimulation", "ModelExchange"])
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("model", ["RollingTorus", "SteeringController"])
def test_the_instances_own_state_is_accepted_in_every_phase(native_fmu, model, version, kind):
    """The state checks refuse what no instance produces, never an instance's own state:
    got and set back (as a handle and through its bytes) when instantiated, in
    initialization mode after its outputs were read, running, and after a reset."""
    with Native(native_fmu(model, version), kind=kind) as f:
        phases = {"instantiated": _own_state(f)[0]}
        if version == 2:
            f.f.setupExperiment(startTime=0.0)
            f.f.enterInitializationMode()
        else:
            f.f.enterInitializationMode(startTime=0.0)
        f.get(*[v.name for v in f.md.modelVariables
                if v.type in ("Real", "Float64") and v.name != "time"])
        phases["initialization"] = _own_state(f)[0]
        assert f.call("exitInitializationMode")[0] in (OK, WARNING)
        if kind == "ModelExchange":
            f.f.enterContinuousTimeMode()
        else:
            assert _timed_step(f, 0.0, 0.1)[0] == OK
        phases["running"] = _own_state(f)[0]
        assert f.call("reset")[0] == OK
        phases["reset"] = _own_state(f)[0]
        assert phases == dict.fromkeys(phases, OK), f.texts(ERROR)


@pytest.mark.parametrize("version", [2, 3])
def test_a_hostile_measurement_leaves_the_law_finite_and_restorable(native_fmu, version):
    """Found by the fuzz targets' rollback check (issue 32; before, at 81f8422): the
    SteeringController accepted the finite measurement speed = 1e308 and DoStep(0, 100)
    answered OK with its integrator z_v = inf, so SetFMUstate then refused the
    instance's own state (no rollback). Since the speed loop reads the pitch-rate error
    through the measured speed (issue 34), such a speed saturates the torques, which
    freezes the integrators: the step answers OK or fails naming the state, the law's
    state stays finite and the instance's own state restores. (model.c's not-finite
    check of the law's state stays as a guard.)"""
    with Native(native_fmu("SteeringController", version)) as f:
        assert f.initialize() == OK
        assert f.set(speed=1e308) == OK
        status = _timed_step(f, 0.0, 100.0)[0]
        assert status in (OK, ERROR)
        if status == ERROR:
            assert "the law's state is not finite" in f.texts(ERROR)[-1]
        assert all(math.isfinite(v) for v in f.get("z_phi", "z_v", "v_f"))
        assert _own_state(f)[0] == OK
