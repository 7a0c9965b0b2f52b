"""Compile ``chost.c`` (FMI 2.0) or ``chost3.c`` (FMI 3.0) and run an FMU in it, outside any Python process.

``python -m interop.chost.run [FMU] [--steps N] [--set name=value ...]`` prints the outputs;
:func:`run_fmu` returns them parsed.

The hosts behave like the common importers: load, instantiate, step, terminate, free, ``dlclose``,
return from ``main``.  Our PythonFMU FMUs need nothing from them: their binary is the loader shim
(:mod:`orchestrator.build.shim`), which finds the Python they were built with.  Native FMUs need
nothing either.  Only a PythonFMU FMU built *without* the shim (no C compiler at build time) needs

* ``LD_PRELOAD=<libpython3.X.so>`` of a Python with the FMU's dependencies (:func:`find_libpython`:
  the running interpreter's, ``sysconfig`` ``LIBDIR`` + ``INSTSONAME``/``LDLIBRARY``; for a venv the
  base installation's, e.g. pyenv's ``~/.pyenv/versions/3.11.7/lib``), and
* ``PYTHONPATH=<site-packages>`` so that the embedded interpreter imports the venv's numpy,

(``docs/design.md``, traps F11 and F12); :func:`run_fmu` sets both variables for such an FMU only.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

from orchestrator.build import shim

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
SOURCE = HERE / "chost.c"
#: the host program of each FMI version
SOURCES = {2: SOURCE, 3: HERE / "chost3.c"}
DEFAULT_BUILD = HERE.parent / "build"
DEFAULT_FMU = REPO / "fmus" / "cranger.fmu"
CFLAGS = ["-O2", "-std=c99", "-Wall", "-Wextra", "-Werror"]


class HostError(RuntimeError):
    """The C host could not be built or run (the message says why)."""


def xml_attr(e: ElementTree.Element | None, name: str, where: str) -> str:
    """The attribute ``name`` of the model-description element ``e``; HostError if either is missing."""
    val = e.get(name) if e is not None else None
    if val is None:
        raise HostError(f"{where}: no {name} attribute in the model description")
    return val


def fmi2_header_dir() -> Path:
    import fmpy

    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise HostError(f"FMPy's FMI 2 headers not found in {d}")
    return d


def build_host(build_dir: Path = DEFAULT_BUILD, gcc: str = "gcc", fmi: int = 2) -> Path:
    """Compile ``chost.c`` (``fmi=3``: ``chost3.c``) into ``build_dir`` (skipped if the binary is newer than
    the source)."""
    source = SOURCES[fmi]
    return compile_host(source, Path(build_dir) / source.stem, gcc, HostError)


def compile_host(source: Path, exe: Path, cc: str, error: type[Exception] = RuntimeError) -> Path:
    """Compile the C host ``source`` into ``exe`` with :data:`CFLAGS` and FMPy's FMI headers (skipped if
    ``exe`` is newer than ``source``); written under a temporary name and renamed, ``error`` if it fails."""
    if exe.is_file() and exe.stat().st_mtime >= source.stat().st_mtime:
        return exe
    if shutil.which(cc) is None:
        raise error(f"C compiler '{cc}' not found on PATH")
    exe.parent.mkdir(parents=True, exist_ok=True)
    tmp = exe.with_name(f"{exe.name}.{os.getpid()}.part")
    cmd = [cc, *CFLAGS, f"-I{fmi2_header_dir()}", str(source), "-o", str(tmp), "-ldl"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0 or res.stderr.strip():
        tmp.unlink(missing_ok=True)
        raise error(f"compiling {source.name} failed (rc {res.returncode}): {' '.join(cmd)}\n{res.stderr}")
    os.replace(tmp, exe)
    return exe


def find_libpython() -> Path:
    """The shared libpython of the running interpreter, to be preloaded into a C host (for an FMU built
    without the loader shim).

    ``$IQV_LIBPYTHON`` overrides the search.  Raises :class:`HostError`
    explaining what to do when there is none (a Python built without
    ``--enable-shared``).
    """
    override = os.environ.get("IQV_LIBPYTHON")
    if override:
        if not Path(override).is_file():
            raise HostError(f"IQV_LIBPYTHON={override} does not exist")
        return Path(override)
    found = shim.find_libpython()
    if found is not None:
        return found
    cv = sysconfig.get_config_var
    shared = cv("Py_ENABLE_SHARED")
    why = ("this interpreter was built without --enable-shared (Py_ENABLE_SHARED = 0), so there is no "
           "libpython to preload; with pyenv: env PYTHON_CONFIGURE_OPTS=--enable-shared pyenv install "
           f"--force {sys.version.split()[0]}; on Debian: apt-get install libpython"
           f"{sys.version_info.major}.{sys.version_info.minor}" if not shared else
           f"the library was not found where sysconfig says it is ({cv('LIBDIR')})")
    raise HostError(f"cannot find the shared libpython of {sys.executable} (Python {sys.version.split()[0]}, "
                    f"base prefix {sys.base_prefix}): {why}. "
                    "Set IQV_LIBPYTHON=/path/to/libpython3.X.so to use another one (same Python version as "
                    "the site-packages on PYTHONPATH).")


def site_packages() -> list[str]:
    """The running interpreter's site-packages (the venv's when run from a venv)."""
    return shim.site_packages()


def host_environment(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for the C host: LD_PRELOAD = libpython, PYTHONPATH = site-packages."""
    env = dict(os.environ if base is None else base)
    lib = str(find_libpython())
    env["LD_PRELOAD"] = lib + ((" " + env["LD_PRELOAD"]) if env.get("LD_PRELOAD") else "")
    env["PYTHONPATH"] = os.pathsep.join(site_packages())
    env.pop("PYTHONHOME", None)
    env["PYTHONNOUSERSITE"] = "1"
    return env


