"""Native FMI 2.0 Co-Simulation twins of the PythonFMU FMUs, translated from the same Python.

For a PythonFMU target of :mod:`orchestrator.build.targets` (a law, the reference, the disturbance, a plant)
this builds ``fmus/native/<name>.fmu``: the same model description (variables, names, value references,
causality, units, start values, default experiment, identity) with a C binary that needs no Python.

Where the C comes from: the twin's slave class (``ControllerSlave`` with ``LAW = "bsiqv"``, ...) is
instantiated once here (the probe: its build-time attributes, e.g. the law class and the vehicle data)
and its methods ``rebuild``, ``start``, ``compute_outputs``, ``advance`` (and ``setup_experiment``
when it has one) are translated by :mod:`orchestrator.build.translate`, with everything they call:
the law's constructor (its checks and ``setup``), ``reset``, ``step``, the kernels, the vehicle data
checks.  ``plant_fmu/native/fmi2_cs.c`` (the FMI functions, written once) runs them as IqvSlave runs
the Python ones.  So a new law gets its native build from its module alone.

There is no deliberate difference: the plant's M^-1 is the adjugate in Python too
(:func:`plant_fmu.kernels.vessel_constants`), so every twin does the same operations as its PythonFMU FMU.

``iqv-build`` builds them (:func:`orchestrator.build.targets.build_fmus`): target ``native/<name>`` is
``fmus/native/<name>.fmu``, the twin of ``fmus/<name>.fmu`` (same file name), for every PythonFMU target.
The translation runs in one fresh interpreter for all the twins of a build (it imports the slaves and
PythonFMU); the C is compiled with the flags of :mod:`orchestrator.build.native` (``-ffp-contract=off``:
no fused multiply-add, so the C rounds as Python does).  A twin is up to date when the build hash it
records (:func:`twin_digest`) is that of its PythonFMU FMU as built now.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
import uuid
import zipfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from .native import (
    CFLAGS,
    NATIVE_DIR,
    NativeBuildError,
    compile_shared_library,
    find_compiler,
    fmi2_header_dir,
    platform_folder,
    write_fmu,
)
from .paths import BUILD_DIR, REPO_ROOT

RUNTIME_FILES = ("fmi2_support.h", "iqv_runtime.h", "fmi2_cs.c")


# -- the generator (runs in a subprocess: it imports the slave classes and PythonFMU) -------------
def _slave_class(spec: Mapping[str, Any]) -> Any:
    """The FMU's slave class as its script makes it: ``spec`` = the target's base, class name and attributes."""
    module, cls_name = spec["base"].split(":")
    base = getattr(__import__(module, fromlist=[cls_name]), cls_name)
    return type(spec["class_name"], (base,), dict(spec["attrs"]))


def _variables(md_xml: bytes) -> dict[str, tuple[int, str]]:
    root = ET.fromstring(md_xml)
    out = {}
    for sv in root.iter("ScalarVariable"):
        kind = "F" if sv.find("Real") is not None else "I"
        out[sv.attrib["name"]] = (int(sv.attrib["valueReference"]), kind)
    return out


def _child(parent: ET.Element, path: str) -> ET.Element:
    """The element at ``path`` below ``parent`` (a model description of ours always has it)."""
    found = parent.find(path)
    if found is None:
        raise NativeBuildError(f"the model description has no {path}")
    return found


def generate(spec: Mapping[str, Any], md_xml: bytes) -> dict[str, Any]:
    """The translated C of one slave class (``spec``: :func:`_slave_class`) and what the build records, for the
    PythonFMU FMU whose model description is ``md_xml``."""
    from plant_fmu import compiled

    from .translate import Dyn, InstanceObj, Static, Translator, Value, leaves

    if compiled.ENABLED:
        raise NativeBuildError("generate the native FMUs with IQV_NUMBA unset (the pure-Python path is translated)")
    cls = _slave_class(spec)
    # the probe: the attributes as the constructor leaves them, before its _initialise (rebuild, start) runs
    probe = type("Probe", (cls,), {"_initialise": lambda self: None})(instance_name="nativeProbe")
    variables = _variables(md_xml)

    class FailCall:
        """``self.fail(message, category=None)``: iqv_fail_in (latch, log under the category), returns False."""

        def call(self, tr: Translator, ctx: Any, args: list[Value], kwargs: dict[str, Value]) -> Value:
            from .translate import Msg, c_string

            msg = args[0]
            category = args[1] if len(args) > 1 else kwargs.get("category", Static(None))
            if not (isinstance(category, Static) and (category.value is None or isinstance(category.value, str))):
                raise NativeBuildError(f"self.fail: the log category must be a constant string, not {category!r}")
            if isinstance(msg, Static):
                msg = Msg(str(msg.value).replace("%", "%%"), ())
            for line in msg.prep:  # type: ignore[attr-defined]
                ctx.emit(line)
            fmt_args = "".join(", " + a for a in msg.args)  # type: ignore[attr-defined]
            where = "NULL" if category.value is None else f'"{c_string(category.value)}"'
            ctx.emit(f'iqv_fail_in(inst, {where}, "{c_string(msg.fmt)}"{fmt_args});')  # type: ignore[attr-defined]
            return Static(False)

    class SlaveObj(InstanceObj):
        """The slave: FMI variables are ``inst->r[vr]`` / ``inst->i[vr]``; other attributes as InstanceObj."""

        def __init__(self) -> None:
            super().__init__(cls)

        def initial(self, name: str) -> Value | None:
            if name in probe.__dict__ and name not in variables:
                return Static(probe.__dict__[name])
            return None

        def getattr(self, tr: Translator, ctx: Any, name: str) -> Value:
            if name in variables:
                vr, kind = variables[name]
                return Dyn(f"inst->r[{vr}]", "F") if kind == "F" else Dyn(f"((long long)inst->i[{vr}])", "I")
            if name == "fail":
                return FailFn
            if name in ("failure", "in_initialization", "log"):
                raise NativeBuildError(f"the translated slave reads self.{name} (handled by fmi2_cs.c)")
            return super().getattr(tr, ctx, name)

        def setattr(self, tr: Translator, ctx: Any, name: str, value: Value) -> None:
            if name in variables:
                vr, kind = variables[name]
                from .translate import as_dyn, convert

                d = as_dyn(value)
                if kind == "F":
                    ctx.emit(f"inst->r[{vr}] = {convert(d.expr, d.ty, 'F')};")
                else:
                    ctx.emit(f"inst->i[{vr}] = (fmi2Integer){convert(d.expr, d.ty, 'I')};")
                return
            # an object attribute (self.law, self.dyn) is None until rebuild makes the object, and set to None
            # again after a failure: the failure latch keeps it from being used then, so only the object counts
            key = self.key(name)
            if isinstance(value, Obj):
                if key not in tr.object_attrs:
                    tr.object_attrs.add(key)
                    raise Retry(key)
                self.attrs[name] = value
                return
            if isinstance(value, Static) and value.value is None and key in tr.object_attrs:
                return
            super().setattr(tr, ctx, name, value)

    from .translate import Obj

    class _Fail(Obj):
        call = FailCall.call

        def __repr__(self) -> str:
            return "<self.fail>"

    FailFn = _Fail()

    from pythonfmu import Fmi2Slave

    from .translate import Retry, cast_to

    widen: dict[Any, Any] = {}
    object_attrs: set[Any] = set()
    for _attempt in range(20):
        tr = Translator(inst_type="ModelData", widen=widen, object_attrs=object_attrs)
        slave = SlaveObj()
        entries = {}
        try:
            if cls.setup_experiment is not Fmi2Slave.setup_experiment:
                entries["setup"] = tr.entry("py_setup_experiment", cls.setup_experiment,
                                            {"self": slave, "start_time": Dyn("start", "F"),
                                             "stop_time": Dyn("stop", "F"), "tolerance": Dyn("tol", "F")},
                                            [("start", "F"), ("stop", "F"), ("tol", "F")])
            entries["rebuild"] = tr.entry("py_rebuild", cls.rebuild, {"self": slave})
            entries["start"] = tr.entry("py_start", cls.start, {"self": slave})
            entries["outputs"] = tr.entry("py_compute_outputs", cls.compute_outputs, {"self": slave})
            entries["advance"] = tr.entry("py_advance", cls.advance,
                                          {"self": slave, "current_time": Dyn("t", "F"), "step_size": Dyn("h", "F")},
                                          [("t", "F"), ("h", "F")])
        except Retry:
            continue
        break
    else:
        raise NativeBuildError(f"{spec['class_name']}: the attributes' shapes did not settle")
    defaults = []
    for dest, first in tr.initials:
        for d, e in zip(leaves(dest), cast_to(first, tr.widen_shape(dest))):
            defaults.append(f"    {d.expr} = {e};")
    defaults_fn = "static void slave_defaults(ModelData *inst)\n{\n    (void)inst;\n" + "\n".join(defaults) + "\n}"

    def wrapper(hook: str, params: str, call_args: str, key: str, returns: bool) -> str:
        f = entries.get(key)
        if f is None:
            body = "(void)inst;" + "".join(f" (void){a};" for a in call_args.split(", ")[1:])
            tail = " return 1;" if returns else ""
            return f"static {'int' if returns else 'void'} {hook}({params}) {{ {body}{tail} }}"
        call = f"{f.name}({call_args})"
        if not returns:
            return f"static void {hook}({params}) {{ {call}; }}"
        if f.ret is None:
            return f"static int {hook}({params}) {{ {call}; return 1; }}"
        if isinstance(f.ret, Dyn):
            return f"static int {hook}({params}) {{ return {call} != 0; }}"
        if isinstance(f.ret, Static):
            return f"static int {hook}({params}) {{ {call}; return {1 if f.ret.value else 0}; }}"
        raise NativeBuildError(f"advance returns {f.ret!r}")

    hooks = "\n".join([defaults_fn,
        wrapper("slave_setup_experiment", "ModelData *inst, double start, double stop, double tol",
                "inst, start, stop, tol", "setup", False),
        wrapper("slave_rebuild", "ModelData *inst", "inst", "rebuild", False),
        wrapper("slave_start", "ModelData *inst", "inst", "start", False),
        wrapper("slave_compute_outputs", "ModelData *inst", "inst", "outputs", False),
        wrapper("slave_advance", "ModelData *inst, double t, double h", "inst, t, h", "advance", True),
    ])
    return {"code": tr.c_code(), "hooks": hooks, "n_sf": tr.n_sf, "n_si": tr.n_si,
            "class_name": cls.__name__, "functions": len(tr.functions)}


# -- the model file and the FMU --------------------------------------------------------------------
def _c_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def model_source(md_xml: bytes, gen: Mapping[str, Any], guid: str, state_tag: str) -> str:
    """The generated ``model.c``: tables from the twin's model description, ModelData, the translated code."""
    root = ET.fromstring(md_xml)
    svs = list(root.iter("ScalarVariable"))
    categories = [c.attrib["name"] for c in root.iterfind("LogCategories/Category")] or ["logAll"]
    n = max(int(sv.attrib["valueReference"]) for sv in svs) + 1
    vtype, names = ["?"] * n, ['""'] * n
    reals, ints = ["0.0"] * n, ["0"] * n
    for sv in svs:
        vr = int(sv.attrib["valueReference"])
        names[vr] = _c_str(sv.attrib["name"])
        real = sv.find("Real")
        if real is not None:
            vtype[vr] = "R"
            start = real.get("start")
            if start is not None:
                reals[vr] = repr(float(start)) if float(start) == float(start) else "NAN"
        else:
            vtype[vr] = "I"
            start = _child(sv, "Integer").get("start")
            if start is not None:
                ints[vr] = str(int(start))
    lines = [
        "/* Generated by orchestrator/build/native_twins.py from the PythonFMU twin's Python; do not edit. */",
        "#include \"fmi2_support.h\"",
        f"#define MODEL_GUID {_c_str(guid)}",
        f"#define MODEL_CLASS {_c_str(gen['class_name'])}",
        f"#define MODEL_STATE_TAG {_c_str(state_tag)}",
        f"#define NUM_VARS {n}",
        f"#define NUM_SF {max(gen['n_sf'], 1)}",
        f"#define NUM_SI {max(gen['n_si'], 1)}",
        f"static const char VAR_TYPE[NUM_VARS + 1] = \"{''.join(vtype)}\";",
        f"static const char *const VAR_NAME[NUM_VARS] __attribute__((unused)) = {{{', '.join(names)}}};",
        f"static const fmi2Real DEFAULT_REAL[NUM_VARS] = {{{', '.join(reals)}}};",
        f"static const fmi2Integer DEFAULT_INTEGER[NUM_VARS] = {{{', '.join(ints)}}};",
        f"#define NUM_MODEL_LOG_CATEGORIES {len(categories)}",
        "static const char *const MODEL_LOG_CATEGORY[NUM_MODEL_LOG_CATEGORIES] = "
        f"{{{', '.join(map(_c_str, categories))}}};",
        f"#define MODEL_LOG_CATEGORY_LIST {_c_str(', '.join(categories))}",
        "",
        "/* Everything that is FMU state, as plain data (a snapshot is a copy). */",
        "typedef struct {",
        "    const FmuBase *base;        /* the logger (fixed up after a state is set) */",
        "    Mode mode;",
        "    fmi2Real r[NUM_VARS];       /* Real variables by value reference */",
        "    fmi2Integer i[NUM_VARS];    /* Integer variables by value reference */",
        "    double sf[NUM_SF];          /* attributes of the objects the Python makes (law, dynamics, ...) */",
        "    long long si[NUM_SI];",
        "    double time;",
        "    int in_initialization;",
        "    int raised;                 /* a Python exception is pending (iqv_raise) */",
        "    char exc_name[48];",
        "    char message[512];",
        "    char failure[512];          /* IqvSlave.failure: the latched failure ('' if none) */",
        "} ModelData;",
        "",
        "static void model_log_error(const ModelData *d, const char *category, const char *msg);",
        "#include \"iqv_runtime.h\"",
        "",
        gen["code"],
        "",
        gen["hooks"],
        "",
        "#include \"fmi2_cs.c\"",
        "",
    ]
    return "\n".join(lines)


