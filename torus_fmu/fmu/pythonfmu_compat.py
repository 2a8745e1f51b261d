"""Work-arounds for pythonfmu 0.7.0's C++ wrapper, in one place (``pythonfmu>=0.7,<0.8``).

Everything here exists because of a measured behaviour of pythonfmu 0.7.0's binary
(``libpythonfmu-export.so``, copied into every FMU as ``binaries/linux64/<Model>.so``;
sources: https://github.com/NTNU-IHB/PythonFMU/blob/v0.7.0/src/pythonfmu/PySlaveInstance.cpp).
When the pin moves, this file is the one to revisit; :class:`CompatSlave` is the base
class through which the project's slaves get all of it.

1. **Leaked classes on re-instantiation.** On every fmi2Instantiate the wrapper
   re-executes the slave module's source with the module namespace as globals and a fresh
   dict as locals (``findClass``), and leaks a list and two strings per MRO entry of
   every class in that fresh dict: each instantiation used to leak a whole new slave class
   (about 40 kB RSS). :class:`_SlaveMeta` returns the class defined the first time
   instead and drops the other classes from that dict; about 1.5 kB per instantiation
   remain. A slave module should therefore define no classes besides its slave class.
2. **Borrowed namespace DECREF'd.** ``findClass`` also Py_DECREFs the borrowed module
   namespace once per instantiation; the leaked classes used to mask this, now the
   metaclass keeps one reference per re-execution (else the namespace is freed after a
   few instances and the host crashes).
3. **sys.path growth.** Every fmi2Instantiate inserts the resources folder into
   ``sys.path`` again: :meth:`CompatSlave.__init__` removes the duplicates.
4. **uuid1's file write.** ``Fmi2Slave.__init__`` calls ``uuid1()``, which makes libuuid
   open ``/var/lib/libuuid/clock.txt`` for writing, outside the FMU's folder:
   :meth:`CompatSlave.__init__` sets the same attributes with ``uuid4()``.
5. **Logged texts are never released** (about 150 B per message) and are passed to the
   FMI logger as a printf format: :meth:`CompatSlave.log` escapes ``%`` and caps messages
   of one kind at :attr:`CompatSlave.MAX_REPEATED_MESSAGES` per instance.
6. **Use after free at process exit** (:func:`install_exit_fix`). The binary keeps its
   interpreter state in a namespace-scope ``std::shared_ptr<PyState> pyState``, destroyed
   by the C++ static destructors that ``exit()`` runs (``__run_exit_handlers``); later in
   the same ``exit()``, ``_dl_fini`` runs the library destructor ``onLibraryUnload`` ->
   ``finalizePythonInterpreter()``, which assigns ``nullptr`` to the destroyed pointer
   and so releases its freed control block a second time. valgrind reports it as an
   invalid read in ``finalizePythonInterpreter`` on every run; glibc sometimes aborts the
   process ("corrupted double-linked list", exit status 134) after a successful script.
   The fix registers the binary's own exported ``finalizePythonInterpreter`` as a C exit
   handler (``__cxa_atexit``) once per loaded binary: exit handlers run last-registered
   first, so it runs before the static destructors (registered when the binary was
   loaded), empties ``pyState`` while it is valid, and leaves nothing for the destructor
   and ``onLibraryUnload`` to release. It is exactly the call pythonfmu makes itself at
   library unload, made earlier; it works the same in every host:

   * a Python host (``python script.py``): the interpreter was initialized by the host,
     pythonfmu's worker thread ended at once, and ``~PyState`` only joins it; the handler
     runs after the host's ``Py_Finalize``, touching no Python object;
   * a non-Python host (libpython preloaded): pythonfmu's worker thread initialized the
     interpreter and finalizes it in ``~PyState``; the handler merely triggers that
     before the static destructors instead of during them. No Python code (no
     :mod:`atexit` handler) takes part, so there is nothing to deadlock on and nothing
     that depends on telling the two hosts apart (``sys.executable`` cannot).

   The handle on the binary (``dlopen`` with ``RTLD_NOLOAD``: only the already loaded
   binary) keeps it mapped until exit even if the host unloads the FMU; the binary is
   not unloadable anyway (its ``STB_GNU_UNIQUE`` symbols make it ``NODELETE``). A second
   call of ``finalizePythonInterpreter`` is a no-op (the pointer is already empty), so
   several instances, FMUs, unfreed instances or fmi2FreeInstance change nothing.

Standard library and pythonfmu only: the build copies this module into each FMU.
"""

