"""The optional compiled path: numba's ``njit`` for the model math, with a disk cache per user.

The hot functions of the model (the vessel's RK4 step in :mod:`plant_fmu.kernels`, the step
kernels of the control laws in :mod:`controller_fmu`) are plain Python written in the subset that
numba compiles: floats, tuples, NamedTuples, ``math``.  :func:`jit` compiles such a function with
numba when numba can be imported, and returns it unchanged otherwise, so that

* the FMUs need nothing beyond numpy (a host without numba runs the pure-Python code);
* the compiled and the pure-Python path are the same source and give the same numbers: numba is
  used without ``fastmath`` (no reassociation, no fused multiply-add) and calls the same C math
  library, so the results are bit-identical (held by ``tests/plant/test_compiled_kernels.py`` over the paper's
  cases).

The compiled path is opt-in per process: ``IQV_NUMBA=1`` in the environment before these modules
are imported turns it on (the campaign engine's workers and ``iqv-paper`` set it for themselves);
anything else, or no numba, runs the pure-Python code.  Why opt-in: starting numba costs a process
about 0.5 s with a warm cache and 3 s with a cold one (importing numba 0.65 s; the first compiled
call imports scipy.linalg for numba's BLAS check), while the compiled math saves about 70 us per
0.05 s step of the FMU loop, so a single 80 s run (1600 steps, 0.1 s saved) comes out slower and
the compiled path pays only from about 7,000 steps in one process.  :data:`ENABLED` and
:data:`REASON` say which path this process uses.

The disk cache
--------------
numba's own cache (``cache=True``) is keyed on the source file's path and modification time.  An
FMU unzips its private copy of these packages into a new temporary folder for every instance
(``resources/iqvlib_<hash>/``), so that cache would never hit.  Here every compiled function gets
a cache entry keyed on *what* it compiles instead: its module name (``iqvlib_<hash>.plant_fmu.
kernels`` inside an FMU, so each FMU build has its own entries), its code objects and the code,
NamedTuple fields and constants of the globals it uses, followed recursively through the other
compiled functions it calls.  The entry lives in :func:`cache_dir` (``$IQV_NUMBA_CACHE_DIR``, else
``$XDG_CACHE_HOME/iqv-cosim/numba``, else ``~/.cache/iqv-cosim/numba``), one sub-folder per key;
folders of code that no longer exists are never read again and can be deleted at any time.  A
second process (a second FMU instance, the next run) loads the machine code from there instead of
compiling it again.  If the folder cannot be written, functions are compiled in memory only.

The cache hooks into numba's ``numba.core.caching`` classes (``FunctionCache`` with our own
locator); if a numba release renames them, functions are still compiled, just not cached.
"""

from __future__ import annotations

import hashlib
import os
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])
T = TypeVar("T")


def _import_numba() -> tuple[Any, str]:
    if os.environ.get("IQV_NUMBA", "") != "1":
        return None, "IQV_NUMBA is not 1"
    try:
        import numba
    except Exception as exc:  # noqa: BLE001  (ImportError, or a numba built for another numpy)
        return None, f"numba is not importable ({type(exc).__name__}: {exc})"
    return numba, ""


#: why the pure-Python path is used ("" when :data:`ENABLED`)
_numba, REASON = _import_numba()
#: True when the model math runs compiled by numba in this process
ENABLED: bool = _numba is not None


