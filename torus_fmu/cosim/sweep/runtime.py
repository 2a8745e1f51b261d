"""What runs inside a sweep's worker process: FMUs loaded once, one case at a time.

The client reads the sweep's FMU files into an :class:`FMUSet` (name -> bytes, with
their SHA-256) and sends it to every worker once, so a worker on another machine needs
no shared file system. In each process, :class:`CaseEnv` writes each FMU once to a
private folder, and :meth:`CaseEnv.master` keeps one :class:`torus_fmu.cosim.Master`
per system (FMUs extracted once, instances created on the first case and ``fmi2Reset``
between cases: ``reuse_instances``). pythonfmu FMUs run inside the host interpreter and
share its modules, so a worker process runs one case at a time (one thread per worker).

:func:`run_case` runs the scenario function on one case: its metrics or -- when it
raises -- the exception as a recorded failure. :func:`run_batch` is the task a worker
runs: a batch of cases one after the other, their rows (a batch's cases and its rows
travel as one :class:`Packed` object each).
"""

from __future__ import annotations

import atexit
import functools
import hashlib
import os
import shutil
import socket
import tempfile
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["CaseEnv", "FMUSet", "Packed", "run_batch", "run_case"]

#: the signature of a scenario function: one case in, a flat record of metrics out
Scenario = Callable[[Mapping[str, Any], "CaseEnv"], Mapping[str, Any]]


@dataclass(frozen=True)
class FMUSet:
    """The FMU files a sweep needs, as bytes: ``{model name: (sha256, bytes)}``; with
    ``loop`` (``(sha256, bytes)`` of the built C loop library,
    :func:`torus_fmu.cosim.native_loop.build_library`) :meth:`CaseEnv.master` runs each case
    in the C loop (:class:`torus_fmu.cosim.native_loop.LoopMaster`) instead of the Python
    master (native FMUs only)."""

    files: Mapping[str, tuple[str, bytes]]
    origin: str = ""
    loop: tuple[str, bytes] | None = None

    @classmethod
    def from_dir(cls, fmu_dir: str | os.PathLike, names: Sequence[str],
                 hint: str = "build them first with `torus-fmu build`") -> FMUSet:
        """Read ``<fmu_dir>/<name>.fmu`` for each name; a missing file is an error
        whose message ends with ``hint``."""
        from .. import FMUNotFoundError

        files = {}
        for n in names:
            p = Path(fmu_dir) / f"{n}.fmu"
            if not p.is_file():
                raise FMUNotFoundError(f"{p} not found: {hint}")
            data = p.read_bytes()
            files[n] = (hashlib.sha256(data).hexdigest(), data)
        return cls(files, str(fmu_dir))

    @functools.cached_property
    def digest(self) -> str:
        """One hash of every file (names and contents); computed once (every case looks
        up its process's :class:`CaseEnv` by it)."""
        h = hashlib.sha256()
        for n in sorted(self.files):
            h.update(n.encode() + b"\0" + self.files[n][0].encode())
        if self.loop is not None:
            h.update(b"loop\0" + self.loop[0].encode())
        return h.hexdigest()[:16]

    def with_loop(self, library: str | os.PathLike) -> FMUSet:
        """This set with the C loop library at ``library`` (its bytes travel with it)."""
        data = Path(library).read_bytes()
        return FMUSet(self.files, self.origin, (hashlib.sha256(data).hexdigest(), data))


