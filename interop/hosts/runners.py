"""One FMU in one host, in a process of its own: FMPy's command line, libcosim, ``ecos simulate``, our C hosts,
and our master (the reference).

Each run gets a fresh, empty ``TMPDIR`` and this process's environment without ``LD_PRELOAD``,
``PYTHONPATH`` and ``PYTHONHOME`` (what a user of the tool has), unless ``preload`` is asked for (the old
recipe for an FMU built without the loader shim: libpython preloaded, the venv's site-packages on
``PYTHONPATH``).  :func:`run` returns a :class:`HostRun`: the exit status, the outputs at t_k, the last
line of stderr, and what the host left in its ``TMPDIR``.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from xml.etree import ElementTree

from .exercise import Exercise

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
#: the hosts, in the table's column order (the master is the reference, not a column)
HOSTS = ("fmpy", "libcosim", "ecos", "chost")
TITLES = {"fmpy": "FMPy CLI (`fmpy simulate`)", "libcosim": "libcosim (libcosimpy)",
          "ecos": "`ecos simulate` (C++)", "chost": "C host (free, dlclose)", "master": "our master"}
TIMEOUT = 300.0
#: (t_k, outputs at t_k) of one run
Rows = tuple[list[float], list[list[float]]]
#: what a runner returns: the finished process and its rows
Ran = tuple[subprocess.CompletedProcess, Rows]


@dataclasses.dataclass
class HostRun:
    """What one host did with one FMU."""

    host: str
    returncode: int | None        #: None: the host could not be started (``message`` says why)
    time: list[float]
    rows: list[list[float]]       #: the exercise's outputs at each ``time``
    message: str                  #: last line of stderr when the run failed ('' otherwise)
    leftovers: list[str]          #: names the host left in its TMPDIR
    seconds: float

    @property
    def signal_name(self) -> str:
        """``SIGSEGV`` ... when the host died of a signal, else ''."""
        if self.returncode is not None and self.returncode < 0:
            try:
                return signal.Signals(-self.returncode).name
            except ValueError:
                return f"signal {-self.returncode}"
        return ""


def host_env(tmpdir: Path, preload: bool = False) -> dict[str, str]:
    """The environment of a host process: no Python variables of ours, its own TMPDIR (and the old preload)."""
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME")}
    env.update(TMPDIR=str(tmpdir), MPLBACKEND="Agg")
    if preload:
        from interop.chost.run import host_environment

        env = host_environment(env)
    return env


def request(ex: Exercise) -> dict[str, object]:
    """``ex`` as the JSON request of :mod:`interop.hosts.libcosim_host` and :mod:`interop.hosts.master_host`."""
    return {"fmu": str(ex.fmu), "start": ex.start, "integers": sorted(ex.integers), "outputs": list(ex.outputs),
            "vrs": ex.vrs, "steps": ex.steps, "h": ex.h}


def _json_rows(stdout: str) -> Rows:
    for line in reversed(stdout.splitlines()):
        if line.startswith("{"):
            data = json.loads(line)
            return data["time"], data["rows"]
    return [], []


def _csv_rows(path: Path, ex: Exercise, prefix: str = "") -> Rows:
    """Rows of a CSV whose header names ``time`` and the outputs (FMPy: ``"x"``; ecos: ``m::x[REAL]``)."""
    if not path.is_file():
        return [], []
    with open(path, newline="") as fh:
        table = list(csv.reader(fh))
    header = [c.strip().split("[")[0].replace("::", ".") for c in table[0]]
    cols = [header.index(prefix + n) for n in ex.outputs]
    t = header.index("time")
    rows = [r for r in table[1:] if r]
    return [float(r[t]) for r in rows], [[float(r[c]) for c in cols] for r in rows]


def _process(cmd: list[str], env: Mapping[str, str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, env=dict(env), cwd=cwd, timeout=TIMEOUT,
                          errors="replace")


def run_fmpy(ex: Exercise, work: Path, env: Mapping[str, str]) -> Ran:
    """``fmpy simulate`` (FMPy's command line, a Python host): the start values, its CSV of every output."""
    out = work / "fmpy.csv"
    starts = [str(x) for n, v in ex.start.items() for x in (n, int(v) if n in ex.integers else repr(v))]
    cmd = [str(Path(sys.executable).with_name("fmpy")), "simulate", str(ex.fmu), "--stop-time", repr(ex.t_final),
           "--output-interval", repr(ex.h), "--output-file", str(out)] + (["--start-values", *starts] if starts else [])
    res = _process(cmd, env, work)
    return res, _csv_rows(out, ex)


def run_libcosim(ex: Exercise, work: Path, env: Mapping[str, str]) -> Ran:
    """libcosimpy in a Python process of its own (:mod:`interop.hosts.libcosim_host`)."""
    res = _process([sys.executable, str(HERE / "libcosim_host.py"), json.dumps(request(ex))], env, work)
    return res, _json_rows(res.stdout)


def ecos_program(work: Path) -> Path:
    """The ``ecos`` program of the ecospy wheel (copied once into ``work/bin``, made executable)."""
    from orchestrator.systems.ecos import ecos_executable

    return ecos_executable(work / "bin")


def write_system(ex: Exercise, folder: Path) -> Path:
    """``folder/SystemStructure.ssd``: one component ``m`` (the FMU) with the start values as one parameter set."""
    from xml.etree import ElementTree as ET

    from orchestrator.systems.structure import PARAMETER_SET, SSD_NS, SSV_NS

    ET.register_namespace("ssd", SSD_NS)
    ET.register_namespace("ssv", SSV_NS)
    root = ET.Element(f"{{{SSD_NS}}}SystemStructureDescription", name="host", version="1.0")
    system = ET.SubElement(root, f"{{{SSD_NS}}}System", name="host")
    comp = ET.SubElement(ET.SubElement(system, f"{{{SSD_NS}}}Elements"), f"{{{SSD_NS}}}Component", name="m",
                         source=os.path.relpath(ex.fmu.resolve(), folder), type="application/x-fmu-sharedlibrary")
    if ex.start:
        values = ET.SubElement(ET.SubElement(ET.SubElement(comp, f"{{{SSD_NS}}}ParameterBindings"),
                                             f"{{{SSD_NS}}}ParameterBinding"), f"{{{SSD_NS}}}ParameterValues")
        params = ET.SubElement(ET.SubElement(values, f"{{{SSV_NS}}}ParameterSet", version="1.0", name=PARAMETER_SET),
                               f"{{{SSV_NS}}}Parameters")
        for n, v in ex.start.items():
            p = ET.SubElement(params, f"{{{SSV_NS}}}Parameter", name=n)
            if n in ex.integers:
                ET.SubElement(p, f"{{{SSV_NS}}}Integer", value=str(int(v)))
            else:
                ET.SubElement(p, f"{{{SSV_NS}}}Real", value=repr(float(v)))
    ET.SubElement(root, f"{{{SSD_NS}}}DefaultExperiment", startTime="0.0", stopTime=repr(ex.t_final))
    folder.mkdir(parents=True, exist_ok=True)
    out = folder / "SystemStructure.ssd"
    ET.ElementTree(root).write(out, encoding="utf-8", xml_declaration=True)
    return out


def run_ecos(ex: Exercise, work: Path, env: Mapping[str, str]) -> Ran:
    """``ecos simulate`` of a one-component SSP folder (the FMU and its start values as a parameter set)."""
    from orchestrator.systems.structure import PARAMETER_SET

    system = work / "system"
    write_system(ex, system)
    cmd = [str(ecos_program(work.parent)), "simulate", "--path", str(system), "--stepSize", repr(ex.h),
           "--stopTime", repr(ex.t_final), "--noParallel", "-l", "err"]
    if ex.start:
        cmd += ["--parameterSet", PARAMETER_SET]
    res = _process(cmd, env, work)
    found = sorted(work.glob("*.csv"))
    return res, _csv_rows(found[-1], ex, "m.") if found else ([], [])


def run_chost(ex: Exercise, work: Path, env: Mapping[str, str]) -> Ran:
    """``interop/chost`` (FMI 2.0) or ``chost3`` (FMI 3.0): load, instantiate, step, free, dlclose, exit."""
    from interop.chost.run import build_host, xml_attr

    exe = build_host(work.parent / "bin", fmi=ex.fmi)
    unzipped = work / "fmu"
    with zipfile.ZipFile(ex.fmu) as z:
        z.extractall(unzipped)
    root = ElementTree.parse(unzipped / "modelDescription.xml").getroot()
    ident = xml_attr(root.find("CoSimulation"), "modelIdentifier", f"{ex.fmu.name}: CoSimulation")
    if ex.fmi == 3:
        cmd = [str(exe), str(unzipped / "binaries" / "x86_64-linux" / f"{ident}.so"),
               xml_attr(root, "instantiationToken", ex.fmu.name), str(unzipped / "resources") + os.sep]
    else:
        cmd = [str(exe), str(unzipped / "binaries" / "linux64" / f"{ident}.so"), xml_attr(root, "guid", ex.fmu.name),
               (unzipped / "resources").as_uri()]
    cmd += [str(ex.steps), repr(ex.h)]
    for n, v in ex.start.items():
        cmd += ["-n", f"{ex.vrs[n]}={int(v)}"] if n in ex.integers else ["-p", f"{ex.vrs[n]}={v!r}"]
    cmd += ["-o", ",".join(str(ex.vrs[n]) for n in ex.outputs)]
    res = _process(cmd, env, work)
    times, rows = [], []
    for line in res.stdout.splitlines():
        if line and not line.startswith("#"):
            fields = line.split()
            times.append(float(fields[1]))
            rows.append([float(x) for x in fields[2:]])
    return res, (times, rows)


def run_master(exercises: list[Exercise], scratch: Path) -> dict[Path, HostRun]:
    """Our master on every exercise, in one process (:mod:`interop.hosts.master_host`): FMU -> its run."""
    scratch.mkdir(parents=True, exist_ok=True)
    env = {**host_env(scratch), "PYTHONPATH": str(REPO)}
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "interop.hosts.master_host"], capture_output=True, text=True,
                         input=json.dumps([request(e) for e in exercises]), env=env, cwd=REPO, timeout=TIMEOUT * 4)
    seconds = (time.perf_counter() - t0) / max(1, len(exercises))
    found = {}
    for line in res.stdout.splitlines():
        if line.startswith("{"):
            data = json.loads(line)
            found[data["fmu"]] = data
    out = {}
    for e in exercises:
        data = found.get(str(e.fmu), {"error": f"no result (master exited {res.returncode}): "
                                               f"{(res.stderr.strip().splitlines() or [''])[-1][:200]}"})
        ok = "error" not in data
        out[e.fmu] = HostRun("master", res.returncode if ok else 1, data.get("time", []), data.get("rows", []),
                             "" if ok else data["error"][:300], [], seconds)
    return out


