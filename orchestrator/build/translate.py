"""Python of the compiled-path subset into C99, by partial evaluation: the native FMUs' model code.

The native FMUs (``orchestrator/build/native_twins.py``) run the *same* Python that the PythonFMU FMUs run:
the slave methods (``rebuild``, ``start``, ``compute_outputs``, ``advance``), the law classes they
construct and the kernels those call.  This module reads that Python (``ast`` of the functions'
sources) and writes C for it.  It is a partial evaluator: everything that is fixed when the FMU is
built is evaluated here, in Python, and only what depends on the FMU's variables becomes C.

*Static* values (known at build time): numbers and strings in the source, module globals (names
tuples such as ``DRAG_NAMES``, the index ``CI`` of a law's constants), classes and functions, the
law's declarations (``GAINS``, ``OPTIONS``, ...), the vehicle data the FMU was built with.  A loop
over a static tuple is unrolled, a comprehension over one becomes the values it makes, ``if`` on a
static test keeps one branch, ``getattr(p, "m11")`` is resolved, ``isinstance`` is decided.

*Dynamic* values (C): the FMU's variables (parameters, inputs, outputs), the hidden state, and
everything computed from them: floats (``double``), integers (``long long``) and booleans (``int``).
Tuples, NamedTuples, dicts with static keys and dataclass instances are aggregates of such values;
they cross C function boundaries flattened into scalar parameters and returned as structs.
Objects (the slave, a law instance, the vessel dynamics) live in the FMU's instance data: their
dynamic attributes get slots there (``inst->sf[k]``, ``inst->si[k]``).

Each Python function called with dynamic arguments becomes one ``static`` C function per
combination of argument shapes (its static arguments baked in).  The arithmetic is written
operation for operation as in the source, fully parenthesised, so that with ``-ffp-contract=off``
(no fused multiply-add) and the same C math library the C rounds exactly like CPython (and numba):

* ``a % b`` on floats is CPython's ``float_rem`` (sign of the divisor), ``min``/``max`` keep Python's
  comparison order, ``abs`` is ``fabs``, ``math.*`` are libm's functions, integer ``/`` converts first;
* literals are written as the shortest decimal that reads back to the same double (``repr``).

What is *not* Python: a failing ``math`` call returns NaN instead of raising (kernels guard their
divisions; the slaves check every result for finiteness), and ``except`` clauses catch every
exception raised inside their ``try`` (our slaves list the only two classes their code raises).

Unsupported constructs (``while`` over a static value, ``try`` with ``finally``, strings at run time
except in messages, a static value that differs between the branches of a dynamic ``if``, ...) stop
the translation with :class:`TranslationError` naming the file and line.
"""

from __future__ import annotations

import ast
import builtins
import dataclasses
import inspect
import itertools
import math
import textwrap
import types
from collections.abc import Callable, Iterable, Sequence
from typing import Any

# ------------------------------------------------------------------------------------------------
# values
# ------------------------------------------------------------------------------------------------

#: C types of the scalar kinds: F float, I int, B bool, A read-only array of doubles (kernel constants)
CTYPE = {"F": "double", "I": "long long", "B": "int", "A": "const double *"}


class TranslationError(Exception):
    """The Python cannot be translated; the message names the source line."""


class Retry(Exception):
    """An object's attribute was given values of two shapes: translate again with it widened (see Translator)."""


class Value:
    """A value during translation (see the subclasses)."""


@dataclasses.dataclass(frozen=True, eq=False)
class Static(Value):
    """A value known at build time."""

    value: Any


@dataclasses.dataclass(frozen=True, eq=False)
class Dyn(Value):
    """A C expression of scalar kind ``ty`` (F, I, B) or a constants array (A)."""

    expr: str
    ty: str
    n: int = 0          #: A: the number of elements


@dataclasses.dataclass(eq=False)
class Tup(Value):
    """A tuple of values; ``cls`` is its NamedTuple class (None for a plain tuple)."""

    items: tuple[Value, ...]
    cls: type | None = None


@dataclasses.dataclass(eq=False)
class Dct(Value):
    """A dict with static keys (mutable at build time only)."""

    items: dict[Any, Value]


@dataclasses.dataclass(eq=False)
class DataObj(Value):
    """An instance of a (frozen) dataclass: static class, field values."""

    cls: type
    fields: dict[str, Value]


@dataclasses.dataclass(eq=False)
class Opt(Value):
    """Either None (``flag`` true) or ``payload``: the result of a function that returns None on one path."""

    flag: Value
    payload: Value


@dataclasses.dataclass(eq=False)
class Msg(Value):
    """A message built at run time (an f-string): printf format, its C arguments, the lines that prepare them."""

    fmt: str
    args: tuple[str, ...]
    prep: tuple[str, ...] = ()


@dataclasses.dataclass(eq=False)
class Exc(Value):
    """An exception instance (only raised, or read with ``str``)."""

    cls: type
    msg: Msg


@dataclasses.dataclass(eq=False)
class Bound(Value):
    """A method bound to a value."""

    fn: Any
    self_value: Value


@dataclasses.dataclass(eq=False)
class Closure(Value):
    """A function defined inside a translated function (its free variables read at call time)."""

    node: ast.FunctionDef
    owner: Ctx
    key: int


class Obj(Value):
    """An object that lives in the FMU's instance data (the slave, a law, the vessel dynamics)."""

    def getattr(self, tr: Translator, ctx: Ctx, name: str) -> Value:
        raise TranslationError(f"{self!r} has no attribute {name!r}")

    def setattr(self, tr: Translator, ctx: Ctx, name: str, value: Value) -> None:
        raise TranslationError(f"cannot set {name!r} on {self!r}")


def static_of(v: Value) -> Any:
    """The build-time value of ``v``, or raise if it is not static."""
    if isinstance(v, Static):
        return v.value
    if isinstance(v, Tup) and all(isinstance(i, Static) for i in v.items):
        items = tuple(static_of(i) for i in v.items)
        return v.cls._make(items) if v.cls is not None else items  # type: ignore[attr-defined]  # a NamedTuple
    raise TranslationError(f"a value known at build time is needed here, not {describe(v)}")


def is_static(v: Value) -> bool:
    try:
        static_of(v)
        return True
    except TranslationError:
        return False


def describe(v: Value) -> str:
    if isinstance(v, Dyn):
        return f"a run-time {'float int bool array'.split()['FIBA'.index(v.ty)]} ({v.expr})"
    if isinstance(v, Static):
        return f"the constant {v.value!r:.60}"
    return type(v).__name__


def kind_of_static(x: Any) -> str | None:
    """F, I or B for a Python number (None otherwise)."""
    if isinstance(x, bool):
        return "B"
    if isinstance(x, int):
        return "I"
    if isinstance(x, float):
        return "F"
    return None


def c_literal(x: Any, ty: str | None = None) -> str:
    """A C literal for a Python number, as type ``ty`` (default its own)."""
    ty = ty or kind_of_static(x)
    if ty == "F":
        f = float(x)
        if math.isnan(f):
            return "NAN"
        if math.isinf(f):
            return "INFINITY" if f > 0 else "(-INFINITY)"
        s = repr(f)
        if "." not in s and "e" not in s:
            s += ".0"
        return f"({s})" if s.startswith("-") else s
    if ty == "I":
        return f"({int(x)}LL)" if int(x) < 0 else f"{int(x)}LL"
    if ty == "B":
        return "1" if x else "0"
    raise TranslationError(f"no C literal for {x!r}")


def as_dyn(v: Value) -> Dyn:
    """A scalar value as a C expression (statics become literals)."""
    if isinstance(v, Dyn):
        return v
    if isinstance(v, Static):
        k = kind_of_static(v.value)
        if k is not None:
            return Dyn(c_literal(v.value), k)
    raise TranslationError(f"a number is needed here, not {describe(v)}")


def convert(expr: str, src: str, dst: str) -> str:
    """C expression of kind ``src`` converted to kind ``dst`` as Python would (bool -> int -> float)."""
    if src == dst:
        return expr
    if dst == "F":
        return f"((double){expr})"
    if dst == "I":
        return f"((long long){expr})"
    if dst == "B":
        return f"({expr} != 0)"
    raise TranslationError(f"cannot convert a {src} to a {dst}")


def unify_kinds(a: str, b: str) -> str:
    if a == b:
        return a
    order = "BIF"
    if a in order and b in order:
        return order[max(order.index(a), order.index(b))]
    raise TranslationError(f"values of kinds {a} and {b} cannot be merged")


# ------------------------------------------------------------------------------------------------
# shapes: how a value crosses a C function boundary
# ------------------------------------------------------------------------------------------------

def shape_of(v: Value) -> Any:
    """A hashable description of ``v``'s structure: its kinds and its static parts."""
    if isinstance(v, Dyn):
        return ("D", v.ty, v.n)
    if isinstance(v, Static):
        x = v.value
        k = kind_of_static(x)
        if k is not None or isinstance(x, (str, type(None))):
            return ("S", type(x).__name__, repr(x))
        if isinstance(x, tuple) and all(kind_of_static(i) or isinstance(i, str) for i in x):
            return ("S", type(x).__qualname__, repr(x))
        return ("S", "id", id(x))
    if isinstance(v, Tup):
        return ("T", id(v.cls) if v.cls else None, tuple(shape_of(i) for i in v.items))
    if isinstance(v, Dct):
        return ("M", tuple((k, shape_of(i)) for k, i in v.items.items()))
    if isinstance(v, DataObj):
        return ("O", id(v.cls), tuple((k, shape_of(i)) for k, i in v.fields.items()))
    if isinstance(v, Opt):
        return ("?", shape_of(v.flag), shape_of(v.payload))
    if isinstance(v, (Obj, Closure)):
        return ("X", id(v))
    if isinstance(v, Bound):
        return ("B", id(v.fn), shape_of(v.self_value))
    raise TranslationError(f"{describe(v)} cannot be passed to a function")


def leaves(v: Value) -> list[Dyn]:
    """The dynamic scalars of ``v`` in a fixed order (what is passed as C arguments)."""
    if isinstance(v, Dyn):
        return [v]
    if isinstance(v, Tup):
        return [x for i in v.items for x in leaves(i)]
    if isinstance(v, Dct):
        return [x for i in v.items.values() for x in leaves(i)]
    if isinstance(v, DataObj):
        return [x for i in v.fields.values() for x in leaves(i)]
    if isinstance(v, Opt):
        return leaves(v.flag) + leaves(v.payload)
    if isinstance(v, Bound):
        return leaves(v.self_value)
    return []


def rebuild(v: Value, exprs: Iterable[str]) -> Value:
    """``v`` with its dynamic scalars replaced by ``exprs`` (in :func:`leaves` order)."""
    it = iter(exprs)

    def go(x: Value) -> Value:
        if isinstance(x, Dyn):
            return Dyn(next(it), x.ty, x.n)
        if isinstance(x, Tup):
            return Tup(tuple(go(i) for i in x.items), x.cls)
        if isinstance(x, Dct):
            return Dct({k: go(i) for k, i in x.items.items()})
        if isinstance(x, DataObj):
            return DataObj(x.cls, {k: go(i) for k, i in x.fields.items()})
        if isinstance(x, Opt):
            return Opt(go(x.flag), go(x.payload))
        if isinstance(x, Bound):
            return Bound(x.fn, go(x.self_value))
        return x

    return go(v)