class CaseEnv:
    """Per-process home of a sweep's FMUs: files written once, masters kept.

    Scenario functions call :meth:`fmu` for a file path and :meth:`master` for a
    co-simulation master that is built on first use and reused by later cases.
    """

    def __init__(self, fmus: FMUSet) -> None:
        self.fmus = fmus
        self.folder = Path(tempfile.mkdtemp(prefix=f"torus_sweep_{fmus.digest}_"))
        self._paths: dict[str, Path] = {}
        self._masters: dict[Any, Any] = {}
        self._starts: dict[str, dict[str, Any]] = {}
        self._loop_path: Path | None = None
        self.cases_run = 0

    def fmu(self, name: str) -> Path:
        """Path of the FMU ``name`` in this process (written on first use)."""
        if name not in self._paths:
            if name not in self.fmus.files:
                raise KeyError(f"the sweep's FMUs are {sorted(self.fmus.files)}, not {name!r}")
            sha, data = self.fmus.files[name]
            p = self.folder / sha[:12] / f"{name}.fmu"
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(data)
            self._paths[name] = p
        return self._paths[name]

    def start_values(self, name: str) -> dict[str, Any]:
        """The start values of the FMU ``name``'s variables, from its model description."""
        if name not in self._starts:
            from fmpy import read_model_description

            md = read_model_description(str(self.fmu(name)), validate=False)
            self._starts[name] = {v.name: v.start for v in md.modelVariables}
        return self._starts[name]

    def loop_library(self) -> Path | None:
        """Path of the C loop library in this process (written on first use), or None."""
        if self.fmus.loop is None:
            return None
        if self._loop_path is None:
            sha, data = self.fmus.loop
            p = self.folder / f"cosim_loop-{sha[:12]}.so"
            p.write_bytes(data)
            self._loop_path = p
        return self._loop_path

    def master(self, units: Sequence[tuple[str, str]],
               connections: Sequence[tuple[str, str]] | str, step_size: float,
               ordering: str = "gauss-seidel") -> Any:
        """The kept master of ``units = [(instance, model)]``: a
        :class:`~torus_fmu.cosim.Master`, or with the sweep's C loop
        (:attr:`FMUSet.loop`) a :class:`~torus_fmu.cosim.native_loop.LoopMaster` (the same
        results, no Python statement per step).

        ``connections``: ``(source, target)`` pairs or ``"by_name"`` (every input fed by
        the other units' output of the same name). Start values are given per case to
        ``simulate``; the master is built on the first call and reused after.
        """
        from .. import Master, Unit

        key = (tuple(units), connections if isinstance(connections, str)
               else tuple(connections), step_size, ordering)
        m = self._masters.get(key)
        if m is None:
            us = [Unit(inst, self.fmu(model)) for inst, model in units]
            library = self.loop_library()
            if library is not None:
                from ..native_loop import LoopMaster

                m = LoopMaster(us, connections, step_size, library, ordering=ordering)
            else:
                m = Master(us, connections, step_size, ordering=ordering,
                           reuse_instances=True, strict=True)
            self._masters[key] = m
        return m

    def close(self) -> None:
        """Free the kept instances and remove this process's FMU copies."""
        for m in self._masters.values():
            m.close()
        self._masters.clear()
        shutil.rmtree(self.folder, ignore_errors=True)


_ENVS: dict[str, CaseEnv] = {}


def _close_all() -> None:
    for env in _ENVS.values():
        try:
            env.close()
        except Exception:  # pragma: no cover - best effort at process exit
            pass
    _ENVS.clear()


atexit.register(_close_all)


def env_for(fmus: FMUSet) -> CaseEnv:
    """This process's :class:`CaseEnv` for ``fmus`` (created on first use)."""
    env = _ENVS.get(fmus.digest)
    if env is None:
        env = _ENVS[fmus.digest] = CaseEnv(fmus)
    return env


@functools.cache
def _hostname() -> str:
    return socket.gethostname()


class Packed:
    """A batch's cases or rows as one object on the way between client and worker.

    dask serializes a list or tuple item by item, and each dict inside value by value:
    for a batch of 500 rows of a sweep that was 26 ms on each side (more than the batch's
    recording), against 1.9 ms for one object pickled whole (measured with
    ``distributed.protocol.dumps``). ``items``: the list.
    """

    __slots__ = ("items",)

    def __init__(self, items: Sequence[Any]) -> None:
        self.items = list(items)


def run_case(scenario: Scenario, fmus: FMUSet, index: int, key: str,
             inputs: Mapping[str, Any]) -> dict[str, Any]:
    """Run one case: ``{case, case_key, **inputs, **metrics, status, message, wall_s, cpu_s,
    worker}`` (``wall_s``, ``cpu_s``: the case's own wall-clock and CPU time).

    A scenario that raises gives ``status = "failed"`` and the exception (type, message
    and the line it came from) as ``message``; the metrics are then absent (NaN in the
    table). A metric must not reuse an input's name or a bookkeeping column's.
    """
    t0, c0 = time.perf_counter(), time.thread_time()
    status, message, metrics = "ok", "", {}
    try:
        env = env_for(fmus)
        metrics = dict(scenario(dict(inputs), env))
        env.cases_run += 1
    except Exception as err:  # noqa: BLE001 - an exception is a recorded failure
        status = "failed"
        where = traceback.extract_tb(err.__traceback__)[-1:]
        at = f" (at {Path(where[0].filename).name}:{where[0].lineno})" if where else ""
        message = f"{type(err).__name__}: {err}{at}"
    clash = set(metrics) & (set(inputs) | {"case", "case_key", "status", "message",
                                            "wall_s", "cpu_s", "worker"})
    if clash:
        status, metrics = "failed", {}
        message = f"the scenario's metrics reuse the column names {sorted(clash)}"
    return {"case": int(index), "case_key": key, **inputs, **metrics, "status": status,
            "message": message, "wall_s": time.perf_counter() - t0,
            "cpu_s": time.thread_time() - c0, "worker": f"{_hostname()}:{os.getpid()}"}


def run_batch(scenario: Scenario, fmus: FMUSet,
              batch: Packed | Sequence[tuple[int, str, Mapping[str, Any]]]) -> Packed:
    """Run the cases ``[(index, key, inputs), ...]`` (a list, or :class:`Packed`) one
    after the other (:func:`run_case` each); their rows in that order, :class:`Packed`."""
    cases = batch.items if isinstance(batch, Packed) else batch
    return Packed([run_case(scenario, fmus, i, key, inputs) for i, key, inputs in cases])
