"""The master's step loop in C: whole co-simulation runs without a Python statement per step.

:class:`LoopMaster` has the interface of :class:`torus_fmu.cosim.Master` that sweeps use
-- ``LoopMaster(units, connections, step_size, ordering=...)`` and
``simulate(stop_time, record=..., start_values=...) -> CoSimResult`` -- and runs each
``simulate`` in one call into ``c_loop/cosim_loop.c``, a small C library of the project's
own loaded in-process with ctypes. The C code dlopens the FMUs' binaries and makes
exactly the FMI 2.0 calls ``Master.simulate`` makes, in the same order (start values,
the initialization exchange, Gauss-Seidel or Jacobi steps, terminate; instances kept and
``fmi2Reset`` between runs), recording the requested outputs into a numpy array; so its
results are the master's bit for bit (``tests/cosim/sweep/test_native_loop.py`` compares them
over hundreds of cases). Python reads the model descriptions (fmpy), resolves connections
(:func:`torus_fmu.cosim.connect_by_name`) and value references once per master, and per
run only packs the start values and wraps the recorded array.

Why this and not libcosim (``libcosimpy``): libcosim's ``fixed_step_algorithm`` steps
its units Jacobi-style, so it cannot give the Gauss-Seidel master's metrics to 1e-9;
and an execution per case costs more than the whole closed loop (measured in
``docs/sweeps.md``). What the C loop does not do: signals as inputs (functions of time),
non-Real start values, FMI 3.0 -- :class:`LoopMaster` refuses those with a message, the
Python :class:`~torus_fmu.cosim.Master` runs them.

:func:`build_library` compiles the C file (FMI headers from fmpy) into
``<dist>/native/loop/`` under a name with the source's hash, once; a sweep's client
sends the library's bytes to its workers with the FMUs (no compiler on the workers).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import time as _time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from torus_fmu.native.make import compiler, fmi_headers, native_dir

from .master import (
    ClosedOnExit,
    CoSimResult,
    FMUNotFoundError,
    Unit,
    check_system,
    connect_by_name,
    run_steps,
    split_name,
)
from .messages import MessageLog

__all__ = ["LOOP_SOURCE", "LoopMaster", "build_library", "library_name", "load_library"]

LOOP_SOURCE = Path(__file__).resolve().parent / "c_loop" / "cosim_loop.c"
_CFLAGS = ("-O3", "-std=c99", "-Wall", "-Wextra", "-fPIC", "-shared")
_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
_MSG = 8192


def library_name() -> str:
    """``cosim_loop-<hash>.so``: the hash of the C source, the FMI headers and the flags."""
    h = hashlib.sha256(LOOP_SOURCE.read_bytes() + " ".join(_CFLAGS).encode())
    for name, data in sorted(fmi_headers(2).items()):
        h.update(name.encode() + data)
    return f"cosim_loop-{h.hexdigest()[:12]}.so"


def build_library(dist: str | os.PathLike = "dist", cc: str | None = None) -> Path:
    """Compile ``c_loop/cosim_loop.c`` into ``<dist>/native/loop/<library_name()>`` unless it
    is there already; returns its path."""
    if platform.system() != "Linux":
        raise RuntimeError("the C loop of native sweeps is built for Linux only; run "
                           "without --native (or use the Python master) elsewhere")
    out = native_dir(dist, 2).parent / "loop" / library_name()
    if out.is_file():
        return out
    cc = cc or compiler()
    if cc is None:
        raise RuntimeError("--native sweeps compile their C loop (torus_fmu/cosim/c_loop/"
                           "cosim_loop.c) and need a C compiler: install gcc or set CC")
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="cosim_loop_") as tmp:
        for name, data in fmi_headers(2).items():
            (Path(tmp) / name).write_bytes(data)
        lib = Path(tmp) / out.name
        cmd = [cc, *_CFLAGS, "-I", tmp, str(LOOP_SOURCE), "-ldl", "-o", str(lib)]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"compiling the C loop failed:\n{' '.join(cmd)}\n{res.stderr}")
        tmp_out = out.with_name(f".{out.name}.{os.getpid()}.tmp")
        shutil.copyfile(lib, tmp_out)
        os.replace(tmp_out, out)   # concurrent builds never load a partial file
    return out


_LIBS: dict[str, Any] = {}


def load_library(path: str | os.PathLike) -> Any:
    """The C loop library at ``path`` with its functions' signatures (loaded once)."""
    key = str(Path(path).resolve())
    lib = _LIBS.get(key)
    if lib is None:
        lib = ctypes.CDLL(key)
        P, I, L, D = ctypes.c_void_p, ctypes.c_int, ctypes.c_long, ctypes.c_double
        UP, IP, DP, LP = (ctypes.POINTER(ctypes.c_uint), ctypes.POINTER(I),
                          ctypes.POINTER(D), ctypes.POINTER(L))
        lib.tl_new.argtypes, lib.tl_new.restype = [I], P
        lib.tl_load.argtypes = [P, I, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p,
                                ctypes.c_char_p, I, ctypes.c_char_p, I]
        lib.tl_wire.argtypes = [P, I, I, UP, I, UP, IP, IP]
        lib.tl_record.argtypes = [P, I, IP, IP]
        lib.tl_run.argtypes = [P, D, D, D, L, I, L, IP, UP, DP, DP, LP, LP, IP, IP,
                               ctypes.c_char_p, I]
        lib.tl_free.argtypes, lib.tl_free.restype = [P], None
        for f in (lib.tl_load, lib.tl_wire, lib.tl_record, lib.tl_run):
            f.restype = I
        _LIBS[key] = lib
    return lib


