"""Documentation generated from the project's own declarations.

The interface tables of the FMUs in ``docs/interfaces.md`` are Markdown tables made from
the ``VARIABLES`` tuple of each slave class (the same ``Var`` declarations the build writes
into ``modelDescription.xml``), written into the page between the comments
``<!-- fmu-variables MODEL -->`` and ``<!-- end fmu-variables -->``, so that the page
reads the same on GitHub and in the site; ``python docs/_ext/torus_docs.py`` rewrites them
and ``tests/test_docs_tables.py`` fails when they differ from the declarations.

The Sphinx directive ``.. fmu-variables:: RollingTorus`` (optional ``:causality:
input,output``) renders the same rows as docutils nodes, for a page that needs none on
GitHub.
"""

from __future__ import annotations

import importlib
import re
import sys
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import Directive, directives


def _slave_class(model_name: str):
    from torus_fmu.fmu.build import spec_by_name

    spec = spec_by_name(model_name)
    return getattr(importlib.import_module(spec.slave_module), model_name)


def _start(v) -> str:  # noqa: ANN001 - a Var
    """The start value as the model description spells it ("" for calculated outputs)."""
    if v.causality == "output" and v.initial != "exact":
        return ""
    if isinstance(v.start, bool):
        return "true" if v.start else "false"
    return f"{v.start:g}" if isinstance(v.start, float) else str(v.start)


def variable_rows(model_name: str, causalities: list[str] | None = None) -> list[list[str]]:
    """[name, causality, unit, start, description] for every variable of the FMU; the
    unit is empty for Integer and Boolean variables, which FMI 2.0 gives none."""
    rows = []
    for v in _slave_class(model_name).VARIABLES:
        if causalities and v.causality not in causalities:
            continue
        unit = v.unit if v.type == "Real" else ""
        rows.append([v.name, v.causality, unit, _start(v), v.description])
    return rows


def _row(cells: list[str], header: bool = False) -> nodes.row:
    row = nodes.row()
    for i, text in enumerate(cells):
        para = nodes.paragraph()
        if i == 0 and not header:
            para += nodes.literal(text=text)
        else:
            para += nodes.Text(text)
        row += nodes.entry("", para)
    return row


class FmuVariables(Directive):
    """``fmu-variables MODEL``: the interface table of an FMU, built as docutils nodes
    (not as markup text, so it renders the same inside MyST and reStructuredText)."""

    required_arguments = 1
    option_spec = {"causality": directives.unchanged}
    has_content = False

    def run(self) -> list[nodes.Node]:
        model = self.arguments[0]
        causalities = None
        if "causality" in self.options:
            causalities = [c.strip() for c in self.options["causality"].split(",")]
        header = ["variable", "causality", "unit", "start", "meaning"]
        widths = [14, 10, 8, 8, 60]
        table = nodes.table(classes=["fmu-variables"])
        group = nodes.tgroup(cols=len(header))
        table += group
        group.extend(nodes.colspec(colwidth=w) for w in widths)
        thead = nodes.thead()
        thead += _row(header, header=True)
        group += thead
        body = nodes.tbody()
        body.extend(_row(cells) for cells in variable_rows(model, causalities))
        group += body
        return [table]


HEADER = ["variable", "causality", "unit", "start", "meaning"]
#: the generated block of a page: ``<!-- fmu-variables MODEL -->`` ... ``<!-- end ... -->``
BLOCK = re.compile(r"(<!-- fmu-variables (\w+) -->\n)(.*?)(<!-- end fmu-variables -->)", re.S)
INTERFACES = Path(__file__).resolve().parent.parent / "interfaces.md"


def _cell(text: str) -> str:
    """Table-cell text: bars escaped, backslashes and emphasis marks kept literal."""
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("*", "\\*")


def markdown_table(model_name: str) -> str:
    """The interface table of an FMU as a Markdown (GitHub and MyST) table."""
    lines = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    for name, *rest in variable_rows(model_name):
        cells = [f"`{name}`"] + [f"`{c}`" if i in (1, 2) and c else _cell(c)
                                 for i, c in enumerate(rest)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def with_tables(text: str) -> str:
    """``text`` with every generated block replaced by the current table of its model."""
    return BLOCK.sub(lambda m: m.group(1) + markdown_table(m.group(2)) + m.group(4), text)


def main() -> int:
    """Rewrite the tables of ``docs/interfaces.md``; print whether it changed."""
    old = INTERFACES.read_text(encoding="utf-8")
    new = with_tables(old)
    if new != old:
        INTERFACES.write_text(new, encoding="utf-8")
    print(f"{INTERFACES}: {'tables rewritten' if new != old else 'tables up to date'}")
    return 0


#: a bar in a docstring's plain text (|theta_dot| as an absolute value), not yet escaped
_PLAIN_BAR = re.compile(r"(?<!\\)\|")


def _escape_bars(text: str) -> str:
    """Escape the bars of ``text`` outside ``literals`` (grid tables are left alone)."""
    if "\n+-" in text or "\n+=" in text:
        return text
    parts = text.split("``")
    parts[::2] = [_PLAIN_BAR.sub(r"\\|", part) for part in parts[::2]]
    return "``".join(parts)


def escape_absolute_values(app, what, name, obj, options, lines) -> None:  # noqa: ANN001
    """The docstrings write absolute values as |x| in plain text; keep them text."""
    lines[:] = _escape_bars("\n".join(lines)).split("\n")


def setup(app):  # noqa: ANN001, ANN201 - Sphinx's signature
    app.add_directive("fmu-variables", FmuVariables)
    app.connect("autodoc-process-docstring", escape_absolute_values)
    return {"parallel_read_safe": True, "parallel_write_safe": True}


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the repository's package
    sys.exit(main())
