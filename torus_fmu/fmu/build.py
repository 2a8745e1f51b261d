"""Build the project's FMUs: registry, vendoring of the core, XML completion, cross-check.

Every FMU is one :class:`FmuSpec` in :data:`REGISTRY`. Adding an FMU is one entry::

    FmuSpec(model_name="SteeringController",
            slave_module="torus_fmu.fmu.steering_controller",
            cross_check=None)          # or a CrossCheck manoeuvre

:func:`build_fmu` for one spec:

1. *Vendoring.* The modules the FMU carries are the import closure of the slave source
   (:func:`import_closure`): its ``from torus_fmu.<mod> import ...`` statements and,
   recursively, the relative imports of those modules. Core modules (``torus_fmu/<mod>.py``)
   may import only the standard library and each other; the FMI layer
   (``torus_fmu/fmu/<mod>.py``) also pythonfmu. They are copied, in the same layout,
   into a package named after the hash of their content (``_tfcore_<hash>``); the
   slave's ``from torus_fmu.<mod> import`` become ``from _tfcore_<hash>.<mod> import``,
   and the slave module itself is named ``<slave>_<hash>``. pythonfmu FMUs share the
   host's ``sys.modules`` (first imported wins), so a content-unique name is what
   makes two FMUs, or an FMU and a different ``torus_fmu`` in the host, not collide.
   Any other ``torus_fmu`` import left in the slave is a build error.
2. pythonfmu's :class:`FmuBuilder` packs it, with ``documentation/index.html``
   generated from the slave's ``VARIABLES`` and ``DOC_NOTES`` and the status table of
   :mod:`torus_fmu.fmu.status`.
3. :func:`~torus_fmu.fmu.model_description.complete_model_description` rewrites
   ``modelDescription.xml`` (units, descriptions, ModelStructure, flags).
4. With a :class:`CrossCheck`, the built FMU is simulated with fmpy and the FMI
   cross-check files ``<Model>_in.csv``, ``<Model>_ref.csv``, ``<Model>_ref.opt`` (and
   a ReadMe.txt and a copy of the FMU) are written to ``<dest>/<Model>/``.

:func:`build_all` builds every registered spec whose slave module exists.
"""

from __future__ import annotations

import ast
import hashlib
import html
import importlib.util
import re
import shutil
import sys
import tempfile
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .model_description import complete_model_description
from .status import html_table

__all__ = [
    "REGISTRY",
    "BuildResult",
    "CrossCheck",
    "FmuSpec",
    "build_all",
    "import_closure",
    "build_fmu",
    "build_manoeuvre_controller",
    "manoeuvre_spec",
    "spec_by_name",
]

PACKAGE_DIR = Path(__file__).resolve().parent.parent  # .../torus_fmu
_STDLIB = set(sys.stdlib_module_names)


@dataclass(frozen=True)
class CrossCheck:
    """A reference manoeuvre for the FMI cross-check files.

    ``inputs`` are piecewise constant: rows ``(t_i, {input: value})`` with the
    values holding from ``t_i`` until the next row (the first row at the start
    time). Breakpoints on the ``step_size`` grid keep every importer's inputs equal.
    ``outputs``: the variables written to ``_ref.csv`` (default: all outputs).
    """

    stop_time: float
    step_size: float
    inputs: Sequence[tuple[float, dict[str, float]]] = ()
    outputs: Sequence[str] | None = None
    start_values: dict[str, float] = field(default_factory=dict)
    start_time: float = 0.0
    rel_tol: float | None = None


