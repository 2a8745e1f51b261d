"""What FMI status the host sees for each kind of bad input or call, written once.

pythonfmu 0.7.0's C wrapper can return only fmi2OK, fmi2Discard (``do_step`` returned
False; the FMU then reports terminated) or fmi2Fatal (an exception escaped, which the FMI
layer never allows). Within that, :data:`STATUS_TABLE` is the behaviour of every FMU of
the project (:class:`torus_fmu.fmu.base.FmuSlaveBase` implements it). The build writes
it into each FMU's ``documentation/index.html`` (:func:`html_table`) and a test checks
that the status table of docs/behaviour.md is :func:`markdown_table`.

Standard library only: the build copies this module into each FMU.
"""

from __future__ import annotations

import html

__all__ = ["STATUS_TABLE", "html_table", "markdown_table"]

#: (what the host does, what the FMU does and which status the host sees)
STATUS_TABLE: tuple[tuple[str, str], ...] = (
    ("set a non-finite real, a value its check refuses, a fixed parameter after "
     "initialization, or a calculated output",
     "refused (old value kept), logged with fmi2Error in logStatusError; the set call "
     "itself returns fmi2OK (wrapper limitation). A refused input blocks the next "
     "fmi2DoStep (fmi2Discard, state kept) until a valid value is set; a refused parameter "
     "or start value makes fmi2ExitInitializationMode log an error and every fmi2DoStep "
     "return fmi2Discard"),
    ("an invalid parameter combination (e.g. a wheel without size, a profile with "
     "rho < 0 or c4 <= 0, |phi| >= phi_max at the start)",
     "fmi2ExitInitializationMode logs fmi2Error; every fmi2DoStep returns fmi2Discard, "
     "nothing is integrated"),
    ("fmi2DoStep with a step size <= 0 or not finite, from a time other than the last "
     "communication point, one that cannot advance the time (t + h == t in floating point, "
     "e.g. h = 0.1 at t = 1e308), or a step the model refuses up front (RollingTorus: one that "
     "would need more than 2000 internal steps of max_step, i.e. more than its work budget "
     "of 10^5 right-hand sides)",
     "logged fmi2Error, fmi2Discard, state unchanged; a corrected call continues normally"),
    ("a call in the wrong state: fmi2SetupExperiment after fmi2EnterInitializationMode, "
     "entering initialization twice or after it, exiting without entering, fmi2DoStep "
     "before initialization or after the FMU terminated",
     "refused with a logged fmi2Error, nothing changes; the call returns fmi2OK "
     "(wrapper limitation), fmi2DoStep returns fmi2Discard"),
    ("fmi2SetFMUstate with a state that is unreadable, of another FMU or of wrong types "
     "(tampered bytes)",
     "logged fmi2Error, the current state is kept"),
    ("a terminal event during a step (RollingTorus: the wheel falls, the normal load "
     "reaches zero, or the validity monitor ends the run)",
     "state and outputs at the event, logged in logEvents and logStatusDiscard, "
     "fmi2Discard, the FMU reports terminated"),
    ("the model fails during a step (solver failure, outputs not finite)",
     "logged fmi2Error, fmi2Discard, outputs at the last communication point, the FMU "
     "reports terminated"),
    ("non-finite outputs at the initial state",
     "fmi2ExitInitializationMode logs fmi2Error; every fmi2DoStep returns fmi2Discard"),
)


def markdown_table() -> str:
    """:data:`STATUS_TABLE` as a Markdown table (the table of docs/behaviour.md)."""
    def cell(text: str) -> str:   # a bar inside a cell (|phi|) would split it
        return text.replace("|", "\\|")

    lines = ["| the host | the FMU |", "|---|---|"]
    lines += [f"| {cell(case)} | {cell(outcome)} |" for case, outcome in STATUS_TABLE]
    return "\n".join(lines) + "\n"


def html_table() -> str:
    """:data:`STATUS_TABLE` as an HTML section (the FMU's documentation)."""
    rows = "\n".join(f"<tr><td>{html.escape(case)}</td><td>{html.escape(outcome)}</td></tr>"
                     for case, outcome in STATUS_TABLE)
    return ("<h2>Status codes</h2>\n<p>pythonfmu 0.7.0's wrapper returns only fmi2OK, "
            "fmi2Discard or fmi2Fatal (never returned: no exception escapes).</p>\n"
            "<table><tr><th>the host</th><th>the FMU</th></tr>\n" + rows + "\n</table>\n")