RUNNERS: dict[str, Callable[[Exercise, Path, Mapping[str, str]], Ran]] = {
    "fmpy": run_fmpy, "libcosim": run_libcosim, "ecos": run_ecos, "chost": run_chost}


def run(host: str, ex: Exercise, scratch: Path, preload: bool = False, env: Mapping[str, str] | None = None) -> HostRun:
    """Run ``ex`` in ``host`` with a fresh TMPDIR (and work folder) under ``scratch``; both are removed after.
    ``env``: more environment variables for the host."""
    scratch.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f"{host}_", dir=scratch))
    tmpdir = work / "tmp"
    tmpdir.mkdir()
    t0 = time.perf_counter()
    try:
        res, (times, rows) = RUNNERS[host](ex, work, {**host_env(tmpdir, preload), **(env or {})})
        rc, err = res.returncode, res.stderr
    except (OSError, subprocess.SubprocessError, RuntimeError, ValueError) as exc:
        rc, err, times, rows = None, f"{type(exc).__name__}: {exc}", [], []
    seconds = time.perf_counter() - t0
    leftovers = sorted(p.name for p in tmpdir.iterdir())
    shutil.rmtree(work, ignore_errors=True)
    lines = [ln.strip() for ln in (err or "").splitlines() if ln.strip()]
    return HostRun(host, rc, times, rows, (lines[-1][:300] if lines else "") if rc != 0 else "", leftovers, seconds)
