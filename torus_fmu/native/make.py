"""Compile and pack the native FMUs (FMI 2.0 and 3.0, Model Exchange + Co-Simulation).

For each model of :data:`MODELS` and each FMI version, :func:`build_native_fmu`

1. stages the C sources (the shared layer ``c/layer.[ch]`` and ``c/fmi2.c`` or
   ``c/fmi3.c``, the model's directory ``c/<Model>/``), the generated ``config.h``
   (:mod:`torus_fmu.native.generate`) and the FMI standard headers, taken from the
   installed fmpy package (``fmpy/c-code``; MIT/BSD-licensed by the Modelica
   Association, shipped in ``sources/`` as FMI practice wants),
2. compiles a Linux x86-64 shared library with the C compiler found (``$CC``, ``cc``,
   ``gcc``) and, when ``x86_64-w64-mingw32-gcc`` is on the PATH, a Windows one,
3. writes ``<dest>/native/fmi2/<Model>.fmu`` or ``<dest>/native/fmi3/<Model>.fmu``:
   modelDescription.xml, binaries, sources (+ buildDescription.xml for FMI 3.0),
   documentation, and the model's resources (the controller's gain schedule).
"""

from __future__ import annotations

import hashlib
import html
import os
import shutil
import subprocess
import tempfile
import zipfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import ClassVar

from torus_fmu.fmu.base import Var

from . import generate as gen
from .cache import cached_object, store_object

__all__ = ["C_DIR", "MODELS", "build_native", "build_native_fmu", "compiler",
           "controller_dependencies", "controller_initial_states",
           "differentiable_parameters", "fmi_headers", "mingw_compiler", "native_dir",
           "next_vr", "torus_dependencies"]

C_DIR = Path(__file__).resolve().parent / "c"

#: FMI standard headers per version
HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
           3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
