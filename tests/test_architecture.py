"""The layering of ``docs/architecture.md`` holds in the code.

The test reads the layer table of ``docs/architecture.md`` (one row per layer, lowest
first, with the modules it holds) and checks, by parsing every module of the package:
every module is in exactly one layer, a module imports only modules of its own or a
lower layer, the physics core imports only the standard library, and no module of the
package imports the applications around it (``scenarios``, ``tests``, ``bench``).
"""

from __future__ import annotations

import ast
import re
import sys
from fnmatch import fnmatch
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "torus_fmu"
DOC = ROOT / "docs" / "architecture.md"


def _layers() -> list[tuple[str, list[str]]]:
    """(layer name, module patterns) from the doc's table, lowest layer first."""
    text = DOC.read_text(encoding="utf-8")
    table = text[text.index("| layer |"):]
    layers = []
    for line in table.splitlines()[2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        patterns = re.findall(r"`([^`]+)`", cells[1])
        layers.append((cells[0], [p.removesuffix(".py") for p in patterns]))
    return layers


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _layer_of(module: str, layers) -> int | None:
    found = [i for i, (_, pats) in enumerate(layers)
             if any(fnmatch(module, f"torus_fmu.{p}") or module == f"torus_fmu.{p}"
                    for p in pats)]
    return found[0] if len(found) == 1 else (None if not found else -len(found))


def _imports(module: str, path: Path) -> list[str]:
    """Absolute names of everything ``module`` imports (relative imports resolved)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                prefix = ".".join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module or ""
            out.append(prefix)
            # `from torus_fmu import cosim` imports the module torus_fmu.cosim
            out += [f"{prefix}.{a.name}" for a in node.names
                    if f"{prefix}.{a.name}" in MODULES]
    return out


def _own(name: str) -> str | None:
    """The package module ``name`` refers to (itself or its longest known parent)."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


def test_the_doc_has_a_layer_table():
    layers = _layers()
    assert len(layers) >= 4, layers
    assert all(pats for _, pats in layers)


def test_every_module_is_in_exactly_one_layer():
    layers = _layers()
    unplaced = [m for m in MODULES if m != "torus_fmu" and _layer_of(m, layers) is None]
    twice = [m for m in MODULES if (_layer_of(m, layers) or 0) < 0]
    assert not unplaced, f"modules missing from docs/architecture.md: {unplaced}"
    assert not twice, f"modules in more than one layer: {twice}"


@pytest.mark.parametrize("module", [m for m in MODULES if m != "torus_fmu"])
def test_imports_go_down_the_layers(module):
    layers = _layers()
    mine = _layer_of(module, layers)
    if mine is None or mine < 0:
        pytest.skip("not placed (reported by test_every_module_is_in_exactly_one_layer)")
    for name in _imports(module, MODULES[module]):
        top = name.split(".")[0]
        assert top not in ("scenarios", "tests", "bench"), f"{module} imports {name}"
        target = _own(name) if top == "torus_fmu" else None
        if target is None or target == "torus_fmu":
            continue
        theirs = _layer_of(target, layers)
        assert theirs is not None and 0 <= theirs <= mine, (
            f"{module} ({layers[mine][0]}) imports {target} "
            f"({layers[theirs][0] if theirs is not None and theirs >= 0 else 'unplaced'})")


def test_the_physics_core_imports_only_the_standard_library():
    layers = _layers()
    core = [m for m in MODULES if _layer_of(m, layers) == 0]
    assert core
    for module in core:
        for name in _imports(module, MODULES[module]):
            top = name.split(".")[0]
            assert top in sys.stdlib_module_names or top == "__future__" or (
                top == "torus_fmu" and _layer_of(_own(name) or "", layers) == 0), (
                f"{module} (vendored into the FMUs) imports {name}")


def test_the_layers_are_folders():
    """Every layer of the table is whole folders (``name`` and ``name.*``), and every
    subpackage at the package's top is a folder of exactly one layer."""
    layers = _layers()
    folders = []
    for name, pats in layers:
        for pat in pats:
            base = pat.removesuffix(".*")
            assert "." not in base, f"{name}: {pat!r} is not a folder at the package's top"
            assert (PACKAGE / base / "__init__.py").is_file(), f"{name}: no folder {base}/"
            folders.append(base)
    tops = sorted(p.name for p in PACKAGE.iterdir()
                  if (p / "__init__.py").is_file())
    assert sorted(set(folders)) == tops, (sorted(set(folders)), tops)


def test_the_top_level_is_the_layers_and_at_most_8_modules():
    modules = sorted(p.name for p in PACKAGE.glob("*.py"))
    assert len(modules) <= 8, modules


def test_no_two_modules_share_a_file_name():
    """A name says one thing: ``build.py`` or ``runner.py`` twice is a reader's trap (a
    package's ``__init__`` counts as its folder's name)."""
    seen: dict[str, list[str]] = {}
    for module in MODULES:
        if module != "torus_fmu":
            seen.setdefault(module.rpartition(".")[2], []).append(module)
    twice = {k: v for k, v in seen.items() if len(v) > 1}
    assert not twice, twice


def test_the_old_module_names_still_import_with_a_warning():
    """The flat names of before 0.2 are deprecated aliases of the same module objects."""
    import importlib
    import warnings

    import torus_fmu

    for old, new in torus_fmu.MOVED_MODULES.items():
        assert new in MODULES, f"{old} -> {new}: no such module"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        old = importlib.import_module("torus_fmu.dynamics")
    assert old is importlib.import_module("torus_fmu.core.dynamics")
    assert any(issubclass(w.category, DeprecationWarning)
               and torus_fmu.REMOVED_IN in str(w.message) for w in caught)