@dataclass(frozen=True)
class FmuSpec:
    """One FMU of the project.

    ``model_name``: the slave class name = modelIdentifier = ``<model_name>.fmu``.
    ``slave_module``: dotted name of the slave source (inside ``torus_fmu``).
    ``cross_check``: reference manoeuvre for the cross-check files, or None.
    ``data_files``: ``torus_fmu/<name>`` data files copied beside the vendored core
    modules (so into the FMU's resources, where the core reads them beside itself).
    ``source``: optional path of the slave source file, overriding the one of
    ``slave_module`` (out-of-tree or modified slaves, e.g. in tests).
    ``resources``: ``(name, path)`` pairs of files from outside the package copied
    beside the vendored core as ``name`` (e.g. the ManoeuvreController's plan,
    ``("core/tracking_plan.json", path)``); like ``data_files`` they enter the content
    hash, so two FMUs with different plans never share a module name.
    """

    model_name: str
    slave_module: str
    cross_check: CrossCheck | None = None
    source: Path | None = None
    data_files: tuple[str, ...] = ()
    resources: tuple[tuple[str, str], ...] = ()

    def source_path(self) -> Path:
        """Path of the slave source file."""
        if self.source is not None:
            return Path(self.source)
        parts = self.slave_module.split(".")
        if parts[0] != "torus_fmu":
            raise ValueError(f"{self.slave_module}: slave modules live inside torus_fmu")
        return PACKAGE_DIR.joinpath(*parts[1:]).with_suffix(".py")

    def exists(self) -> bool:
        """True when the slave source file is there."""
        return self.source_path().is_file()

    @property
    def vendored_modules(self) -> tuple[str, ...]:
        """Every module the FMU carries, relative to ``torus_fmu`` (e.g. ``"dynamics"``,
        ``"fmu.base"``): the import closure of the slave source."""
        return import_closure(self.source_path().read_text(encoding="utf-8"))

    @property
    def core_modules(self) -> tuple[str, ...]:
        """The physics-core modules the FMU carries (``torus_fmu/core/<name>.py``, as
        ``"core.<name>"``)."""
        return tuple(m for m in self.vendored_modules if m.startswith("core."))


@dataclass(frozen=True)
class BuildResult:
    """What :func:`build_fmu` produced."""

    spec: FmuSpec
    fmu: Path
    package: str
    module: str
    cross_check_dir: Path | None


def _rolling_torus_manoeuvre() -> CrossCheck:
    """5 s: accelerate and steer right, then brake and steer left (changes every 0.5 s)."""
    rows = []
    for k in range(10):
        t = 0.5 * k
        rows.append((t, {"tau_drive": (1.5, 1.5, 0.5, -0.5, -1.0, 0.0, 0.8, 0.8, 0.0, -0.3)[k],
                         "tau_steer": (0.0, 0.4, 0.4, 0.0, -0.5, -0.5, 0.0, 0.3, 0.0, 0.0)[k]}))
    return CrossCheck(stop_time=5.0, step_size=0.01, inputs=rows,
                      outputs=("phi", "theta", "psi", "x", "y", "phi_dot", "theta_dot",
                               "psi_dot", "speed", "F_normal", "energy"))


#: every FMU of the project; build_all builds those whose slave module exists
REGISTRY: list[FmuSpec] = [
    FmuSpec("RollingTorus", "torus_fmu.fmu.rolling_torus", _rolling_torus_manoeuvre()),
    FmuSpec("SteeringController", "torus_fmu.fmu.steering_controller", None,
            data_files=("core/gain_schedule.json",)),
]


def manoeuvre_spec(plan: str | Path) -> FmuSpec:
    """The ManoeuvreController of one tracking plan (a JSON file of
    :data:`torus_fmu.core.tracking_law.PLAN_FORMAT`, :func:`torus_fmu.analysis.tracking_design.
    design_tracking`): not in :data:`REGISTRY`, an FMU per plan."""
    from torus_fmu.core.tracking_law import PLAN_FILE

    return FmuSpec("ManoeuvreController", "torus_fmu.fmu.manoeuvre_controller", None,
                   data_files=("core/gain_schedule.json",),
                   resources=((f"core/{PLAN_FILE}", str(Path(plan).resolve())),))


def build_manoeuvre_controller(plan: str | Path, dest: str | Path = "dist", *,
                               log: Callable[[str], None] | None = None) -> BuildResult:
    """Build ``<dest>/ManoeuvreController.fmu`` carrying the tracking plan file ``plan``
    (checked first: a plan the FMU would refuse is a build error)."""
    from torus_fmu.core.tracking_law import load_plan

    load_plan(plan)
    return build_fmu(manoeuvre_spec(plan), dest, cross_check=False, log=log)


def spec_by_name(name: str) -> FmuSpec:
    """The registered spec of a model name."""
    for spec in REGISTRY:
        if spec.model_name == name:
            return spec
    raise KeyError(f"no FMU {name!r} registered; known: {[s.model_name for s in REGISTRY]}")


# ---------------------------------------------------------------------- vendoring
_IMPORT_RE = re.compile(r"^(\s*from\s+)torus_fmu\.([A-Za-z_][\w.]*)(\s+import\b)",
                        re.MULTILINE)