def _array(ctype: Any, values: Sequence[Any]) -> Any:
    return (ctype * max(1, len(values)))(*values)


class LoopMaster(ClosedOnExit):
    """A :class:`~torus_fmu.cosim.Master` whose runs are one call into the C loop.

    ``units``, ``connections`` (pairs or ``"by_name"``), ``step_size`` and ``ordering`` as
    for the master; ``library``: the path of the built C loop (:func:`build_library`).
    Instances are made on the first run, kept and ``fmi2Reset`` for the next (the
    master's ``reuse_instances``), freed by :meth:`close`. FMU logging is on, as in the
    master; the messages of a run that stopped early are in its ``message``.
    """

    def __init__(self, units: Sequence[Unit], connections: Iterable[tuple[str, str]] | str,
                 step_size: float, library: str | os.PathLike,
                 ordering: str = "gauss-seidel", fmu_logging: bool = True) -> None:
        from fmpy import extract, read_model_description

        check_system(units, step_size, ordering)
        self.units, self.step_size, self.ordering = list(units), float(step_size), ordering
        self._lib = load_library(library)
        self._index = {u.name: i for i, u in enumerate(self.units)}
        self._dirs: list[str] = []
        self._vars: list[dict[str, Any]] = []
        self._loop = None
        self._loop = self._lib.tl_new(len(self.units))
        if not self._loop:
            raise ValueError(f"the C loop takes 1..16 units, not {len(self.units)}")
        err = ctypes.create_string_buffer(_MSG)
        system = platform.system().lower()
        for i, u in enumerate(self.units):
            path = Path(u.fmu)
            if not path.is_file():
                raise FMUNotFoundError(f"{path} not found: build the FMUs first "
                                       "(`torus-fmu build`)")
            md = read_model_description(str(path), validate=False)
            if md.fmiVersion != "2.0" or md.coSimulation is None:
                raise ValueError(f"{path}: the C loop runs FMI 2.0 co-simulation FMUs")
            d = extract(str(path))
            self._dirs.append(d)
            self._vars.append({v.name: v for v in md.modelVariables})
            mid = md.coSimulation.modelIdentifier
            binary = Path(d) / "binaries" / f"{system}64" / f"{mid}.so"
            if not binary.is_file():
                raise ValueError(f"{path} has no {system}64 binary (a pythonfmu FMU runs in "
                                 "the Python master, not in the C loop)")
            rc = self._lib.tl_load(self._loop, i, str(binary).encode(), md.guid.encode(),
                                   u.name.encode(), Path(d, "resources").as_uri().encode(),
                                   int(fmu_logging), err, _MSG)
            if rc != 0:
                raise RuntimeError(f"{u.name}: {err.value.decode(errors='replace')}")
        if isinstance(connections, str):
            if connections != "by_name":
                raise ValueError(f"connections must be pairs or 'by_name', got {connections!r}")
            connections = connect_by_name(*self.units)
        self.connections = [(str(a), str(b)) for a, b in connections]
        self._wired: tuple[str, ...] | None = None
        driven = {b for _, b in self.connections}
        self._loose = [[n for n, v in vs.items() if v.causality == "input"
                        and f"{u.name}.{n}" not in driven] for u, vs in zip(self.units,
                                                                          self._vars)]

    # ----------------------------------------------------------------- wiring
    def _var(self, unit: int, name: str) -> Any:
        try:
            return self._vars[unit][name]
        except KeyError:
            raise KeyError(f"{self.units[unit].name} has no variable {name!r}") from None

    def _wire(self, record: tuple[str, ...]) -> None:
        """Outputs read per unit (connection sources, then recorded), inputs with sources."""
        outs: list[list[str]] = [[] for _ in self.units]
        ins: list[list[tuple[str, int, int]]] = [[] for _ in self.units]

        def out_pos(q: str) -> tuple[int, int]:
            un, vn = split_name(q)
            if un not in self._index:
                raise KeyError(f"{q}: no unit named {un!r}")
            u = self._index[un]
            if self._var(u, vn).type != "Real":
                raise TypeError(f"{q} is not Real: only Real variables are connected or "
                                "recorded")
            if vn not in outs[u]:
                outs[u].append(vn)
            return u, outs[u].index(vn)

        for src, dst in self.connections:
            su, sp = out_pos(src)
            dn, dv = split_name(dst)
            if dn not in self._index:
                raise KeyError(f"connection {src} -> {dst}: no unit named {dn!r}")
            du = self._index[dn]
            if self._var(du, dv).causality != "input":
                raise ValueError(f"connection {src} -> {dst}: target is not an input")
            ins[du].append((dv, su, sp))
        cols = [out_pos(q) for q in record]
        for u in range(len(self.units)):
            vrs = [self._vars[u][n].valueReference for n in outs[u]]
            ivr = [self._vars[u][n].valueReference for n, _, _ in ins[u]]
            rc = self._lib.tl_wire(self._loop, u, len(vrs), _array(ctypes.c_uint, vrs),
                                   len(ivr), _array(ctypes.c_uint, ivr),
                                   _array(ctypes.c_int, [s for _, s, _ in ins[u]]),
                                   _array(ctypes.c_int, [p for _, _, p in ins[u]]))
            if rc != 0:
                raise RuntimeError("the C loop refused the wiring")
        rc = self._lib.tl_record(self._loop, len(cols), _array(ctypes.c_int, [c[0] for c in cols]),
                                 _array(ctypes.c_int, [c[1] for c in cols]))
        if rc != 0:
            raise RuntimeError("the C loop refused the recorded columns")
        self._wired = record

    def default_record(self) -> list[str]:
        """Every Real output and input of every unit (the master's default)."""
        return [f"{u.name}.{v.name}" for i, u in enumerate(self.units)
                for v in self._vars[i].values()
                if v.type == "Real" and v.causality in ("output", "input")]

    # ------------------------------------------------------------------- runs
    def simulate(self, stop_time: float, start_time: float = 0.0,
                 inputs: Mapping[str, Any] | None = None,
                 record: Sequence[str] | None = None, record_interval: int = 1,
                 start_values: Mapping[str, Mapping[str, float]] | None = None,
                 ) -> CoSimResult:
        """One run from ``start_time`` to ``stop_time``, as :meth:`Master.simulate` (the
        same result, ``meta`` left empty); ``inputs`` (signals) are not supported."""
        if inputs:
            raise ValueError("the C loop takes no input signals: use torus_fmu.cosim.Master")
        h, t0 = self.step_size, float(start_time)
        n_steps = run_steps(h, t0, stop_time, record_interval)
        names = tuple(self.default_record() if record is None else record)
        if names != self._wired:
            self._wire(names)
        start_values = start_values or {}
        unknown = set(start_values) - set(self._index)
        if unknown:
            raise KeyError(f"start_values for unknown units {sorted(unknown)}")
        counts, vrs, vals = [], [], []
        for i, u in enumerate(self.units):
            given = {**u.start_values, **start_values.get(u.name, {})}
            loose = [f"{u.name}.{n}" for n in self._loose[i] if n not in given]
            if loose:  # the strict master's rule: no input left at the FMU's default
                raise ValueError(f"input(s) {', '.join(loose)} are not connected and not "
                                 "given a start value")
            for name, value in given.items():
                v = self._var(i, name)
                if v.type != "Real":
                    raise TypeError(f"{u.name}.{name} is {v.type}: the C loop sets Real start "
                                    "values only (use torus_fmu.cosim.Master)")
                vrs.append(v.valueReference)
                vals.append(float(value))
            counts.append(len(given))
        n_rows = n_steps // record_interval + 1
        # the C loop writes rows of 1 + len(names) doubles: exactly the memory of a
        # structured array of float64 fields, which it fills in place (no copy)
        dtype = [("time", np.float64)] + [(n, np.float64) for n in names]
        data = np.empty(n_rows, dtype=dtype)
        rows, steps = ctypes.c_long(), ctypes.c_long()
        fail_unit, fail_status = ctypes.c_int(), ctypes.c_int()
        msg = ctypes.create_string_buffer(_MSG)
        wall0 = _time.perf_counter()
        rc = self._lib.tl_run(self._loop, t0, float(stop_time), h, n_steps,
                              int(self.ordering == "gauss-seidel"), record_interval,
                              _array(ctypes.c_int, counts), _array(ctypes.c_uint, vrs),
                              _array(ctypes.c_double, vals),
                              data.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                              ctypes.byref(rows), ctypes.byref(steps), ctypes.byref(fail_unit),
                              ctypes.byref(fail_status), msg, _MSG)
        wall = _time.perf_counter() - wall0
        text = msg.value.decode(errors="replace")
        if rc < 0:
            raise RuntimeError(f"co-simulation set-up failed: {text}")
        status, message = "ok", ""
        if rc != 0:
            status = "discard" if rc == 2 else "error"
            unit = self.units[fail_unit.value].name
            message = (f"{unit}: doStep at t = {t0 + steps.value * h:.6g} s returned "
                       f"{_STATUS[min(fail_status.value, 5)]}; run ended with {steps.value} "
                       f"of {n_steps} steps ({t0 + steps.value * h:.6g} s) completed"
                       + (f". {text}" if text else ""))
        return CoSimResult(data=data[:rows.value].copy() if rows.value < n_rows else data,
                           status=status, message=message, steps=steps.value,
                           step_size=h, ordering=self.ordering, wall_time=wall,
                           engine="c-loop", messages=MessageLog(), stop_time=float(stop_time))

    def close(self) -> None:
        """Free the instances and the loop; remove the extracted FMUs."""
        if self._loop:
            self._lib.tl_free(self._loop)
            self._loop = None
        for d in self._dirs:
            shutil.rmtree(d, ignore_errors=True)
        self._dirs.clear()


HOST_SOURCE = Path(__file__).resolve().parent / "c_loop" / "closed_loop.c"


def build_host(out_dir: str | Path, cc: str | None = None) -> Path:
    """Compile the C co-simulation master ``c_loop/closed_loop.c`` (FMI 2.0 headers from
    fmpy) into ``out_dir/closed_loop``; returns the executable."""
    cc = cc or compiler()
    if cc is None:
        raise RuntimeError("no C compiler found (set CC or install gcc)")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, data in fmi_headers(2).items():
        (out_dir / name).write_bytes(data)
    exe = out_dir / "closed_loop"
    cmd = [cc, "-O2", "-std=c99", "-Wall", "-I", str(out_dir), str(HOST_SOURCE), "-ldl", "-lm",
           "-o", str(exe)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"compiling the C host failed:\n{' '.join(cmd)}\n{res.stderr}")
    return exe