def merge_shapes(a: Value, b: Value) -> Value:
    """A value whose shape holds both ``a`` and ``b`` (returns of one function, branches of an ``if``)."""
    if isinstance(a, Static) and isinstance(b, Static):
        if type(a.value) is type(b.value) and (a.value is b.value or (is_plain(a.value) and a.value == b.value
                                                                      and repr(a.value) == repr(b.value))):
            return a
    na, nb = scalar_kind(a), scalar_kind(b)
    if na and nb:
        return Dyn("?", unify_kinds(na, nb))
    if isinstance(a, Static) and a.value is None and not (isinstance(b, Static) and b.value is None):
        return Opt(Dyn("?", "B"), b if not isinstance(b, Opt) else b.payload)
    if isinstance(b, Static) and b.value is None:
        return merge_shapes(b, a)
    if isinstance(a, Opt) and isinstance(b, Opt):
        return Opt(Dyn("?", "B"), merge_shapes(a.payload, b.payload))
    if isinstance(a, Opt):
        return Opt(Dyn("?", "B"), merge_shapes(a.payload, b))
    if isinstance(b, Opt):
        return merge_shapes(b, a)
    if isinstance(a, Tup) and isinstance(b, Tup) and len(a.items) == len(b.items):
        return Tup(tuple(merge_shapes(x, y) for x, y in zip(a.items, b.items)), a.cls if a.cls is b.cls else None)
    if isinstance(a, Dct) and isinstance(b, Dct) and list(a.items) == list(b.items):
        return Dct({k: merge_shapes(a.items[k], b.items[k]) for k in a.items})
    if isinstance(a, DataObj) and isinstance(b, DataObj) and a.cls is b.cls:
        return DataObj(a.cls, {k: merge_shapes(a.fields[k], b.fields[k]) for k in a.fields})
    if a is b:
        return a
    raise TranslationError(f"{describe(a)} and {describe(b)} cannot be merged (two branches or two returns "
                           "give values of different shapes)")


def is_plain(x: Any) -> bool:
    return isinstance(x, (bool, int, float, str, type(None))) or (
        isinstance(x, tuple) and all(is_plain(i) for i in x))


def scalar_kind(v: Value) -> str | None:
    if isinstance(v, Dyn) and v.ty != "A":
        return v.ty
    if isinstance(v, Static):
        return kind_of_static(v.value)
    return None


def cast_to(v: Value, shape: Value) -> list[str]:
    """The C expressions of ``v``'s values in the leaves of ``shape`` (a merged shape holding ``v``)."""
    if isinstance(shape, Dyn):
        d = as_dyn(v)
        if shape.ty == "A":
            return [d.expr]
        return [convert(d.expr, d.ty, shape.ty)]
    if isinstance(shape, Opt):
        if isinstance(v, Static) and v.value is None:
            return ["1"] + [zero(leaf.ty) for leaf in leaves(shape.payload)]
        payload = v.payload if isinstance(v, Opt) else v
        flag = cast_to(v.flag, shape.flag) if isinstance(v, Opt) else ["0"]
        return flag + cast_to(payload, shape.payload)
    if isinstance(shape, Tup):
        if not isinstance(v, Tup):
            raise TranslationError(f"a tuple is needed here, not {describe(v)}")
        return [e for x, s in zip(v.items, shape.items) for e in cast_to(x, s)]
    if isinstance(shape, Dct):
        return [e for k in shape.items for e in cast_to(v.items[k], shape.items[k])]  # type: ignore[attr-defined]
    if isinstance(shape, DataObj):
        return [e for k in shape.fields for e in cast_to(v.fields[k], shape.fields[k])]  # type: ignore[attr-defined]
    return []


def zero(ty: str) -> str:
    return {"F": "0.0", "I": "0LL", "B": "0", "A": "NULL"}[ty]


# ------------------------------------------------------------------------------------------------
# the function being written
# ------------------------------------------------------------------------------------------------

class Ret:
    """A ``return`` whose C text is known when every return of the function has been seen."""

    def __init__(self, value: Value | None, indent: int, raised: bool = False, where: str = "") -> None:
        self.value, self.indent, self.raised, self.where = value, indent, raised, where


@dataclasses.dataclass
class Ctx:
    """One C function being written."""

    tr: Translator
    name: str
    fn_globals: dict[str, Any]
    closure: dict[str, Any]
    filename: str
    line_offset: int
    env: dict[str, Value] = dataclasses.field(default_factory=dict)
    lines: list[Any] = dataclasses.field(default_factory=list)
    decls: dict[str, str] = dataclasses.field(default_factory=dict)
    var_of: dict[tuple[str, str], str] = dataclasses.field(default_factory=dict)
    indent: int = 1
    dynamic: int = 0          #: depth of dynamic control flow (ifs, loops) around the current statement
    loops: int = 0            #: depth of C loops (break/continue allowed)
    forced: set[str] = dataclasses.field(default_factory=set)   #: names that must live in C variables
    returns: list[Ret] = dataclasses.field(default_factory=list)
    may_raise: bool = False
    handlers: list[str] = dataclasses.field(default_factory=list)   #: labels of the enclosing try blocks
    counter: itertools.count = dataclasses.field(default_factory=itertools.count)
    line: int = 0

    def emit(self, text: str) -> None:
        self.lines.append("    " * self.indent + text)

    def where(self) -> str:
        return f"{self.filename}:{self.line_offset + self.line}"

    def tmp(self, ty: str, hint: str = "t") -> str:
        name = f"_{hint}{next(self.counter)}"
        self.decls[name] = CTYPE[ty]
        return name

    def var(self, name: str, ty: str) -> str:
        """The C variable of Python local ``name`` as kind ``ty``."""
        key = (name, ty)
        if key not in self.var_of:
            base = "v_" + name.replace(".", "_")
            cname = base if base not in self.decls else f"{base}_{ty}{next(self.counter)}"
            self.var_of[key] = cname
            self.decls[cname] = CTYPE[ty]
        return self.var_of[key]


# ------------------------------------------------------------------------------------------------
# the translator
# ------------------------------------------------------------------------------------------------

MATH_FUNCTIONS = {
    "cos": 1, "sin": 1, "tan": 1, "acos": 1, "asin": 1, "atan": 1, "atan2": 2, "sqrt": 1, "tanh": 1,
    "sinh": 1, "cosh": 1, "exp": 1, "log": 1, "log10": 1, "fabs": 1, "hypot": 2, "copysign": 2, "fmod": 2,
}
MATH_PREDICATES = {"isfinite": "isfinite", "isnan": "isnan", "isinf": "isinf"}
BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Mod: "%", ast.FloorDiv: "//"}
CMPOPS = {ast.Eq: "==", ast.NotEq: "!=", ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">="}
PY_CMP = {"==": lambda a, b: a == b, "!=": lambda a, b: a != b, "<": lambda a, b: a < b,
          "<=": lambda a, b: a <= b, ">": lambda a, b: a > b, ">=": lambda a, b: a >= b}


@dataclasses.dataclass
class CFunction:
    name: str
    ret: Value | None          #: merged shape of the returns (None: void)
    code: str = ""
    may_raise: bool = False
    params: tuple[str, ...] = ()