def _imports(src: str) -> list[tuple[str, int]]:
    """(module, level) of every import statement in a source; ``from . import a, b``
    gives ``("a", 1), ("b", 1)``."""
    out = []
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, ast.Import):
            out.extend((a.name, 0) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.module is None:
                out.extend((a.name, node.level) for a in node.names)
            else:
                out.append((node.module, node.level))
    return out


def _module_path(name: str) -> Path:
    """``torus_fmu/<name with / for .>.py``."""
    return PACKAGE_DIR.joinpath(*name.split(".")).with_suffix(".py")


def import_closure(slave_src: str) -> tuple[str, ...]:
    """The modules (relative to ``torus_fmu``, sorted) a slave source needs: its
    ``from torus_fmu.<mod> import`` and, recursively, their relative imports. Raises
    ValueError when one of them imports anything but the standard library, pythonfmu
    (FMI layer only) and each other."""
    todo = [mod[len("torus_fmu."):] for mod, level in _imports(slave_src)
            if not level and mod.startswith("torus_fmu.")]
    seen: set[str] = set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        path = _module_path(name)
        if not path.is_file():
            raise ValueError(f"torus_fmu.{name} is not a module file of torus_fmu "
                             f"({path} missing)")
        seen.add(name)
        package = name.split(".")[:-1]
        layer = package == ["fmu"]
        allowed = _STDLIB | ({"pythonfmu"} if layer else set())
        for mod, level in _imports(path.read_text(encoding="utf-8")):
            if level:
                if level - 1 > len(package):
                    raise ValueError(f"torus_fmu.{name}: relative import {mod!r} leaves "
                                     "the package")
                todo.append(".".join(package[:len(package) - (level - 1)] + [mod]))
            elif mod.split(".")[0] not in allowed:
                raise ValueError(f"torus_fmu.{name} imports {mod!r}: only the standard "
                                 "library" + (" and pythonfmu are" if layer else " is")
                                 + " allowed (the FMU carries a copy)")
    return tuple(sorted(seen))


def _vendor(spec: FmuSpec, stage: Path) -> tuple[str, str, Path]:
    """Write the hashed package and slave module into ``stage``; return names and path."""
    slave_src = spec.source_path().read_text(encoding="utf-8")
    modules = {m: _module_path(m).read_text(encoding="utf-8")
               for m in import_closure(slave_src)}
    data = {n: (PACKAGE_DIR / n).read_text(encoding="utf-8") for n in spec.data_files}
    data.update({n: Path(src).read_text(encoding="utf-8") for n, src in spec.resources})
    h = hashlib.sha256()
    for label, src in [("slave", slave_src), *sorted(modules.items()), *sorted(data.items())]:
        h.update(label.encode() + b"\0" + src.encode("utf-8") + b"\0")
    digest = h.hexdigest()[:12]
    package = f"_tfcore_{digest}"
    module = f"{spec.source_path().stem}_{digest}"

    def repl(match: re.Match) -> str:
        head, target, tail = match.groups()
        return f"{head}{package}.{target}{tail}"

    new_src = _IMPORT_RE.sub(repl, slave_src)
    for mod, _ in _imports(new_src):
        if mod.split(".")[0] == "torus_fmu":
            raise ValueError(f"{spec.slave_module} still imports {mod!r} after vendoring "
                             "(use 'from torus_fmu.<module> import ...')")
    pkg_dir = stage / package
    for sub in {(), *(tuple(m.split(".")[:-1]) for m in modules)}:
        (pkg_dir.joinpath(*sub)).mkdir(parents=True, exist_ok=True)
        (pkg_dir.joinpath(*sub) / "__init__.py").write_text(
            f'"""Vendored torus_fmu core of the {spec.model_name} FMU (content hash '
            f'{digest})."""\n', encoding="utf-8")
    for m, src in modules.items():
        pkg_dir.joinpath(*m.split(".")).with_suffix(".py").write_text(src, encoding="utf-8")
    for n, src in data.items():
        (pkg_dir / n).write_text(src, encoding="utf-8")
    slave_path = stage / f"{module}.py"
    slave_path.write_text(new_src, encoding="utf-8")
    return package, module, slave_path


# ---------------------------------------------------------------------- documentation
def _documentation(cls, spec: FmuSpec, package: str) -> str:
    rows = []
    for v in cls.VARIABLES:
        start = "" if (v.causality == "output" and v.initial != "exact") else f"{v.start!r}"
        unit = v.unit if v.type == "Real" else ""
        rows.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in (
            v.name, v.causality, v.fmi_variability, unit, start, v.description)) + "</tr>")
    from torus_fmu import __version__

    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{spec.model_name}</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}}