def _variables(root: ElementTree.Element) -> dict[str, tuple[int, str]]:
    """name -> (value reference, "Real" or "Integer"...) of an FMI 2.0 or 3.0 model description."""
    out: dict[str, tuple[int, str]] = {}
    if root.get("fmiVersion", "").startswith("3"):
        kinds = {"Float64": "Real", "Int32": "Integer"}
        for v in root.find("ModelVariables") or ():
            out[xml_attr(v, "name", v.tag)] = (int(xml_attr(v, "valueReference", v.tag)), kinds.get(v.tag, v.tag))
        return out
    for sv in root.iter("ScalarVariable"):
        typ = next(iter(sv)).tag
        out[xml_attr(sv, "name", "ScalarVariable")] = (int(xml_attr(sv, "valueReference", "ScalarVariable")), typ)
    return out


def needs_preload(fmu: Path) -> bool:
    """Whether ``fmu`` is a PythonFMU FMU without the loader shim (it needs libpython preloaded in a C host)."""
    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
    return "resources/slavemodule.txt" in names and f"resources/{shim.CFG_NAME}" not in names


def run_fmu(fmu: str | Path = DEFAULT_FMU, steps: int = 1600, h: float = 0.05,
            params: Mapping[str, float] | None = None, inputs: Mapping[str, float] | None = None,
            outputs: Sequence[str] = ("x", "y", "psi", "u", "v", "r"), every: int = 1,
            logging: bool = False, dlclose: bool = True, timeout: float = 120.0,
            build_dir: Path = DEFAULT_BUILD, preload_python: bool | None = None,
            env: Mapping[str, str] | None = None, check: bool = True) -> dict[str, Any]:
    """Run ``fmu`` (FMI 2.0 in ``chost``, FMI 3.0 in ``chost3``) with constant ``inputs`` (set before every
    step) for ``steps`` steps.

    ``preload_python``: start the host with libpython preloaded (:func:`host_environment`); default:
    only for a PythonFMU FMU built without the loader shim (:func:`needs_preload`).  ``dlclose``: the
    host unloads the library before it returns (the default, as most importers do).  ``env``: the
    host's environment (default this process's without ``LD_PRELOAD``, ``PYTHONPATH``, ``PYTHONHOME``).
    ``check``: raise :class:`HostError` when the host exits non-zero (else see ``returncode``).

    Returns ``{"outputs": names, "steps": [k...], "time": [t...], "rows": [[...]...],
    "us_per_step": float, "stderr": str, "returncode": int, "env": {"LD_PRELOAD": ..., "PYTHONPATH": ...}}``
    (``env``: the two variables as set for the host, absent when not set); row 0 is the state after
    initialisation.
    """
    fmu = Path(fmu)
    if not fmu.is_file():
        raise HostError(f"{fmu}: no such FMU (build it with .venv/bin/iqv-build)")
    if preload_python is None:
        preload_python = needs_preload(fmu)
    base = {k: v for k, v in (os.environ if env is None else env).items()
            if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME")}
    run_env = host_environment(base) if preload_python else base
    with tempfile.TemporaryDirectory(prefix="chost_fmu_") as tmp:
        with zipfile.ZipFile(fmu) as z:
            z.extractall(tmp)
        root = ElementTree.parse(Path(tmp) / "modelDescription.xml").getroot()
        fmi3 = root.get("fmiVersion", "").startswith("3")
        exe = build_host(build_dir, fmi=3 if fmi3 else 2)
        ident = xml_attr(root.find("CoSimulation"), "modelIdentifier", f"{fmu.name}: CoSimulation")
        variables = _variables(root)

        def ref(name: str, kind: str | None = None) -> tuple[int, str]:
            if name not in variables:
                raise HostError(f"{fmu.name}: no variable named {name!r}")
            vr, typ = variables[name]
            if kind and typ != kind:
                raise HostError(f"{fmu.name}: {name} is {typ}, not {kind}")
            return vr, typ

        if fmi3:
            cmd = [str(exe), str(Path(tmp) / "binaries" / "x86_64-linux" / f"{ident}.so"),
                   xml_attr(root, "instantiationToken", fmu.name), str(Path(tmp) / "resources") + os.sep]
        else:
            cmd = [str(exe), str(Path(tmp) / "binaries" / "linux64" / f"{ident}.so"), xml_attr(root, "guid", fmu.name),
                   (Path(tmp) / "resources").as_uri()]
        cmd += [str(steps), repr(float(h))]
        for name, value in (params or {}).items():
            vr, typ = ref(name)
            cmd += ["-n", f"{vr}={int(value)}"] if typ == "Integer" else ["-p", f"{vr}={float(value)!r}"]
        for name, value in (inputs or {}).items():
            cmd += ["-i", f"{ref(name, 'Real')[0]}={float(value)!r}"]
        cmd += ["-o", ",".join(str(ref(n, "Real")[0]) for n in outputs), "-e", str(every)]
        if logging:
            cmd.append("-v")
        if not dlclose:
            cmd.append("--no-dlclose")
        res = subprocess.run(cmd, capture_output=True, text=True, env=run_env, timeout=timeout, cwd=tmp)
    if res.returncode != 0 and check:
        raise HostError(f"{exe.name} exited with {res.returncode} (LD_PRELOAD={run_env.get('LD_PRELOAD', '')}, "
                        f"PYTHONPATH={run_env.get('PYTHONPATH', '')}):\n{res.stderr[-3000:]}")
    ks, ts, rows, us = [], [], [], float("nan")
    for line in res.stdout.splitlines():
        m = re.match(r"# us_per_step (\S+)", line)
        if m:
            us = float(m.group(1))
        elif line and not line.startswith("#"):
            fields = line.split()
            ks.append(int(fields[0]))
            ts.append(float(fields[1]))
            rows.append([float(x) for x in fields[2:]])
    return {"outputs": list(outputs), "steps": ks, "time": ts, "rows": rows, "us_per_step": us,
            "stderr": res.stderr, "returncode": res.returncode,
            "env": {k: run_env[k] for k in ("LD_PRELOAD", "PYTHONPATH") if k in run_env}}


def _assignments(items: Sequence[str]) -> dict[str, float]:
    out = {}
    for item in items:
        name, _, value = item.partition("=")
        out[name] = float(value)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m interop.chost.run",
                                 description="Run an FMU (FMI 2.0 or 3.0) in the C host (load, step, free, dlclose).")
    ap.add_argument("fmu", nargs="?", type=Path, default=DEFAULT_FMU)
    ap.add_argument("--steps", type=int, default=1600)
    ap.add_argument("--h", type=float, default=0.05)
    ap.add_argument("--input", action="append", default=[], metavar="NAME=VALUE",
                    help="constant input (default: tau_u=90 tau_r=3 f_u=15)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="parameter")
    ap.add_argument("--output", action="append", default=[], metavar="NAME",
                    help="output to print (default: x y psi u v r)")
    ap.add_argument("--every", type=int, default=100)
    args = ap.parse_args(argv)
    inputs = _assignments(args.input) if args.input else {"tau_u": 90.0, "tau_r": 3.0, "f_u": 15.0}
    try:
        res = run_fmu(args.fmu, args.steps, args.h, _assignments(args.set), inputs,
                      args.output or ("x", "y", "psi", "u", "v", "r"), args.every)
    except HostError as exc:
        print(f"chost.run: error: {exc}", file=sys.stderr)
        return 2
    for name, value in res["env"].items():  # only for an FMU built without the loader shim
        print(f"# {name}={value}")
    print("step time " + " ".join(res["outputs"]))
    for k, t, row in zip(res["steps"], res["time"], res["rows"]):
        print(k, f"{t:.6g}", " ".join(f"{v:.12g}" for v in row))
    print(f"# {res['us_per_step']:.1f} us per step (setReal + doStep + getReal)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
