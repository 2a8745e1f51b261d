"""FMUs that other tools make from the project's FMUs, as their users make them: the native
FMUs compiled again from the sources they ship (``fmpy compile``; ``fmi-bd2cmake`` and
cmake from the FMI 3.0 ``sources/buildDescription.xml``; plain gcc from the model
description's ``SourceFiles`` or the build description), and
the closed loop RollingTorus + SteeringController as one FMU (fmu-manipulation-toolbox's
``fmucontainer``); and that toolbox's checker (``fmutool -check``). The compatibility
matrix (:mod:`tests.hosts.matrix`) runs them in its hosts.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np

BIN = Path(sys.executable).parent
#: the container's communication step and the Master run it is compared with
LOOP_STEP = 0.005
LOOP_STOP = 3.0
#: what the container exposes (named "<unit>.<variable>" as the Master records them)
LOOP_OUTPUTS = {"torus": ("phi", "theta", "psi"), "controller": ("tau_steer", "tau_drive")}


def script(name: str) -> Path | None:
    """A console script of this Python's environment (fmutool, fmucontainer, fmpy)."""
    p = BIN / name
    if p.is_file():
        return p
    found = shutil.which(name)
    return Path(found) if found else None


def why_no_toolbox() -> str | None:
    if script("fmutool") is None or script("fmucontainer") is None:
        return ("fmu-manipulation-toolbox is not installed: pip install "
                "'fmu-manipulation-toolbox>=2.0' (the test extra has it)")
    return None


def why_no_bd2cmake() -> str | None:
    return None if script("fmi-bd2cmake") else (
        "fmi-bd2cmake is not installed: pip install 'fmi-bd2cmake>=0.1' (the test extra "
        "has it)")


def why_no_cmake() -> str | None:
    return None if shutil.which("cmake") or (BIN / "cmake").is_file() else (
        "cmake not found (fmpy compile drives it): pip install cmake or apt-get install cmake")


