"""The FMUs' log messages, captured and filtered, and how a run ended, in words.

An FMI 2 FMU says why it refused a value or ended a step only through its logger, and
only when it was instantiated with logging on. Every host of the project (``torus-fmu
simulate``, the scenarios, the co-simulation master) therefore instantiates with logging
on and hands the messages to a :class:`MessageLog`, which

* keeps every message (``--log`` prints them all: the debug chatter);
* picks out what a user must see (:meth:`MessageLog.important`): errors, warnings and
  terminal events (status fmi2Warning or worse), each text once (the FMUs log a terminal
  event in two categories, ``logEvents`` and ``logStatusDiscard``);
* says how the run ended (:func:`run_end`): completed, ended early by an event (with its
  cause and time), or failed (an invalid set-up or a refused value, with the FMU's reason).

Exit statuses of the command line and the scenario scripts (:data:`EXIT_STATUS`):
0 completed, 2 invalid set-up or bad arguments (nothing was simulated, or the FMU refused
a value), 3 the run ended before its stop time because of an event (the wheel fell over,
left the road, ...). The co-simulation command follows the same convention.

From an fmpy script::

    from fmpy import simulate_fmu
    from torus_fmu.cosim.messages import MessageLog, run_end

    log = MessageLog(echo=print)           # prints errors, warnings and events as they come
    res = simulate_fmu("dist/RollingTorus.fmu", stop_time=5, start_values={"m": -1},
                       debug_logging=True, logger=log.logger)
    print(run_end(log, res["time"][-1], 5.0).sentence)

An FMI 3.0 FMU (``dist/native/fmi3/``) takes ``logger=log.logger_for(model_description)``:
FMI 3's ``logMessage`` has another signature.
"""

from __future__ import annotations

import ctypes
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "EXIT_STATUS",
    "LABELS",
    "Message",
    "MessageLog",
    "RunEnd",
    "run_end",
]

#: FMI 2 status names by value
LABELS = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")
_WARNING, _DISCARD, _ERROR = 1, 2, 3

#: process exit status by sidecar status (see :mod:`torus_fmu.cosim.results`)
EXIT_STATUS = {"completed": 0, "failed": 2, "ended_early": 3}

_TIME = re.compile(r"\bat t = ([-+0-9.eE]+|inf|nan) s\b")
_LINE = re.compile(r"^(?P<inst>[^:]*): \[(?P<label>[A-Z]+)\] (?P<text>.*)$", re.S)


def _decode(b: bytes | None) -> str:
    return b.decode("utf-8", "replace") if b else ""


@dataclass(frozen=True)
class Message:
    """One FMU log message."""

    instance: str
    status: int
    category: str
    text: str

    @property
    def label(self) -> str:
        """``OK``, ``WARNING``, ``DISCARD``, ``ERROR``, ``FATAL``."""
        return LABELS[self.status] if 0 <= self.status < len(LABELS) else str(self.status)

    @property
    def time(self) -> float | None:
        """The time the message names (``... at t = 0.9794 s``), or None."""
        m = _TIME.search(self.text)
        if not m:
            return None
        try:
            return float(m.group(1))
        except ValueError:  # pragma: no cover - the pattern admits only floats
            return None

    def __str__(self) -> str:
        return f"{self.instance}: [{self.label}] {self.text}"