def native_description(md_xml: bytes, guid: str, source_digest: str, compiler: str) -> bytes:
    """The twin's model description with this build's GUID and the capabilities of a C binary."""
    root = ET.fromstring(md_xml)
    root.set("guid", guid)
    root.set("generationTool", f"{root.get('generationTool', '')}; native C by orchestrator/build/native_twins.py "
                               f"({compiler})")
    root.set("description", root.get("description", "") + " (native C, no Python at run time)")
    cs = _child(root, "CoSimulation")
    cs.set("needsExecutionTool", "false")
    cs.set("canNotUseMemoryManagementFunctions", "false")
    for old in list(cs):
        cs.remove(old)
    files = ET.SubElement(cs, "SourceFiles")
    ET.SubElement(files, "File", name="model.c")
    annotations = root.find("VendorAnnotations")
    if annotations is not None:   # the twin's identity stays as it is; the native build says so in its own Tool
        tool = ET.SubElement(annotations, "Tool", name="iqv-cosim-native")
        ET.SubElement(tool, "Native", {"translator": "orchestrator/build/translate.py", "build": source_digest})
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def translation_inputs() -> list[Path]:
    """Files whose content goes into every native twin besides the twin itself (hashed into its GUID)."""
    return [Path(__file__), BUILD_DIR / "translate.py", *(NATIVE_DIR / f for f in RUNTIME_FILES)]