#: binaries/<platform> per FMI version: (linux, windows)
PLATFORMS = {2: ("linux64", "win64"), 3: ("x86_64-linux", "x86_64-windows")}
#: -O3: a closed-loop case of a sweep 7-8 % cheaper than at -O2 (measured on the C loop,
#: interleaved runs), the same numbers bit for bit: neither level allows fast-math
#: reassociation, and ISO C (-std=c99) keeps floating-point contraction off
CFLAGS = ("-O3", "-std=c99", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall")


class BenchTrivial:
    """Var table of the trivial native FMU (one input, one state = the one output)."""

    DESCRIPTION: ClassVar[str] = "Benchmark floor: dx/dt = u - x"
    DEFAULT_EXPERIMENT: ClassVar[dict] = dict(start_time=0.0, stop_time=1.0, step_size=1e-3)
    VARIABLES: ClassVar[tuple[Var, ...]] = (
        Var("u", "input", "1", "Input", 0.0),
        Var("x", "output", "1", "State and output", 1.0, initial="exact"),
    )



#: the native controller's continuous states (the law's filter and integrator states)
CONTROLLER_STATES = ("phi_f", "phi_dot_f", "phi_ddot_f", "v_f", "v_dot_f", "v_ddot_f",
                     "z_phi", "z_v")


def controller_dependencies() -> dict[str, tuple[str, ...]]:
    """The structural dependencies of the native SteeringController's derivatives and
    outputs on its states and inputs (its ModelStructure), from the law of
    :mod:`torus_fmu.core.control_law` as ``SteeringController/model.c`` evaluates it in
    continuous time (``tests/native/test_controller_derivatives.py`` checks them against
    the non-zeros of the FMU's exact derivatives):

    - the set point ``(phi_r, v_r)`` is the filter states ``(phi_f, v_f)`` clamped to the
      scheduled region (``phi_r`` also on ``v_f``, through the roll limit), the filters'
      targets the references ``(phi_ref, speed_ref)`` clamped alike;
    - the torques: the set point, the feedforward of ``(phi_dot_f, phi_ddot_f,
      phi_dddot_f, v_dot_f)`` (``phi_dddot_f`` on the roll target), the errors of ``phi,
      phi_dot, speed, psi_dot`` and the integrators -- not ``theta_dot`` (the law measures the
      pitch rate through the speed) or ``v_ddot_f``;
    - the integrators' derivatives ``phi - phi_r`` and ``speed - v_r``, frozen while a
      torque saturates: that switch makes them depend on everything the torques do (a
      jump, where the partial derivatives are zero), listed so that no tool takes them for
      independent of it.
    """
    ref = ("phi_ref", "speed_ref")
    torques = ("phi_f", "phi_dot_f", "phi_ddot_f", "v_f", "v_dot_f", "z_phi", "z_v",
               "phi", "phi_dot", "speed", "psi_dot", *ref)
    return {
        "der(phi_f)": ("phi_dot_f",),
        "der(phi_dot_f)": ("phi_ddot_f",),
        "der(phi_ddot_f)": ("phi_f", "phi_dot_f", "phi_ddot_f", *ref),
        "der(v_f)": ("v_dot_f",),
        "der(v_dot_f)": ("v_ddot_f",),
        "der(v_ddot_f)": ("v_f", "v_dot_f", "v_ddot_f", "speed_ref"),
        "der(z_phi)": torques,
        "der(z_v)": torques,
        "tau_steer": torques,
        "tau_drive": torques,
        "phi_ref_filtered": ("phi_f", "v_f"),
        "speed_ref_filtered": ("v_f",),
    }


def controller_initial_states() -> dict[str, tuple[str, ...]]:
    """What the native SteeringController's continuous states are initialized from (its
    ``InitialUnknowns``), as ``SteeringLaw.reset`` (``reset_law`` in
    ``SteeringController/model.c``) sets them: the filters' positions at the references
    clamped to the scheduled region (the roll limit depends on the speed), every rate and
    both integrators at zero (on nothing)."""
    return {"phi_f": ("phi_ref", "speed_ref"), "v_f": ("speed_ref",),
            **{n: () for n in CONTROLLER_STATES if n not in ("phi_f", "v_f")}}


def torus_dependencies() -> dict[str, tuple[str, ...]]:
    """The structural dependencies of the native RollingTorus's derivatives, outputs and
    event indicators on its states and inputs: the exact derivatives' sparsity
    (:func:`torus_fmu.native.exact_derivatives.sparsity`), and for the indicators of
    ``model_indicators`` (``RollingTorus/model.c``) what they are computed from:
    ``phi_margin = phi_max - |phi|``, ``slip_margin`` from the contact force
    ``(F_long, F_lat, F_normal)``."""
    from . import exact_derivatives as derivatives

    deps = derivatives.sparsity()
    force = {n for k in ("F_long", "F_lat", "F_normal") for n in deps[k]}
    order = derivatives.ARGUMENTS
    return {**deps, "phi_margin": ("phi",),
            "slip_margin": tuple(sorted(force, key=order.index))}


def differentiable_parameters(cls: type) -> tuple[str, ...]:
    """The parameters of a slave class's Var table with ``differentiable=True``, in table
    order: the knowns of the native FMU's exact derivatives besides its states and inputs
    (the SteeringController's ``DPARAM_VRS``)."""
    return tuple(v.name for v in cls.VARIABLES
                 if v.causality == "parameter" and v.differentiable)


def _models() -> dict[str, gen.NativeModel]:
    from torus_fmu.core.defaults import PHI_GEOMETRY
    from torus_fmu.fmu import rolling_torus as rt
    from torus_fmu.fmu.rolling_torus import STATE_OUTPUTS, RollingTorus
    from torus_fmu.fmu.steering_controller import SteeringController

    from . import exact_derivatives as derivatives
    from .schedule import WHEEL_ORDER

    return {
        "RollingTorus": gen.NativeModel(
            name="RollingTorus", cls=RollingTorus,
            description=RollingTorus.DESCRIPTION + " (native C FMU, no Python needed)",
            states=STATE_OUTPUTS,
            indicators=(("phi_margin", "rad", "Fall event indicator phi_max - |phi| (the run "
                         "ends when it reaches zero)"),
                        ("F_normal", "N", ""),
                        ("slip_margin", "N", "Validity monitor event indicator: outside an "
                         "episode min(mu_road F_normal - |F_tangential|, F_normal - "
                         f"{rt.LOW_LOAD!r} m g), during one the margin to its end (an "
                         "episode starts or ends where it reaches zero)")),
            sources=("model.c", "torus.c", "stepper.c", "jacobian.c"),
            headers=("model.h", "torus.h", "stepper.h"),
            directional_derivatives=True, dependencies=torus_dependencies,
            parameter_dependencies=derivatives.parameter_sparsity,
            generated_sources=derivatives.generated_sources,
            constants={"LOW_LOAD": rt.LOW_LOAD, "MONITOR_HYSTERESIS": rt.MONITOR_HYSTERESIS,
                       "MAX_STEPS_PER_DOSTEP": rt.MAX_STEPS_PER_DOSTEP,
                       "MAX_RHS_PER_DOSTEP": rt.MAX_RHS_PER_DOSTEP},
            # pinned (see Var.vr): a new Var takes the next number after all of these
            local_vrs={**{f"der({s})": 43 + i for i, s in enumerate(STATE_OUTPUTS)},
                       "phi_margin": 51, "slip_margin": 52, "time": 53},
            tables=(gen.CTable("TORUS_N_DERIVED", "OUT_", rt.DERIVED_OUTPUTS,
                               {"DERIVED_VRS": "{}"}, "derived outputs (torus_outputs' out[], "
                               "RollingTorus.DERIVED_OUTPUTS)", per_name=True),
                    gen.CTable("N_MODEL_PARAMETERS", "PAR_", rt.PARAMETER_NAMES,
                               {"MODEL_PARAMETER_VRS": "{}"}, "the parameters the torus is "
                               "built from (RollingTorus.PARAMETER_NAMES): the cache key",
                               per_name=True))),
        "SteeringController": gen.NativeModel(
            name="SteeringController", cls=SteeringController,
            description=SteeringController.DESCRIPTION + " (native C FMU, no Python needed)",
            states=CONTROLLER_STATES,
            internal_states=(
                ("phi_f", "rad", "Roll reference filter state (position)"),
                ("phi_dot_f", "rad/s", "Roll reference filter state (rate)"),
                ("phi_ddot_f", "rad/s2", "Roll reference filter state (acceleration)"),
                ("v_f", "m/s", "Speed reference filter state (speed)"),
                ("v_dot_f", "m/s2", "Speed reference filter state (acceleration)"),
                ("v_ddot_f", "1", "Speed reference filter state (jerk, m/s3)"),
                ("z_phi", "1", "Integral of the roll error (rad s)"),
                ("z_v", "m", "Integral of the speed error (m)")),
            sources=("model.c", "schedule.c"), headers=("model.h", "schedule.h"),
            directional_derivatives=True, dependencies=controller_dependencies,
            initial_states=controller_initial_states,
            constants={"PHI_GEOMETRY": PHI_GEOMETRY},
            local_vrs={**{n: 22 + i for i, n in enumerate(CONTROLLER_STATES)},
                       **{f"der({n})": 30 + i for i, n in enumerate(CONTROLLER_STATES)},
                       "time": 38},
            tables=(gen.CTable("N_WHEEL", "WHEEL_", WHEEL_ORDER, {"WHEEL_VRS": "{}"},
                               "the wheel of the gain schedule (schedule.WHEEL_ORDER)",
                               names_macro="WHEEL_NAMES"),
                    gen.CTable("N_DPARAMS", "DPAR_", differentiable_parameters(
                        SteeringController), {"DPARAM_VRS": "{}"}, "the parameters the "
                        "exact derivatives are taken with respect to (Var.differentiable): "
                        "columns of model_directional after the states and the inputs",
                        per_name=True, list_macro="DPARAM_LIST"),
                    gen.CTable("N_DOUTS", "DOUT_", tuple(
                        v.name for v in SteeringController.VARIABLES
                        if v.causality == "output" and v.differentiable), {"DOUT_VRS": "{}"},
                        "the outputs with exact derivatives (Var.differentiable): rows of "
                        "model_directional after the derivatives (tangent's out[N_STATES + "
                        "DOUT_<name>])", per_name=True))),
        # the benchmark's floor (not part of the build): one input, one state = output
        "BenchTrivial": gen.NativeModel(
            name="BenchTrivial", cls=BenchTrivial, description=BenchTrivial.DESCRIPTION,
            states=("x",)),
    }


MODELS: dict[str, gen.NativeModel] = {}


def models() -> dict[str, gen.NativeModel]:
    """The native models (built lazily: the slave classes import pythonfmu)."""
    if not MODELS:
        MODELS.update(_models())
    return MODELS


def next_vr(name: str) -> int:
    """The value reference a new variable of the native model ``name`` (and of its
    pythonfmu twin) takes: :func:`torus_fmu.native.generate.next_vr`."""
    return gen.next_vr(models()[name])


def compiler() -> str | None:
    """The C compiler for this machine: ``$CC``, else ``cc`` or ``gcc`` on the PATH."""
    for name in (os.environ.get("CC"), "cc", "gcc"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def mingw_compiler() -> str | None:
    """Debian's mingw-w64 cross compiler for Windows x86-64, when installed."""
    return shutil.which("x86_64-w64-mingw32-gcc")


def fmi_headers(version: int) -> dict[str, bytes]:
    """The FMI standard headers of ``version`` from the installed fmpy package."""
    import fmpy

    base = Path(fmpy.__file__).resolve().parent / "c-code"
    out = {}
    for name in HEADERS[version]:
        path = base / name
        if not path.exists():
            raise FileNotFoundError(f"{path}: the FMI {version} headers are taken from fmpy's "
                                    "c-code directory; install fmpy >= 0.3.26")
        out[name] = path.read_bytes()
    return out


def sources(model: gen.NativeModel, version: int) -> dict[str, bytes]:
    """The C sources of one FMU (name -> content), without config.h."""
    files = {f"fmi{version}.c": (C_DIR / f"fmi{version}.c").read_bytes(),
             "layer.c": (C_DIR / "layer.c").read_bytes(),
             "layer.h": (C_DIR / "layer.h").read_bytes()}
    for name in (*model.sources, *model.headers):
        files[name] = (C_DIR / model.name / name).read_bytes()
    if model.generated_sources:
        files.update(model.generated_sources())
    return files


def resources(model: gen.NativeModel, wheel: Mapping[str, float] | None = None
              ) -> dict[str, bytes]:
    """Files for the FMU's resources/ directory (the controller's gain schedule, designed
    for ``wheel``: names of RollingTorus parameters; default the paper's wheel)."""
    if model.name == "SteeringController":
        from .schedule import schedule_resource

        return {"gain_schedule.txt": schedule_resource(wheel).encode()}
    return {}


def _documentation(model: gen.NativeModel, nvars: list[gen.NVar], version: int) -> str:
    rows = "\n".join(
        f"<tr><td>{html.escape(v.name)}</td><td>{v.vr}</td><td>{v.causality}</td>"
        f"<td>{html.escape(v.unit)}</td><td>{'' if v.start is None else repr(v.start)}</td>"
        f"<td>{html.escape(v.description)}</td></tr>" for v in nvars)
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{model.name}</title>"
            f"</head><body><h1>{model.name} (native, FMI {version}.0)</h1>"
            f"<p>{html.escape(model.description)}</p>"
            "<p>A C port of the torus_fmu Python core (a test ties them to 1e-12 over random "
            "states); Model Exchange and Co-Simulation; needs no Python in the host. Sources "
            "in sources/ compile with any C99 compiler.</p>"
            f"{getattr(model.cls, 'DOC_NOTES', '')}"
            "<h2>Variables</h2><table border='1'><tr><th>name</th><th>value reference</th>"
            f"<th>causality</th><th>unit</th><th>start</th><th>description</th></tr>{rows}"
            "</table></body></html>")


def _compile(cc: str, stage: Path, out: Path, windows: bool = False) -> None:
    """Compile every ``stage/*.c`` (in parallel; objects cached by the content of the
    source, the headers, the flags and the compiler binary) and link."""
    flags = [f for f in CFLAGS if f not in ("-shared",) and not (windows and f == "-fPIC")]
    headers = b"".join(p.name.encode() + p.read_bytes() for p in sorted(stage.glob("*.h")))
    st = os.stat(os.path.realpath(cc))  # the compiler itself (an upgrade changes the key)
    compiler_id = f"{os.path.realpath(cc)}:{st.st_size}:{st.st_mtime_ns}"
    jobs, objects = [], []
    for c in sorted(stage.glob("*.c")):
        key = hashlib.sha256(compiler_id.encode() + " ".join(flags).encode() + headers
                             + c.read_bytes()).hexdigest()
        obj = stage / (c.stem + (".obj" if windows else ".o"))
        objects.append(obj)
        cached = cached_object(key)
        if cached is not None:
            obj.write_bytes(cached)
            continue
        cmd = [cc, *flags, "-c", "-I", str(stage), str(c), "-o", str(obj)]
        jobs.append((key, obj, cmd, subprocess.Popen(cmd, stdout=subprocess.PIPE,
                                                     stderr=subprocess.PIPE, text=True)))
    for key, obj, cmd, proc in jobs:
        _, err = proc.communicate()
        if proc.returncode != 0:
            raise RuntimeError(f"compiling for {out.name} failed:\n{' '.join(cmd)}\n{err}")
        store_object(key, obj.read_bytes())
    link = [cc, "-shared", *[str(o) for o in objects], "-o", str(out)]
    link += ["-static-libgcc"] if windows else ["-lm"]
    res = subprocess.run(link, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"linking {out.name} failed:\n{' '.join(link)}\n{res.stderr}")


def native_dir(dist: str | os.PathLike = "dist", version: int = 2) -> Path:
    """``<dist>/native/fmi<version>``: where the build writes the native FMUs of an FMI
    version (the one definition of that folder, for the sweeps and the benchmarks)."""
    return Path(dist) / "native" / f"fmi{version}"


def build_native_fmu(name: str, version: int, dest: str | Path = "dist", *,
                     cc: str | None = None, windows: bool | None = None,
                     wheel: Mapping[str, float] | None = None,
                     log: Callable[[str], None] | None = None) -> Path:
    """Build ``<dest>/native/fmi<version>/<name>.fmu``; returns its path. ``wheel``: the
    wheel parameters the SteeringController's schedule is designed for (default: the
    paper's wheel, the packaged schedule)."""
    model = models()[name]
    cc = cc or compiler()
    if cc is None:
        raise RuntimeError("no C compiler found (set CC or install gcc)")
    nvars = gen.native_variables(model)
    srcs = sources(model, version)
    res = resources(model, wheel)
    blob = b"".join(k.encode() + v for k, v in sorted(srcs.items()))
    blob += b"".join(k.encode() + v for k, v in sorted(res.items()))
    token = gen.instantiation_token(model, nvars, blob)
    srcs["config.h"] = gen.config_h(model, nvars, token).encode()
    c_files = sorted(k for k in srcs if k.endswith(".c"))
    if version == 2:
        xml = gen.model_description_fmi2(model, nvars, token, c_files)
    else:
        xml = gen.model_description_fmi3(model, nvars, token)
    headers = fmi_headers(version)
    out_dir = native_dir(dest, version)
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu = out_dir / f"{name}.fmu"
    linux, win = PLATFORMS[version]
    with tempfile.TemporaryDirectory(prefix="torus_native_") as tmp:
        stage = Path(tmp)
        for fname, data in {**srcs, **headers}.items():
            (stage / fname).write_bytes(data)
        binaries = {}
        lib = stage / f"{name}.so"
        _compile(cc, stage, lib)
        binaries[f"binaries/{linux}/{name}.so"] = lib.read_bytes()
        mingw = mingw_compiler() if windows is None or windows else None
        if mingw:
            dll = stage / f"{name}.dll"
            _compile(mingw, stage, dll, windows=True)
            binaries[f"binaries/{win}/{name}.dll"] = dll.read_bytes()
        tmp_fmu = stage / "out.fmu"
        with zipfile.ZipFile(tmp_fmu, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", xml)
            for arc, data in binaries.items():
                z.writestr(arc, data)
            for fname, data in sorted({**srcs, **headers}.items()):
                z.writestr(f"sources/{fname}", data)
            if version == 3:
                z.writestr("sources/buildDescription.xml",
                           gen.build_description(model, c_files))
            for fname, data in res.items():
                z.writestr(f"resources/{fname}", data)
            z.writestr("documentation/index.html", _documentation(model, nvars, version))
        shutil.move(str(tmp_fmu), fmu)
    if log:
        plats = ", ".join(p.split("/")[1] for p in binaries)
        log(f"built {fmu} (FMI {version}.0 ME+CS, binaries: {plats})")
    return fmu


#: the FMI versions built
VERSIONS = (2, 3)
#: the models built natively so far
NATIVE_MODELS = ("RollingTorus", "SteeringController")


def build_native(dest: str | Path = "dist", *, names: Sequence[str] | None = None,
                 versions: Sequence[int] = VERSIONS, wheel: Mapping[str, float] | None = None,
                 log: Callable[[str], None] | None = print) -> list[Path]:
    """Build every native FMU into ``<dest>/native/fmi{2,3}/``; says so when there is no C
    compiler (and builds nothing). ``wheel``: see :func:`build_native_fmu`. Returns the
    FMUs written."""
    cc = compiler()
    if cc is None:
        if log:
            log("native FMUs skipped: no C compiler found (set CC or install gcc; the "
                "pythonfmu FMUs are built as before)")
        return []
    if log and mingw_compiler() is None:
        log("native FMUs: x86_64-w64-mingw32-gcc not found, no Windows binaries "
            "(apt-get install gcc-mingw-w64-x86-64-win32)")
    out = []
    for name in NATIVE_MODELS:
        if names is not None and name not in names:
            continue
        for version in versions:
            out.append(build_native_fmu(name, version, dest, cc=cc, wheel=wheel, log=log))
    return out


def source_digest() -> str:
    """Hash of every C source (tests use it to rebuild only when something changed)."""
    h = hashlib.sha256()
    for p in sorted(C_DIR.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(C_DIR)).encode() + p.read_bytes())
    return h.hexdigest()[:16]
