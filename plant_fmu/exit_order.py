"""PythonFMU's exit order, fixed from Python: for an FMU built without the loader shim (docs/design.md, trap F12).

PythonFMU 0.7.0's (and pythonfmu3 0.3.4's) binary frees its static ``std::shared_ptr<PyState>`` in ``exit()``
and then releases it once more from an ELF destructor (``finalizePythonInterpreter``): a write into freed
memory at every exit, which aborts a share of the host processes.  The loader shim in front of our FMUs'
binary fixes the order (``orchestrator/build/shim.py``); an FMU built without it (no C compiler at build time)
gets the same fix here: :func:`order_pythonfmu_exit` registers the loaded library's own
``finalizePythonInterpreter`` with ``__cxa_atexit`` once the library is loaded, so that ``exit()``, which runs
the last-registered handler first, resets the shared_ptr while it is alive.  Nothing runs in Python at exit:
the handler is the library's C function.  ``IQV_PYTHONFMU_EXIT_FIX=0`` in the host's environment leaves
PythonFMU's order as it is (to reproduce the bug).
"""

from __future__ import annotations

import os
import sys

#: the loader shim's configuration: an FMU that has it is fixed by its binary
SHIM_CFG = "pythonfmu_shim.cfg"
#: set to "0" to leave PythonFMU's exit order as it is
SWITCH = "IQV_PYTHONFMU_EXIT_FIX"
#: the libraries registered so far in this process (each once)
_DONE: set[str] = set()


def order_pythonfmu_exit(resources: str | None) -> str:
    """Register the exit-order fix for the PythonFMU library of the FMU unzipped above ``resources``.

    Returns the library registered, or '' (the FMU has the loader shim, not Linux, switched off, no such
    library loaded, or registered before).
    """
    if (not resources or not sys.platform.startswith("linux") or os.environ.get(SWITCH) == "0"
            or os.path.exists(os.path.join(resources, SHIM_CFG))):
        return ""
    import ctypes

    top = os.path.realpath(os.path.join(resources, os.pardir, "binaries")) + os.sep
    try:
        with open("/proc/self/maps") as maps:
            libs = {f[5].strip() for f in (line.split(None, 5) for line in maps) if len(f) == 6}
    except OSError:
        return ""
    for path in sorted(p for p in libs if p.startswith(top) and p.endswith(".so") and p not in _DONE):
        try:
            fn = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_LOCAL).finalizePythonInterpreter
        except (OSError, AttributeError):
            continue
        cxa_atexit = ctypes.CDLL(None)["__cxa_atexit"]
        cxa_atexit.argtypes = (ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p)
        cxa_atexit.restype = ctypes.c_int
        # no DSO handle: the handler belongs to the process and runs in exit() only; the library is never
        # unmapped (NODELETE through its unique symbols), so the pointer stays valid
        if cxa_atexit(ctypes.cast(fn, ctypes.c_void_p), None, None) == 0:
            _DONE.add(path)
            return path
    return ""
