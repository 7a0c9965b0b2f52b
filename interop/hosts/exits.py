"""How often a host process ends badly with our PythonFMU FMUs: many processes per host, half of them beside a
second process that loads the machine (a measurement, not a test; README "Which FMU for which host").

``python -m interop.hosts.exits --after 500 --before 100`` runs, per host (FMPy's command line, libcosim,
``ecos simulate``, our C host with ``dlclose``), the exercise (:mod:`interop.hosts.exercise`) of
``cranger.fmu``, ``bsiqv.fmu``, ``reference.fmu``, ``disturbance.fmu`` and ``fmi3/cranger.fmu`` (not in libcosim,
which has no FMI 3.0) in turn, one process each; the host ``loop`` is our master on the paper's loop of the
first four, ended by a normal interpreter exit (:data:`LOOP`), and ``fmpy-default`` is FMPy's command line as
issue 19 ran it (each FMU's default experiment, 80 s):

* ``after``: the FMUs of ``fmus/`` as built (the loader shim in front), no ``LD_PRELOAD``, no ``PYTHONPATH``;
* ``before``: the same FMUs with PythonFMU's own binary back in place (:func:`without_shim`: what the build made
  before the shim) and the Python-side fix switched off (``IQV_PYTHONFMU_EXIT_FIX=0``,
  ``plant_fmu/exit_order.py``), and in the C hosts the old recipe (``LD_PRELOAD`` = libpython, ``PYTHONPATH`` =
  the venv's site-packages), without which they cannot load at all (``--before-bare`` counts that too);
* ``python-fix`` (``--python-fix N``): PythonFMU's binary with the Python-side fix, what a build without a C
  compiler gives (C hosts preloaded as for ``before``).

The second half of each series runs with ``nice -n 10 python -c 'while True: pass'`` beside it, started before
and stopped after that half.  A process counts as failed when it exits non-zero or gives fewer rows than the
exercise has steps.  Every process appends one JSON line to ``--log``; the summary (counts per host, variant,
load and failure) goes to :data:`SUMMARY` and is printed.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

from .exercise import exercise
from .runners import HOSTS, REPO, HostRun, host_env, run

HERE = Path(__file__).resolve().parent
SUMMARY = HERE / "exits.json"
FMUS = ("cranger.fmu", "bsiqv.fmu", "reference.fmu", "disturbance.fmu", "fmi3/cranger.fmu")
#: hosts without FMI 3.0 (measured: libcosim 0.0.6 segfaults on the FMI Reference FMUs' FMI 3.0 Dahlquist too)
NO_FMI3 = frozenset({"libcosim"})


def without_shim(src: Path, dst: Path) -> Path:
    """A copy of a shimmed FMU with PythonFMU's binary back as ``<id>.so`` and no shim configuration."""
    from orchestrator.build import shim

    with zipfile.ZipFile(src) as z, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as out:
        names = z.namelist()
        backends = [n for n in names if n.endswith(shim.BACKEND_SUFFIX)]
        if not backends:
            raise ValueError(f"{src}: no loader shim in it")
        fronts = {b[: -len(shim.BACKEND_SUFFIX)] + ".so" for b in backends}
        for item in z.infolist():
            if item.filename in fronts or item.filename.endswith(shim.CFG_NAME):
                continue
            data = z.read(item)
            if item.filename in backends:
                item = zipfile.ZipInfo(item.filename[: -len(shim.BACKEND_SUFFIX)] + ".so", date_time=item.date_time)
                item.external_attr, item.compress_type = 0o755 << 16, zipfile.ZIP_DEFLATED
            out.writestr(item, data)
    return dst


#: the ``loop`` host: our master on the paper's loop (four FMUs, 2 s), ended by a normal interpreter exit as a
#: user's script would (our own commands end with os._exit, docs/design.md trap F14)
LOOP = """import sys
from orchestrator.cosim.plan import build_cosimulation
from orchestrator.model.scenario import Scenario
sc = Scenario(plant=sys.argv[1], controller=sys.argv[2], reference=sys.argv[3], disturbance=sys.argv[4], t_final=2.0)
cosim, _ = build_cosimulation(sc)
res = cosim.run(2.0, 0.05)
cosim.close()
print(len(res.time))
sys.exit(0 if res.complete else 1)
"""


def _variant_env(variant: str) -> dict[str, str]:
    """``before``: PythonFMU's binary as it is, the Python-side fix switched off (plant_fmu/exit_order.py)."""
    return {"IQV_PYTHONFMU_EXIT_FIX": "0"} if variant.startswith("before") else {}


def _tidy(message: str, scratch: Path) -> str:
    """A failure's last line without the run's scratch paths."""
    return re.sub(re.escape(str(scratch)) + r"/[^/ ]+/", "", message)[:160]