def twin_digest(md_xml: bytes) -> str:
    """The build hash of a native twin: its PythonFMU FMU's model description (which holds the build hash of
    every Python source), the translator, the C runtime, the compiler flags and FMPy's version (its FMI headers)."""
    import fmpy

    h = hashlib.sha256(md_xml)
    for f in translation_inputs():
        h.update(f.read_bytes())
    h.update(f"{CFLAGS!r}|fmpy {fmpy.__version__}".encode())
    return h.hexdigest()[:12]


def built_digest(path: Path) -> str | None:
    """The build hash recorded in a native twin (None if there is none or it is unreadable)."""
    try:
        with zipfile.ZipFile(path) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
        return None
    native = root.find("VendorAnnotations/Tool[@name='iqv-cosim-native']/Native")
    return native.get("build") if native is not None else None


# -- the targets: one native twin per PythonFMU target ---------------------------------------------
#: the folder of ``fmus/`` that holds the native twins (same file names as their PythonFMU FMUs)
NATIVE_FOLDER = "native"


@dataclasses.dataclass(frozen=True)
class TwinTarget:
    """The native twin ``fmus/native/<twin>.fmu`` of the PythonFMU target ``twin`` (target name ``native/<twin>``)."""

    name: str
    twin: str
    doc: str
    #: what the generator needs of the twin's target: its slave class ("package.module:Class"), name, attributes
    base: str
    class_name: str
    attrs: tuple[tuple[str, str], ...]