# ----------------------------------------------------------------------------- fmutool
def fmutool_start(fmu: Path) -> subprocess.Popen:
    """Start ``fmutool -input FMU -check`` under an empty environment (it takes seconds:
    the matrix runs it beside the row's other cells); :func:`fmutool_verdict` reads it."""
    return subprocess.Popen(["env", "-i", str(script("fmutool")), "-input", str(fmu),
                             "-check"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


def fmutool_check(fmu: Path) -> tuple[bool, str]:
    """``fmutool -input FMU -check`` under an empty environment: (clean, its verdict)."""
    return fmutool_verdict(fmutool_start(fmu))


def fmutool_verdict(proc: subprocess.Popen) -> tuple[bool, str]:
    """(clean, its verdict) of a started check: clean when it exits 0, says the FMU is
    compliant and finds no semantic error, and logs no warning or error."""
    out, _ = proc.communicate(timeout=300)
    compliant = [ln.split("|", 1)[-1].strip() for ln in out.splitlines()
                 if "seems to be compliant" in ln]
    semantic = "No semantic error" in out
    bad = [ln.split("|", 1)[-1].strip() for ln in out.splitlines()
           if ln.startswith(("ERROR", "WARNING", "CRITICAL"))]
    ok = proc.returncode == 0 and bool(compliant) and semantic and not bad
    verdict = (compliant[0].removeprefix("This FMU seems to be ").rstrip(".")
               + ", no semantic error") if ok else \
        "; ".join(bad or [f"exit {proc.returncode}: {out.strip()[-200:]}"])
    return ok, verdict


# ----------------------------------------------------------------------------- sources
def _platform(version: int) -> str:
    return "linux64" if version == 2 else "x86_64-linux"


def _model(fmu_dir: Path) -> tuple[int, str]:
    root = ET.parse(fmu_dir / "modelDescription.xml").getroot()
    version = 3 if root.get("fmiVersion", "").startswith("3") else 2
    cs = root.find("CoSimulation")
    return version, cs.get("modelIdentifier")


def build_inputs(fmu_dir: Path) -> tuple[list[str], list[str]]:
    """(source files, libraries) as the FMU states them: FMI 3.0 in
    ``sources/buildDescription.xml`` (its ``Library`` names), FMI 2.0 in the model
    description's ``SourceFiles`` (which has no element for a library)."""
    version, _ = _model(fmu_dir)
    if version == 3:
        bc = ET.parse(fmu_dir / "sources" / "buildDescription.xml").getroot().find(
            "BuildConfiguration")
        return ([f.get("name") for f in bc.iter("SourceFile")],
                [lib.get("name") for lib in bc.iter("Library")])
    cs = ET.parse(fmu_dir / "modelDescription.xml").getroot().find("CoSimulation")
    return [f.get("name") for f in cs.iter("File")], []


def repack(fmu_dir: Path, out: Path) -> Path:
    out.unlink(missing_ok=True)
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        for p in sorted(fmu_dir.rglob("*")):
            if p.is_file():
                z.write(p, p.relative_to(fmu_dir).as_posix())
    return out


def compile_with_fmpy(fmu: Path, work: Path) -> Path:
    """A copy of ``fmu`` whose Linux binary ``fmpy compile`` built from its sources (the
    command line, as its users run it: cmake from fmpy's own CMakeLists)."""
    out = work / f"fmpy_compile_{fmu.parent.name}_{fmu.name}"
    shutil.copy(fmu, out)
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}"}
    res = subprocess.run([str(script("fmpy")), "compile", str(out)], capture_output=True,
                         text=True, env=env, timeout=600)
    assert res.returncode == 0, f"fmpy compile {out}:\n{res.stdout[-2000:]}{res.stderr[-2000:]}"
    return out


def compile_with_bd2cmake(fmu: Path, work: Path) -> Path:
    """A copy of the FMI 3.0 ``fmu`` whose Linux binary cmake built from the CMakeLists.txt
    that ``fmi-bd2cmake`` (0.1) writes from ``sources/buildDescription.xml``: its
    suggested workflow (configure with the FMU's own headers, build, install into
    ``binaries/``)."""
    src = work / f"bd2cmake_{fmu.stem}"
    build = work / f"bd2cmake_{fmu.stem}_build"
    for d in (src, build):
        shutil.rmtree(d, ignore_errors=True)
    shutil.unpack_archive(str(fmu), src, "zip")
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}"}
    for cmd in ([str(script("fmi-bd2cmake"))],
                ["cmake", "-S", ".", "-B", str(build), f"-DFMI_HEADERS_DIR={src / 'sources'}"],
                ["cmake", "--build", str(build)], ["cmake", "--install", str(build)]):
        res = subprocess.run(cmd, cwd=src, env=env, capture_output=True, text=True,
                             timeout=600)
        assert res.returncode == 0, f"{' '.join(cmd)}:\n{res.stdout[-2000:]}{res.stderr[-2000:]}"
    return repack(src, work / f"bd2cmake_{fmu.name}")


def compile_with_gcc(fmu: Path, work: Path, cc: str) -> Path:
    """A copy of ``fmu`` whose Linux binary plain ``cc`` built from the sources and the
    libraries the FMU names (:func:`build_inputs`), -O2 -fPIC -shared."""
    src = work / f"gcc_{fmu.parent.name}_{fmu.stem}"
    shutil.rmtree(src, ignore_errors=True)
    shutil.unpack_archive(str(fmu), src, "zip")
    version, ident = _model(src)
    files, libs = build_inputs(src)
    binary = src / "binaries" / _platform(version) / f"{ident}.so"
    cmd = [cc, "-shared", "-fPIC", "-O2", "-I", str(src / "sources"),
           *[str(src / "sources" / f) for f in files], "-o", str(binary),
           *[f"-l{lib}" for lib in libs]]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, f"{' '.join(cmd)}\n{res.stderr[-2000:]}"
    return repack(src, work / f"gcc_{fmu.parent.name}_{fmu.name}")


def needed_libraries(fmu: Path, work: Path) -> list[str]:
    """The shared libraries the FMU's Linux binary names (readelf -d: NEEDED)."""
    x = work / f"needed_{fmu.parent.name}_{fmu.stem}"
    shutil.rmtree(x, ignore_errors=True)
    shutil.unpack_archive(str(fmu), x, "zip")
    version, ident = _model(x)
    res = subprocess.run(["readelf", "-d", str(x / "binaries" / _platform(version)
                                              / f"{ident}.so")], capture_output=True,
                         text=True)
    assert res.returncode == 0, f"readelf (binutils, beside gcc): {res.stderr[-500:]}"
    return [ln.split("[", 1)[1].rstrip("]") for ln in res.stdout.splitlines()
            if "(NEEDED)" in ln]