def cache_dir() -> Path:
    """Where compiled functions are cached: ``$IQV_NUMBA_CACHE_DIR``, ``$XDG_CACHE_HOME/iqv-cosim/numba``
    or ``~/.cache/iqv-cosim/numba``."""
    env = os.environ.get("IQV_NUMBA_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "iqv-cosim" / "numba"


def python_of(fn: Callable[..., Any]) -> Callable[..., Any]:
    """The pure-Python function behind ``fn`` (``fn`` itself on the pure-Python path)."""
    return getattr(fn, "py_func", fn)


def kernel_constants(constants: tuple[Any, ...]) -> Any:
    """The numbers of a NamedTuple of constants as kernels take them (first argument ``c``).

    Compiled: a read-only float64 array (numba passes an array faster than a long tuple, and much
    faster than a NamedTuple or a record).  Pure Python: a tuple of floats (plain floats come out).
    Booleans become 1.0/0.0 either way; kernels read ``c`` by field name through :func:`field_index`.
    """
    values = tuple(float(v) for v in constants)
    if not ENABLED:
        return values
    import numpy as np

    arr = np.array(values, dtype=np.float64)
    arr.flags.writeable = False
    return arr


def field_index(fields: Callable[..., T]) -> T:
    """The names kernels read their constants by: an instance of the NamedTuple class ``fields`` in
    which every field holds its own position.

    A kernel takes the numbers of its constants as ``c`` (:func:`kernel_constants`) and reads them
    as ``c[CI.name]`` with ``CI = field_index(Constants)``: by name, so no kernel depends on the order
    of the fields.  numba freezes the global ``CI`` (a tuple of integers) at compile time, so the index
    is a constant in the machine code; the C translation of the kernels
    (``orchestrator/build/translate.py``) does the same.
    """
    return fields._make(range(len(fields._fields)))  # type: ignore[attr-defined]


def is_compiled(fn: Any) -> bool:
    """Whether ``fn`` is a function compiled by :func:`jit`."""
    return getattr(fn, "_iqv_jit", False)


# -- cache key ---------------------------------------------------------------------------------

def _code_digest(code: types.CodeType, h: Any, names: set[str]) -> None:
    """Feed what a code object computes (not its file name or line numbers) and its nested code to ``h``."""
    for part in (code.co_code, getattr(code, "co_exceptiontable", b"")):
        h.update(part)
    h.update(repr((code.co_argcount, code.co_kwonlyargcount, code.co_flags, code.co_names, code.co_varnames,
                   code.co_freevars, code.co_cellvars)).encode())
    names.update(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            _code_digest(const, h, names)
        else:
            h.update(repr(const).encode())


def _value_digest(value: Any, h: Any, seen: set[int]) -> None:
    """What numba freezes of a global value at compile time."""
    if isinstance(value, (bool, int, float, complex, str, bytes, type(None))) or (
            isinstance(value, tuple) and all(isinstance(v, (bool, int, float, str)) for v in value)):
        h.update(repr(value).encode())
    elif isinstance(value, types.ModuleType):
        h.update(value.__name__.encode())
    elif is_compiled(value) or isinstance(value, types.FunctionType):
        _function_digest(python_of(value), h, seen)
    elif isinstance(value, type):
        h.update(f"{value.__module__}.{value.__qualname__}{getattr(value, '_fields', '')}".encode())
    elif hasattr(value, "tobytes") and hasattr(value, "dtype"):   # a global array: frozen into the code
        h.update(f"{value.dtype}{getattr(value, 'shape', '')}".encode())
        h.update(value.tobytes())
    else:  # e.g. a builtin (math.cos): its name is what numba resolves
        h.update(repr(getattr(value, "__qualname__", type(value).__qualname__)).encode())


def _function_digest(fn: Any, h: Any, seen: set[int]) -> None:
    # fn: a plain Python function (types.FunctionType), as python_of returns it for a compiled one
    if id(fn) in seen:
        return
    seen.add(id(fn))
    h.update(f"{fn.__module__}.{fn.__qualname__}".encode())
    names: set[str] = set()
    _code_digest(fn.__code__, h, names)
    for name in sorted(names):
        if name in fn.__globals__:
            h.update(name.encode())
            _value_digest(fn.__globals__[name], h, seen)
    for cell in fn.__closure__ or ():
        _value_digest(cell.cell_contents, h, seen)


def cache_key(fn: Callable[..., Any]) -> str:
    """The digest a compiled function is cached under (see the module docstring)."""
    h = hashlib.sha256()
    _function_digest(python_of(fn), h, set())
    return h.hexdigest()[:24]


# -- numba cache plumbing ------------------------------------------------------------------------

def _cache_classes() -> tuple[Any, Any] | None:
    """(FunctionCache subclass, NullCache) wired to our locator, or None if numba's internals differ."""
    try:
        from numba.core import caching
    except ImportError:
        return None
    base_locator = getattr(caching, "_CacheLocator", None) or getattr(caching, "CacheLocator", None)
    impl = getattr(caching, "CompileResultCacheImpl", None)
    function_cache = getattr(caching, "FunctionCache", None)
    null_cache = getattr(caching, "NullCache", None)
    if None in (base_locator, impl, function_cache, null_cache):
        return None

    class KeyedLocator(base_locator):  # type: ignore[misc, valid-type]
        """Cache files in ``cache_dir()/<key>``; fresh as long as the key is the same."""

        def __init__(self, py_func: Any, py_file: str) -> None:
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._key = cache_key(py_func)
            self._path = str(cache_dir() / self._key)

        def get_cache_path(self) -> str:
            return self._path

        def get_source_stamp(self) -> str:
            return self._key

        def get_disambiguator(self) -> str:
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            self = cls(py_func, py_file)
            try:
                self.ensure_cache_path()
            except OSError:
                return None
            return self

    class KeyedImpl(impl):  # type: ignore[misc, valid-type]
        _locator_classes = [KeyedLocator]

    class KeyedFunctionCache(function_cache):  # type: ignore[misc, valid-type]
        _impl_class = KeyedImpl

    return KeyedFunctionCache, null_cache


class _LazyCache:
    """numba's cache for one function, made at its first compilation (when every global it uses exists)."""

    def __init__(self, py_func: Any, classes: tuple[Any, Any]) -> None:
        self._py_func = py_func
        self._classes = classes
        self._cache: Any = None

    def _get(self) -> Any:
        if self._cache is None:
            keyed, null = self._classes
            try:
                self._cache = keyed(self._py_func)
            except Exception:  # noqa: BLE001  (no writable cache folder: compile in memory only)
                self._cache = null()
        return self._cache

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        return self._get().load_overload(sig, target_context)

    def save_overload(self, sig: Any, data: Any) -> None:
        self._get().save_overload(sig, data)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._get(), name)


_CACHE_CLASSES = _cache_classes() if ENABLED else None


def jit(fn: F) -> F:
    """``fn`` compiled by numba (nopython, no fastmath, disk-cached), or ``fn`` itself without numba."""
    if not ENABLED:
        return fn
    dispatcher = _numba.njit(fn)
    if _CACHE_CLASSES is not None:
        dispatcher._cache = _LazyCache(dispatcher.py_func, _CACHE_CLASSES)
    dispatcher._iqv_jit = True
    return dispatcher


def specialise(template: Callable[..., Any], compiled: bool = True, **bindings: Any) -> Callable[..., Any]:
    """A copy of ``template`` in which some global names are bound to other objects.

    This is how one function is compiled for several kernels (e.g. the in-process closed loop for
    each control law): numba resolves globals at compile time, so each binding gives its own
    machine code, cached under its own key.  ``compiled=False`` (or no numba) gives the pure-Python
    copy, for bindings numba cannot compile (a Python object's method).
    """
    py = python_of(template)
    scope = dict(py.__globals__)
    scope.update(bindings)
    fn = types.FunctionType(py.__code__, scope, py.__name__, py.__defaults__, py.__closure__)
    fn.__qualname__ = py.__qualname__
    fn.__module__ = py.__module__
    fn.__doc__ = py.__doc__
    return jit(fn) if compiled else fn