def twin_targets(targets: Mapping[str, Any]) -> dict[str, TwinTarget]:
    """``native/<name>`` for every PythonFMU target of ``targets`` (:data:`orchestrator.build.targets.TARGETS`)."""
    out = {}
    for t in targets.values():
        if t.builder == "pythonfmu":
            name = f"{NATIVE_FOLDER}/{t.name}"
            out[name] = TwinTarget(name, t.name, f"native C twin of {t.name}.fmu (FMI 2.0 CS, no Python at run time)",
                                   t.base, t.class_name, t.attrs)
    return out


@dataclasses.dataclass(frozen=True)
class NativeTwin:
    """What :func:`build_native_twins` did for one twin."""

    path: Path
    built: bool           #: False: it was up to date
    seconds: float
    functions: int        #: C functions translated (0 when up to date)
    warnings: str         #: the compiler's warnings ('' for a clean build)


def is_twin_up_to_date(target: TwinTarget, dest_dir: Path) -> bool:
    """Whether ``dest_dir/native/<twin>.fmu`` is the twin of the current ``dest_dir/<twin>.fmu``."""
    twin, path = Path(dest_dir) / f"{target.twin}.fmu", Path(dest_dir) / f"{target.name}.fmu"
    try:
        with zipfile.ZipFile(twin) as z:
            md_xml = z.read("modelDescription.xml")
    except (OSError, KeyError, zipfile.BadZipFile):
        return False
    return built_digest(path) == twin_digest(md_xml)