# ----------------------------------------------------------------------------- container
def loop_units(fmu_dir: Path):
    """The flagship's closed loop (RollingTorus + SteeringController, the unstable turn
    after the 1 deg kick) from ``fmu_dir``: (units, connections)."""
    from torus_fmu.cosim import systems

    torus, ctrl = systems.flagship_units(fmu_dir)
    return [torus, ctrl], systems.closed_loop(torus, ctrl)


def container_description(fmu_dir: Path) -> dict:
    """fmucontainer's JSON: both FMUs, the loop's links, its start values, explicit
    outputs (no automatic links, inputs or outputs)."""
    units, connections = loop_units(fmu_dir)
    files = {u.name: Path(u.fmu).name for u in units}

    def port(qualified: str) -> list[str]:
        unit, var = qualified.split(".", 1)
        return [files[unit], var]

    return {"name": "ClosedLoop.fmu", "step_size": LOOP_STEP, "auto_link": False,
            "auto_input": False, "auto_output": False, "fmu": list(files.values()),
            "link": [[*port(a), *port(b)] for a, b in connections],
            "output": [[files[u], v, f"{u}.{v}"] for u, vs in LOOP_OUTPUTS.items()
                       for v in vs],
            "start": [[files[u.name], k, repr(float(v))] for u in units
                      for k, v in u.start_values.items()]}


def make_container(fmu_dir: Path, work: Path) -> Path:
    """``fmucontainer -container loop.json`` (its command line) over copies of the two FMUs
    of ``fmu_dir``; the container FMU."""
    work.mkdir(parents=True, exist_ok=True)
    units, _ = loop_units(fmu_dir)
    for u in units:
        shutil.copy(u.fmu, work / Path(u.fmu).name)
    (work / "loop.json").write_text(json.dumps(container_description(fmu_dir), indent=1))
    res = subprocess.run([str(script("fmucontainer")), "-container", "loop.json",
                          "-fmu-directory", str(work)], capture_output=True, text=True,
                         timeout=600)
    out = work / "ClosedLoop.fmu"
    assert res.returncode == 0 and out.is_file(), res.stdout[-3000:] + res.stderr[-3000:]
    return out


def master_loop(fmu_dir: Path, stop: float = LOOP_STOP, ordering: str = "jacobi"):
    """The same loop through the project's :class:`~torus_fmu.cosim.Master`."""
    from torus_fmu.cosim import Master

    units, connections = loop_units(fmu_dir)
    with Master(units, connections, LOOP_STEP, ordering=ordering) as m:
        return m.simulate(stop, record=[f"{u}.{v}" for u, vs in LOOP_OUTPUTS.items()
                                        for v in vs])


def loop_error(time: np.ndarray, columns: dict[str, np.ndarray], ref, stop: float) -> float:
    """Largest |angle - Master| (rad) of torus.phi, theta, psi at the run's own times up to
    ``stop`` (the Master's grid); inf when the run recorded too little or off its grid."""
    t = np.asarray(time, dtype=float)
    if len(t) < 2 or t[-1] < stop - 1e-9:
        return float("inf")
    keep = t <= stop + 1e-9
    idx = np.searchsorted(ref.time, t[keep] - 1e-9)
    if np.any(idx >= len(ref.time)) or np.max(np.abs(ref.time[idx] - t[keep])) > 1e-9:
        return float("inf")
    return max(float(np.max(np.abs(np.asarray(columns[f"torus.{a}"], dtype=float)[keep]
                                   - ref[f"torus.{a}"][idx]))) for a in ("phi", "theta", "psi"))


def repoint_fmpy_logger() -> None:
    """Point fmpy's process-wide C logger proxy at a logger that lives as long as the
    process (tests/conftest.py says why: an FMU that logs through fmpy's default callbacks
    after an earlier instance's logger was collected crashes the process; the container
    logs at instantiation)."""
    from ctypes import byref

    from fmpy.fmi2 import fmi2CallbackFunctions
    from fmpy.logging import addLoggerProxy

    target = fmi2CallbackFunctions()
    target.logger = _LOGGER
    _KEEP.append(target)
    addLoggerProxy(byref(target))


def _drop(env, instance_name, status, category, message):
    pass


try:
    from fmpy.fmi2 import fmi2CallbackLoggerTYPE as _T

    _LOGGER = _T(_drop)
except Exception:  # fmpy absent: the matrix skips before
    _LOGGER = None
_KEEP: list = []