class Translator:
    """Translates functions into one C translation unit (see the module docstring).

    ``inst_type`` is the C type of the FMU's instance data, passed to every generated function as ``inst``.
    """

    def __init__(self, inst_type: str = "ModelData", prefix: str = "k",
                 widen: dict[tuple[str, str], Value] | None = None,
                 object_attrs: set[tuple[str, str]] | None = None) -> None:
        #: (class, attribute) that hold an object (a law, the dynamics): None assigned to them is ignored
        #: (the slave sets them to None after a failure; the failure latch keeps the object from use)
        self.object_attrs = object_attrs if object_attrs is not None else set()
        #: (class, attribute) -> the shape of every value the attribute takes (found by a first pass that
        #: raised Retry): such attributes live in slots of that shape from the start
        self.widen = widen if widen is not None else {}
        #: (slots, value): what widened attributes of the slave hold before any code ran
        self.initials: list[tuple[Value, Value]] = []
        self.inst_type = inst_type
        self.prefix = prefix
        self.functions: dict[Any, CFunction] = {}
        self.order: list[Any] = []
        self.structs: dict[tuple[str, ...], str] = {}
        self.in_progress: set[Any] = set()
        self.n_sf = 0   #: double slots of objects in the instance data
        self.n_si = 0   #: integer slots
        self.names: set[str] = set()
        self.closure_ids = itertools.count()

    @staticmethod
    def widen_shape(dest: Value) -> Value:
        return shape_value(dest)

    # -- slots and structs ---------------------------------------------------------------------
    def slot(self, ty: str) -> str:
        if ty == "F":
            self.n_sf += 1
            return f"inst->sf[{self.n_sf - 1}]"
        if ty in ("I", "B"):
            self.n_si += 1
            return f"inst->si[{self.n_si - 1}]"
        raise TranslationError("an array cannot be kept in an object's attribute")

    def struct(self, kinds: Sequence[str]) -> str:
        key = tuple(kinds)
        if key not in self.structs:
            self.structs[key] = f"R{len(self.structs)}"
        return self.structs[key]

    def unique(self, base: str) -> str:
        base = "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in base)
        name, k = base, 1
        while name in self.names:
            k += 1
            name = f"{base}_{k}"
        self.names.add(name)
        return name

    # -- the C text ----------------------------------------------------------------------------
    def c_code(self) -> str:
        """Struct typedefs, prototypes and bodies of every function translated so far."""
        out = ["/* translated by orchestrator/build/translate.py: Python's operations, one for one */",
               "#pragma GCC diagnostic ignored \"-Wunused-but-set-variable\"  /* fields of a result not used */",
               "#pragma GCC diagnostic ignored \"-Wtautological-compare\"  /* int(v) == v of an int: Python's check */"]
        for kinds, name in self.structs.items():
            fields = " ".join(f"{CTYPE[k]} v{i};" for i, k in enumerate(kinds))
            out.append(f"typedef struct {{ {fields} }} {name};")
        out.append("")
        for key in self.order:
            f = self.functions[key]
            out.append(f"static {self.ret_ctype(f.ret)} {f.name}({', '.join(f.params)});")
        out.append("")
        out += [self.functions[key].code for key in self.order]
        return "\n".join(out)

    def ret_ctype(self, shape: Value | None) -> str:
        if shape is None:
            return "void"
        ls = leaves(shape)
        if isinstance(shape, Dyn):
            return CTYPE[shape.ty]
        if not ls:
            return "void"
        return self.struct([x.ty for x in ls])

    # -- entry points ----------------------------------------------------------------------------
    def entry(self, name: str, fn: Any, bindings: dict[str, Value],
              cparams: Sequence[tuple[str, str]] = ()) -> CFunction:
        """Translate ``fn`` as the C function ``name(inst, cparams...)`` with its parameters bound to values."""
        pyfn = self.python_function(fn)
        node, filename, offset = self.parse(pyfn)
        ctx = Ctx(self, name, pyfn.__globals__, closure_vars(pyfn), filename, offset)
        params = [f"{self.inst_type} *inst"] + [f"{CTYPE[ty]} {cname}" for cname, ty in cparams]
        for pname, value in bindings.items():
            ctx.env[pname] = value
        f = CFunction(self.unique(name), None, params=tuple(params))
        key = ("entry", name, id(pyfn))
        self.functions[key] = f
        self.order.append(key)
        self.translate_body(ctx, node, f)
        return f

    # -- functions -----------------------------------------------------------------------------
    @staticmethod
    def python_function(fn: Any) -> Any:
        fn = getattr(fn, "py_func", fn)            # a numba dispatcher: its Python function
        fn = getattr(fn, "__func__", fn)           # a staticmethod / classmethod object
        if not isinstance(fn, types.FunctionType):
            raise TranslationError(f"{fn!r} is not a Python function")
        return fn

    @staticmethod
    def parse(fn: types.FunctionType) -> tuple[ast.FunctionDef, str, int]:
        try:
            src = textwrap.dedent(inspect.getsource(fn))
        except (OSError, TypeError) as exc:
            raise TranslationError(f"no source for {fn.__qualname__}: {exc}") from None
        tree = ast.parse(src)
        node = tree.body[0]
        if not isinstance(node, ast.FunctionDef):
            raise TranslationError(f"{fn.__qualname__} is not a plain function")
        return node, inspect.getsourcefile(fn) or "?", fn.__code__.co_firstlineno - 1

    def call_python(self, ctx: Ctx, fn: Any, args: list[Value], kwargs: dict[str, Value]) -> Value:
        """A call of a Python function: a C function per argument shape, called here."""
        pyfn = self.python_function(fn)
        node, filename, offset = self.parse(pyfn)
        bound = bind_arguments(pyfn, args, kwargs)
        return self.call_node(ctx, node, pyfn.__globals__, closure_vars(pyfn), filename, offset, bound,
                              ("py", id(pyfn)), pyfn.__qualname__)

    def call_closure(self, ctx: Ctx, clo: Closure, args: list[Value], kwargs: dict[str, Value]) -> Value:
        node = clo.node
        names = [a.arg for a in node.args.args]
        if kwargs or len(args) != len(names) or node.args.defaults or node.args.vararg or node.args.kwarg:
            raise TranslationError(f"{ctx.where()}: call of the inner function {node.name} with keywords, "
                                   "defaults or a wrong number of arguments")
        bound = dict(zip(names, args))
        owner = clo.owner
        free = sorted(free_names(node) - set(bound))
        captured = {n: owner.env[n] for n in free if n in owner.env}
        bound.update(captured)
        return self.call_node(ctx, node, owner.fn_globals, owner.closure, owner.filename, owner.line_offset, bound,
                              ("closure", clo.key), f"{owner.name}_{node.name}")

    def call_node(self, ctx: Ctx, node: ast.FunctionDef, fn_globals: dict[str, Any], closure: dict[str, Any],
                  filename: str, offset: int, bound: dict[str, Value], ident: Any, qualname: str) -> Value:
        key = (ident, tuple((k, shape_of(v)) for k, v in bound.items()))
        if key in self.in_progress:
            raise TranslationError(f"{ctx.where()}: recursion ({qualname}) is not supported")
        if key not in self.functions:
            self.in_progress.add(key)
            try:
                callee = Ctx(self, qualname, fn_globals, closure, filename, offset)
                params = [f"{self.inst_type} *inst"]
                for pname, value in bound.items():
                    ls = leaves(value)
                    names = []
                    for i, leaf in enumerate(ls):
                        cname = f"a_{pname}{'_' + str(i) if len(ls) > 1 else ''}"
                        names.append(cname)
                        params.append(f"{CTYPE[leaf.ty]} {cname}")
                    callee.env[pname] = rebuild(value, names)
                f = CFunction(self.unique(f"{self.prefix}_{qualname.replace('.<locals>.', '_').replace('.', '_')}"),
                              None, params=tuple(params))
                self.translate_body(callee, node, f)
                self.functions[key] = f
                self.order.append(key)
            finally:
                self.in_progress.discard(key)
        f = self.functions[key]
        args = ["inst"] + [x.expr for v in bound.values() for x in leaves(v)]
        call = f"{f.name}({', '.join(args)})"
        result: Value
        if f.ret is None:
            ctx.emit(call + ";")
            result = Static(None)
        elif isinstance(f.ret, Dyn):
            if f.may_raise:
                t = ctx.tmp(f.ret.ty, "r")
                ctx.emit(f"{t} = {call};")
                result = Dyn(t, f.ret.ty, f.ret.n)
            else:
                result = Dyn(call, f.ret.ty, f.ret.n)
        else:
            ls = leaves(f.ret)
            if ls:
                t = f"_r{next(ctx.counter)}"
                ctx.decls[t] = self.ret_ctype(f.ret)
                ctx.emit(f"{t} = {call};")
                result = rebuild(f.ret, [f"{t}.v{i}" for i in range(len(ls))])
            else:
                ctx.emit(call + ";")
                result = f.ret
        if f.may_raise:
            self.raise_check(ctx)
        return result

    def raise_check(self, ctx: Ctx) -> None:
        ctx.may_raise = True
        if ctx.handlers:
            ctx.emit(f"if (inst->raised) goto {ctx.handlers[-1]};")
        else:
            ctx.emit("if (inst->raised)")
            ctx.lines.append(Ret(None, ctx.indent + 1, raised=True))

    def translate_body(self, ctx: Ctx, node: ast.FunctionDef, f: CFunction) -> None:
        falls_off = not self.statements(ctx, node.body)
        f.may_raise = ctx.may_raise
        values = [r.value for r in ctx.returns if not r.raised and r.value is not None]
        if falls_off and values:
            values.append(Static(None))
        shape: Value | None = None
        for v in values:
            shape = v if shape is None else merge_shapes(shape, v)
        if shape is not None and isinstance(shape, Static) and shape.value is None:
            shape = None
        f.ret = shape     # a shape without dynamic parts (the same value on every return): a void C function
        ctype = self.ret_ctype(f.ret)
        body = []
        for item in ctx.lines:
            if isinstance(item, Ret):
                body.append("    " * item.indent + self.return_text(f, item, ctype))
            else:
                body.append(item)
        if falls_off and ctype != "void":
            body.append("    " + self.return_text(f, Ret(Static(None), 1), ctype))
        decls = [f"    {t} {n};" for n, t in ctx.decls.items()]
        f.code = (f"/* {ctx.name} ({ctx.filename.rsplit('/', 2)[-2:][-1] if ctx.filename else '?'}:"
                  f"{ctx.line_offset + node.lineno}) */\n"
                  f"static {ctype} {f.name}({', '.join(f.params)})\n{{\n" + "\n".join(decls + body) + "\n}\n")
        unused = " ".join(f"(void){p.rsplit(' ', 1)[1].lstrip('*')};" for p in f.params)
        f.code = f.code.replace("{\n", "{\n    " + unused + "\n", 1)

    def return_text(self, f: CFunction, r: Ret, ctype: str) -> str:
        if ctype == "void":
            return "return;"
        shape = f.ret
        if r.raised or r.value is None or shape is None:
            if isinstance(shape, Dyn):
                return f"return {zero(shape.ty)};"
            return f"return ({ctype}){{0}};"
        exprs = cast_to(r.value, shape)
        if isinstance(shape, Dyn):
            return f"return {exprs[0]};"
        return f"return ({ctype}){{{', '.join(exprs)}}};"

    # -- statements ------------------------------------------------------------------------------
    def statements(self, ctx: Ctx, stmts: Sequence[ast.stmt]) -> bool:
        """Translate a block; True if it certainly ends in return, raise, break or continue (the rest is dead)."""
        for s in stmts:
            ctx.line = s.lineno
            try:
                ends = self.statement(ctx, s)
            except TranslationError as exc:
                if getattr(exc, "located", False):
                    raise
                located = TranslationError(f"{ctx.where()}: {exc}")
                located.located = True  # type: ignore[attr-defined]
                raise located from None
            if ends or isinstance(s, (ast.Return, ast.Raise, ast.Break, ast.Continue)):
                return True
        return False

    def statement(self, ctx: Ctx, s: ast.stmt) -> bool | None:
        if isinstance(s, ast.Expr):
            if isinstance(s.value, ast.Constant):
                return None   # docstring
            v = self.expr(ctx, s.value)
            if isinstance(v, Dyn) and "(" in v.expr:
                ctx.emit(f"(void){v.expr};")
        elif isinstance(s, ast.Assign):
            value = self.expr(ctx, s.value)
            if len(s.targets) > 1:
                value = self.materialize(ctx, value)
            for target in s.targets:
                self.assign(ctx, target, value)
        elif isinstance(s, ast.AnnAssign):
            if s.value is not None:
                self.assign(ctx, s.target, self.expr(ctx, s.value))
        elif isinstance(s, ast.AugAssign):
            cur = self.expr(ctx, load_of(s.target))
            self.assign(ctx, s.target, self.binop(ctx, type(s.op), cur, self.expr(ctx, s.value)))
        elif isinstance(s, ast.If):
            return self.if_statement(ctx, s)
        elif isinstance(s, ast.For):
            self.for_statement(ctx, s)
        elif isinstance(s, ast.While):
            self.while_statement(ctx, s)
        elif isinstance(s, ast.Return):
            value = self.expr(ctx, s.value) if s.value is not None else Static(None)
            value = self.materialize(ctx, value) if ctx.handlers else value
            ctx.returns.append(Ret(value, ctx.indent, where=ctx.where()))
            ctx.lines.append(ctx.returns[-1])
        elif isinstance(s, ast.Raise):
            self.raise_statement(ctx, s)
        elif isinstance(s, ast.Assert):   # as Python runs it without -O: if not test: raise AssertionError(msg)
            check = ast.If(test=ast.UnaryOp(op=ast.Not(), operand=s.test), orelse=[], body=[ast.Raise(
                exc=ast.Call(func=ast.Name(id="AssertionError", ctx=ast.Load()), args=[s.msg] if s.msg else [],
                             keywords=[]), cause=None)])
            return self.statement(ctx, ast.fix_missing_locations(ast.copy_location(check, s)))
        elif isinstance(s, ast.Try):
            self.try_statement(ctx, s)
        elif isinstance(s, ast.Pass):
            pass
        elif isinstance(s, ast.Break):
            if not ctx.loops:
                raise TranslationError("break outside a run-time loop")
            ctx.emit("break;")
        elif isinstance(s, ast.Continue):
            if not ctx.loops:
                raise TranslationError("continue outside a run-time loop")
            ctx.emit("continue;")
        elif isinstance(s, ast.FunctionDef):
            if s.decorator_list:
                raise TranslationError(f"inner function {s.name} with decorators")
            ctx.env[s.name] = Closure(s, ctx, next(self.closure_ids))
        else:
            raise TranslationError(f"unsupported statement {type(s).__name__}")
        return None

    # assignment --------------------------------------------------------------------------------
    def materialize(self, ctx: Ctx, v: Value) -> Value:
        """``v`` with every dynamic scalar copied into a fresh C temporary (a snapshot)."""
        def go(x: Value) -> Value:
            if isinstance(x, Dyn):
                if x.ty == "A" or is_simple(x.expr):
                    return x
                t = ctx.tmp(x.ty)
                ctx.emit(f"{t} = {x.expr};")
                return Dyn(t, x.ty, x.n)
            if isinstance(x, Tup):
                return Tup(tuple(go(i) for i in x.items), x.cls)
            if isinstance(x, Dct):
                return Dct({k: go(i) for k, i in x.items.items()})
            if isinstance(x, DataObj):
                return DataObj(x.cls, {k: go(i) for k, i in x.fields.items()})
            if isinstance(x, Opt):
                return Opt(go(x.flag), go(x.payload))
            return x
        return go(v)

    def snapshot(self, ctx: Ctx, v: Value) -> Value:
        """``v`` with every value that can still change (a C variable, the instance data) copied now."""
        def changes(x: Dyn) -> bool:
            return x.ty != "A" and (x.expr in ctx.decls or "inst->" in x.expr or not is_simple(x.expr))
        ls = leaves(v)
        exprs = []
        for x in ls:
            if changes(x):
                t = ctx.tmp(x.ty)
                ctx.emit(f"{t} = {x.expr};")
                exprs.append(t)
            else:
                exprs.append(x.expr)
        return rebuild(v, exprs)

    def assign(self, ctx: Ctx, target: ast.expr, value: Value) -> None:
        if isinstance(target, ast.Name):
            self.bind(ctx, target.id, value)
        elif isinstance(target, (ast.Tuple, ast.List)):
            items = self.unpack(ctx, value, len(target.elts))
            if len(items) > 1:
                items = [self.materialize(ctx, i) for i in items]
            for t, v in zip(target.elts, items):
                self.assign(ctx, t, v)
        elif isinstance(target, ast.Attribute):
            obj = self.expr(ctx, target.value)
            if not isinstance(obj, Obj):
                raise TranslationError(f"cannot set attribute {target.attr} on {describe(obj)}")
            obj.setattr(self, ctx, target.attr, value)
        elif isinstance(target, ast.Subscript):
            obj = self.expr(ctx, target.value)
            key = static_of(self.expr(ctx, target.slice))
            if not isinstance(obj, Dct):
                raise TranslationError(f"item assignment on {describe(obj)}")
            if ctx.dynamic and key not in obj.items:
                raise TranslationError(f"a new dict key {key!r} inside a run-time branch or loop")
            if key in obj.items and ctx.dynamic:
                self.store_into(ctx, obj.items[key], value)
            else:
                obj.items[key] = self.own(ctx, value, f"d{next(ctx.counter)}")
        else:
            raise TranslationError(f"unsupported assignment target {type(target).__name__}")

    def own(self, ctx: Ctx, value: Value, hint: str) -> Value:
        """``value`` with its dynamic scalars in C variables of its own (a new binding)."""
        def go(x: Value, path: str) -> Value:
            if isinstance(x, Dyn):
                if x.ty == "A":
                    return x
                cvar = ctx.var(path, x.ty)
                ctx.emit(f"{cvar} = {x.expr};")
                return Dyn(cvar, x.ty)
            if isinstance(x, Tup):
                return Tup(tuple(go(i, f"{path}_{k}") for k, i in enumerate(x.items)), x.cls)
            if isinstance(x, Dct):
                return Dct({k: go(i, f"{path}_{j}") for j, (k, i) in enumerate(x.items.items())})
            if isinstance(x, DataObj):
                return DataObj(x.cls, {k: go(i, f"{path}_{k}") for k, i in x.fields.items()})
            if isinstance(x, Opt):
                return Opt(go(x.flag, path + "_none"), go(x.payload, path))
            return x
        return go(self.materialize(ctx, value) if not isinstance(value, Dyn) else value, hint)

    def store_into(self, ctx: Ctx, dest: Value, value: Value) -> None:
        """Assign ``value`` into the C variables of ``dest`` (same shape)."""
        if isinstance(dest, Dyn):
            d = as_dyn(value)
            ctx.emit(f"{dest.expr} = {convert(d.expr, d.ty, dest.ty)};")
            return
        if isinstance(dest, Tup) and isinstance(value, Tup) and len(dest.items) == len(value.items):
            tup = self.materialize(ctx, value)
            assert isinstance(tup, Tup)   # materialize keeps the shape
            for a, b in zip(dest.items, tup.items):
                self.store_into(ctx, a, b)
            return
        if isinstance(dest, Dct) and isinstance(value, Dct) and list(dest.items) == list(value.items):
            dct = self.materialize(ctx, value)
            assert isinstance(dct, Dct)
            for k in dest.items:
                self.store_into(ctx, dest.items[k], dct.items[k])
            return
        if shape_of(dest) == shape_of(value):
            return
        raise TranslationError(f"{describe(value)} does not fit the variable's earlier value {describe(dest)}")

    def bind(self, ctx: Ctx, name: str, value: Value) -> None:
        old = ctx.env.get(name)
        sk = scalar_kind(value)
        if sk and (name in ctx.forced or isinstance(value, Dyn) or isinstance(old, Dyn)):
            if isinstance(old, Dyn) and old.expr == ctx.var_of.get((name, old.ty)) and \
                    unify_kinds(old.ty, sk) == old.ty:
                ty = old.ty
            else:
                ty = sk
            cvar = ctx.var(name, ty)
            d = as_dyn(value)
            ctx.emit(f"{cvar} = {convert(d.expr, d.ty, ty)};")
            ctx.env[name] = Dyn(cvar, ty)
            return
        if isinstance(value, Dyn) and value.ty == "A":
            ctx.env[name] = value
            return
        if isinstance(value, (Tup, Dct, DataObj, Opt)) and leaves(value):
            if old is not None and shape_of(old) == shape_of(value) and owned(ctx, old):
                self.store_into(ctx, old, value)
                return
            ctx.env[name] = self.own(ctx, value, name)
            return
        if name in ctx.forced and not isinstance(value, Static):
            raise TranslationError(f"{name} is assigned {describe(value)} inside a run-time loop")
        ctx.env[name] = value

    def unpack(self, ctx: Ctx, value: Value, n: int) -> list[Value]:
        if isinstance(value, Tup):
            items = list(value.items)
        elif isinstance(value, Dyn) and value.ty == "A":
            items = [Dyn(f"{value.expr}[{i}]", "F") for i in range(value.n)]
        elif isinstance(value, Static) and isinstance(value.value, (tuple, list)):
            items = [Static(x) for x in value.value]
        elif isinstance(value, Opt):
            items = self.unpack(ctx, value.payload, n)
        else:
            raise TranslationError(f"cannot unpack {describe(value)}")
        if len(items) != n:
            raise TranslationError(f"unpacking {len(items)} values into {n} names")
        return items

    # control flow --------------------------------------------------------------------------------
    def branch(self, ctx: Ctx, stmts: Sequence[ast.stmt] | None, expr: ast.expr | None = None
               ) -> tuple[list[Any], dict[str, Value], Value | None, bool]:
        """Translate one branch into its own lines; returns (lines, env after, value of expr, returns?)."""
        saved_lines, saved_env = ctx.lines, dict(ctx.env)
        ctx.lines = []
        ctx.indent += 1
        ctx.dynamic += 1
        value = None
        ends = False
        try:
            if stmts is not None:
                ends = self.statements(ctx, stmts)
            if expr is not None:
                value = self.expr(ctx, expr)
            lines, env = ctx.lines, ctx.env
        finally:
            ctx.lines, ctx.env = saved_lines, saved_env
            ctx.indent -= 1
            ctx.dynamic -= 1
        return lines, env, value, ends

    def merge_envs(self, ctx: Ctx, before: dict[str, Value], arms: list[tuple[list[Any], dict[str, Value], bool]]
                   ) -> dict[str, Value]:
        """The environment after a run-time ``if``: names that differ between the arms get C variables."""
        live = [(lines, env) for lines, env, returns in arms if not returns]
        if not live:
            return before
        out: dict[str, Value] = {}
        names = {n for _, env in live for n in env}
        for name in names:
            found = [env.get(name) for _, env in live]
            present = [v for v in found if v is not None]
            if len(present) < len(found) and all(v is present[0] for v in present):
                out[name] = present[0]      # defined on some paths only (Python would raise elsewhere)
                continue
            vals = [v if v is not None else present[0] for v in found]
            if all(v is vals[0] for v in vals):
                out[name] = vals[0]
                continue
            shape = vals[0]
            for v in vals[1:]:
                shape = merge_shapes(shape, v)
            if not leaves(shape):
                if all(shape_of(v) == shape_of(vals[0]) for v in vals):
                    out[name] = vals[0]
                    continue
                raise TranslationError(f"{name} holds different build-time values on the branches of a run-time if")
            dest = self.destination(ctx, name, shape, vals)
            for (lines, _env), v in zip(live, vals):
                if v is dest:
                    continue
                exprs = cast_to(v, shape)
                targets = [x.expr for x in leaves(dest)]
                for t, e in zip(targets, exprs):
                    if t != e:
                        lines.append("    " * (ctx.indent + 1) + f"{t} = {e};")
            out[name] = dest
        return out

    def destination(self, ctx: Ctx, name: str, shape: Value, vals: list[Value]) -> Value:
        """C variables for ``name`` after a merge: an arm's own variables if they fit, else new ones."""
        for v in vals:
            if owned(ctx, v) and shape_of(v) == shape_of(rebuild(shape, [x.expr for x in leaves(v)])) \
                    and all(a.ty == b.ty for a, b in zip(leaves(v), leaves(shape))):
                return v
        k = next(ctx.counter)
        return rebuild(shape, [ctx.var(f"{name}_m{k}_{i}", x.ty) for i, x in enumerate(leaves(shape))])

    def truth(self, ctx: Ctx, v: Value) -> Value:
        """Python's truth value of ``v`` (static if it can be decided now)."""
        if isinstance(v, Static):
            return Static(bool(v.value))
        if isinstance(v, Dyn):
            if v.ty == "B":
                return v
            if v.ty == "I":
                return Dyn(f"({v.expr} != 0)", "B")
            if v.ty == "F":
                return Dyn(f"({v.expr} != 0.0)", "B")
        if isinstance(v, Opt):
            return Dyn(f"(!{as_dyn(v.flag).expr})", "B")      # not None
        if isinstance(v, (Tup, Dct)):
            return Static(bool(v.items))
        if isinstance(v, (DataObj, Obj, Bound, Closure)):
            return Static(True)
        raise TranslationError(f"truth value of {describe(v)}")

    def not_(self, v: Value) -> Value:
        if isinstance(v, Static):
            return Static(not v.value)
        return Dyn(f"(!{v.expr})", "B")  # type: ignore[attr-defined]

    def if_statement(self, ctx: Ctx, s: ast.If) -> bool:
        test = self.truth(ctx, self.expr(ctx, s.test))
        if isinstance(test, Static):
            return self.statements(ctx, s.body if test.value else s.orelse)
        before = dict(ctx.env)
        then = self.branch(ctx, s.body)
        other = self.branch(ctx, s.orelse)
        env = self.merge_envs(ctx, before, [(then[0], then[1], then[3]), (other[0], other[1], other[3])])
        ctx.emit(f"if ({test.expr}) {{")   # type: ignore[attr-defined]
        ctx.lines += then[0]
        if other[0]:
            ctx.emit("} else {")
            ctx.lines += other[0]
        ctx.emit("}")
        ctx.env = env
        return then[3] and other[3]

    def loop_prepare(self, ctx: Ctx, body: Sequence[ast.stmt], target_names: set[str]) -> set[str]:
        """Names assigned in a run-time loop's body must live in C variables from before the loop."""
        assigned = assigned_names(body) | target_names
        for name in sorted(assigned):
            v = ctx.env.get(name)
            if v is None:
                continue
            if scalar_kind(v):
                # one C variable holds it through every iteration: the body reads what the last one wrote
                if not (isinstance(v, Dyn) and v.expr == ctx.var_of.get((name, v.ty))):
                    self.bind_forced(ctx, name, v)
            elif leaves(v) and not owned(ctx, v):
                ctx.env[name] = self.own(ctx, v, name)
        return assigned

    def bind_forced(self, ctx: Ctx, name: str, v: Value) -> None:
        saved = set(ctx.forced)
        ctx.forced.add(name)
        self.bind(ctx, name, v)
        ctx.forced = saved

    def loop_body(self, ctx: Ctx, body: Sequence[ast.stmt], assigned: set[str]) -> None:
        saved_forced = set(ctx.forced)
        ctx.forced |= assigned
        before = dict(ctx.env)
        lines, env, _, returns = self.branch_loop(ctx, body)
        # what a name holds after an iteration must be what it held before (the next iteration reads it)
        merged = self.merge_envs(ctx, before, [(lines, env, returns), ([], before, False)])
        ctx.lines += lines
        ctx.env = merged
        ctx.forced = saved_forced

    def branch_loop(self, ctx: Ctx, body: Sequence[ast.stmt]) -> tuple[list[Any], dict[str, Value], None, bool]:
        ctx.loops += 1
        try:
            lines, env, _, returns = self.branch(ctx, body)
        finally:
            ctx.loops -= 1
        return lines, env, None, False

    def for_statement(self, ctx: Ctx, s: ast.For) -> None:
        if s.orelse:
            raise TranslationError("for ... else is not supported")
        it = s.iter
        if isinstance(it, ast.Call) and isinstance(it.func, ast.Name) and it.func.id == "range" \
                and self.lookup(ctx, "range").value is range:  # type: ignore[attr-defined]
            bounds = [self.expr(ctx, a) for a in it.args]
            if all(is_static(b) for b in bounds):
                for i in range(*[static_of(b) for b in bounds]):
                    self.assign(ctx, s.target, Static(i))
                    self.statements(ctx, s.body)
                return
            if not isinstance(s.target, ast.Name):
                raise TranslationError("a run-time range loop needs one loop variable")
            start, stop, step = (Static(0), bounds[0], Static(1)) if len(bounds) == 1 else (
                bounds[0], bounds[1], bounds[2] if len(bounds) > 2 else Static(1))
            step_v = static_of(step)
            lo, hi = as_dyn(start), as_dyn(stop)
            stop_t = ctx.tmp("I")
            ctx.emit(f"{stop_t} = {convert(hi.expr, hi.ty, 'I')};")
            assigned = self.loop_prepare(ctx, s.body, {s.target.id})
            cvar = ctx.var(s.target.id, "I")
            ctx.env[s.target.id] = Dyn(cvar, "I")
            cmp = "<" if step_v > 0 else ">"
            ctx.emit(f"for ({cvar} = {convert(lo.expr, lo.ty, 'I')}; {cvar} {cmp} {stop_t}; {cvar} += {step_v}) {{")
            self.loop_body(ctx, s.body, assigned)
            ctx.emit("}")
            return
        iterable = self.iterate(ctx, self.expr(ctx, it))
        for item in iterable:
            self.assign(ctx, s.target, item)
            self.statements(ctx, s.body)

    def while_statement(self, ctx: Ctx, s: ast.While) -> None:
        if s.orelse:
            raise TranslationError("while ... else is not supported")
        assigned = self.loop_prepare(ctx, s.body, set())
        ctx.forced |= assigned
        test = self.truth(ctx, self.expr(ctx, s.test))
        if isinstance(test, Static):
            raise TranslationError("a while loop needs a run-time condition")
        ctx.emit("for (;;) {")
        ctx.indent += 1
        ctx.emit(f"if (!{test.expr}) break;")  # type: ignore[attr-defined]
        ctx.indent -= 1
        self.loop_body(ctx, s.body, assigned)
        ctx.emit("}")

    def iterate(self, ctx: Ctx, v: Value) -> list[Value]:
        """The items of a value iterated at build time (a static sequence, a tuple, a dict)."""
        if isinstance(v, Tup):
            return list(v.items)
        if isinstance(v, Dct):
            return [Static(k) for k in v.items]
        if isinstance(v, Dyn) and v.ty == "A":
            return [Dyn(f"{v.expr}[{i}]", "F") for i in range(v.n)]
        if isinstance(v, Static):
            x = v.value
            if isinstance(x, dict):
                return [Static(k) for k in x]
            try:
                return [Static(i) for i in x]
            except TypeError:
                pass
        if isinstance(v, _Items):
            return list(v.values)
        if isinstance(v, Opt):      # used where Python would have raised on None: the payload
            return self.iterate(ctx, v.payload)
        raise TranslationError(f"cannot iterate over {describe(v)} at build time")

    def raise_statement(self, ctx: Ctx, s: ast.Raise) -> None:
        if s.exc is None:
            raise TranslationError("a bare raise is not supported")
        exc = self.expr(ctx, s.exc)
        if isinstance(exc, Static) and isinstance(exc.value, type) and issubclass(exc.value, BaseException):
            exc = Exc(exc.value, Msg("", ()))
        if not isinstance(exc, Exc):
            raise TranslationError(f"raise of {describe(exc)}")
        self.emit_raise(ctx, exc)

    def emit_raise(self, ctx: Ctx, exc: Exc) -> None:
        for line in exc.msg.prep:
            ctx.emit(line)
        args = "".join(", " + a for a in exc.msg.args)
        ctx.emit(f'iqv_raise(inst, "{exc.cls.__name__}", "{c_string(exc.msg.fmt)}"{args});')
        ctx.may_raise = True
        if ctx.handlers:
            ctx.emit(f"goto {ctx.handlers[-1]};")
        else:
            ctx.lines.append(Ret(None, ctx.indent, raised=True))

    def try_statement(self, ctx: Ctx, s: ast.Try) -> None:
        if s.finalbody or s.orelse:
            raise TranslationError("try with else or finally is not supported")
        label = f"except_{next(ctx.counter)}"
        done = f"tried_{next(ctx.counter)}"
        ctx.handlers.append(label)
        before = dict(ctx.env)
        try:
            body = self.branch(ctx, s.body)
        finally:
            ctx.handlers.pop()
        if not any(f"goto {label};" in ln for ln in body[0] if isinstance(ln, str)):
            # nothing in the body can raise in C: the handlers are unreachable
            ctx.lines += [ln if not isinstance(ln, str) else ln[4:] for ln in body[0]]
            ctx.env = body[1]
            return
        if len(s.handlers) != 1:
            raise TranslationError("try with more than one except clause is not supported")
        h = s.handlers[0]
        ctx.env = dict(before)
        if h.name:
            ctx.env[h.name] = Exc(Exception, Msg("%s", ("inst->message",)))
        handler = self.branch(ctx, h.body)
        env = self.merge_envs(ctx, before, [(body[0], body[1], body[3]), (handler[0], handler[1], handler[3])])
        ctx.emit("{")
        ctx.lines += body[0]
        ctx.emit(f"    goto {done};")
        ctx.emit("}")
        ctx.emit(f"{label}:")
        ctx.emit("{")
        ctx.emit("    inst->raised = 0;")
        ctx.lines += handler[0]
        ctx.emit("}")
        ctx.emit(f"{done}:;")
        ctx.env = env

    # -- expressions -----------------------------------------------------------------------------
    def lookup(self, ctx: Ctx, name: str) -> Value:
        if name in ctx.env:
            return ctx.env[name]
        if name in ctx.closure:
            return Static(ctx.closure[name])
        if name in ctx.fn_globals:
            return Static(ctx.fn_globals[name])
        if hasattr(builtins, name):
            return Static(getattr(builtins, name))
        raise TranslationError(f"name {name!r} is not defined")

    def expr(self, ctx: Ctx, e: ast.expr) -> Value:
        if isinstance(e, ast.Constant):
            return Static(e.value)
        if isinstance(e, ast.Name):
            return self.lookup(ctx, e.id)
        if isinstance(e, ast.Attribute):
            return self.attribute(ctx, self.expr(ctx, e.value), e.attr)
        if isinstance(e, ast.Subscript):
            return self.subscript(ctx, self.expr(ctx, e.value), e.slice)
        if isinstance(e, ast.BinOp):
            return self.binop(ctx, type(e.op), self.expr(ctx, e.left), self.expr(ctx, e.right))
        if isinstance(e, ast.UnaryOp):
            return self.unaryop(ctx, e)
        if isinstance(e, ast.BoolOp):
            return self.boolop(ctx, e)
        if isinstance(e, ast.Compare):
            return self.compare(ctx, e)
        if isinstance(e, ast.IfExp):
            return self.ifexp(ctx, e)
        if isinstance(e, ast.Call):
            return self.call(ctx, e)
        if isinstance(e, (ast.Tuple, ast.List)):
            items: list[Value] = []
            for elt in e.elts:
                if isinstance(elt, ast.Starred):
                    items += self.iterate(ctx, self.expr(ctx, elt.value))
                else:
                    items.append(self.expr(ctx, elt))
            return Tup(tuple(items))
        if isinstance(e, ast.Dict):
            out: dict[Any, Value] = {}
            for k, v in zip(e.keys, e.values):
                if k is None:
                    out.update(self.as_mapping(ctx, self.expr(ctx, v)))
                else:
                    out[static_of(self.expr(ctx, k))] = self.expr(ctx, v)
            return Dct(out)
        if isinstance(e, (ast.GeneratorExp, ast.ListComp, ast.SetComp)):
            vals = self.comprehension(ctx, e.generators, lambda: [self.expr(ctx, e.elt)])
            if isinstance(e, ast.SetComp):
                return Static({static_of(v) for v in vals})
            return Tup(tuple(vals))
        if isinstance(e, ast.DictComp):
            pairs = self.comprehension(ctx, e.generators, lambda: [(static_of(self.expr(ctx, e.key)),
                                                                     self.expr(ctx, e.value))])
            return Dct(dict(pairs))
        if isinstance(e, ast.JoinedStr):
            return self.fstring(ctx, e)
        raise TranslationError(f"unsupported expression {type(e).__name__}")

    def comprehension(self, ctx: Ctx, gens: list[ast.comprehension], make: Callable[[], list[Any]]) -> list[Any]:
        saved = dict(ctx.env)
        out: list[Any] = []

        def level(i: int) -> None:
            if i == len(gens):
                # each value made now: the loop variable's C variable is reassigned for the next one
                out.extend(self.snapshot(ctx, v) if isinstance(v, Value) else
                           (v[0], self.snapshot(ctx, v[1])) for v in make())
                return
            g = gens[i]
            for item in self.iterate(ctx, self.expr(ctx, g.iter)):
                self.assign(ctx, g.target, item)
                if all(static_of(self.truth(ctx, self.expr(ctx, c))) for c in g.ifs):
                    level(i + 1)
        try:
            level(0)
        finally:
            ctx.env = saved
        return out

    def as_mapping(self, ctx: Ctx, v: Value) -> dict[Any, Value]:
        if isinstance(v, Dct):
            return dict(v.items)
        if isinstance(v, Static) and isinstance(v.value, dict):
            return {k: Static(x) for k, x in v.value.items()}
        if isinstance(v, DataObj):
            return dict(v.fields)
        raise TranslationError(f"** of {describe(v)}")

    # attributes and items
    def attribute(self, ctx: Ctx, obj: Value, name: str) -> Value:
        if isinstance(obj, Obj):
            return obj.getattr(self, ctx, name)
        if isinstance(obj, Tup) and obj.cls is not None:
            fields = obj.cls._fields  # type: ignore[attr-defined]
            if name in fields:
                return obj.items[fields.index(name)]
            if name in ("_make", "_asdict"):
                return Bound(name, obj)
            if name == "_fields":
                return Static(fields)
        if isinstance(obj, DataObj):
            if name in obj.fields:
                return obj.fields[name]
            attr = inspect.getattr_static(obj.cls, name)
            if isinstance(attr, types.FunctionType):
                return Bound(attr, obj)
            return Static(getattr(obj.cls, name))
        if isinstance(obj, Dct) and name in ("items", "keys", "values", "get"):
            return Bound(name, obj)
        if isinstance(obj, Exc):
            raise TranslationError("attributes of an exception are not supported")
        if isinstance(obj, Static):
            x = obj.value
            if isinstance(x, type) and issubclass(x, tuple) and hasattr(x, "_fields") and name == "_make":
                return Bound(name, obj)
            if isinstance(x, dict) and name in ("items", "keys", "values", "get"):
                return Static(getattr(x, name))
            if dataclasses.is_dataclass(x) and not isinstance(x, type):
                attr = inspect.getattr_static(type(x), name, None)
                if isinstance(attr, types.FunctionType):
                    return Bound(attr, obj)
            try:
                return Static(getattr(x, name))
            except AttributeError:
                raise TranslationError(f"{x!r:.60} has no attribute {name!r}") from None
        raise TranslationError(f"attribute {name!r} of {describe(obj)}")

    def subscript(self, ctx: Ctx, obj: Value, index: ast.expr) -> Value:
        if isinstance(index, ast.Slice):
            parts = [static_of(self.expr(ctx, p)) if p is not None else None
                     for p in (index.lower, index.upper, index.step)]
            if isinstance(obj, Tup):
                return Tup(obj.items[slice(*parts)])
            return Static(static_of(obj)[slice(*parts)])
        key_v = self.expr(ctx, index)
        if isinstance(obj, Dyn) and obj.ty == "A":
            i = static_of(key_v)
            if not isinstance(i, int) or not -obj.n <= i < obj.n:
                raise TranslationError(f"index {i!r} of an array of {obj.n}")
            return Dyn(f"{obj.expr}[{i % obj.n}]", "F")
        if isinstance(obj, Tup):
            i = static_of(key_v)
            return obj.items[i]
        if isinstance(obj, Dct):
            key = static_of(key_v)
            if key not in obj.items:
                raise TranslationError(f"KeyError {key!r}")
            return obj.items[key]
        if isinstance(obj, Obj) and hasattr(obj, "getitem"):
            return obj.getitem(self, ctx, static_of(key_v))
        if isinstance(obj, Static):
            if is_static(key_v):
                return Static(obj.value[static_of(key_v)])
            raise TranslationError("a build-time sequence indexed by a run-time value")
        raise TranslationError(f"item of {describe(obj)}")

    # arithmetic
    def binop(self, ctx: Ctx, op: type, a: Value, b: Value) -> Value:
        if op not in BINOPS:
            raise TranslationError(f"operator {op.__name__} is not supported")
        sym = BINOPS[op]
        if is_static(a) and is_static(b):
            x, y = static_of(a), static_of(b)
            return Static({"+": lambda: x + y, "-": lambda: x - y, "*": lambda: x * y, "/": lambda: x / y,
                           "%": lambda: x % y, "//": lambda: x // y}[sym]())
        if isinstance(a, Tup) and isinstance(b, Tup) and sym == "+":
            return Tup(a.items + b.items)
        if isinstance(a, Tup) and sym == "*" and is_static(b):
            return Tup(a.items * static_of(b))
        da, db = as_dyn(a), as_dyn(b)
        ka, kb = ("I" if da.ty == "B" else da.ty), ("I" if db.ty == "B" else db.ty)
        ea, eb = convert(da.expr, da.ty, ka), convert(db.expr, db.ty, kb)
        if sym == "/":
            return Dyn(f"({convert(ea, ka, 'F')} / {convert(eb, kb, 'F')})", "F")
        ty = "F" if "F" in (ka, kb) else "I"
        if sym == "%":
            return Dyn(f"iqv_pymod({convert(ea, ka, 'F')}, {convert(eb, kb, 'F')})", "F") if ty == "F" else \
                Dyn(f"iqv_pyimod({ea}, {eb})", "I")
        if sym == "//":
            if ty == "F":
                raise TranslationError("// on floats is not supported")
            return Dyn(f"iqv_pyfloordiv({ea}, {eb})", "I")
        return Dyn(f"({ea} {sym} {eb})", ty)

    def unaryop(self, ctx: Ctx, e: ast.UnaryOp) -> Value:
        v = self.expr(ctx, e.operand)
        if isinstance(e.op, ast.Not):
            return self.not_(self.truth(ctx, v))
        if is_static(v):
            x = static_of(v)
            return Static(-x if isinstance(e.op, ast.USub) else +x)
        d = as_dyn(v)
        if isinstance(e.op, ast.USub):
            ty = "I" if d.ty == "B" else d.ty
            return Dyn(f"(-{convert(d.expr, d.ty, ty)})", ty)
        if isinstance(e.op, ast.UAdd):
            return d
        raise TranslationError(f"unary {type(e.op).__name__}")

    def boolop(self, ctx: Ctx, e: ast.BoolOp) -> Value:
        """``a and b`` / ``a or b`` with Python's value and laziness (b is evaluated only when needed)."""
        return self.boolop_rest(ctx, isinstance(e.op, ast.And), e.op, self.expr(ctx, e.values[0]), e.values[1:])

    def boolop_rest(self, ctx: Ctx, is_and: bool, op: ast.boolop, cur: Value, rest: list[ast.expr]) -> Value:
        if not rest:
            return cur
        t = self.truth(ctx, cur)
        if isinstance(t, Static):
            if t.value != is_and:        # decided: False for and, True for or
                return cur
            return self.boolop_rest(ctx, is_and, op, self.expr(ctx, rest[0]), rest[1:])
        cur = self.materialize(ctx, cur)
        t = self.truth(ctx, cur)
        node = rest[0] if len(rest) == 1 else ast.BoolOp(op=op, values=list(rest))
        lines, _env, val, _ = self.branch(ctx, None, node)
        assert val is not None
        ka, kb = scalar_kind(cur), scalar_kind(val)
        if not (ka and kb):
            raise TranslationError("and/or of values that are not numbers or bools")
        dv = as_dyn(val)
        if not lines:
            if ka == "B" and kb == "B":
                return Dyn(f"({t.expr} {'&&' if is_and else '||'} {dv.expr})", "B")  # type: ignore[attr-defined]
            ty = unify_kinds(ka, kb)
            dc = as_dyn(cur)
            a, b = convert(dv.expr, dv.ty, ty), convert(dc.expr, dc.ty, ty)
            return Dyn(f"({t.expr} ? {a} : {b})" if is_and else f"({t.expr} ? {b} : {a})", ty)  # type: ignore[attr-defined]
        ty = unify_kinds(ka, kb)
        dest = ctx.tmp(ty, "b")
        dc = as_dyn(cur)
        ctx.emit(f"{dest} = {convert(dc.expr, dc.ty, ty)};")
        ctx.emit(f"if ({'' if is_and else '!'}{t.expr}) {{")  # type: ignore[attr-defined]
        ctx.lines += lines
        ctx.emit(f"    {dest} = {convert(dv.expr, dv.ty, ty)};")
        ctx.emit("}")
        return Dyn(dest, ty)

    def compare(self, ctx: Ctx, e: ast.Compare) -> Value:
        left = self.expr(ctx, e.left)
        parts: list[Value] = []
        for op, right_node in zip(e.ops, e.comparators):
            right = self.expr(ctx, right_node)
            parts.append(self.compare_one(ctx, op, left, right))
            left = right
        result: Value = parts[0]
        for p in parts[1:]:
            if isinstance(result, Static):
                result = p if result.value else result
            elif isinstance(p, Static):
                result = result if p.value else p
            else:
                result = Dyn(f"({result.expr} && {p.expr})", "B")  # type: ignore[attr-defined]
        return result

    def compare_one(self, ctx: Ctx, op: ast.cmpop, a: Value, b: Value) -> Value:
        if isinstance(op, (ast.Is, ast.IsNot)):
            if isinstance(b, Static) and b.value is None:
                if isinstance(a, Opt):
                    flag = self.truth(ctx, a.flag)
                    return flag if isinstance(op, ast.Is) else self.not_(flag)
                res = isinstance(a, Static) and a.value is None
                return Static(res if isinstance(op, ast.Is) else not res)
            if is_static(a) and is_static(b):
                res = static_of(a) is static_of(b)
                return Static(res if isinstance(op, ast.Is) else not res)
            raise TranslationError("'is' on run-time values")
        if isinstance(op, (ast.In, ast.NotIn)):
            found = self.contains(ctx, b, a)
            return found if isinstance(op, ast.In) else self.not_(found)
        sym = CMPOPS[type(op)]
        if is_static(a) and is_static(b):
            return Static(PY_CMP[sym](static_of(a), static_of(b)))
        da, db = as_dyn(a), as_dyn(b)
        ty = unify_kinds("I" if da.ty == "B" else da.ty, "I" if db.ty == "B" else db.ty)
        return Dyn(f"({convert(da.expr, da.ty, ty)} {sym} {convert(db.expr, db.ty, ty)})", "B")

    def contains(self, ctx: Ctx, container: Value, item: Value) -> Value:
        if isinstance(container, Dct):
            return Static(static_of(item) in container.items)
        if isinstance(container, Obj) and hasattr(container, "contains"):
            return container.contains(self, ctx, static_of(item))
        if isinstance(container, Static) and isinstance(container.value, range) and not is_static(item):
            r = container.value
            d = as_dyn(item)
            x = convert(d.expr, d.ty, "I") if d.ty != "F" else d.expr
            cond = f"({x} >= {r.start} && {x} < {r.stop}" if r.step > 0 else f"({x} <= {r.start} && {x} > {r.stop}"
            if abs(r.step) != 1:
                cond += f" && iqv_pyimod({x} - {r.start}, {r.step}) == 0"
            return Dyn(cond + ")", "B")
        if is_static(item):
            x = static_of(item)
            try:
                return Static(x in static_of(container))
            except TranslationError:
                pass
        elems = self.iterate(ctx, container)
        parts = [self.compare_one(ctx, ast.Eq(), item, el) for el in elems]
        dyn = [p.expr for p in parts if isinstance(p, Dyn)]
        if any(isinstance(p, Static) and p.value for p in parts):
            return Static(True)
        if not dyn:
            return Static(False)
        return Dyn("(" + " || ".join(dyn) + ")", "B")

    def ifexp(self, ctx: Ctx, e: ast.IfExp) -> Value:
        test = self.truth(ctx, self.expr(ctx, e.test))
        if isinstance(test, Static):
            return self.expr(ctx, e.body if test.value else e.orelse)
        then = self.branch(ctx, None, e.body)
        other = self.branch(ctx, None, e.orelse)
        a, b = then[2], other[2]
        assert a is not None and b is not None
        if not then[0] and not other[0] and scalar_kind(a) and scalar_kind(b):
            da, db = as_dyn(a), as_dyn(b)
            ty = unify_kinds(da.ty, db.ty)
            return Dyn(f"({test.expr} ? {convert(da.expr, da.ty, ty)} : {convert(db.expr, db.ty, ty)})", ty)  # type: ignore[attr-defined]
        shape = merge_shapes(a, b)
        k = next(ctx.counter)
        dest = rebuild(shape, [ctx.var(f"ifexp{k}_{i}", x.ty) for i, x in enumerate(leaves(shape))])
        for lines, v in ((then[0], a), (other[0], b)):
            for t, x in zip([d.expr for d in leaves(dest)], cast_to(v, shape)):
                lines.append("    " * (ctx.indent + 1) + f"{t} = {x};")
        ctx.emit(f"if ({test.expr}) {{")  # type: ignore[attr-defined]
        ctx.lines += then[0]
        ctx.emit("} else {")
        ctx.lines += other[0]
        ctx.emit("}")
        return dest

    # messages
    def fstring(self, ctx: Ctx, e: ast.JoinedStr) -> Msg:
        fmt, args, prep = "", [], []
        for part in e.values:
            if isinstance(part, ast.Constant):
                fmt += str(part.value).replace("%", "%%")
                continue
            assert isinstance(part, ast.FormattedValue)
            v = self.expr(ctx, part.value)
            spec = ""
            if part.format_spec is not None:
                spec = "".join(str(static_of(self.expr(ctx, p))) if not isinstance(p, ast.Constant) else str(p.value)
                               for p in part.format_spec.values)  # type: ignore[attr-defined]
            conv = chr(part.conversion) if part.conversion and part.conversion > 0 else ""
            f, a, p = self.format_value(ctx, v, conv, spec)
            fmt += f
            args += a
            prep += p
        return Msg(fmt, tuple(args), tuple(prep))

    def format_value(self, ctx: Ctx, v: Value, conv: str, spec: str) -> tuple[str, list[str], list[str]]:
        if is_static(v):
            x = static_of(v)
            text = repr(x) if conv == "r" else (str(x) if conv in ("", "s") else ascii(x))
            return format(text if conv else x, spec).replace("%", "%%") if not conv else text.replace("%", "%%"), [], []
        if isinstance(v, Msg):
            return v.fmt, list(v.args), list(v.prep)
        if isinstance(v, Exc):
            return v.msg.fmt, list(v.msg.args), list(v.msg.prep)
        if isinstance(v, Dyn):
            if v.ty == "F":
                if spec:
                    if spec[-1] not in "eEfFgG":
                        raise TranslationError(f"format spec {spec!r} of a float")
                    return f"%{spec}", [v.expr], []
                buf = f"_s{next(ctx.counter)}"
                return "%s", [f"iqv_repr(({buf}), {v.expr})"], [f"char {buf}[32];"]
            if v.ty == "I":
                if spec:
                    raise TranslationError(f"format spec {spec!r} of an int")
                return "%lld", [v.expr], []
            if v.ty == "B":
                return "%s", [f'({v.expr} ? "True" : "False")'], []
        if isinstance(v, Dct):
            fmt, args, prep = "{", [], []
            for i, (k, x) in enumerate(v.items.items()):
                f, a, p = self.format_value(ctx, x, "r", "")
                fmt += ("" if i == 0 else ", ") + repr(k).replace("%", "%%") + ": " + f
                args += a
                prep += p
            return fmt + "}", args, prep
        raise TranslationError(f"formatting {describe(v)} in a message")

    # calls
    def call(self, ctx: Ctx, e: ast.Call) -> Value:
        fn = self.expr(ctx, e.func)
        args: list[Value] = []
        for a in e.args:
            if isinstance(a, ast.Starred):
                args += self.iterate(ctx, self.expr(ctx, a.value))
            else:
                args.append(self.expr(ctx, a))
        kwargs: dict[str, Value] = {}
        for kw in e.keywords:
            if kw.arg is None:
                kwargs.update(self.as_mapping(ctx, self.expr(ctx, kw.value)))
            else:
                kwargs[kw.arg] = self.expr(ctx, kw.value)
        return self.apply(ctx, fn, args, kwargs)

    def apply(self, ctx: Ctx, fn: Value, args: list[Value], kwargs: dict[str, Value]) -> Value:
        if isinstance(fn, Closure):
            return self.call_closure(ctx, fn, args, kwargs)
        if isinstance(fn, Bound):
            if fn.fn in ("_make", "_asdict"):   # NamedTuple methods
                return self.namedtuple_method(ctx, fn, args, kwargs)
            if isinstance(fn.fn, str):        # a method of a Dct
                return self.dict_method(ctx, fn.self_value, fn.fn, args)  # type: ignore[arg-type]
            return self.apply(ctx, Static(fn.fn), [fn.self_value] + args, kwargs)
        if isinstance(fn, Obj) and hasattr(fn, "call"):
            return fn.call(self, ctx, args, kwargs)
        if not isinstance(fn, Static):
            raise TranslationError(f"call of {describe(fn)}")
        f = fn.value
        special = self.builtin(ctx, f, args, kwargs)
        if special is not None:
            return special
        if all(is_static(a) for a in args) and all(is_static(v) for v in kwargs.values()) and is_pure_static(f):
            return Static(f(*[static_of(a) for a in args], **{k: static_of(v) for k, v in kwargs.items()}))
        if isinstance(f, type):
            return self.construct(ctx, f, args, kwargs)
        if isinstance(f, types.MethodType):
            return self.apply(ctx, Static(f.__func__), [Static(f.__self__)] + args, kwargs)
        return self.call_python(ctx, f, args, kwargs)

    def dict_method(self, ctx: Ctx, d: Dct, name: str, args: list[Value]) -> Value:
        if name == "items":
            return _Items([Tup((Static(k), v)) for k, v in d.items.items()])
        if name == "keys":
            return _Items([Static(k) for k in d.items])
        if name == "values":
            return _Items(list(d.items.values()))
        if name == "get":
            key = static_of(args[0])
            return d.items.get(key, args[1] if len(args) > 1 else Static(None))
        raise TranslationError(f"dict.{name}")

    def namedtuple_method(self, ctx: Ctx, fn: Bound, args: list[Value], kwargs: dict[str, Value]) -> Value:
        name = fn.fn
        target = fn.self_value
        if name == "_make":
            cls = static_of(target) if isinstance(target, Static) else target.cls  # type: ignore[attr-defined]
            items = self.iterate(ctx, args[0])
            return Tup(tuple(items), cls)
        if name == "_asdict":
            assert isinstance(target, Tup) and target.cls is not None
            return Dct(dict(zip(target.cls._fields, target.items)))  # type: ignore[attr-defined]
        raise TranslationError(f"NamedTuple.{name}")

    def construct(self, ctx: Ctx, cls: type, args: list[Value], kwargs: dict[str, Value]) -> Value:
        if issubclass(cls, tuple) and hasattr(cls, "_fields"):
            fields = cls._fields
            defaults = getattr(cls, "_field_defaults", {})
            items = dict(zip(fields, args))
            items.update(kwargs)
            missing = [f for f in fields if f not in items and f not in defaults]
            if missing or len(args) > len(fields) or set(kwargs) - set(fields):
                raise TranslationError(f"{cls.__name__}(...) with fields {missing} missing or unknown fields")
            return Tup(tuple(items[f] if f in items else Static(defaults[f]) for f in fields), cls)
        if issubclass(cls, BaseException):
            msg = args[0] if args else Static("")
            if isinstance(msg, Static):
                msg = Msg(str(msg.value).replace("%", "%%"), ())
            if isinstance(msg, Exc):
                msg = msg.msg
            if not isinstance(msg, Msg):
                raise TranslationError(f"exception message {describe(msg)}")
            return Exc(cls, msg)
        if dataclasses.is_dataclass(cls):
            return self.make_dataclass(ctx, cls, args, kwargs)
        factory = self.object_factory(cls)
        if factory is not None:
            obj = factory(self, ctx, cls)
            init = inspect.getattr_static(cls, "__init__", None)
            if isinstance(init, types.FunctionType):
                self.call_python(ctx, init, [obj] + args, kwargs)
            return obj
        raise TranslationError(f"construction of {cls.__qualname__}")

    def object_factory(self, cls: type) -> Callable[..., Obj] | None:
        """How instances of a plain class are made (objects with slots in the instance data)."""
        return lambda tr, ctx, c: InstanceObj(c)

    def make_dataclass(self, ctx: Ctx, cls: type, args: list[Value], kwargs: dict[str, Value]) -> Value:
        fields = [f for f in dataclasses.fields(cls)]
        values: dict[str, Value] = {}
        for f, a in zip(fields, args):
            values[f.name] = a
        values.update(kwargs)
        for f in fields:
            if f.name not in values:
                if f.default is not dataclasses.MISSING:
                    values[f.name] = Static(f.default)
                elif f.default_factory is not dataclasses.MISSING:
                    values[f.name] = Static(f.default_factory())
                else:
                    raise TranslationError(f"{cls.__name__}: field {f.name} missing")
        obj = DataObj(cls, {f.name: self.snapshot(ctx, values[f.name]) for f in fields})
        post = getattr(cls, "__post_init__", None)
        if post is not None:
            self.call_python(ctx, post, [obj], {})
        return obj

    def builtin(self, ctx: Ctx, f: Any, args: list[Value], kwargs: dict[str, Value]) -> Value | None:
        """The builtins and math functions the subset uses (None if ``f`` is not one)."""
        name = getattr(f, "__name__", "")
        from_math = getattr(math, name, None) is f
        if name in (*MATH_FUNCTIONS, *MATH_PREDICATES) and from_math:
            if all(is_static(a) for a in args):
                return Static(f(*[static_of(a) for a in args]))
            ds = [as_dyn(a) for a in args]
            if name in MATH_PREDICATES:
                return Dyn(f"({MATH_PREDICATES[name]}({convert(ds[0].expr, ds[0].ty, 'F')}) != 0)", "B")
            return Dyn(f"{name}({', '.join(convert(d.expr, d.ty, 'F') for d in ds)})", "F")
        if f is abs:
            v = args[0]
            if is_static(v):
                return Static(abs(static_of(v)))
            d = as_dyn(v)
            if d.ty == "F":
                return Dyn(f"fabs({d.expr})", "F")
            return Dyn(f"llabs({convert(d.expr, d.ty, 'I')})", "I")
        if f in (min, max):
            items = args if len(args) > 1 else self.iterate(ctx, args[0])
            if all(is_static(a) for a in items):
                return Static(f(*[static_of(a) for a in items]))
            op = "<" if f is min else ">"
            result = as_dyn(items[0])
            for item in items[1:]:
                a = self.materialize(ctx, result)
                b = self.materialize(ctx, as_dyn(item))
                da, db = as_dyn(a), as_dyn(b)
                ty = unify_kinds(da.ty, db.ty)
                ea, eb = convert(da.expr, da.ty, ty), convert(db.expr, db.ty, ty)
                result = Dyn(f"({eb} {op} {ea} ? {eb} : {ea})", ty)
            return result
        if f is float:
            v = args[0] if args else Static(0.0)
            if is_static(v):
                return Static(float(static_of(v)))
            d = as_dyn(v)
            return Dyn(convert(d.expr, d.ty, "F"), "F")
        if f is int:
            v = args[0] if args else Static(0)
            if is_static(v):
                return Static(int(static_of(v)))
            d = as_dyn(v)
            return Dyn(convert(d.expr, d.ty, "I"), "I")
        if f is bool:
            return self.truth(ctx, args[0]) if args else Static(False)
        if f is len:
            v = args[0]
            if isinstance(v, Dyn) and v.ty == "A":
                return Static(v.n)
            if isinstance(v, (Tup, Dct)):
                return Static(len(v.items))
            return Static(len(static_of(v)))
        if f is tuple:
            if not args:
                return Tup(())
            v = args[0]
            if is_static(v):
                return Static(tuple(static_of(v)))
            return Tup(tuple(self.iterate(ctx, v)))
        if f is dict:
            return Dct(self.as_mapping(ctx, args[0]) if args else {}) if not kwargs else Dct(
                {**(self.as_mapping(ctx, args[0]) if args else {}), **kwargs})
        if f is isinstance:
            return Static(self.isinstance_(args[0], static_of(args[1])))
        if f is getattr:
            name = static_of(args[1])
            obj = args[0]
            try:
                return self.attribute(ctx, obj, name)
            except TranslationError:
                if len(args) > 2:
                    return args[2]
                raise
        if f is setattr:
            obj = args[0]
            if not isinstance(obj, Obj):
                raise TranslationError(f"setattr on {describe(obj)}")
            obj.setattr(self, ctx, static_of(args[1]), args[2])
            return Static(None)
        if f is zip:
            seqs = [self.iterate(ctx, a) for a in args]
            return _Items([Tup(t) for t in zip(*seqs)])
        if f is enumerate:
            return _Items([Tup((Static(i), v)) for i, v in enumerate(self.iterate(ctx, args[0]))])
        if f is sum:
            total: Value = args[1] if len(args) > 1 else Static(0)
            for item in self.iterate(ctx, args[0]):
                total = self.binop(ctx, ast.Add, total, item)
            return total
        if f in (all, any):
            parts = [self.truth(ctx, v) for v in self.iterate(ctx, args[0])]
            want = f is all
            dyn = []
            for p in parts:
                if isinstance(p, Static):
                    if p.value != want:
                        return Static(not want)
                else:
                    dyn.append(p.expr)  # type: ignore[attr-defined]
            if not dyn:
                return Static(want)
            return Dyn("(" + (" && " if want else " || ").join(dyn) + ")", "B")
        if f is str:
            v = args[0]
            if isinstance(v, Exc):
                return v.msg
            if is_static(v):
                return Static(str(static_of(v)))
            raise TranslationError(f"str of {describe(v)}")
        if f is dataclasses.replace:
            obj = args[0]
            base: dict[str, Value] = dict(obj.fields) if isinstance(obj, DataObj) else {
                fl.name: Static(getattr(static_of(obj), fl.name)) for fl in dataclasses.fields(static_of(obj))}
            cls = obj.cls if isinstance(obj, DataObj) else type(static_of(obj))
            base.update(kwargs)
            return self.make_dataclass(ctx, cls, [], base)
        if f is sorted or f is set or f is list:
            if all(is_static(a) for a in args):
                return Static(f(*[static_of(a) for a in args]))
        return None

    @staticmethod
    def isinstance_(v: Value, types_: Any) -> bool:
        if isinstance(v, Dyn):
            sample = {"F": 0.0, "I": 0, "B": False, "A": ()}[v.ty]
            return isinstance(sample, types_)
        if isinstance(v, Static):
            return isinstance(v.value, types_)
        if isinstance(v, Tup):
            ts = types_ if isinstance(types_, tuple) else (types_,)
            return isinstance((), types_) or (v.cls is not None and v.cls in ts)
        if isinstance(v, Dct):
            return isinstance({}, types_)
        if isinstance(v, DataObj):
            ts = types_ if isinstance(types_, tuple) else (types_,)
            return any(issubclass(v.cls, t) for t in ts)
        if isinstance(v, InstanceObj):
            ts = types_ if isinstance(types_, tuple) else (types_,)
            return any(issubclass(v.cls, t) for t in ts)
        raise TranslationError(f"isinstance of {describe(v)}")


@dataclasses.dataclass(eq=False)
class _Items(Value):
    """The items of a build-time iteration (dict.items(), zip, enumerate)."""

    values: list[Value]


#: methods of build-time objects that may run at build time (they change nothing)
PURE_METHODS = {"items", "keys", "values", "get", "index", "count", "startswith", "endswith", "format", "join",
                "split", "replace", "lower", "upper", "strip", "rstrip", "lstrip", "copy"}


def is_pure_static(f: Any) -> bool:
    """Builtins safe to call at build time on static arguments."""
    if isinstance(f, types.BuiltinMethodType) and f.__name__ in PURE_METHODS and \
            isinstance(f.__self__, (dict, tuple, str, list, frozenset, set, range)):
        return True
    return f in (sorted, set, list, repr, str, round, divmod, pow, frozenset, tuple, map, filter, range, reversed,
                 ascii, format) or (
        getattr(f, "__module__", None) == "math")


def is_simple(expr: str) -> bool:
    """A C variable, a literal or an array element: safe to read more than once."""
    e = expr.strip("()")
    return e.replace("_", "").replace(".", "").replace("->", "").replace("[", "").replace("]", "").isalnum() \
        and not any(c in e for c in "+*/%?:")


def owned(ctx: Ctx, v: Value) -> bool:
    """Whether every dynamic scalar of ``v`` is a C variable of this function (not a parameter)."""
    ls = leaves(v)
    return bool(ls) and all(x.expr in ctx.decls for x in ls if x.ty != "A")


def c_string(s: str) -> str:
    return s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")


def load_of(target: ast.expr) -> ast.expr:
    node = ast.parse(ast.unparse(target), mode="eval").body
    return node


def assigned_names(stmts: Sequence[ast.stmt]) -> set[str]:
    out: set[str] = set()
    for s in stmts:
        for node in ast.walk(s):
            if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
                out.add(node.id)
    return out


def free_names(fn: ast.FunctionDef) -> set[str]:
    loaded: set[str] = set()
    stored = {a.arg for a in fn.args.args}
    for node in ast.walk(fn):
        if isinstance(node, ast.Name):
            (loaded if isinstance(node.ctx, ast.Load) else stored).add(node.id)
    return loaded - stored


def closure_vars(fn: types.FunctionType) -> dict[str, Any]:
    cells = fn.__closure__ or ()
    return {name: cell.cell_contents for name, cell in zip(fn.__code__.co_freevars, cells)}


def bind_arguments(fn: types.FunctionType, args: list[Value], kwargs: dict[str, Value]) -> dict[str, Value]:
    """Parameter name -> value for a call (defaults as static values, *args as a tuple, **kw as a dict)."""
    sig = inspect.signature(fn)
    out: dict[str, Value] = {}
    rest = list(args)
    kw = dict(kwargs)
    for p in sig.parameters.values():
        if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD):
            if rest:
                out[p.name] = rest.pop(0)
            elif p.name in kw:
                out[p.name] = kw.pop(p.name)
            elif p.default is not p.empty:
                out[p.name] = Static(p.default)
            else:
                raise TranslationError(f"{fn.__qualname__}: argument {p.name} missing")
        elif p.kind == p.VAR_POSITIONAL:
            out[p.name] = Tup(tuple(rest))
            rest = []
        elif p.kind == p.KEYWORD_ONLY:
            out[p.name] = kw.pop(p.name) if p.name in kw else Static(p.default)
        elif p.kind == p.VAR_KEYWORD:
            out[p.name] = Dct(kw)
            kw = {}
    if rest or kw:
        raise TranslationError(f"{fn.__qualname__}: unexpected arguments {list(kw) or len(rest)}")
    return out


# ------------------------------------------------------------------------------------------------
# objects in the instance data
# ------------------------------------------------------------------------------------------------

class InstanceObj(Obj):
    """An instance of a plain Python class made by the translated code (a law, the vessel dynamics):
    its attributes are set by its ``__init__`` and kept in slots of the instance data.

    An attribute keeps the shape of its first value; a value of another shape (``self.xc = None`` at
    construction, a tuple of floats later) makes the translator start again with the attribute widened
    to both shapes (:class:`Retry`), so that no code is written for a value that the attribute does not
    hold at run time.
    """

    def __init__(self, cls: type) -> None:
        self.cls = cls
        self.attrs: dict[str, Value] = {}

    def __repr__(self) -> str:
        return f"<{self.cls.__qualname__} object>"

    def initial(self, name: str) -> Value | None:
        """What the attribute holds before the translated code sets it (None: nothing)."""
        return None

    def key(self, name: str) -> tuple[str, str]:
        return (self.cls.__qualname__, name)

    def class_attribute(self, tr: Translator, name: str) -> Value:
        try:
            attr = inspect.getattr_static(self.cls, name)
        except AttributeError:
            raise TranslationError(f"{self.cls.__qualname__} has no attribute {name!r} (set in code not "
                                   "translated?)") from None
        if isinstance(attr, staticmethod):
            return Static(attr.__func__)
        if isinstance(attr, classmethod):
            return Bound(attr.__func__, Static(self.cls))
        if isinstance(attr, types.FunctionType):
            return Bound(attr, self)
        if isinstance(attr, property):
            return Bound(attr.fget, self)   # called at once below
        return Static(getattr(self.cls, name))

    def widened(self, tr: Translator, name: str) -> Value:
        """The slots of a widened attribute (made at its first use, holding its initial value)."""
        if name not in self.attrs:
            shape = tr.widen[self.key(name)]
            dest = rebuild(shape, [tr.slot(x.ty) for x in leaves(shape)])
            self.attrs[name] = dest
            first = self.initial(name)
            if first is not None:
                tr.initials.append((dest, first))
        return self.attrs[name]

    def getattr(self, tr: Translator, ctx: Ctx, name: str) -> Value:
        if self.key(name) in tr.widen:
            return as_array(self.widened(tr, name))
        if name in self.attrs:
            return as_array(self.attrs[name])
        first = self.initial(name)
        if first is not None:
            return first
        v = self.class_attribute(tr, name)
        attr = inspect.getattr_static(self.cls, name, None)
        if isinstance(attr, property):
            return tr.apply(ctx, v, [], {})
        return v

    def setattr(self, tr: Translator, ctx: Ctx, name: str, value: Value) -> None:
        key = self.key(name)
        if key in tr.widen:
            dest = self.widened(tr, name)
            shape = tr.widen[key]
            try:
                exprs = cast_to(value, shape)
                fits = shape_of(merge_shapes(shape, value)) == shape_of(shape)
            except TranslationError:
                fits = False
            if not fits:
                tr.widen[key] = merge_shapes(shape, value)
                raise Retry(key)
            value = tr.materialize(ctx, value)
            exprs = cast_to(value, shape)
            for d, e in zip(leaves(dest), exprs):
                ctx.emit(f"{d.expr} = {e};")
            return
        old = self.attrs.get(name, self.initial(name))
        if old is not None and not fits_in(old, value):
            tr.widen[key] = merge_shapes(shape_value(old), value)
            raise Retry(key)
        if not leaves(value):
            self.attrs[name] = value
            return
        if old is not None and leaves(old) and all(x.expr.startswith("inst->s") for x in leaves(old)):
            dest = old
        else:
            if any(x.ty == "A" for x in leaves(value)):
                raise TranslationError(f"attribute {name}: an array cannot be kept")
            dest = rebuild(value, [tr.slot(x.ty) for x in leaves(value)])
        value = tr.materialize(ctx, value)
        for d, v in zip(leaves(dest), leaves(value)):
            ctx.emit(f"{d.expr} = {convert(v.expr, v.ty, d.ty)};")
        self.attrs[name] = dest


def shape_value(v: Value) -> Value:
    """``v`` as a shape (its dynamic scalars unnamed)."""
    return rebuild(v, ["?"] * len(leaves(v)))


def fits_in(old: Value, new: Value) -> bool:
    """Whether ``new`` can be stored where ``old`` is (same shape, same kinds; equal if build-time)."""
    if not leaves(old) and not leaves(new):
        if isinstance(old, Static) and isinstance(new, Static):
            return old.value is new.value or (is_plain(old.value) and type(old.value) is type(new.value)
                                              and repr(old.value) == repr(new.value))
        return old is new or shape_of(old) == shape_of(new)
    return shape_of(shape_value(old)) == shape_of(shape_value(new)) and \
        [x.ty for x in leaves(old)] == [x.ty for x in leaves(new)]


def as_array(v: Value) -> Value:
    """A plain tuple of floats in consecutive slots reads as an array (how kernels take their constants)."""
    if isinstance(v, Tup) and v.cls is None and v.items and all(isinstance(i, Dyn) and i.ty == "F" for i in v.items):
        exprs = [i.expr for i in v.items]  # type: ignore[attr-defined]
        if all(e.startswith("inst->sf[") for e in exprs):
            idx = [int(e[len("inst->sf["):-1]) for e in exprs]
            if idx == list(range(idx[0], idx[0] + len(idx))):
                return Dyn(f"(inst->sf + {idx[0]})", "A", len(idx))
    return v