def _generate_all(targets: Sequence[TwinTarget], md: Mapping[str, bytes]) -> dict[str, dict[str, Any]]:
    """The translated C of every target, in one fresh interpreter (it imports the slaves and PythonFMU)."""
    request = [{"name": t.name, "base": t.base, "class_name": t.class_name, "attrs": [list(a) for a in t.attrs],
                "md": md[t.name].decode()} for t in targets]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO_ROOT), os.environ.get("PYTHONPATH", "")]))
    env.pop("IQV_NUMBA", None)   # the pure-Python path is what is translated
    code = "from orchestrator.build.native_twins import generator_main; generator_main()"
    res = subprocess.run([sys.executable, "-c", code], input=json.dumps(request), capture_output=True, text=True,
                         env=env, cwd=REPO_ROOT)
    out = res.stdout.rpartition("@@GEN@@")[2]
    if res.returncode != 0 or not out:
        last = (res.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise NativeBuildError(f"translating {', '.join(t.twin for t in targets)} failed: {last}")
    result: dict[str, dict[str, Any]] = json.loads(out)
    return result


def generator_main() -> None:
    """The generator's process: the request (:func:`_generate_all`) on stdin, ``@@GEN@@<json>`` on stdout."""
    out = {}
    for req in json.loads(sys.stdin.read()):
        t0 = time.perf_counter()
        spec = {"base": req["base"], "class_name": req["class_name"], "attrs": [tuple(a) for a in req["attrs"]]}
        out[req["name"]] = {**generate(spec, req["md"].encode()), "seconds": time.perf_counter() - t0}
    sys.stdout.write("@@GEN@@" + json.dumps(out))
    sys.stdout.flush()
    os._exit(0)   # docs/design.md F14: PythonFMU was imported; no interpreter exit


def build_native_twins(targets: Sequence[TwinTarget], dest_dir: Path, force: bool = False,
                       report: Callable[[NativeTwin], None] | None = None) -> list[NativeTwin]:
    """Build the native twins ``dest_dir/native/<twin>.fmu`` of the PythonFMU FMUs ``dest_dir/<twin>.fmu``.

    Parameters
    ----------
    targets : sequence of TwinTarget
        The twins to build; each one's PythonFMU FMU must be built already (and current).
    dest_dir : Path
        The FMU folder (``fmus/``).
    force : bool
        Build even the twins that are up to date.
    report : callable, optional
        Called with each twin as it is done (up to date or built).

    Returns
    -------
    list of NativeTwin
        In the order of ``targets``.
    """
    dest_dir = Path(dest_dir)
    md, todo, done = {}, [], {}
    for t in targets:
        twin = dest_dir / f"{t.twin}.fmu"
        if not twin.is_file():
            raise NativeBuildError(f"{t.name}: its PythonFMU FMU {twin} is missing (build {t.twin} first)")
        with zipfile.ZipFile(twin) as z:
            md[t.name] = z.read("modelDescription.xml")
        if not force and is_twin_up_to_date(t, dest_dir):
            done[t.name] = NativeTwin(dest_dir / f"{t.name}.fmu", False, 0.0, 0, "")
            if report:
                report(done[t.name])
        else:
            todo.append(t)
    if todo:
        compiler = find_compiler()
        folder = platform_folder()
        gens = _generate_all(todo, md)
        for t in todo:
            t0 = time.perf_counter()
            path, warnings = _compile_twin(t, md[t.name], gens[t.name], dest_dir, compiler, folder)
            done[t.name] = NativeTwin(path, True, gens[t.name]["seconds"] + time.perf_counter() - t0,
                                      gens[t.name]["functions"], warnings)
            if report:
                report(done[t.name])
    return [done[t.name] for t in targets]


def _compile_twin(t: TwinTarget, md_xml: bytes, gen: Mapping[str, Any], dest_dir: Path, compiler: Any,
                  folder: str) -> tuple[Path, str]:
    """Compile one twin's generated C and write its FMU; returns its path and the compiler's warnings."""
    digest = twin_digest(md_xml)
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"iqv-cosim/native-twin/{t.twin}/{digest}")) + "}"
    with tempfile.TemporaryDirectory(prefix="iqv_twin_") as tmp:
        tmp_dir = Path(tmp)
        source = model_source(md_xml, gen, guid, ("N" + digest)[:8])
        (tmp_dir / "model.c").write_text(source)
        ident = _child(ET.fromstring(md_xml), "CoSimulation").attrib["modelIdentifier"]
        lib = tmp_dir / f"{ident}.so"
        warnings = compile_shared_library(compiler, tmp_dir / "model.c", [tmp_dir, NATIVE_DIR, fmi2_header_dir()], lib)
        files = {"modelDescription.xml": native_description(md_xml, guid, digest, compiler.version),
                 f"binaries/{folder}/{ident}.so": lib.read_bytes(), "sources/model.c": source.encode()}
        for f in RUNTIME_FILES:
            files[f"sources/{f}"] = (NATIVE_DIR / f).read_bytes()
        path = write_fmu(dest_dir / f"{t.name}.fmu", files)
    return path, warnings
