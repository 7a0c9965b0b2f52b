"""Write and read system-structure files: OSP's ``OspSystemStructure.xml`` and SSP's ``SystemStructure.ssd``.

A :class:`SystemSpec` is what a co-simulation needs besides the FMUs' own
descriptions: components (name -> FMU file), connections (with an optional
linear transformation), parameter values, and the fixed step.  It can be

* written from a scenario (:func:`spec_from_scenario`) so that another master
  (libcosim: ``CosimExecution.from_osp_config_file`` / ``from_ssp_file``) runs
  the same loop, and
* read back (:func:`read_system`) so that a loop assembled in another tool runs
  here unchanged (``iqv-cosim --system FILE``).

FMU sources are written relative to the file's folder.  OSP's format has no
per-connection linear transformation; a spec that needs one must use SSD.

What a system file names is held to where it came from: every component's FMU must lie in the file's
own folder (or below it), or in iqv-cosim's folder of built FMUs (what ``--write-system`` refers to),
or in a folder the user gives (``extra_dirs``, ``iqv-cosim --fmu-dir DIR``); an ``.ssp`` archive's
components must be its own members (:mod:`orchestrator.systems.ssp`).  Two components of one name, a
value without a name, or one value given twice are refused, each in one line.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from ..cosim.master import Connection
from ..errors import FmuError, ScenarioError
from ..fmu import describe_fmu, inspect_fmu
from ..fmu.archive import parse_untrusted_xml
from ..user_files import MAX_USER_FILE_BYTES, read_user_bytes

OSP_NS = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"
SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSPA_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
#: a system-structure file larger than this is refused before it is parsed [bytes] (as every file a user gives)
MAX_SYSTEM_FILE_BYTES = MAX_USER_FILE_BYTES
#: the one name of every component's parameter set in a written SSD: ecos applies the values of one
#: named set only (``ecos simulate --parameterSet iqv-cosim``), libcosim applies them all
PARAMETER_SET = "iqv-cosim"


@dataclasses.dataclass
class SystemSpec:
    """Components, connections, parameter values and timing of a co-simulation.

    ``h_given`` is False when the file states no step (``h`` is then a placeholder: the run takes the
    FMUs' DefaultExperiment, :func:`orchestrator.systems.run.system_timing`).
    """

    components: dict[str, Path]
    connections: list[Connection]
    parameters: dict[str, dict[str, Any]]
    h: float = 0.05
    t0: float = 0.0
    t_final: float | None = None
    name: str = "iqv-cosim"
    h_given: bool = True


def spec_from_scenario(sc: Any) -> SystemSpec:
    """The :class:`SystemSpec` of a :class:`~orchestrator.model.scenario.Scenario` (connections by name)."""
    from ..cosim.plan import build_cosimulation

    cosim, info = build_cosimulation(sc)
    try:
        comps = {n: Path(info["paths"][n]).resolve() for n in cosim.order}
        # the values under the FMUs' own names and units (a mapping's our names are not in the FMU)
        return SystemSpec(comps, list(cosim.connections), {k: dict(v) for k, v in cosim.parameters.items()},
                          sc.h, 0.0, sc.final_time)
    finally:
        cosim.close()


def _folder(folder: str | Path) -> Path:
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenarioError(f"cannot write into {folder}: {exc.strerror or exc}") from None
    return folder


def _types(spec: SystemSpec) -> dict[str, dict[str, str]]:
    return {n: {v.name: v.type for v in inspect_fmu(p).modelVariables} for n, p in spec.components.items()}


#: the SSP/OSP value element of each FMI type (FMI 3 types under their SSP 1.0 names)
_TAGS = {"Real": "Real", "Float64": "Real", "Float32": "Real", "Integer": "Integer", "Enumeration": "Integer",
         "Int8": "Integer", "Int16": "Integer", "Int32": "Integer", "Int64": "Integer", "UInt8": "Integer",
         "UInt16": "Integer", "UInt32": "Integer", "UInt64": "Integer", "Boolean": "Boolean", "String": "String",
         "Binary": "Binary"}


def _value_tag(vtype: str) -> str:
    return _TAGS[vtype]


def _fmt(vtype: str, value: Any) -> str:
    tag = _TAGS[vtype]
    if tag == "Integer":
        return str(int(value))
    if tag == "Boolean":
        return "true" if value else "false"
    if tag == "String":
        return str(value)
    if tag == "Binary":
        return bytes(value).hex() if isinstance(value, (bytes, bytearray)) else str(value)
    return repr(float(value))


def write_osp(spec: SystemSpec, folder: str | Path) -> Path:
    """Write ``folder/OspSystemStructure.xml`` (libcosim's native format)."""
    folder = _folder(folder)
    for c in spec.connections:
        if (c.gain, c.offset) != (1.0, 0.0):
            raise ScenarioError(f"connection {c}: OspSystemStructure.xml has no linear transformation; write SSD")
    types = _types(spec)
    root = ET.Element("OspSystemStructure", {"xmlns": OSP_NS, "version": "0.1"})
    ET.SubElement(root, "StartTime").text = repr(spec.t0)
    ET.SubElement(root, "BaseStepSize").text = repr(spec.h)
    ET.SubElement(root, "Algorithm").text = "fixedStep"
    sims = ET.SubElement(root, "Simulators")
    for name, path in spec.components.items():
        sim = ET.SubElement(sims, "Simulator", name=name, source=os.path.relpath(path, folder))
        values = spec.parameters.get(name, {})
        if values:
            iv = ET.SubElement(sim, "InitialValues")
            for var, val in values.items():
                t = types[name][var]
                e = ET.SubElement(iv, "InitialValue", variable=var)
                ET.SubElement(e, _value_tag(t), value=_fmt(t, val))
    conns = ET.SubElement(root, "Connections")
    for c in spec.connections:
        vc = ET.SubElement(conns, "VariableConnection")
        ET.SubElement(vc, "Variable", simulator=c.src, name=c.src_var)
        ET.SubElement(vc, "Variable", simulator=c.dst, name=c.dst_var)
    ET.indent(root, space="  ")
    out = folder / "OspSystemStructure.xml"
    ET.ElementTree(root).write(out, encoding="utf-8", xml_declaration=True)
    return out


def write_ssd(spec: SystemSpec, folder: str | Path) -> Path:
    """Write ``folder/SystemStructure.ssd`` (SSP 1.0, OSP step-size annotation, inline parameter values)."""
    folder = _folder(folder)
    types = _types(spec)
    q = lambda ns, tag: f"{{{ns}}}{tag}"  # noqa: E731
    ET.register_namespace("ssd", SSD_NS)
    ET.register_namespace("ssc", SSC_NS)
    ET.register_namespace("ssv", SSV_NS)
    ET.register_namespace("osp", OSPA_NS)
    root = ET.Element(q(SSD_NS, "SystemStructureDescription"), name=spec.name, version="1.0")
    system = ET.SubElement(root, q(SSD_NS, "System"), name=spec.name)
    elements = ET.SubElement(system, q(SSD_NS, "Elements"))
    used: dict[str, dict[str, str]] = {n: {} for n in spec.components}
    for c in spec.connections:
        used[c.src][c.src_var] = "output"
        used[c.dst][c.dst_var] = "input"
    for name, path in spec.components.items():
        comp = ET.SubElement(elements, q(SSD_NS, "Component"), name=name, source=os.path.relpath(path, folder),
                             type="application/x-fmu-sharedlibrary")
        connectors = ET.SubElement(comp, q(SSD_NS, "Connectors"))
        for var, kind in used[name].items():
            con = ET.SubElement(connectors, q(SSD_NS, "Connector"), name=var, kind=kind)
            ET.SubElement(con, q(SSC_NS, _TAGS.get(types[name].get(var, "Real"), "Real")))
        values = spec.parameters.get(name, {})
        if values:
            pb = ET.SubElement(comp, q(SSD_NS, "ParameterBindings"))
            binding = ET.SubElement(pb, q(SSD_NS, "ParameterBinding"))
            pv = ET.SubElement(binding, q(SSD_NS, "ParameterValues"))
            ps = ET.SubElement(pv, q(SSV_NS, "ParameterSet"), version="1.0", name=PARAMETER_SET)
            params = ET.SubElement(ps, q(SSV_NS, "Parameters"))
            for var, val in values.items():
                t = types[name][var]
                p = ET.SubElement(params, q(SSV_NS, "Parameter"), name=var)
                ET.SubElement(p, q(SSV_NS, _value_tag(t)), value=_fmt(t, val))
    conns = ET.SubElement(system, q(SSD_NS, "Connections"))
    for c in spec.connections:
        e = ET.SubElement(conns, q(SSD_NS, "Connection"), startElement=c.src, startConnector=c.src_var,
                          endElement=c.dst, endConnector=c.dst_var)
        if (c.gain, c.offset) != (1.0, 0.0):
            ET.SubElement(e, q(SSC_NS, "LinearTransformation"), factor=repr(c.gain), offset=repr(c.offset))
    de = ET.SubElement(root, q(SSD_NS, "DefaultExperiment"), startTime=repr(spec.t0))
    if spec.t_final is not None:
        de.set("stopTime", repr(spec.t_final))
    ann = ET.SubElement(ET.SubElement(de, q(SSD_NS, "Annotations")), q(SSC_NS, "Annotation"),
                        type="com.opensimulationplatform")
    alg = ET.SubElement(ann, q(OSPA_NS, "Algorithm"))
    ET.SubElement(alg, q(OSPA_NS, "FixedStepAlgorithm"), baseStepSize=repr(spec.h))
    ET.indent(root, space="  ")
    out = folder / "SystemStructure.ssd"
    ET.ElementTree(root).write(out, encoding="utf-8", xml_declaration=True)
    return out


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _children(e: ET.Element, name: str) -> list[ET.Element]:
    return [c for c in e if _local(c.tag) == name]


def _child(e: ET.Element, name: str) -> ET.Element | None:
    found = _children(e, name)
    return found[0] if found else None


def _grandchildren(e: ET.Element, child: str, name: str) -> list[ET.Element]:
    c = _child(e, child)
    return _children(c, name) if c is not None else []


def _value(e: ET.Element, where: str) -> float | int | bool | str | bytes:
    """A typed value: ``<Real value=..>`` a finite float, ``<Integer>`` an int, ``<Boolean>`` xs:boolean,
    ``<String>`` its text, ``<Enumeration>`` its item's name (the FMU's declared type turns it into a number),
    ``<Binary>`` hexadecimal bytes."""
    for c in e:
        kind, text = _local(c.tag), c.get("value")
        if kind == "String":
            return "" if text is None else text
        if kind == "Enumeration":
            return _attr(c, "value", where)
        if kind == "Binary":
            try:
                return bytes.fromhex(str(text or "").strip())
            except ValueError:
                raise ScenarioError(f"{where}: Binary value {text!r} is not hexadecimal") from None
        if kind == "Real":
            value = _float(text, f"{where} value")
            if not math.isfinite(value):
                raise ScenarioError(f"{where}: Real value {text!r} is not finite")
            return value
        if kind == "Integer":
            try:
                return int(str(text).strip())
            except ValueError:
                raise ScenarioError(f"{where}: Integer value {text!r} is not an integer") from None
        if kind == "Boolean":
            word = str(text).strip()
            if word not in ("true", "false", "1", "0"):
                raise ScenarioError(f"{where}: Boolean value {text!r} is not one of true, false, 1, 0")
            return word in ("true", "1")
    raise ScenarioError(f"{where}: only Real, Integer, Boolean, String, Enumeration and Binary values are supported")


def _float(text: str | float | None, where: str) -> float:
    try:
        return float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ScenarioError(f"{where}: {text!r} is not a number") from None


def _attr(e: ET.Element, name: str, where: str) -> str:
    val = e.get(name)
    if not val:
        raise ScenarioError(f"{where}: <{_local(e.tag)}> has no {name} attribute")
    return val


class _Sources:
    """Where a system file's FMUs may come from (see the module docstring) and the check of each one."""

    def __init__(self, path: Path, extra_dirs: Sequence[str | Path], own_fmus: bool, archive: str | None) -> None:
        from ..build.paths import fmu_dir

        self.path, self.archive = path, archive
        self.roots = [path.parent.resolve()]
        if own_fmus:
            self.roots.append(fmu_dir().resolve())
        self.roots += [Path(d).resolve() for d in extra_dirs]
        self.names: set[str] = set()

    def component(self, name: str, source: str) -> Path:
        """The resolved FMU of component ``name``; one line for a second component of that name or a
        source outside the allowed folders."""
        if name in self.names:
            raise ScenarioError(f"{self.path}: two components are named {name!r}; each component needs its own "
                                "name")
        self.names.add(name)
        resolved = (self.path.parent / source).resolve()
        if not any(resolved.is_relative_to(root) for root in self.roots):
            where = (f"the archive {self.archive}" if self.archive else
                     f"{self.roots[0]}" + (" and iqv-cosim's built FMUs" if len(self.roots) > 1 else ""))
            raise ScenarioError(f"{self.path}: component {name}'s FMU {source} is outside {where}; an FMU from "
                                "another folder is loaded only if you allow it (iqv-cosim --fmu-dir DIR)")
        return resolved


def _named_value(values: dict[str, Any], var: str, value: Any, where: str) -> None:
    if var in values:
        raise ScenarioError(f"{where}: {var} is given twice; give each value once")
    values[var] = value


def read_system(path: str | Path, extra_dirs: Sequence[str | Path] = (), own_fmus: bool = True,
                archive: str | None = None) -> SystemSpec:
    """Read an ``OspSystemStructure.xml`` or a ``SystemStructure.ssd`` (file or its folder).

    Parameters
    ----------
    path : str or Path
        The file, or a folder holding one of the two.
    extra_dirs : sequence of str or Path, optional
        Folders its FMUs may come from besides the file's own (see the module docstring).
    own_fmus : bool, optional
        Whether iqv-cosim's built FMUs may be named too (not for an ``.ssp``).
    archive : str, optional
        The ``.ssp`` the file was unpacked from: its FMUs must be members.

    Returns
    -------
    SystemSpec
        Components (name -> FMU file), connections, parameter values, step h [s], start and stop time [s].

    Raises
    ------
    ScenarioError
        One line naming the file and what in it cannot be read.
    """
    path = Path(path)
    if path.is_dir():
        for cand in ("OspSystemStructure.xml", "SystemStructure.ssd"):
            if (path / cand).is_file():
                path = path / cand
                break
    if not path.exists():
        raise ScenarioError(f"{path}: no such system-structure file")
    data = read_user_bytes(path, "system-structure file", MAX_SYSTEM_FILE_BYTES)  # bounded: a FIFO stats as 0 B
    try:  # untrusted XML: no entities, no DTD, no network (orchestrator.fmu.archive)
        root = parse_untrusted_xml(path, data, "system-structure file")
    except FmuError as exc:
        raise ScenarioError(str(exc)) from None
    sources = _Sources(path, extra_dirs, own_fmus, archive)
    kind = _local(root.tag)
    if kind in ("OspSystemStructure", "SystemStructureDescription"):
        spec = (_read_osp if kind == "OspSystemStructure" else _read_ssd)(root, sources, path)
        check_system(spec, path)
        return spec
    raise ScenarioError(f"{path}: root element <{kind}> is neither OspSystemStructure nor SystemStructureDescription")


def _read_osp(root: ET.Element, sources: _Sources, path: Path) -> SystemSpec:
    h_el, t0_el = _child(root, "BaseStepSize"), _child(root, "StartTime")
    comps: dict[str, Path] = {}
    params: dict[str, dict[str, Any]] = {}
    for sim in _grandchildren(root, "Simulators", "Simulator"):
        name = _attr(sim, "name", str(path))
        comps[name] = sources.component(name, _attr(sim, "source", f"{path}: simulator {name}"))
        for v in _grandchildren(sim, "InitialValues", "InitialValue"):
            var = _attr(v, "variable", f"{path}: simulator {name}")
            _named_value(params.setdefault(name, {}), var, _value(v, f"{path}: {name}.{var}"), f"{path}: {name}")
    conns = []
    cs = _child(root, "Connections")
    for vc in _grandchildren(root, "Connections", "VariableConnection"):
        ends = _children(vc, "Variable")
        if len(ends) != 2:
            raise ScenarioError(f"{path}: a VariableConnection needs exactly two <Variable> elements, "
                                f"found {len(ends)}")
        a, b = ((_attr(e, "simulator", str(path)), _attr(e, "name", str(path))) for e in ends)
        conns.append(_by_causality(a, b, comps, path))
    if cs is not None and [c for c in cs if _local(c.tag) != "VariableConnection"]:
        raise ScenarioError(f"{path}: only VariableConnection elements are supported")
    h = _float(h_el.text, f"{path}: BaseStepSize") if h_el is not None else 0.05
    t0 = _float(t0_el.text, f"{path}: StartTime") if t0_el is not None else 0.0
    return SystemSpec(comps, conns, params, h, t0, None, path.stem, h_el is not None)


def _causality(comps: dict[str, Path], comp: str, var: str, path: Path) -> str:
    if comp not in comps:
        raise ScenarioError(f"{path}: a connection names simulator '{comp}', which is not among the Simulators "
                            f"({', '.join(comps) or 'none'})")
    v = describe_fmu(comps[comp]).variables.get(var)
    if v is None:
        raise ScenarioError(f"{path}: simulator '{comp}' ({comps[comp].name}) has no variable '{var}'")
    return v.causality


def _by_causality(a: tuple[str, str], b: tuple[str, str], comps: dict[str, Path], path: Path) -> Connection:
    """An OSP VariableConnection lists its two ends in any order: the output is the source (as in libcosim)."""
    ca, cb = _causality(comps, *a, path), _causality(comps, *b, path)
    if ca == "output" and cb == "input":
        return Connection(*a, *b)
    if ca == "input" and cb == "output":
        return Connection(*b, *a)
    raise ScenarioError(f"{path}: VariableConnection {a[0]}.{a[1]} ({ca}) - {b[0]}.{b[1]} ({cb}) "
                        "must join an output and an input")


def check_system(spec: SystemSpec, path: str | Path) -> None:
    """Refuse a system that cannot be what it means: no components, several with no connections, an isolated
    one among several (a single component runs alone, with its inputs at their start values)."""
    if not spec.components:
        raise ScenarioError(f"{path}: the system has no components")
    if len(spec.components) == 1:
        return
    if not spec.connections:
        raise ScenarioError(f"{path}: the system has no connections ({len(spec.components)} components, "
                            "none wired to another)")
    wired = {c.src for c in spec.connections} | {c.dst for c in spec.connections}
    alone = [n for n in spec.components if n not in wired]
    if alone:
        raise ScenarioError(f"{path}: component(s) {', '.join(alone)} connected to nothing; "
                            "connect or remove them")


def _read_ssd(root: ET.Element, sources: _Sources, path: Path) -> SystemSpec:
    system = _child(root, "System")
    if system is None:
        raise ScenarioError(f"{path}: no <ssd:System>")
    comps: dict[str, Path] = {}
    params: dict[str, dict[str, Any]] = {}
    for comp in _grandchildren(system, "Elements", "Component"):
        name = _attr(comp, "name", str(path))
        comps[name] = sources.component(name, _attr(comp, "source", f"{path}: component {name}"))
        for pb in _grandchildren(comp, "ParameterBindings", "ParameterBinding"):
            if pb.get("source"):
                raise ScenarioError(f"{path}: external parameter files ({pb.get('source')}) are not supported; "
                               "inline the values")
            pv = _child(pb, "ParameterValues")
            ps = _child(pv, "ParameterSet") if pv is not None else None
            plist = _child(ps, "Parameters") if ps is not None else None
            for p in (_children(plist, "Parameter") if plist is not None else []):
                var = _attr(p, "name", f"{path}: component {name}")
                _named_value(params.setdefault(name, {}), var, _value(p, f"{path}: {name}.{var}"), f"{path}: {name}")
    conns = []
    for c in _grandchildren(system, "Connections", "Connection"):
        lt = _child(c, "LinearTransformation")
        gain = _float(lt.get("factor", 1.0), f"{path}: LinearTransformation factor") if lt is not None else 1.0
        offset = _float(lt.get("offset", 0.0), f"{path}: LinearTransformation offset") if lt is not None else 0.0
        src, src_var, dst, dst_var = (_attr(c, a, f"{path}: Connection") for a in
                                      ("startElement", "startConnector", "endElement", "endConnector"))
        conns.append(Connection(src, src_var, dst, dst_var, gain, offset, lt is not None))
    h, t0, t_final, h_given = 0.05, 0.0, None, False
    de = _child(root, "DefaultExperiment")
    if de is not None:
        t0 = _float(de.get("startTime", 0.0), f"{path}: startTime")
        t_final = _float(de.get("stopTime"), f"{path}: stopTime") if de.get("stopTime") else None
        for fs in de.iter():
            if _local(fs.tag) == "FixedStepAlgorithm" and fs.get("baseStepSize"):
                h, h_given = _float(fs.get("baseStepSize"), f"{path}: baseStepSize"), True
    return SystemSpec(comps, conns, params, h, t0, t_final, root.get("name", path.stem), h_given)
