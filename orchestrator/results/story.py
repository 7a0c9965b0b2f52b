"""What happens in a run, as sentences derived from its own data (the README's account of the default run).

:func:`input_episodes` finds the intervals an applied input sits at its limit; :func:`run_story` turns a run's
data and metrics into a few sentences: the start and the turn, the travel direction, each episode at a limit
(a later one is a second manoeuvre), the law's unsaturated demand, the largest yaw rate after the start, and
when ||e|| settles.  Every number comes from the data; nothing here is typed in.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from .heading import continuous_offset, heading_figures, heading_series

#: episodes at a limit closer than this are one [s]
MERGE_GAP = 0.2
#: an episode at a limit that starts this long after the previous one ended is a new manoeuvre [s]
NEW_MANOEUVRE = 5.0


#: the adaptive estimates' symbols
ESTIMATES = {"w1_hat": "ŵ1", "w2_hat": "ŵ2"}


class Episode(NamedTuple):
    """An interval an applied input sits at its limit [s]."""

    start: float
    end: float

    @property
    def duration(self) -> float:
        return self.end - self.start


def input_episodes(t: np.ndarray, applied: np.ndarray, limit: float) -> list[Episode]:
    """The intervals over which the applied input (row k: what acted over [t_(k-1), t_k]) is at +-limit."""
    t, applied = np.asarray(t, dtype=float), np.asarray(applied, dtype=float)
    at = np.abs(applied[1:]) >= limit * (1 - 1e-12)
    out: list[Episode] = []
    for k in np.nonzero(at)[0]:
        a, b = float(t[k]), float(t[k + 1])
        if out and a - out[-1].end <= MERGE_GAP:
            out[-1] = Episode(out[-1].start, b)
        else:
            out.append(Episode(a, b))
    return out


def _span(e: Episode) -> str:
    return f"{e.start:.3g}–{e.end:.4g} s"


def run_story(data: Mapping[str, np.ndarray], metrics: Mapping[str, Any], limits: Mapping[str, float]) -> list[str]:
    """Sentences on what the run does (module docstring)."""
    t = np.asarray(data["time"], dtype=float)
    s = heading_series(data)
    fig = heading_figures(t, s)
    off = continuous_offset(t, s)
    psi0 = math.degrees(float(np.asarray(data["psi"])[0]))
    turn = math.degrees(float(off[-1] - off[0])) if np.isfinite(off[[0, -1]]).all() else math.nan
    out = [f"The vessel starts at ψ0 = {psi0:.1f}° at rest, turns by {abs(turn):.0f}° "
           f"({'clockwise, to starboard' if turn > 0 else 'anticlockwise, to port'}) and ends "
           + ("stern first (late ψ − ψ_d ≈ " if fig.stern_first else "bow first (late ψ − ψ_d ≈ ")
           + f"{math.degrees(fig.late_offset):.0f}°)."]
    manoeuvres: list[list[str]] = []
    for key, sym, unit in (("tau_r", "τ_r", "N·m"), ("tau_u", "τ_u", "N")):
        lim = limits.get(f"{key}_max")
        if lim is None or f"{key}_applied" not in data:
            continue
        eps = input_episodes(t, data[f"{key}_applied"], lim)
        if not eps:
            continue
        total = sum(e.duration for e in eps)
        text = (f"{sym} is at its ±{lim:g} {unit} limit for {total:.1f} s in {len(eps)} episode"
                f"{'s' if len(eps) > 1 else ''}: " + ", ".join(_span(e) for e in eps))
        demand = data.get(f"{key}_demand")
        if demand is not None and np.isfinite(demand).any():
            k = int(np.nanargmax(np.abs(demand)))
            text += (f"; the law's unsaturated demand peaks at {abs(float(demand[k])):.3g} {unit} "
                     f"({abs(float(demand[k])) / lim:.2g} × the limit) at t = {t[k]:.3g} s")
        manoeuvres.append([text + "."])
        later = [e for i, e in enumerate(eps) if i and e.start - eps[i - 1].end > NEW_MANOEUVRE]
        if later and key == "tau_r":
            first = later[0]
            after = t >= first.start
            r = np.degrees(np.asarray(data["r"], dtype=float))
            j = int(np.argmax(np.abs(np.where(after, r, 0.0))))
            manoeuvres[-1].append(f"From {first.start:.3g} s on a second manoeuvre: τ_r back at its limit, the yaw "
                                  f"rate up to {abs(r[j]):.0f}°/s at {t[j]:.3g} s.")
    for m in manoeuvres:
        out += m
    est = [n for n in ESTIMATES if n in data]
    if est:
        out.append("The adaptive estimates only grow: " + ", ".join(
            f"{ESTIMATES[n]} from {float(data[n][0]):.3g} to {float(data[n][-1]):.3g}" for n in est) + ".")
    settle = metrics.get("settling_time")
    band = metrics.get("settling_band", 0.1)
    if isinstance(settle, (int, float)) and math.isfinite(settle):
        out.append(f"‖e‖ enters the {band:g} m settling band for good at {settle:.4g} s.")
    else:
        out.append(f"‖e‖ is outside the {band:g} m settling band at the end.")
    return out


def format_story(sentences: Sequence[str]) -> str:
    """The sentences as one paragraph."""
    return " ".join(sentences)
