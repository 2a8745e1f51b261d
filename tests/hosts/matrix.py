"""The compatibility matrix: every FMU kind of the project in every FMI host of this
machine, each cell the result and its figure, rendered into ``docs/compatibility.md``.

Rows are the FMU kinds (the pythonfmu FMI 2.0 FMU, the native FMI 2.0 and 3.0 FMUs in
Co-Simulation and Model Exchange, the flagship SSP), columns the hosts; :func:`compute`
runs every cell once (``tests/hosts/test_matrix.py`` calls it, checks each cell and that
the page is current, and rewrites the page when ``TORUS_FMU_WRITE_MATRIX=1``). A cell's
figure is its largest angle error against the Python core (phi, theta, psi of the turn,
:data:`~tests.hosts.hosts.TURN`), the fall time of the terminal event, or for the SSP the
largest roll error after 5 s; a cell that cannot run here says why.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import casadi_host as CA
from . import hosts as H
from . import rebuilt as R
from . import wine as W

ROWS = ("pythonfmu FMI 2.0 CS", "native FMI 2.0 CS", "native FMI 2.0 ME",
        "native FMI 3.0 CS", "native FMI 3.0 ME", "flagship SSP")
COLUMNS = ("fmpy", "fmusim", "FMU Compliance Checker", "libcosim C library", "libcosimpy",
           "fmpy.ssp", "project master", "C host under wine", "CasADi")
# ----- the rows of FMUs other tools make from ours, and fmu-manipulation-toolbox's checker
#: the native FMUs' Linux binary compiled again from the sources they ship: (kind, tool)
COMPILED = {"native FMI 2.0 CS, fmpy compile": ("fmi2", "fmpy"),
            "native FMI 3.0 CS, fmpy compile": ("fmi3", "fmpy"),
            "native FMI 3.0 CS, fmi-bd2cmake + cmake": ("fmi3", "bd2cmake"),
            "native FMI 2.0 CS, gcc from SourceFiles": ("fmi2", "gcc"),
            "native FMI 3.0 CS, gcc from buildDescription": ("fmi3", "gcc")}
#: the closed loop RollingTorus + SteeringController as one FMU (fmucontainer): its pair
CONTAINERS = {"fmucontainer: native FMI 2.0 pair": "fmi2",
              "fmucontainer: pythonfmu pair": "pythonfmu"}
ROWS = ROWS[:-1] + tuple(COMPILED) + tuple(CONTAINERS) + ROWS[-1:]
FMUTOOL = "fmutool -check"
COLUMNS = COLUMNS + (FMUTOOL,)
#: the rows' FMU: (session build kind, interface)
KINDS = {"pythonfmu FMI 2.0 CS": ("pythonfmu", "cs"), "native FMI 2.0 CS": ("fmi2", "cs"),
         "native FMI 2.0 ME": ("fmi2", "me"), "native FMI 3.0 CS": ("fmi3", "cs"),
         "native FMI 3.0 ME": ("fmi3", "me"),
         **{row: (kind, "cs") for row, (kind, _) in COMPILED.items()}}
PAGE = H.ROOT / "docs" / "compatibility.md"
BEGIN, END = "<!-- matrix: begin -->", "<!-- matrix: end -->"
SSP_STOP, SSP_STEP = 6.0, 0.005


@dataclass
class Cell:
    result: str          # "pass", "FAIL" or "n/a"
    figure: str          # the figure, or why the cell cannot run

    def text(self) -> str:
        return f"**{self.result}** {self.figure}" if self.result != "n/a" else \
            f"n/a: {self.figure}"


def na(why: str) -> Cell:
    return Cell("n/a", why)


def error_cell(run: H.Run, limit: float, start=H.TURN, stop=H.TURN_STOP, what="turn") -> Cell:
    """pass when the run ended normally and its angles are within ``limit`` of the core."""
    err = H.core_error(run, start, stop)
    ok = run.returncode == 0 and err <= limit
    return Cell("pass" if ok else "FAIL",
                f"{what}: {H.magnitude(err)} rad vs core" + ("" if ok else
                                                              f" (exit {run.returncode})"))


def _result(res, names=("phi", "theta", "psi"), unit: str = "torus") -> H.Run:
    return H.Run(0, {"time": np.asarray(res.time, dtype=float),
                     **{n: np.asarray(res[f"{unit}.{n}"], dtype=float) for n in names}})


class Context:
    """What the cells share: the session's FMUs, a work directory, built hosts."""

    def __init__(self, fmus: Callable[..., Path], work: Path, flagship: Path) -> None:
        self.fmus, self.work, self.flagship = fmus, work, flagship
        self._built: dict[str, object] = {}

    def once(self, key: str, make: Callable[[], object]) -> object:
        if key not in self._built:
            self._built[key] = make()
        return self._built[key]

    def row_fmu(self, row: str) -> Path:
        """The FMU of an FMU row: the session build's, or compiled again from its sources
        (:data:`COMPILED`), or the closed loop's container (:data:`CONTAINERS`)."""
        if row in CONTAINERS:
            kind = CONTAINERS[row]
            return self.once(f"container_{kind}", lambda: R.make_container(
                self.fmus(kind).parent, self.work / f"container_{kind}"))
        if row in COMPILED:
            kind, how = COMPILED[row]

            def make():
                from torus_fmu.native.make import compiler

                if how == "fmpy":
                    return R.compile_with_fmpy(self.fmus(kind), self.work)
                if how == "bd2cmake":
                    return R.compile_with_bd2cmake(self.fmus(kind), self.work)
                return R.compile_with_gcc(self.fmus(kind), self.work, compiler())
            return self.once(f"compiled_{row}", make)
        return self.fmus(KINDS[row][0])

    def single_ssp(self, row: str) -> Path:
        """The row's FMU alone as an SSP: the wheel (the turn's start values, 10 ms,
        TURN_STOP), or a container with the values it was built with (5 ms, LOOP_STOP)."""
        from torus_fmu.cosim import Unit, write_ssp

        def make():
            if row in CONTAINERS:
                return write_ssp(self.work / f"single_{CONTAINERS[row]}_loop.ssp",
                                 [Unit("loop", self.row_fmu(row), {})], [], R.LOOP_STEP,
                                 stop_time=R.LOOP_STOP, system_name="ClosedLoop",
                                 outputs=[f"loop.torus.{a}" for a in H.ANGLES])
            return write_ssp(self.work / f"single_{ROWS.index(row)}.ssp",
                             [Unit("torus", self.row_fmu(row), {**H.TURN, "tau_drive": 0.0,
                                                                 "tau_steer": 0.0})], [],
                             H.INTERVAL, stop_time=H.TURN_STOP, system_name="Turn",
                             outputs=[f"torus.{a}" for a in H.ANGLES])
        return self.once(f"ssp_{row}", make)

    def fmutool(self, row: str, fmu: Path | None = None):
        """``fmutool -check`` of the row's FMU (or ``fmu``), started once per file (the CS
        and ME rows are one FMU) and left running beside the row's other cells."""
        fmu = fmu or self.row_fmu(row)
        return self.once(f"fmutool_{fmu}", lambda: R.fmutool_start(fmu))

    def master_loop(self, kind: str):
        """The container's closed loop through the project's Master (Jacobi, 5 ms)."""
        return self.once(f"master_loop_{kind}", lambda: R.master_loop(self.fmus(kind).parent))

    def ssp_host(self) -> Path | None:
        def make():
            import libcosimpy

            from torus_fmu.native.make import compiler

            if compiler() is None:
                return None
            libdir = Path(libcosimpy.__file__).parent / "libcosimc"
            exe = self.work / "ssp_host"
            subprocess.run([compiler(), "-O1", "-Wall", "-o", str(exe),
                            str(H.ROOT / "tests" / "cosim" / "ssp_host.c"), f"-L{libdir}",
                            "-l:libcosimc.so", f"-Wl,-rpath,{libdir}"], check=True)
            return exe
        return self.once("ssp_host", make)

    def run_ssp_host(self, ssp: Path, n_steps: int, variables: list[tuple[str, str]]
                     ) -> H.Run:
        """libcosim's C library under ``env -i``: (slave, variable) columns by name."""
        from fmpy import read_model_description

        from torus_fmu.cosim import read_ssp

        c = read_ssp(ssp, self.work / f"x_{ssp.stem}")
        fmus = {u.name: u.fmu for u in c.units}
        args = []
        for slave, name in variables:
            vrs = {v.name: v.valueReference for v in read_model_description(
                str(fmus[slave])).modelVariables}
            args += [slave, str(vrs[name])]
        res = subprocess.run(["env", "-i", str(self.ssp_host()), str(ssp), str(n_steps),
                              *args], capture_output=True, text=True, timeout=600)
        rows = np.array([[float(x) for x in ln.split(",")]
                         for ln in res.stdout.splitlines()[1:]]).reshape(-1, len(args) // 2 + 1)
        data = {"time": rows[:, 0], **{n: rows[:, i + 1] for i, (_, n) in enumerate(variables)}}
        return H.Run(res.returncode, data, res.stderr)

    def wine_hosts(self) -> tuple[Path, Path]:
        return self.once("wine", lambda: W.build(self.work / "cs_host"))

    def extracted(self, kind: str, name: str = "RollingTorus") -> Path:
        def make():
            target = self.work / f"x_{kind}_{name}"
            shutil.unpack_archive(str(self.fmus(kind, name)), target, "zip")
            return target
        return self.once(f"x_{kind}_{name}", make)


# ----------------------------------------------------------------------------- the cells
FMI3_NOT_IN_CHECKER = "the Compliance Checker covers FMI 1.0/2.0 only"
NOT_LIBCOSIM = "libcosim (libcosimpy 0.0.6) loads FMI 1.0/2.0 Co-Simulation only"
CS_ENGINE = "a Co-Simulation engine (the row is Model Exchange)"


def casadi_cell(ctx: Context, row: str) -> Cell:
    """CasADi's DaeBuilder on a Model Exchange row: f(x, u) and its Jacobian from the
    FMU's directional derivatives against the core (tests/hosts/casadi_host.py)."""
    if row == "flagship SSP":
        return na("not an SSP engine (the FMU rows)")
    if row in CONTAINERS:
        return na("CasADi imports Model Exchange FMUs (DaeBuilder): the container is "
                  "Co-Simulation")
    kind, iface = KINDS[row]
    if iface == "cs":
        return na("CasADi imports Model Exchange FMUs (DaeBuilder)" + (
            ": this FMU is Co-Simulation only" if kind == "pythonfmu" else
            ": the same FMU's ME row"))
    if CA.why_no_casadi():
        return na(CA.why_no_casadi())
    c = CA.check_me(ctx.fmus(kind), ctx.work)
    ok = c.f_error <= 1e-12 and c.jac_core <= 1e-9 and c.jac_fd <= 1e-8 and c.inputs == [
        "tau_drive", "tau_steer"] and len(c.states) == 8
    return Cell("pass" if ok else "FAIL",
                f"f(x, u): {H.magnitude(c.f_error)} vs core; its Jacobian (directional "
                f"derivatives): {H.magnitude(c.jac_core)} vs the core's (6), "
                f"{H.magnitude(c.jac_fd)} vs central differences ({c.n} random points)")


def fmu_cell(ctx: Context, row: str, col: str) -> Cell:
    if col == "CasADi":
        return casadi_cell(ctx, row)
    kind, iface = KINDS[row]
    fmu = ctx.row_fmu(row)
    if row in COMPILED and col in ("fmpy", "FMU Compliance Checker", "C host under wine"):
        return compiled_cell(ctx, row, col)
    if col == "fmpy":
        run = H.fmpy_run(fmu, iface, H.TURN, H.TURN_STOP)
        return error_cell(run, 1e-6)
    if col == "fmusim":
        run = H.fmusim(fmu, iface, H.TURN, H.TURN_STOP, ctx.work)
        cell = error_cell(run, 1e-6)
        if kind == "fmi3" and cell.result == "pass":
            fall = H.fmusim(fmu, iface, H.FALL, H.FALL_STOP, ctx.work,
                            extra=("--early-return-allowed",) if iface == "cs" else ())
            t = fall.data["time"][-1] if fall.returncode == 0 and fall.data else math.nan
            ok = abs(t - H.core_fall_time()) < 1e-6
            return Cell("pass" if ok else "FAIL", f"{cell.figure}; fall at {t:.6f} s "
                        + ("(early return)" if iface == "cs" else "(CVODE event)"))
        return cell
    if col == "FMU Compliance Checker":
        if kind == "fmi3":
            return na(FMI3_NOT_IN_CHECKER)
        run = H.fmu_check(fmu, iface, 1.0, ctx.work)
        clean = "0 Warning(s)" in run.log and "0 Error(s)" in run.log
        # it sets no start values (defaults: upright rolling); ME with its explicit Euler
        cell = error_cell(run, 1e-2 if iface == "me" else 1e-6, start={}, stop=1.0,
                          what="defaults, 0 warnings, 0 errors" if clean else "defaults")
        if not clean:
            cell.result = "FAIL"
        if iface == "me":
            cell.figure += " (its explicit Euler, h = 1 ms)"
        return cell
    if iface == "me":
        return na(CS_ENGINE) if col != "C host under wine" else na(
            "the test host drives Co-Simulation")
    if kind == "fmi3" and col in ("libcosim C library", "libcosimpy"):
        return na(NOT_LIBCOSIM)
    if col == "libcosim C library":
        if ctx.ssp_host() is None:
            return na("no C compiler")
        n = round(H.TURN_STOP / H.INTERVAL)
        run = ctx.run_ssp_host(ctx.single_ssp(row), n, [("torus", a) for a in H.ANGLES])
        return error_cell(run, 1e-6, what="turn (SSP of the wheel, env -i)")
    if col == "libcosimpy":
        from torus_fmu.cosim import run_ssp_libcosim

        res = run_ssp_libcosim(ctx.single_ssp(row), record=[f"torus.{a}" for a in H.ANGLES])
        return error_cell(_result(res), 1e-6, what="turn (SSP of the wheel)")
    if kind == "fmi3" and col == "fmpy.ssp":
        return na("fmpy.ssp instantiates FMI 1.0/2.0 only")
    if col == "fmpy.ssp":
        from torus_fmu.cosim import run_ssp_fmpy

        res = run_ssp_fmpy(ctx.single_ssp(row))
        return error_cell(_result(res), 1e-6, what="turn (SSP of the wheel)")
    if col == "project master":
        from torus_fmu.cosim import run_ssp_master

        res = run_ssp_master(ctx.single_ssp(row), record=[f"torus.{a}" for a in H.ANGLES])
        return error_cell(_result(res), 1e-6, what="turn (SSP of the wheel)")
    if col == "C host under wine":
        if W.why_no_wine():
            return na(W.why_no_wine())
        if kind == "pythonfmu":
            return na("its win64 binary is pythonfmu's and needs a Windows CPython, which "
                      "wine here does not have")
        version = 2 if kind == "fmi2" else 3
        linux, windows = ctx.wine_hosts()
        torus = ctx.extracted(kind)
        with W.server():
            code, rows, err = W.run(windows, version, H.TURN_STOP, H.INTERVAL, torus, None,
                                    H.TURN)
            _, lin, _ = W.run(linux, version, H.TURN_STOP, H.INTERVAL, torus, None, H.TURN)
        run = H.Run(code, {c: rows[:, i] for i, c in enumerate(W.COLUMNS)}, err)
        cell = error_cell(run, 1e-6, what="turn (Windows binary)")
        rel = W.relative_difference(lin, rows)
        if rel > 1e-12:
            cell.result = "FAIL"
        cell.figure += f"; vs Linux binary {H.magnitude(rel)} relative"
        return cell
    raise KeyError(col)


def ssp_cell(ctx: Context, col: str) -> Cell:
    from scenarios.stabilized_turn import PHI

    if col == "CasADi":
        return casadi_cell(ctx, "flagship SSP")

    def held(t, phi) -> Cell:
        sel = np.asarray(t) >= 5.0 - 1e-9
        err = float(np.degrees(np.max(np.abs(np.asarray(phi)[sel] - PHI)))) if sel.any() \
            else math.inf
        ok = err < 0.2 and np.asarray(t)[-1] >= SSP_STOP - 1e-6
        return Cell("pass" if ok else "FAIL", f"holds the turn: {err:.3f} deg after 5 s")

    if col in ("fmpy", "fmusim", "FMU Compliance Checker"):
        return na("not an SSP engine (the FMU rows)")
    if col == "libcosim C library":
        if ctx.ssp_host() is None:
            return na("no C compiler")
        run = ctx.run_ssp_host(ctx.flagship, round(SSP_STOP / SSP_STEP), [("torus", "phi")])
        cell = held(run.data["time"], run.data["phi"])
        if run.returncode:
            cell.result = "FAIL"
        cell.figure += " (env -i)"
        return cell
    if col == "libcosimpy":
        from torus_fmu.cosim import run_ssp_libcosim

        res = run_ssp_libcosim(ctx.flagship, record=["torus.phi"])
        return held(res.time, res["torus.phi"])
    if col == "fmpy.ssp":
        from torus_fmu.cosim import run_ssp_fmpy

        res = run_ssp_fmpy(ctx.flagship)
        return held(res.time, res["torus.phi"])
    if col == "project master":
        from torus_fmu.cosim import run_ssp_master

        full = run_ssp_master(ctx.flagship, record=["torus.phi"])
        named = run_ssp_master(ctx.flagship, record=["torus.phi"],
                               parameter_set="StabilizedTurn")
        cell = held(full.time, full["torus.phi"])
        if not np.array_equal(full["torus.phi"], named["torus.phi"]):
            cell.result = "FAIL"
        cell.figure += "; the same with the component sets of StabilizedTurn alone"
        return cell
    if col == "C host under wine":
        return na("the host runs FMUs, not SSP files: the closed loop of the native "
                  "Windows binaries holds the turn in tests/hosts/test_wine.py")
    raise KeyError(col)


def compiled_cell(ctx: Context, row: str, col: str) -> Cell:
    """A compiled row's own cells: fmpy's turn also against the shipped binary's (the
    same to the last bit?), the Compliance Checker (not linked to libm: does the binary
    load?), no Windows binary of its own."""
    kind, how = COMPILED[row]
    fmu = ctx.row_fmu(row)
    if col == "fmpy":
        run = H.fmpy_run(fmu, "cs", H.TURN, H.TURN_STOP)
        cell = error_cell(run, 1e-6)
        shipped = ctx.once(f"fmpy_turn_{kind}", lambda: H.fmpy_run(
            ctx.fmus(kind), "cs", H.TURN, H.TURN_STOP))
        diff = max(float(np.max(np.abs(run.data[a] - shipped.data[a]))) for a in H.ANGLES)
        if diff > 1e-12:
            cell.result = "FAIL"
        libs = R.needed_libraries(fmu, ctx.work)
        cell.figure += (f"; vs the shipped binary: {H.magnitude(diff)}"
                        + (" rad" if diff else "") + "; the binary needs " + ", ".join(libs)
                        + ("" if any(lib.startswith("libm.") for lib in libs) else
                           " (not libm)"))
        return cell
    if col == "FMU Compliance Checker":
        if kind == "fmi3":
            return na(FMI3_NOT_IN_CHECKER)
        run = H.fmu_check(fmu, "cs", 1.0, ctx.work)
        note = ""
        if run.returncode != 0 and "undefined symbol" in run.log:
            symbol = run.log.split("undefined symbol:", 1)[1].split()[0]
            note = (f" (it cannot load the binary: undefined symbol: {symbol}; with "
                    "LD_PRELOAD=libm.so.6)")
            run = H.fmu_check(fmu, "cs", 1.0, ctx.work, preload="libm.so.6")
        clean = "0 Warning(s)" in run.log and "0 Error(s)" in run.log
        cell = error_cell(run, 1e-6, start={}, stop=1.0,
                          what="defaults, 0 warnings, 0 errors" if clean else "defaults")
        if not clean:
            cell.result = "FAIL"
        cell.figure += note
        return cell
    if col == "C host under wine":
        return na("the Windows binary is the shipped one (compiled here: the Linux binary)")
    raise KeyError(col)


def container_cell(ctx: Context, row: str, col: str) -> Cell:
    """The closed loop as one FMU in each host, against the same loop in the project's
    Master (Jacobi, 5 ms: the container's own schedule), torus.phi, theta, psi."""
    from torus_fmu.cosim import run_ssp_fmpy, run_ssp_libcosim, run_ssp_master

    kind = CONTAINERS[row]
    fmu = ctx.row_fmu(row)
    ref = ctx.master_loop(kind)
    R.repoint_fmpy_logger()   # the container logs at instantiation (see rebuilt.py)
    stop, what = R.LOOP_STOP, "closed loop"
    names = [f"loop.torus.{a}" for a in H.ANGLES]

    def verdict(run_ok: bool, time, columns, limit: float = 1e-9, stop=stop,
                what=what) -> Cell:
        err = R.loop_error(time, columns, ref, stop)
        ok = run_ok and err <= limit
        return Cell("pass" if ok else "FAIL", f"{what}: {H.magnitude(err)} rad vs master")

    def unprefixed(res) -> dict:
        return {n.removeprefix("loop."): res[n] for n in names}

    if col == "fmpy":
        import fmpy

        res = fmpy.simulate_fmu(str(fmu), stop_time=stop, output_interval=R.LOOP_STEP)
        return verdict(True, res["time"], {n: res[n] for n in res.dtype.names})
    if col == "fmusim":
        run = H.fmusim(fmu, "cs", {}, stop, ctx.work)
        return verdict(run.returncode == 0, run.data.get("time", []), run.data)
    if col == "FMU Compliance Checker":
        run = H.fmu_check(fmu, "cs", 1.0, ctx.work, step=R.LOOP_STEP)
        clean = "0 Warning(s)" in run.log and "0 Error(s)" in run.log
        return verdict(run.returncode == 0 and clean, run.data.get("time", []), run.data,
                       stop=1.0, what="1 s, 0 warnings, 0 errors" if clean else "1 s")
    if col == "libcosim C library":
        if ctx.ssp_host() is None:
            return na("no C compiler")
        run = ctx.run_ssp_host(ctx.single_ssp(row), round(stop / R.LOOP_STEP),
                               [("loop", n.removeprefix("loop.")) for n in names])
        return verdict(run.returncode == 0, run.data["time"], run.data,
                       what="closed loop (SSP of the container, env -i)")
    if col == "libcosimpy":
        res = run_ssp_libcosim(ctx.single_ssp(row), record=names)
        return verdict(True, res.time, unprefixed(res), what="closed loop (SSP of the container)")
    if col == "fmpy.ssp":
        res = run_ssp_fmpy(ctx.single_ssp(row))
        return verdict(True, res.time, unprefixed(res), what="closed loop (SSP of the container)")
    if col == "project master":
        res = run_ssp_master(ctx.single_ssp(row), record=names)
        return verdict(res.status == "ok", res.time, unprefixed(res),
                       what="closed loop (SSP of the container)")
    if col == "C host under wine":
        return na("the tests' C host drives the RollingTorus's variables by name; the "
                  "container's are torus.phi, ...")
    raise KeyError(col)


def fmutool_cell(ctx: Context, row: str) -> Cell:
    """fmu-manipulation-toolbox's ``fmutool -check`` (schema and semantic checks) on the
    row's FMU (an ME row: the same FMU as its CS row); the session build's rows also check
    their kind's SteeringController, so every FMU the project ships is checked."""
    if row == "flagship SSP":
        return na("it checks FMUs, not SSP files (the FMU rows)")
    ok, verdict = ctx.once(f"fmutool_verdict_{ctx.row_fmu(row)}",
                           lambda: R.fmutool_verdict(ctx.fmutool(row)))
    if row in COMPILED or row in CONTAINERS:
        return Cell("pass" if ok else "FAIL", verdict)
    controller = ctx.fmus(KINDS[row][0], "SteeringController")
    c_ok, c_verdict = ctx.once(f"fmutool_verdict_{controller}",
                               lambda: R.fmutool_verdict(ctx.fmutool(row, controller)))
    both = ok and c_ok and verdict == c_verdict
    return Cell("pass" if both else "FAIL",
                f"RollingTorus and SteeringController: {verdict}" if both else
                f"RollingTorus: {verdict}; SteeringController: {c_verdict}")


def compute(ctx: Context) -> dict[tuple[str, str], Cell]:
    cells = {}
    for row in ROWS:
        if row != "flagship SSP":
            ctx.fmutool(row)   # runs while the row's other cells do
        if row in KINDS and row not in COMPILED:
            ctx.fmutool(row, ctx.fmus(KINDS[row][0], "SteeringController"))
        for col in COLUMNS:
            if col == FMUTOOL:
                cells[row, col] = fmutool_cell(ctx, row)
            elif col == "CasADi":
                cells[row, col] = casadi_cell(ctx, row)
            elif row in CONTAINERS:
                cells[row, col] = container_cell(ctx, row, col)
            else:
                cells[row, col] = ssp_cell(ctx, col) if row == "flagship SSP" \
                    else fmu_cell(ctx, row, col)
    return cells


def render(cells: dict[tuple[str, str], Cell]) -> str:
    """The matrix as a Markdown table: one row per FMU kind, one column per host."""
    lines = ["| FMU \\ host | " + " | ".join(COLUMNS) + " |",
             "|---" * (len(COLUMNS) + 1) + "|"]
    for row in ROWS:
        lines.append(f"| {row} | " + " | ".join(cells[row, c].text() for c in COLUMNS)
                     + " |")
    return "\n".join(lines)


def page_table(text: str) -> str:
    """The table between the markers of docs/compatibility.md."""
    a, b = text.index(BEGIN) + len(BEGIN), text.index(END)
    return text[a:b].strip()


def write_page(cells: dict[tuple[str, str], Cell], page: Path = PAGE) -> None:
    text = page.read_text()
    a, b = text.index(BEGIN) + len(BEGIN), text.index(END)
    page.write_text(text[:a] + "\n" + render(cells) + "\n" + text[b:])