def run_loop(fmus: dict[str, Path], scratch: Path, variant: str) -> HostRun:
    """One process of the ``loop`` host with ``fmus`` (cranger, bsiqv, reference, disturbance)."""
    work = Path(tempfile.mkdtemp(prefix="loop_", dir=scratch))
    env = {**host_env(work), "PYTHONPATH": str(REPO), **_variant_env(variant)}
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", LOOP, *(str(fmus[f]) for f in FMUS[:4])], capture_output=True,
                         text=True, env=env, cwd=work, timeout=300, errors="replace")
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    rows = [[0.0]] * int(res.stdout.split()[-1]) if res.stdout.split() else []
    shutil.rmtree(work, ignore_errors=True)
    return HostRun("loop", res.returncode, [], rows, lines[-1][:300] if res.returncode and lines else "", [],
                   time.perf_counter() - t0)


def run_fmpy_as_issued(fmu: Path, scratch: Path, variant: str) -> HostRun:
    """The ``fmpy-default`` host: ``fmpy simulate FMU --output-file r.csv`` as issue 19 ran it (the FMU's default
    experiment: 80 s, 1,600 steps, no start values)."""
    work = Path(tempfile.mkdtemp(prefix="fmpy_default_", dir=scratch))
    t0 = time.perf_counter()
    res = subprocess.run([str(Path(sys.executable).with_name("fmpy")), "simulate", str(fmu), "--output-file",
                          str(work / "r.csv")], capture_output=True, text=True,
                         env={**host_env(work), **_variant_env(variant)}, cwd=work,
                         timeout=300, errors="replace")
    n = max(0, len((work / "r.csv").read_text().splitlines()) - 1) if (work / "r.csv").is_file() else 0
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    shutil.rmtree(work, ignore_errors=True)
    return HostRun("fmpy-default", res.returncode, [], [[0.0]] * n, lines[-1][:300] if res.returncode and lines else "",
                   [], time.perf_counter() - t0)


def series(host: str, variant: str, n: int, fmus: dict[str, Path], scratch: Path, log: Path) -> None:
    """``n`` processes of ``host``; the second half beside a busy loop."""
    if host in ("loop", "fmpy-default"):
        series_whole(host, variant, n, fmus, scratch, log)
        return
    names = [f for f in FMUS if not (host in NO_FMI3 and f.startswith("fmi3/"))]
    exercises = {f: exercise(fmus[f]) for f in names}
    preload = variant in ("before", "python-fix") and host in ("chost", "ecos")
    env = _variant_env(variant)

    def one(i: int) -> tuple[str, HostRun, int]:
        name = names[i % len(names)]
        return name, run(host, exercises[name], scratch, preload=preload, env=env), exercises[name].steps

    _record_series(host, variant, n, one, scratch, log)


def series_whole(host: str, variant: str, n: int, fmus: dict[str, Path], scratch: Path, log: Path) -> None:
    """``n`` processes of ``loop`` (the paper's loop) or ``fmpy-default`` (the FMI 2.0 FMUs in turn, 80 s each)."""
    names = FMUS[:4]

    def one(i: int) -> tuple[str, HostRun, int]:
        if host == "loop":
            return "paper loop", run_loop(fmus, scratch, variant), 41
        name = names[i % len(names)]
        return name, run_fmpy_as_issued(fmus[name], scratch, variant), 800  # FMPy: every 0.1 s

    _record_series(host, variant, n, one, scratch, log)


def _record_series(host: str, variant: str, n: int, one: Callable[[int], tuple[str, HostRun, int]],
                   scratch: Path, log: Path) -> None:
    """Run ``one(i)`` (the FMU's name, the process's run, the rows it must give) ``n`` times, one JSON line each
    into ``log``; the second half beside a ``nice``d busy loop."""
    loader = None
    try:
        with log.open("a") as out:
            for i in range(n):
                if i >= n // 2 and loader is None:
                    loader = subprocess.Popen(["nice", "-n", "10", sys.executable, "-c", "while True: pass"])
                name, res, want = one(i)
                ok = res.returncode == 0 and len(res.rows) >= want
                out.write(json.dumps({"host": host, "variant": variant, "fmu": name, "loaded": i >= n // 2,
                                      "rc": res.returncode, "signal": res.signal_name, "ok": ok,
                                      "message": _tidy(res.message, scratch), "s": round(res.seconds, 2)}) + "\n")
                out.flush()
    finally:
        if loader is not None:
            loader.send_signal(signal.SIGTERM)
            loader.wait()


def summarise(log: Path) -> dict:
    """Counts per host and variant: processes and failures, quiet and loaded, and the failures' kinds."""
    out: dict[str, dict] = {}
    for line in log.read_text().splitlines():
        r = json.loads(line)
        key = f"{r['host']}/{r['variant']}"
        s = out.setdefault(key, {"quiet": [0, 0], "loaded": [0, 0], "failures": collections.Counter(),
                                 "fmus": collections.Counter()})
        s["loaded" if r["loaded"] else "quiet"][0] += 1
        s["fmus"][r["fmu"]] += 1
        if not r["ok"]:
            s["loaded" if r["loaded"] else "quiet"][1] += 1
            what = r["signal"] or f"rc {r['rc']}"
            s["failures"][f"{r['fmu']}: {what}: {r['message'][:80]}"] += 1
    return {k: {"processes": v["quiet"][0] + v["loaded"][0], "failed": v["quiet"][1] + v["loaded"][1],
                "quiet": {"processes": v["quiet"][0], "failed": v["quiet"][1]},
                "loaded": {"processes": v["loaded"][0], "failed": v["loaded"][1]},
                "fmus": dict(v["fmus"]), "failures": dict(v["failures"].most_common())} for k, v in out.items()}


