"""Memory of a long-lived process that loads our FMUs again and again (what a campaign worker does).

Run: .venv/bin/python benchmarks/bench_memory.py [--cycles 2000] [--mode load|reset]

``load``: each cycle loads, instantiates, initialises, steps 10 times and frees the plant and the
controller FMU (a new ``Fmu`` each time).  ``reset``: the two instances are made once and each cycle
is fmi2Reset + initialise + 10 steps.  Prints the resident set size (RSS) after warm-up and at the
end, and the growth per cycle.
"""

from __future__ import annotations

import argparse
import gc
import resource
import sys

from orchestrator.build.targets import build_fmus, fmu_dir
from orchestrator.fmu import Fmu
from orchestrator.interrupt import exit_process


def rss_kb() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * resource.getpagesize() // 1024


def cycle(fmus: list[Fmu] | None) -> list[Fmu] | None:
    own = fmus is None
    if own:
        fmus = [Fmu(fmu_dir() / f"{n}.fmu") for n in ("cranger", "bsiqv")]
        for f in fmus:
            f.instantiate(0.0, 1.0)
    else:
        for f in fmus:
            f.reset(0.0, 1.0)
    for f in fmus:
        f.initialise({})
    for k in range(10):
        for f in fmus:
            f.do_step(k * 0.05, 0.05)
    if own:
        for f in fmus:
            f.close()
        return None
    return fmus


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cycles", type=int, default=2000)
    ap.add_argument("--mode", choices=("load", "reset"), default="load")
    args = ap.parse_args()
    build_fmus(["cranger", "bsiqv"])
    keep = None if args.mode == "load" else cycle(None) or [Fmu(fmu_dir() / f"{n}.fmu") for n in ("cranger", "bsiqv")]
    if keep is not None:
        for f in keep:
            f.instantiate(0.0, 1.0)
    warm = max(50, args.cycles // 10)
    for _ in range(warm):
        cycle(keep)
    gc.collect()
    r0 = rss_kb()
    for _ in range(args.cycles):
        cycle(keep)
    gc.collect()
    r1 = rss_kb()
    print(f"{args.mode}: {args.cycles} cycles after {warm} warm-up: RSS {r0 / 1024:.1f} -> {r1 / 1024:.1f} MiB, "
          f"{(r1 - r0) / args.cycles:.2f} kB per cycle", flush=True)
    if keep is not None:
        for f in keep:
            f.close()
    sys.stdout.flush()
    exit_process(0)


if __name__ == "__main__":
    main()
