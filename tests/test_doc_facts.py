"""Facts the prose states come from the code: every default, variable list and count the
documentation (docs/*.md, README.md) and the code's own comments and docstrings state is
read back here and compared with the code.

* **Defaults**: the pages write the number, so that they read on GitHub as on the site
  (no ``{{ NAME }}`` substitution, which GitHub shows raw), in a form this test
  attributes to its variable: "`mu_road` (default 1.0)", "`mu_road`
  (Real, default 1.0)", "`phi_max`, 1.2 rad by default", "the default tolerance (1e-8)",
  "`SPEED_START` = 3 m/s" -- the
  value of that FMU variable's start (``RollingTorus``/``SteeringController``
  ``VARIABLES``) or of that ``torus_fmu.core.defaults`` constant. A default stated without a
  name this test can attribute fails too (say which variable it is).
* **Lists**: a list of RollingTorus's derived outputs (five or more of their names in a
  row) or of its state outputs (six or more) is the whole list, in the table's order
  (``DERIVED_OUTPUTS``, ``STATE_OUTPUTS``) -- better, link the generated interface
  tables ({doc}`interfaces`) instead of repeating it.
* **Counts**: "N continuous states", "N derived outputs", "N event indicators", "N % of
  m g" (the monitor's low-load threshold).

Not read: docs/changelog.md and docs/benchmarks.md are dated records (what was true, or
measured, on that day, of the code of that day).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from by_name import assert_same_names

from torus_fmu.core import defaults
from torus_fmu.fmu.rolling_torus import DERIVED_OUTPUTS, LOW_LOAD, STATE_OUTPUTS, RollingTorus
from torus_fmu.fmu.steering_controller import SteeringController
from torus_fmu.native.make import models

ROOT = Path(__file__).resolve().parent.parent
#: dated records, not statements about the current code (see the module doc)
RECORDS = {"changelog.md", "benchmarks.md"}
WORDS = {w: i for i, w in enumerate(("zero one two three four five six seven eight nine ten "
                                     "eleven twelve").split())}
NUM = r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?"


def _sources() -> list[Path]:
    docs = [p for p in sorted((ROOT / "docs").glob("*.md")) if p.name not in RECORDS]
    code = sorted((ROOT / "torus_fmu").rglob("*.py")) + sorted(
        (ROOT / "torus_fmu" / "native" / "c").rglob("*.[ch]"))
    return [ROOT / "README.md", *docs, *code]


def _text(path: Path) -> str:
    # the prose writes a minus sign and non-breaking spaces; a C comment's lines start with *
    text = path.read_text(encoding="utf-8").replace("\u2212", "-").replace("\u00a0", " ")
    return re.sub(r"\n\s*\* ", "\n", text) if path.suffix in (".c", ".h") else text


def _where(path: Path, text: str, pos: int) -> str:
    return f"{path.relative_to(ROOT)}:{text.count(chr(10), 0, pos) + 1}"


def _known_defaults() -> dict[str, list[float]]:
    """name -> the values it has in the code: each FMU variable's start, each constant of
    torus_fmu.core.defaults (by its name, and lower-cased: ``tolerance`` is ``TOLERANCE``)."""
    out: dict[str, list[float]] = {}
    for cls in (RollingTorus, SteeringController):
        for v in cls.VARIABLES:
            out.setdefault(v.name, []).append(float(v.start))
    for name in dir(defaults):
        value = getattr(defaults, name)
        if name.isupper() and isinstance(value, (int, float)):
            for key in (name, name.lower()):
                out.setdefault(key, []).append(float(value))
    return out


def _value(text: str) -> float:
    return {"true": 1.0, "false": 0.0}.get(text.lower()) if text.isalpha() else float(text)


#: how a default is stated: the name, the value (a sentence at most, no other name between)
DEFAULT_FORMS = (
    # `mu_road` (default 1.0) / `mu_road` (Real, default 1.0) / `x`, default: 2
    re.compile(rf"`(?P<name>\w+)`[^.;`]{{0,40}}?\bdefault:? (?P<value>{NUM}|true|false)\b",
               re.I),
    # `phi_max`, 1.2 rad by default
    re.compile(rf"`(?P<name>\w+)`[^.;`]{{0,40}}?(?P<value>{NUM})(?: [\w/.]+)? by default"),
    # the default tolerance (1e-8)
    re.compile(rf"\bdefault (?P<name>[a-z_]\w*) \((?P<value>{NUM})\)"),
    # `SPEED_START` = 3 m/s (a constant of torus_fmu.core.defaults)
    re.compile(rf"`(?P<name>[A-Z][A-Z0-9_]+)` = (?P<value>{NUM})\b"),
)
#: any statement of a default value (each must be one of DEFAULT_FORMS)
ANY_DEFAULT = re.compile(rf"\bdefault:? (?:is |of )?(?P<value>{NUM}|true|false)\b|"
                         rf"(?P<value2>{NUM})(?: [\w/.]+)? by default", re.I)


def _docs() -> list[Path]:
    return [p for p in _sources() if p.suffix == ".md"]


def default_problems(where: str, text: str, known: dict[str, list[float]]
                     ) -> tuple[int, list[str]]:
    """The defaults ``text`` states (how many) and what is wrong with them."""
    problems, found = [], 0
    claimed: set[int] = set()

    def at(pos: int) -> str:
        return f"{where}:{text.count(chr(10), 0, pos) + 1}"

    for form in DEFAULT_FORMS:
        for m in form.finditer(text):
            name, value = m.group("name"), _value(m.group("value"))
            if name not in known and form is not DEFAULT_FORMS[3]:
                continue  # another name (an option, a file): see the attribution below
            claimed.add(m.end("value"))
            found += 1
            if name not in known:
                problems.append(f"{at(m.start())}: {name} is not a constant of "
                                "torus_fmu.core.defaults")
            elif not any(value == pytest.approx(v, rel=1e-12) for v in known[name]):
                problems.append(f"{at(m.start())}: says {name} defaults to "
                                f"{m.group('value')}; the code's is "
                                f"{' or '.join(repr(v) for v in set(known[name]))}")
    for m in ANY_DEFAULT.finditer(text):
        end = m.end("value") if m.group("value") else m.end("value2")
        if end not in claimed:
            problems.append(f"{at(m.start())}: a default ({m.group(0)!r}) without the name "
                            "of its variable: write \"`name` (default value)\" so that it is "
                            "checked")
    return found, problems


def test_every_default_stated_in_the_docs_is_the_codes():
    known = _known_defaults()
    problems, found = [], 0
    for path in _docs():
        n, p = default_problems(str(path.relative_to(ROOT)), _text(path), known)
        found += n
        problems += p
    assert found >= 1, "no written-out default found: has the docs' wording changed?"
    assert not problems, "\n".join(problems)


def test_the_default_check_catches_a_stale_or_unnamed_default():
    """(The check itself: the sentences of the mu_road change of issue 27.)"""
    known = _known_defaults()
    ok = ("the road's `mu_road` (default " + repr(defaults.MU_ROAD) + ") and `phi_max`, "
          + repr(defaults.PHI_MAX) + " rad by default")
    assert default_problems("ok", ok, known) == (2, [])
    stale = "the road's `mu_road` (default 7.5), or `phi_max`, 0.3 rad by default"
    found, problems = default_problems("page.md", stale, known)
    assert found == 2 and len(problems) == 2, problems
    assert "page.md:1: says mu_road defaults to 7.5; the code's is" in problems[0]
    _, problems = default_problems("page.md", "the road's friction (default 0.9)", known)
    assert problems and "without the name of its variable" in problems[0]


#: identifiers in a row: separated by commas, "and", spaces or an ellipsis
_RUN = re.compile(r"`?\w+`?(?:(?:\s*,\s*(?:and\s+)?|\s+and\s+|\s+)`?\w+`?){3,}")


@pytest.mark.parametrize("listed", [DERIVED_OUTPUTS, STATE_OUTPUTS],
                         ids=["DERIVED_OUTPUTS", "STATE_OUTPUTS"])
def test_lists_of_the_outputs_are_whole_and_in_order(listed):
    """A list of five (state outputs: six) or more of the names of ``listed`` in a row is
    all of it, in order."""
    names = set(listed)
    problems, found = [], 0
    for path in _sources():
        text = _text(path)
        for m in _RUN.finditer(text):
            words = [w.strip("`") for w in re.findall(r"`?\w+`?", m.group())]
            words = [w for w in words if w != "and"]
            # the longest stretch of the list's own names
            best, cur = [], []
            for w in words:
                cur = [*cur, w] if w in names else []
                best = max(best, cur, key=len)
            # (five state names are the pose: phi, theta, psi, x, y)
            if len(best) < (5 if listed is DERIVED_OUTPUTS else 6):
                continue
            found += 1
            if tuple(best) != tuple(listed):
                problems.append(f"{_where(path, text, m.start())}: lists {', '.join(best)}; "
                                f"the table's are {', '.join(listed)}")
    assert not problems, "\n".join(problems)
    assert found >= 1  # (the C port's comment or the docs say the state order)


def _count(word: str) -> int:
    return WORDS[word.lower()] if word.lower() in WORDS else int(word)


def test_counts_stated_are_the_codes():
    native = models()
    counts = {
        "continuous states": {len(m.states) for m in native.values() if m.name != "BenchTrivial"},
        "derived outputs": {len(DERIVED_OUTPUTS)},
        "event indicators": {len(native["RollingTorus"].indicators)},
    }
    number = "|".join([r"\d+", *WORDS])
    problems, found = [], 0
    for path in _sources():
        text = _text(path)
        for what, allowed in counts.items():
            for m in re.finditer(rf"\b({number}) {what}\b", text, re.I):
                found += 1
                if _count(m.group(1)) not in allowed:
                    problems.append(f"{_where(path, text, m.start())}: {m.group(0)!r}; the "
                                    f"code has {' or '.join(map(str, sorted(allowed)))}")
        for m in re.finditer(rf"({NUM}) ?% of m ?g", text):
            found += 1
            if float(m.group(1)) != pytest.approx(100.0 * LOW_LOAD):
                problems.append(f"{_where(path, text, m.start())}: {m.group(0)!r}; the "
                                f"monitor's threshold is LOW_LOAD = {LOW_LOAD!r} m g")
    assert found >= 3
    assert not problems, "\n".join(problems)


def test_no_page_uses_a_substitution():
    """A page reads on GitHub as on the site (issue 26): ``{{ NAME }}`` would show raw
    there, so a default is written out and checked by the tests above."""
    problems = []
    for path in _docs():
        if path.name == "conventions.md":
            continue  # it names the form it forbids
        text = _text(path)
        problems += [f"{_where(path, text, m.start())}: {m.group(0)!r}: write the value "
                     "(checked here) instead" for m in re.finditer(r"\{\{\s*\w+\s*\}\}", text)]
    assert not problems, "\n".join(problems)


def test_the_core_computes_exactly_the_fmus_derived_outputs():
    """``TorusModel.outputs`` (the physics core) returns one value per derived output of
    the FMU's table, no more: a formula without a Var would never reach a host, a Var
    without a formula would stay at its start value."""
    from torus_fmu import paper_wheel

    keys = paper_wheel().outputs([0.1, 0.0, 0.0, 0.0, 0.0, 0.2, -10.0, 0.3], 1.0, 0.5)
    assert_same_names(sorted(keys), sorted(DERIVED_OUTPUTS),
                      "TorusModel.outputs' keys and RollingTorus's derived outputs")
