"""Compile ``chost.c`` and run a PythonFMU FMU in it, outside any Python process.

``python -m interop.chost.run [FMU] [--steps N] [--set name=value ...]`` prints the outputs;
:func:`run_fmu` returns them parsed.

A PythonFMU binary does not link libpython: every ``Py_*`` symbol is resolved
from the host process (``docs/design.md``, trap F11).  A non-Python host
therefore needs

* ``LD_PRELOAD=<libpython3.X.so>`` of a Python with the FMU's dependencies;
  :func:`find_libpython` takes the one of the interpreter running this module
  (``sysconfig`` ``LIBDIR`` + ``INSTSONAME``/``LDLIBRARY``; for a venv that is
  the base installation, e.g. pyenv's ``~/.pyenv/versions/3.11.7/lib``), and
* ``PYTHONPATH=<site-packages>`` so that the embedded interpreter imports the
  venv's numpy; an embedded libpython only sees its own installation's
  site-packages otherwise.  The libpython and the site-packages must be of the
  same Python version (compiled extension modules are version-specific).

The C host leaves the library loaded at exit (no ``dlclose``; see ``chost.c``).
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

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
SOURCE = HERE / "chost.c"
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


def build_host(build_dir: Path = DEFAULT_BUILD, gcc: str = "gcc") -> Path:
    """Compile ``chost.c`` into ``build_dir/chost`` (skipped if the binary is newer than the source)."""
    exe = Path(build_dir) / "chost"
    if exe.is_file() and exe.stat().st_mtime >= SOURCE.stat().st_mtime:
        return exe
    if shutil.which(gcc) is None:
        raise HostError(f"C compiler '{gcc}' not found on PATH")
    exe.parent.mkdir(parents=True, exist_ok=True)
    tmp = exe.with_name(f"chost.{os.getpid()}.part")
    cmd = [gcc, *CFLAGS, f"-I{fmi2_header_dir()}", str(SOURCE), "-o", str(tmp), "-ldl"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0 or res.stderr.strip():
        tmp.unlink(missing_ok=True)
        raise HostError(f"gcc failed (rc {res.returncode}): {' '.join(cmd)}\n{res.stderr}")
    os.replace(tmp, exe)
    return exe


def find_libpython() -> Path:
    """The shared libpython of the running interpreter, to be preloaded into the C host.

    ``$IQV_LIBPYTHON`` overrides the search.  Raises :class:`HostError`
    explaining what to do when there is none (a Python built without
    ``--enable-shared``).
    """
    override = os.environ.get("IQV_LIBPYTHON")
    if override:
        if not Path(override).is_file():
            raise HostError(f"IQV_LIBPYTHON={override} does not exist")
        return Path(override)
    cv = sysconfig.get_config_var
    names = [n for n in (cv("INSTSONAME"), cv("LDLIBRARY")) if n and ".so" in n]
    names.append(f"libpython{sys.version_info.major}.{sys.version_info.minor}.so.1.0")
    dirs = [cv("LIBDIR"), cv("LIBPL"), os.path.join(sys.base_prefix, "lib")]
    if cv("MULTIARCH") and cv("LIBDIR"):
        dirs.append(os.path.join(cv("LIBDIR"), cv("MULTIARCH")))
    tried = []
    for d in dict.fromkeys(x for x in dirs if x):
        for n in dict.fromkeys(names):
            p = Path(d) / n
            tried.append(str(p))
            if p.is_file():
                return p.resolve()
    shared = cv("Py_ENABLE_SHARED")
    why = ("this interpreter was built without --enable-shared (Py_ENABLE_SHARED = 0), so there is no "
           "libpython to preload; with pyenv: env PYTHON_CONFIGURE_OPTS=--enable-shared pyenv install "
           f"--force {sys.version.split()[0]}; on Debian: apt-get install libpython"
           f"{sys.version_info.major}.{sys.version_info.minor}" if not shared else
           "the library was not found where sysconfig says it is")
    raise HostError(f"cannot find the shared libpython of {sys.executable} (Python {sys.version.split()[0]}, "
                    f"base prefix {sys.base_prefix}): {why}. Tried: {', '.join(tried)}. "
                    "Set IQV_LIBPYTHON=/path/to/libpython3.X.so to use another one (same Python version as "
                    "the site-packages on PYTHONPATH).")


def site_packages() -> list[str]:
    """The running interpreter's site-packages (the venv's when run from a venv)."""
    paths = sysconfig.get_paths()
    return list(dict.fromkeys(p for p in (paths["purelib"], paths["platlib"]) if p and os.path.isdir(p)))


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
    out = {}
    for sv in root.iter("ScalarVariable"):
        typ = next(iter(sv)).tag
        out[xml_attr(sv, "name", "ScalarVariable")] = (int(xml_attr(sv, "valueReference", "ScalarVariable")), typ)
    return out


def run_fmu(fmu: str | Path = DEFAULT_FMU, steps: int = 1600, h: float = 0.05,
            params: Mapping[str, float] | None = None, inputs: Mapping[str, float] | None = None,
            outputs: Sequence[str] = ("x", "y", "psi", "u", "v", "r"), every: int = 1,
            logging: bool = False, dlclose: bool = False, timeout: float = 120.0,
            build_dir: Path = DEFAULT_BUILD, preload_python: bool | None = None) -> dict[str, Any]:
    """Run ``fmu`` in the C host with constant ``inputs`` (set before every step) for ``steps`` steps.

    ``preload_python``: start the host with libpython preloaded (:func:`host_environment`); default:
    only for a PythonFMU FMU (one with ``resources/slavemodule.txt``).  A native FMU such as
    ``fmus/cranger_me.fmu`` runs without it.

    Returns ``{"outputs": names, "steps": [k...], "time": [t...], "rows": [[...]...],
    "us_per_step": float, "stderr": str, "env": {"LD_PRELOAD": ..., "PYTHONPATH": ...}}`` (``env``: the
    two variables as set for the host, absent when not set); row 0 is the state after initialisation.
    """
    exe = build_host(build_dir)
    fmu = Path(fmu)
    if not fmu.is_file():
        raise HostError(f"{fmu}: no such FMU (build it with .venv/bin/iqv-build)")
    with zipfile.ZipFile(fmu) as z:
        is_pythonfmu = "resources/slavemodule.txt" in z.namelist()
    if preload_python is None:
        preload_python = is_pythonfmu
    if preload_python:
        env = host_environment()
    else:
        env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME")}
    with tempfile.TemporaryDirectory(prefix="chost_fmu_") as tmp:
        with zipfile.ZipFile(fmu) as z:
            z.extractall(tmp)
        root = ElementTree.parse(Path(tmp) / "modelDescription.xml").getroot()
        ident = xml_attr(root.find("CoSimulation"), "modelIdentifier", f"{fmu.name}: CoSimulation")
        variables = _variables(root)

        def ref(name: str, kind: str | None = None) -> tuple[int, str]:
            if name not in variables:
                raise HostError(f"{fmu.name}: no variable named {name!r}")
            vr, typ = variables[name]
            if kind and typ != kind:
                raise HostError(f"{fmu.name}: {name} is {typ}, not {kind}")
            return vr, typ

        cmd = [str(exe), str(Path(tmp) / "binaries" / "linux64" / f"{ident}.so"), xml_attr(root, "guid", fmu.name),
               (Path(tmp) / "resources").as_uri(), str(steps), repr(float(h))]
        for name, value in (params or {}).items():
            vr, typ = ref(name)
            cmd += ["-n", f"{vr}={int(value)}"] if typ == "Integer" else ["-p", f"{vr}={float(value)!r}"]
        for name, value in (inputs or {}).items():
            cmd += ["-i", f"{ref(name, 'Real')[0]}={float(value)!r}"]
        cmd += ["-o", ",".join(str(ref(n, "Real")[0]) for n in outputs), "-e", str(every)]
        if logging:
            cmd.append("-v")
        if dlclose:
            cmd.append("--dlclose")
        res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout, cwd=tmp)
    if res.returncode != 0:
        raise HostError(f"chost exited with {res.returncode} (LD_PRELOAD={env.get('LD_PRELOAD', '')}, "
                        f"PYTHONPATH={env.get('PYTHONPATH', '')}):\n{res.stderr[-3000:]}")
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
            "stderr": res.stderr, "env": {k: env[k] for k in ("LD_PRELOAD", "PYTHONPATH") if k in env}}


def _assignments(items: Sequence[str]) -> dict[str, float]:
    out = {}
    for item in items:
        name, _, value = item.partition("=")
        out[name] = float(value)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m interop.chost.run",
                                 description="Run a PythonFMU FMU in the C host (LD_PRELOAD'ed libpython).")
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
    print(f"# LD_PRELOAD={res['env'].get('LD_PRELOAD', '')}\n# PYTHONPATH={res['env'].get('PYTHONPATH', '')}")
    print("step time " + " ".join(res["outputs"]))
    for k, t, row in zip(res["steps"], res["time"], res["rows"]):
        print(k, f"{t:.6g}", " ".join(f"{v:.12g}" for v in row))
    print(f"# {res['us_per_step']:.1f} us per step (setReal + doStep + getReal)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