from __future__ import annotations

import ctypes
import os
import sys
import uuid
from collections import OrderedDict
from typing import Any, ClassVar

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

__all__ = ["PYTHONFMU_BINARY", "CompatSlave", "install_exit_fix"]

#: (id of the defining module namespace, qualname) -> slave class (see _SlaveMeta)
_DEFINED: dict[tuple[int, str], type] = {}
#: one reference to the module namespace per re-execution by the wrapper (see _SlaveMeta)
_WRAPPER_REFS: list[dict] = []
#: (st_dev, st_ino) of each FMU binary whose exit handler is registered -> its handle
_EXIT_FIXED: dict[tuple[int, int], Any] = {}


class _SlaveMeta(type(Fmi2Slave)):
    """Metaclass of the slaves: a class statement executed again in the same module
    namespace (pythonfmu's wrapper re-executes the slave module on every instantiation)
    gives the class it defined the first time instead of a new, leaked class."""

    def __new__(mcls, name, bases, namespace, **kwargs):
        frame = sys._getframe(1)
        defining = frame.f_globals
        key = (id(defining), namespace.get("__qualname__", name))
        old = _DEFINED.get(key)
        if (old is not None and frame.f_locals is not defining
                and old.__module__ == namespace.get("__module__")):
            # the wrapper's re-execution: module namespace as globals, a fresh dict as
            # locals. It also Py_DECREFs the borrowed module dict once per execution
            # (measured: the dict's reference count falls by one per instantiation); the
            # leaked classes used to hold that reference, now this list does.
            _WRAPPER_REFS.append(defining)
            # the wrapper then leaks a list and two strings per MRO entry of every class
            # in that fresh locals dict: drop the imported ones (later code of the module
            # finds them in the module namespace all the same)
            try:
                scope = frame.f_locals
                for n in [n for n, v in scope.items() if isinstance(v, type)]:
                    del scope[n]
            except Exception:  # noqa: BLE001 - housekeeping only
                pass
            cell = namespace.get("__classcell__")  # zero-argument super() in the body
            if cell is not None:
                cell.cell_contents = old
            return old
        cls = super().__new__(mcls, name, bases, namespace, **kwargs)
        _DEFINED[key] = cls
        return cls


#: pythonfmu's binary in our FMUs, beside the loader that is binaries/linux64/<model>.so
#: (torus_fmu.fmu.loader); an FMU without the loader has it as <model>.so
PYTHONFMU_BINARY = "libpythonfmu-export.so"


def _binary_of(resources: str, model: str) -> str | None:
    """Path of pythonfmu's binary that loaded this slave: ``<unzipdir>/binaries/linux64/
    libpythonfmu-export.so`` (or ``<model>.so``) beside the resources folder, else a
    mapped file of that name."""
    if not sys.platform.startswith("linux"):
        return None  # the use after free is in the Linux destructor (see the module doc)
    names = (PYTHONFMU_BINARY, f"{model}.so")
    candidates = []
    if isinstance(resources, str) and resources:
        candidates += [os.path.join(os.path.dirname(os.path.abspath(resources)), "binaries",
                                    "linux64", name) for name in names]
    try:
        with open("/proc/self/maps") as maps:
            for line in maps:
                path = line.rstrip("\n").split(None, 5)[-1]
                if any(path.endswith("/" + n) for n in names) and path not in candidates:
                    candidates.append(path)
    except OSError:
        pass
    for path in candidates:
        if os.path.isfile(path):
            return path
    return None