TITLES = {"fmpy": "FMPy CLI", "libcosim": "libcosim", "ecos": "`ecos simulate`", "chost": "C host (dlclose)",
          "loop": "our master, `sys.exit`", "fmpy-default": "FMPy CLI, 80 s"}
VARIANTS = {"before-bare": "PythonFMU's binary, nothing preloaded", "before": "PythonFMU's binary",
            "python-fix": "PythonFMU's binary + the Python-side fix (built without a compiler)",
            "after": "ours (loader shim)"}


def render(summary: dict) -> str:
    """The markdown table of a summary: per host and variant, failed / processes, quiet and loaded, and why."""
    lines = ["| host | FMUs | failed / processes | quiet | loaded | what failed |", "|---|---|---|---|---|---|"]
    hosts = [h for h in (*HOSTS, "fmpy-default", "loop") if any(k.startswith(h + "/") for k in summary)]
    for h in hosts:
        for v in ("before-bare", "before", "python-fix", "after"):
            s = summary.get(f"{h}/{v}")
            if not s:
                continue
            kinds: dict[str, list[str]] = {}
            for key, count in s["failures"].items():
                fmu, _, what = key.partition(": ")
                kinds.setdefault(what[:48].rstrip(": "), []).extend([fmu.removesuffix(".fmu")] * count)
            why = "; ".join(f"{len(f)}× {k} ({', '.join(dict.fromkeys(f))})" for k, f in kinds.items()) or "–"
            what = VARIANTS[v] + (", libpython preloaded" if v in ("before", "python-fix") and h in ("chost", "ecos")
                                  else "")
            lines.append(f"| {TITLES[h]} | {what} | **{s['failed']} / {s['processes']}** | "
                         f"{s['quiet']['failed']} / {s['quiet']['processes']} | "
                         f"{s['loaded']['failed']} / {s['loaded']['processes']} | {why} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m interop.hosts.exits", description=__doc__.splitlines()[0])
    ap.add_argument("--after", type=int, default=500, help="processes per host with the shipped FMUs (default 500)")
    ap.add_argument("--before", type=int, default=100, help="processes per host without the shim (default 100)")
    ap.add_argument("--python-fix", type=int, default=0,
                    help="processes per host of PythonFMU's binary with the Python-side fix (no compiler's build)")
    ap.add_argument("--before-bare", type=int, default=0,
                    help="processes per C host without the shim and without LD_PRELOAD (default 0)")
    ap.add_argument("--hosts", default=",".join(HOSTS),
                    help=f"comma-separated, of {','.join(HOSTS)},fmpy-default,loop (default {','.join(HOSTS)})")
    ap.add_argument("--fmus", type=Path, default=REPO / "fmus")
    ap.add_argument("--log", type=Path, default=None, help="JSON lines, one per process (default: a temp file)")
    ap.add_argument("--summary", type=Path, default=SUMMARY)
    ap.add_argument("--render", action="store_true", help="only print the table of the summary file")
    args = ap.parse_args(argv)
    if args.render:
        print(render(json.loads(args.summary.read_text())["series"]))
        return 0
    scratch = Path(tempfile.mkdtemp(prefix="iqv_exits_"))
    log = args.log or scratch / "exits.jsonl"
    t0 = time.time()
    try:
        # private copies: a rebuild of fmus/ during the measurement cannot change what is measured
        after = {f: Path(shutil.copy(args.fmus / f, scratch / f.replace("/", "_"))) for f in FMUS}
        before = {f: without_shim(p, scratch / f"before_{p.name}") for f, p in after.items()}
        for host in args.hosts.split(","):
            for variant, n, fmus in (("after", args.after, after), ("before", args.before, before),
                                     ("python-fix", args.python_fix, before),
                                     ("before-bare", args.before_bare if host in ("chost", "ecos") else 0, before)):
                if n:
                    series(host, variant, n, fmus, scratch, log)
                    print(f"{host} {variant}: {n} processes, {time.time() - t0:.0f} s so far", flush=True)
    finally:
        summary = summarise(log) if log.is_file() else {}
        shutil.rmtree(scratch, ignore_errors=True)
    data = {"command": "python -m interop.hosts.exits " + " ".join(argv if argv is not None else sys.argv[1:]),
            "seconds": round(time.time() - t0), "cpus": os.cpu_count(), "series": summary}
    args.summary.write_text(json.dumps(data, indent=1) + "\n")
    for key, s in summary.items():
        print(f"{key:22s} {s['failed']:4d}/{s['processes']:<4d} failed (quiet {s['quiet']['failed']}/"
              f"{s['quiet']['processes']}, loaded {s['loaded']['failed']}/{s['loaded']['processes']})"
              + "".join(f"\n    {v:4d} x {k}" for k, v in s["failures"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