table{{border-collapse:collapse}}td,th{{border:1px solid #999;padding:2px 6px}}</style>
</head><body>
<h1>{spec.model_name}</h1>
<p>{html.escape(getattr(cls, "DESCRIPTION", "") or "")}</p>
<p>FMI 2.0 Co-Simulation FMU built with pythonfmu by torus_fmu {__version__}
(vendored core package <code>{package}</code>). Units are SI; angles are displayed in
degrees.</p>
<h2>Variables</h2>
<table><tr><th>name</th><th>causality</th><th>variability</th><th>unit</th><th>start</th>
<th>description</th></tr>
{chr(10).join(rows)}
</table>
{getattr(cls, "DOC_NOTES", "")}
{html_table()}
</body></html>
"""


# ---------------------------------------------------------------------- build
def _load_class(module: str, slave_path: Path, model_name: str):
    mod_spec = importlib.util.spec_from_file_location(module, slave_path)
    mod = importlib.util.module_from_spec(mod_spec)
    mod_spec.loader.exec_module(mod)
    return getattr(mod, model_name)


def build_fmu(spec: FmuSpec, dest: str | Path = "dist", *, cross_check: bool = True,
              log: Callable[[str], None] | None = None) -> BuildResult:
    """Build ``<dest>/<model_name>.fmu`` (and the cross-check set) for one spec."""
    from pythonfmu.builder import FmuBuilder

    say = log or (lambda s: None)
    dest = Path(dest).resolve()
    dest.mkdir(parents=True, exist_ok=True)
    before_modules = set(sys.modules)
    before_path = list(sys.path)
    module = ""
    try:
        with tempfile.TemporaryDirectory(prefix="torus_fmu_build_") as tmp:
            tmp = Path(tmp)
            stage = tmp / "stage"
            stage.mkdir()
            package, module, slave_path = _vendor(spec, stage)
            sys.path.insert(0, str(stage))
            cls = _load_class(module, slave_path, spec.model_name)
            doc_dir = tmp / "documentation"
            doc_dir.mkdir()
            (doc_dir / "index.html").write_text(_documentation(cls, spec, package),
                                                encoding="utf-8")
            raw = tmp / "raw"
            raw.mkdir()
            built = FmuBuilder.build_FMU(slave_path, dest=raw, project_files=[stage / package],
                                         documentation_folder=doc_dir,
                                         canGetAndSetFMUstate=True, canSerializeFMUstate=True)
            fmu_path = dest / f"{spec.model_name}.fmu"
            de = getattr(cls, "DEFAULT_EXPERIMENT", None) or {}
            default_experiment = {"startTime": de.get("start_time"),
                                  "stopTime": de.get("stop_time"),
                                  "stepSize": de.get("step_size"),
                                  "tolerance": de.get("tolerance")}
            _rewrite_zip(Path(built), fmu_path, lambda xml: complete_model_description(
                xml, cls.VARIABLES, default_experiment=default_experiment,
                description=getattr(cls, "DESCRIPTION", None)), spec.model_name, say)
    finally:
        sys.path[:] = before_path
        for name in set(sys.modules) - before_modules:
            if name.startswith("_tfcore_") or (module and name.split(".")[0] == module):
                del sys.modules[name]
    say(f"built {fmu_path}")
    cc_dir = None
    if cross_check and spec.cross_check is not None:
        cc_dir = write_cross_check(fmu_path, spec.cross_check, dest / spec.model_name)
        say(f"FMI cross-check set (a reference run: inputs, options, result; see "
            f"docs/cli.md) in {cc_dir}")
    return BuildResult(spec, fmu_path, package, module, cc_dir)


def _rewrite_zip(src: Path, dst: Path, fix_xml: Callable[[bytes], bytes],
                 model_identifier: str, say: Callable[[str], None]) -> None:
    """Copy pythonfmu's archive with the completed modelDescription.xml and our loader in
    front of its Linux binary (:mod:`torus_fmu.fmu.loader`: C hosts load the FMU)."""
    from torus_fmu.native.make import compiler

    from .loader import install_loader

    with zipfile.ZipFile(src) as zin:
        infos = zin.infolist()
        entries = {i.filename: zin.read(i.filename) for i in infos}
    entries["modelDescription.xml"] = fix_xml(entries["modelDescription.xml"])
    why = install_loader(entries, model_identifier, compiler())
    if why:
        say(f"{dst.name}: pythonfmu's binary kept, C hosts need libpython preloaded ({why})")
    tmp = dst.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for name, data in entries.items():
            zout.writestr(name, data)
    tmp.replace(dst)


def build_all(dest: str | Path = "dist", *, names: Sequence[str] | None = None,
              cross_check: bool = True, native: bool = True,
              log: Callable[[str], None] | None = None) -> list[BuildResult]:
    """Build every registered FMU whose slave module exists (or only ``names``), and with
    ``native`` their native C FMUs beside them (:func:`torus_fmu.native.build_native`,
    whose paths are not in the returned list: call it yourself to have them)."""
    results = []
    for spec in REGISTRY:
        if names is not None and spec.model_name not in names:
            continue
        if not spec.exists():
            if log:
                log(f"skipping {spec.model_name}: {spec.source_path()} does not exist")
            continue
        results.append(build_fmu(spec, dest, cross_check=cross_check, log=log))
    # the native C FMUs beside them (dest/native/fmi2, fmi3), when a C compiler is found
    if native:
        from torus_fmu.native import build_native

        build_native(dest, names=[r.spec.model_name for r in results], log=log)
    return results


# ---------------------------------------------------------------------- cross-check
def _csv_name(name: str) -> str:
    return f'"{name}"' if re.search(r"[^A-Za-z0-9_]", name) else name


def write_cross_check(fmu_path: Path, cc: CrossCheck, out_dir: Path) -> Path:
    """Simulate ``fmu_path`` with fmpy along ``cc``; write the FMI cross-check files.

    ``<Model>_in.csv`` (inputs, a discontinuity as two rows at the same time),
    ``<Model>_ref.csv`` (time + outputs at every communication point),
    ``<Model>_ref.opt`` (StartTime, StopTime, StepSize, RelTol), a ReadMe.txt and a
    copy of the FMU, following the layout of the FMI cross-check repository.
    """
    import numpy as np
    from fmpy import read_model_description, simulate_fmu

    out_dir.mkdir(parents=True, exist_ok=True)
    model = fmu_path.stem
    md = read_model_description(str(fmu_path))
    outputs = list(cc.outputs) if cc.outputs else [
        v.name for v in md.modelVariables if v.causality == "output"]
    input_names = sorted({k for _, vals in cc.inputs for k in vals})
    signals = None
    if input_names:
        rows = []
        current = {k: 0.0 for k in input_names}
        for i, (t, vals) in enumerate(cc.inputs):
            if i > 0:
                rows.append((t, *[current[k] for k in input_names]))
            current.update(vals)
            rows.append((t, *[current[k] for k in input_names]))
        rows.append((cc.stop_time, *[current[k] for k in input_names]))
        signals = np.array(rows, dtype=[("time", np.float64)]
                           + [(k, np.float64) for k in input_names])
        with open(out_dir / f"{model}_in.csv", "w", encoding="utf-8") as f:
            f.write(",".join(["time", *map(_csv_name, input_names)]) + "\n")
            for row in rows:
                f.write(",".join(repr(float(v)) for v in row) + "\n")
    res = simulate_fmu(str(fmu_path), start_time=cc.start_time, stop_time=cc.stop_time,
                       output_interval=cc.step_size, input=signals, output=outputs,
                       start_values=dict(cc.start_values), relative_tolerance=cc.rel_tol)
    with open(out_dir / f"{model}_ref.csv", "w", encoding="utf-8") as f:
        f.write(",".join(["time", *map(_csv_name, outputs)]) + "\n")
        for row in res:
            f.write(",".join(repr(float(row[n])) for n in ["time", *outputs]) + "\n")
    rel_tol = cc.rel_tol if cc.rel_tol is not None else 1e-8
    (out_dir / f"{model}_ref.opt").write_text(
        f"StartTime, {cc.start_time!r}\nStopTime, {cc.stop_time!r}\n"
        f"StepSize, {cc.step_size!r}\nRelTol, {rel_tol!r}\n", encoding="utf-8")
    (out_dir / "ReadMe.txt").write_text(
        f"FMI cross-check set of {model}.fmu (FMI 2.0 co-simulation, torus_fmu).\n"
        f"{model}_ref.csv was computed by fmpy from {model}.fmu with the inputs of "
        f"{model}_in.csv\n(piecewise constant: a change is two rows at the same time), "
        f"communication step {cc.step_size!r} s,\nthe FMU's internal tolerance "
        f"{rel_tol!r}, start values {dict(cc.start_values)!r} (else the defaults).\n"
        "Regenerate with: python build_fmu.py\n", encoding="utf-8")
    shutil.copy2(fmu_path, out_dir / fmu_path.name)
    return out_dir