def install_exit_fix(resources: str | None, model: str) -> bool:
    """Register the loaded FMU binary's ``finalizePythonInterpreter`` as a C exit handler,
    once per binary (see item 6 of the module doc). True when registered now or before;
    False when there is nothing to fix (not Linux, not a pythonfmu binary, not loaded)."""
    path = _binary_of(resources or "", model)
    if path is None:
        return False
    try:
        st = os.stat(path)
        key = (st.st_dev, st.st_ino)
        if key in _EXIT_FIXED:
            return True
        # only the binary already loaded by the host (RTLD_NOLOAD loads nothing new);
        # the handle is kept for the life of the process, so the function stays mapped
        lib = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_NOW)
        finalize = lib.finalizePythonInterpreter
        libc = ctypes.CDLL(None)
        cxa_atexit = libc.__cxa_atexit
        cxa_atexit.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        cxa_atexit.restype = ctypes.c_int
        # a plain C function pointer, no Python callback: it runs after Py_Finalize
        if cxa_atexit(ctypes.cast(finalize, ctypes.c_void_p), None, None) != 0:
            return False
        _EXIT_FIXED[key] = lib
        return True
    except (OSError, AttributeError, ValueError):
        return False  # not loaded under that path, or not a pythonfmu binary


class CompatSlave(Fmi2Slave, metaclass=_SlaveMeta):
    """``Fmi2Slave`` with the work-arounds of the module doc (1-6)."""

    #: messages of one kind (status, category, first words) logged before the rest are
    #: suppressed: the wrapper never releases a logged message's text, so a master
    #: repeating a refused call for ever would otherwise grow the memory for ever
    MAX_REPEATED_MESSAGES: ClassVar[int] = 100

    def __init__(self, **kwargs: Any) -> None:
        # Fmi2Slave.__init__ (pythonfmu 0.7.0), except for its ``self.guid = uuid1()``
        # (item 4); tests/fmu/test_reliability.py checks that no attribute is missing
        self.vars = OrderedDict()
        self.instance_name = kwargs["instance_name"]
        self.resources = kwargs.get("resources", None)
        self.visible = kwargs.get("visible", False)
        self.log_queue = []
        self.guid = uuid.uuid4()
        self.author: str | None = None
        self.license: str | None = None
        self.version: str | None = None
        self.copyright: str | None = None
        self.modelName: str | None = self.__class__.__name__
        self.description: str | None = None
        self.default_experiment = None
        #: message kind -> count (see log: repeated messages are capped)
        self._log_counts: dict[tuple, int] = {}
        resources = kwargs.get("resources")
        _dedupe_sys_path(resources)
        if resources is not None:  # instantiated by the wrapper (not by the build)
            install_exit_fix(resources, type(self).__name__)

    def log(self, msg: str, status: Fmi2Status = Fmi2Status.ok, category: str | None = None,
            debug: Any = None) -> None:
        """pythonfmu's log, with ``%`` escaped (the wrapper passes the text to the FMI
        logger as a printf format) and repeated kinds capped (item 5)."""
        text = str(msg)
        key = (int(status), category, text[:24])
        n = self._log_counts.get(key, 0) + 1
        if n > self.MAX_REPEATED_MESSAGES:
            return
        self._log_counts[key] = n
        if n == self.MAX_REPEATED_MESSAGES:
            text += (f" [message {n} of this kind: further ones are suppressed until "
                     "fmi2Reset]")
        super().log(text.replace("%", "%%"), status, category)


def _dedupe_sys_path(entry: Any) -> None:
    """Keep only the first ``sys.path`` occurrence of ``entry`` (item 3)."""
    if not isinstance(entry, str) or not entry:
        return
    try:
        if sys.path.count(entry) > 1:
            first = sys.path.index(entry)
            sys.path[first + 1:] = [p for p in sys.path[first + 1:] if p != entry]
    except Exception:  # noqa: BLE001 - housekeeping only, never fatal
        pass