@dataclass
class MessageLog:
    """Collects FMU log messages; ``echo`` prints the important ones as they arrive, each
    text once: those whose status is in ``echo_statuses`` (default: warnings, discards,
    errors, fatal; a host that states how the run ended itself may echo only warnings),
    every message with ``verbose``."""

    echo: Callable[[str], None] | None = None
    verbose: bool = False
    echo_statuses: tuple[int, ...] = (1, 2, 3, 4)
    messages: list[Message] = field(default_factory=list)
    _echoed: set = field(default_factory=set, repr=False)

    # ------------------------------------------------------------------ capture
    def clear(self) -> None:
        """Forget every message (and which were echoed): a new run starts here."""
        self.messages.clear()
        self._echoed.clear()

    def add(self, instance: str, status: int, category: str, text: str) -> None:
        """Record one message (and echo it when it is important or ``verbose``)."""
        msg = Message(instance, int(status), category, text)
        self.messages.append(msg)
        if self.echo is None:
            return
        if self.verbose:
            self.echo(str(msg))
        elif msg.status in self.echo_statuses and (msg.instance, msg.text) not in self._echoed:
            self._echoed.add((msg.instance, msg.text))
            self.echo(str(msg))

    def logger(self, component: Any, instance: bytes | None, status: int,
               category: bytes | None, message: bytes | None) -> None:
        """An fmpy / FMI 2 logger (``simulate_fmu(..., logger=log.logger)``)."""
        self.add(_decode(instance) or "?", status, _decode(category), _decode(message))

    def fmi3_logger(self, instance: str) -> Callable[[Any, int, bytes | None, bytes | None],
                                                       None]:
        """An fmpy / FMI 3 ``logMessage`` callback (``instanceEnvironment, status, category,
        message``: FMI 3 passes no instance name, so the messages are filed under
        ``instance``). The FMI 3 status values are those of FMI 2."""
        def log_message(env: Any, status: int, category: bytes | None,
                        message: bytes | None) -> None:
            self.add(instance, status, _decode(category), _decode(message))

        return log_message

    def logger_for(self, model_description: Any) -> Callable[..., None]:
        """The logger fmpy's ``simulate_fmu(..., logger=...)`` needs for this FMU: the
        FMI 2 signature, or the FMI 3 one filed under the model identifier."""
        if str(model_description.fmiVersion).startswith("3"):
            iface = model_description.coSimulation or model_description.modelExchange
            name = iface.modelIdentifier if iface is not None else model_description.modelName
            return self.fmi3_logger(name)
        return self.logger

    def add_lines(self, lines: Iterable[str]) -> MessageLog:
        """Record ``"<instance>: [STATUS] text"`` lines (the co-simulation master's log)."""
        for line in lines:
            m = _LINE.match(line)
            if m and m.group("label") in LABELS:
                self.add(m.group("inst"), LABELS.index(m.group("label")), "", m.group("text"))
            else:
                self.add("?", 0, "", line)
        return self

    def callbacks(self) -> Any:
        """An ``fmi2CallbackFunctions`` structure logging here, for ``FMU2Slave.instantiate``
        (keep it alive as long as the instance)."""
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(self.logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(cb))
        except Exception:  # pragma: no cover - the proxy only formats varargs
            pass
        return cb

    # ------------------------------------------------------------------- filter
    def important(self) -> list[Message]:
        """Errors, warnings and terminal events (status >= fmi2Warning), each text once."""
        seen, out = set(), []
        for m in self.messages:
            if m.status >= _WARNING and (m.instance, m.text) not in seen:
                seen.add((m.instance, m.text))
                out.append(m)
        return out

    def errors(self) -> list[Message]:
        """fmi2Error and fmi2Fatal messages, each text once."""
        return [m for m in self.important() if m.status >= _ERROR]

    def events(self) -> list[Message]:
        """Terminal events (fmi2Discard messages), each text once."""
        return [m for m in self.important() if m.status == _DISCARD]


@dataclass(frozen=True)
class RunEnd:
    """How a run ended: ``status`` (``completed`` / ``ended_early`` / ``failed``), the time
    the last values belong to, the cause in words, and the exit status to report."""

    status: str
    end_time: float
    stop_time: float
    cause: str = ""

    @property
    def exit_status(self) -> int:
        return EXIT_STATUS[self.status]

    @property
    def sentence(self) -> str:
        """One line for the user."""
        if self.status == "completed":
            return f"completed: reached the stop time {self.stop_time:g} s"
        if self.status == "ended_early":
            return (f"ended early at t = {self.end_time:.6g} s (stop time {self.stop_time:g} s): "
                    f"{self.cause}")
        return f"failed at t = {self.end_time:.6g} s: {self.cause}"


def run_end(log: MessageLog, t_last: float, stop_time: float,
            tol: float = 1e-9) -> RunEnd:
    """Classify a run from its messages and the last time reached.

    * an fmi2Error/Fatal message -> ``failed`` (the FMU refused the set-up or a value); the
      cause is the first error (the reason; later errors are its consequences);
    * else a terminal event (fmi2Discard message) -> ``ended_early`` at the event's time;
    * else ``t_last`` short of ``stop_time`` -> ``ended_early`` with an unknown cause;
    * else ``completed``.
    """
    errors = log.errors()
    if errors:
        reason = next((m for m in errors if "invalid configuration" in m.text), errors[0])
        return RunEnd("failed", float(t_last), float(stop_time), reason.text)
    events = log.events()
    if events:
        ev = events[-1]
        t = ev.time if ev.time is not None else float(t_last)
        return RunEnd("ended_early", t, float(stop_time), f"{ev.instance}: {ev.text}")
    if t_last < stop_time - tol * max(1.0, abs(stop_time)):
        return RunEnd("ended_early", float(t_last), float(stop_time),
                      "the importer stopped without a message from the FMU")
    return RunEnd("completed", float(t_last), float(stop_time))
