"""What a run's results say at a glance: the summary table, the warnings and the paper comparison.

:func:`assess` looks at a finished run (its plant-view columns, the indices of
:mod:`orchestrator.results.metrics` and its :class:`~orchestrator.model.context.RunContext`) and returns an
:class:`Assessment`: the
heading figures (:mod:`orchestrator.results.heading`), command chattering, the warnings an engineer must
not miss, and whether the paper's numbers belong next to ours (:mod:`orchestrator.paper.case`).
``Assessment.as_metrics()`` is what ``metrics.json`` records; :func:`format_summary` prints a
``metrics.json`` dictionary as the table ``iqv-cosim`` shows.

Warnings (each one line with the measured figure; thresholds below, with units):

* ``chattering_tau_u`` / ``chattering_tau_r`` -- the *commanded* input changes sign (outside a
  dead band of ``CHATTER_DEADBAND`` x its limit) at least ``CHATTER_RATE`` times per second in
  windows of ``CHATTER_WINDOW`` s that add up to ``CHATTER_MIN_TIME`` s or more;
* ``saturation_tau_u`` / ``saturation_tau_r`` -- the applied input sits at its limit for at least
  ``SATURATION_SHARE`` of the run;
* ``not_settled`` -- the position error ||e|| is still outside the settling band at the end;
* ``final_error`` -- ||e|| at the end exceeds ``FINAL_ERROR_LIMIT`` m;
* ``paper_ratio_<index>`` -- (only for the paper's case) ours / paper outside ``RATIO_BAND``; for
  the position indices (MIA x_e, MIA y_e, RMS e) only when the two also differ by more than
  ``RATIO_FLOOR_POSITION`` m, half the settling band: a smaller difference in a mean position
  error is below what the band resolves.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from ..model.context import RunContext
from ..paper.case import paper_differences
from ..paper.data import paper_row
from .heading import LATE_SHARE, HeadingFigures, heading_figures, heading_series
from .metrics import POSITION_INDICES, TABLE_INDICES, TrackingMetrics, tracking_metrics

#: the settling band of :func:`orchestrator.results.metrics.tracking_metrics` [m] (its default, read from it)
SETTLING_BAND: float = inspect.signature(tracking_metrics).parameters["band"].default
#: chattering: sign changes within this share of the input's limit are not counted [-]
CHATTER_DEADBAND = 0.1
#: chattering: window over which sign changes are counted [s]
CHATTER_WINDOW = 1.0
#: chattering: a window chatters with at least this many sign changes per second [1/s]
CHATTER_RATE = 3.0
#: chattering: warn when the chattering windows add up to at least this long [s]
CHATTER_MIN_TIME = 2.0
#: saturation: warn when an applied input is at its limit for at least this share of the run [-]
SATURATION_SHARE = 0.10
#: final error: warn when ||e|| at the end is above this [m]
FINAL_ERROR_LIMIT = 0.5
#: paper comparison: warn when ours / paper is outside this band [-]
RATIO_BAND = (0.5, 2.0)
#: paper comparison: position indices closer to the paper's than this are not flagged [m]
RATIO_FLOOR_POSITION = 0.5 * SETTLING_BAND
#: the indices of the paper's Tables 2-4 compared with ours
PAPER_INDICES = (*TABLE_INDICES, "mean_K")


class Row(NamedTuple):
    """One row of the printed summary: a ``metrics.json`` key, a label, its unit, a display scale."""

    key: str
    label: str
    unit: str
    scale: float = 1.0


#: the printed summary (ASCII, so that any terminal can show it)
ROWS = (
    Row("MIA_xe", "MIA x_e (body frame, surge axis)", "m"),
    Row("MIA_ye", "MIA y_e (body frame, sway axis)", "m"),
    Row("RMS_e", "RMS ||e||", "m"),
    Row("MIAC_tau_u", "MIAC tau_u", "N"),
    Row("MIAC_tau_r", "MIAC tau_r", "N.m"),
    Row("MIAC_tau", "MIAC tau_u + MIAC tau_r", "N+N.m"),
    Row("mean_K", "mean K", "J"),
    Row("max_abs_tau_u_applied", "max |tau_u| applied", "N"),
    Row("max_abs_tau_r_applied", "max |tau_r| applied", "N.m"),
    Row("time_in_saturation_u", "tau_u at its limit", "s"),
    Row("time_in_saturation_r", "tau_r at its limit", "s"),
    Row("settling_time", "settling time", "s"),
    Row("final_position_error", "final ||e||", "m"),
    Row("late_mean_abs_heading_offset", f"|psi - psi_d|, last {LATE_SHARE:.0%}", "deg", 180.0 / math.pi),
    Row("heading_swing", "heading swing (max - min)", "deg", 180.0 / math.pi),
)
#: the unit of every number ``metrics.json`` holds (SI; angles in rad)
UNITS = {
    "t_end": "s", **TrackingMetrics.units(), "settling_band": "m", "late_mean_abs_heading_offset": "rad",
    "heading_swing": "rad", "chatter_time_tau_u": "s", "chatter_time_tau_r": "s", "peak_sign_changes_tau_u": "1/s",
    "peak_sign_changes_tau_r": "1/s",
}

GLOSSARY = f"""\
Glossary of the summary and metrics.json (Herman 2025, Sec. 5.4 and Appendix B):
  x_e, y_e      position error in the vessel's body frame, [x_e, y_e] = J1(psi)^T (eta1 - eta1_d):
                x_e along the vessel's surge axis, y_e across it (sway axis) [m]
  ||e||         distance to the desired point, sqrt(x_e^2 + y_e^2) [m]
  MIA           mean integral of the absolute value, (1/T) int |.| dt: MIA x_e, MIA y_e [m]
  RMS ||e||     sqrt((1/T) int (x_e^2 + y_e^2) dt) [m]
  MIAC          mean integral of the absolute control, (1/T) int |tau| dt of the applied
                (saturated) input: MIAC tau_u [N], MIAC tau_r [N.m]; MIAC tau is their sum
  K, K1..K3     kinetic energy and its parts in the inertial quasi-velocities zeta1..3,
                K = K1 + K2 + K3 [J]; "mean K" is (1/T) int K dt
  Delta zeta    zeta1 - u, zeta2 - v: how far the quasi-velocities are from the velocities [m/s]
  settling      the first time after which ||e|| stays inside the settling band
                ({SETTLING_BAND:g} m) to the end; "not settled" if it is outside at the end
  psi_d         path tangent atan2(yd_dot, xd_dot) (x North, y East, psi from North);
                |psi - psi_d| near 180 deg means the vessel goes stern first
  saturation    time during which the applied input sits at its limit tau_u_max / tau_r_max [s]
  paper, ratio  the paper's value and ours / paper; shown only when the run is the paper's case
                unchanged (FMUs, gains, disturbance, model error, ordering, step, horizon,
                initial state, no --set); otherwise the differences are listed instead
Warnings (one line each, also listed in metrics.json):
  chattering    the command changes sign >= {CHATTER_RATE:g} times/s, outside a dead band of
                {CHATTER_DEADBAND:.0%} of its limit, in {CHATTER_WINDOW:g}-s windows that add up to \
>= {CHATTER_MIN_TIME:g} s
  saturation    an input at its limit for >= {SATURATION_SHARE:.0%} of the run
  not settled   ||e|| outside the settling band at the end
  final error   ||e|| at the end > {FINAL_ERROR_LIMIT:g} m
  paper ratio   ours / paper outside [{RATIO_BAND[0]:g}, {RATIO_BAND[1]:g}]; for MIA x_e, MIA y_e and RMS ||e||
                only when they also differ by more than {RATIO_FLOOR_POSITION:g} m (half the settling band)
"""


class Chatter(NamedTuple):
    """Sign changes of a command, counted in windows of ``CHATTER_WINDOW`` seconds."""

    time: float        # total length of the windows with >= CHATTER_RATE sign changes per second [s]
    peak_rate: float   # sign changes per second in the worst window [1/s]
    amplitude: float   # max |command| inside the chattering windows (0 if none) [N or N m]


def chatter(t: np.ndarray, command: np.ndarray, limit: float | None) -> Chatter:
    """:class:`Chatter` of ``command`` sampled at ``t`` (a sign change must cross the dead band)."""
    t, command = np.asarray(t, dtype=float), np.asarray(command, dtype=float)
    if len(t) < 2:
        return Chatter(0.0, 0.0, 0.0)
    scale = limit if limit is not None else float(np.max(np.abs(command)))
    outside = np.abs(command) > CHATTER_DEADBAND * scale
    signs, times = np.sign(command[outside]), t[outside]
    changes = times[1:][np.diff(signs) != 0]
    edges = np.arange(t[0], t[-1] + CHATTER_WINDOW, CHATTER_WINDOW)
    if len(edges) < 2:
        edges = np.array([t[0], t[0] + CHATTER_WINDOW])
    counts = np.histogram(changes, bins=edges)[0]
    rates = counts / CHATTER_WINDOW
    hot = rates >= CHATTER_RATE
    amplitude = 0.0
    if hot.any():
        which = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, len(counts) - 1)
        amplitude = float(np.max(np.abs(command[hot[which]])))
    return Chatter(float(np.sum(hot) * CHATTER_WINDOW), float(rates.max(initial=0.0)), amplitude)


@dataclasses.dataclass(frozen=True)
class RunWarning:
    """One thing about a run an engineer must not miss."""

    code: str          # e.g. "chattering_tau_r"
    message: str       # one line with the measured figure
    value: float       # the measured figure
    threshold: float   # the threshold it crossed
    unit: str          # unit of value and threshold


@dataclasses.dataclass(frozen=True)
class PaperComparison:
    """Whether the paper's numbers belong next to ours, and if not, why."""

    is_paper_case: bool
    differences: tuple[str, ...]                 # empty for the paper's case
    values: Mapping[str, float] | None = None     # the paper's indices (paper's case only)
    table: int | None = None                      # the paper's table they come from

    def ratios(self, metrics: Mapping[str, Any]) -> dict[str, float]:
        """ours / paper for every index both have (paper's case only)."""
        if not self.values:
            return {}
        out = {}
        for k, p in self.values.items():
            v = metrics.get(k)
            if isinstance(v, (int, float)) and p and math.isfinite(v):
                out[k] = v / p
        return out


@dataclasses.dataclass(frozen=True)
class Assessment:
    """Heading, chattering, warnings and the paper comparison of one run."""

    heading: HeadingFigures | None
    chatter: Mapping[str, Chatter]               # by input: "tau_u", "tau_r"
    warnings: tuple[RunWarning, ...]
    paper: PaperComparison

    def as_metrics(self, metrics: Mapping[str, Any]) -> dict[str, Any]:
        """The entries ``metrics.json`` gets (SI units; see ``UNITS``)."""
        out: dict[str, Any] = {"settling_band": SETTLING_BAND}
        if self.heading is not None:
            out.update(late_mean_abs_heading_offset=self.heading.late_offset, heading_swing=self.heading.swing,
                       stern_first=self.heading.stern_first)
        for name, c in self.chatter.items():
            out[f"chatter_time_{name}"] = c.time
            out[f"peak_sign_changes_{name}"] = c.peak_rate
        out["warnings"] = [dataclasses.asdict(w) for w in self.warnings]
        out["paper"] = {"is_paper_case": self.paper.is_paper_case, "differences": list(self.paper.differences),
                        "values": dict(self.paper.values) if self.paper.values else None, "table": self.paper.table,
                        "ratios": self.paper.ratios(metrics) or None}
        out["units"] = dict(UNITS)
        return out


def compare_with_paper(run: RunContext, complete: bool = True) -> PaperComparison:
    """:class:`PaperComparison` of a run (a system-file run is never the paper's case)."""
    diffs = paper_differences(run)
    if not complete and run.scenario is not None:
        diffs = ["the run stopped early", *diffs]
    if diffs:
        return PaperComparison(False, tuple(diffs))
    assert run.scenario is not None and run.vehicle is not None and run.law is not None
    row = paper_row(run.vehicle, run.law, run.scenario.trajectory)
    assert row is not None  # paper_differences said it exists
    return PaperComparison(True, (), {k: float(row[k]) for k in PAPER_INDICES if k in row}, row.get("table"))


def _saturation_warnings(metrics: Mapping[str, Any], limits: Mapping[str, Any], duration: float) -> list[RunWarning]:
    out = []
    for axis, name, unit in (("u", "tau_u", "N"), ("r", "tau_r", "N.m")):
        sat, lim = metrics.get(f"time_in_saturation_{axis}"), limits.get(f"{name}_max")
        if sat is None or lim is None or duration <= 0:
            continue
        if sat >= SATURATION_SHARE * duration:
            out.append(RunWarning(f"saturation_{name}", f"{name} at its limit +-{lim:g} {unit} for {sat:.1f} s "
                                  f"({sat / duration:.0%} of the run; threshold {SATURATION_SHARE:.0%})",
                                  sat / duration, SATURATION_SHARE, "1"))
    return out


def _ratio_warnings(metrics: Mapping[str, Any], paper: PaperComparison) -> list[RunWarning]:
    out: list[RunWarning] = []
    if not paper.values:  # not the paper's case: no ratios (as paper.ratios says)
        return out
    lo, hi = RATIO_BAND
    for k, ratio in paper.ratios(metrics).items():
        if lo <= ratio <= hi:
            continue
        ours, theirs = metrics[k], paper.values[k]
        if k in POSITION_INDICES and abs(ours - theirs) <= RATIO_FLOOR_POSITION:
            continue
        unit = UNITS.get(k, "")
        out.append(RunWarning(f"paper_ratio_{k}", f"{k} = {ours:.4g} {unit} is {ratio:.2f} x the paper's "
                              f"{theirs:.4g} {unit} (outside [{lo:g}, {hi:g}])", ratio, lo if ratio < lo else hi, "1"))
    return out


#: a Model Exchange participant with more events than this per communication step is warned about
EVENTS_PER_STEP = 1.0


def event_warnings(events: Mapping[str, int], n_steps: int) -> list[RunWarning]:
    """A warning per participant whose events (time, state and step events) came at nearly every step or
    more often: an event indicator that changes sign at every evaluation makes a run many times slower."""
    out = []
    for name, n in events.items():
        rate = n / max(1, n_steps)
        if n and rate > EVENTS_PER_STEP:
            out.append(RunWarning(f"events_{name}", f"{name}: {n:,} events in {n_steps:,} steps ({rate:.3g} a step); "
                                  "an event indicator that changes sign at every evaluation (chattering) makes the run "
                                  "slow: check the FMU's event indicators", rate, EVENTS_PER_STEP, "1/step"))
    return out


def _vehicle_warnings(run: RunContext) -> list[RunWarning]:
    """``--vehicle`` naming another vehicle than the plant FMU says it is: its gains tune another hull."""
    vehicle, plant = run.vehicle, run.plant_identity
    if vehicle and plant and plant != vehicle:
        return [RunWarning("vehicle_mismatch", f"the gains are the preset for {vehicle}, but the plant FMU is "
                           f"{plant} (--vehicle chose them)", 0.0, 0.0, "")]
    if run.gain_preset.startswith("controller FMU defaults") and run.law:
        return [RunWarning("no_gain_preset", "the controller runs its FMU's default gains: the plant states no "
                           "vehicle; --vehicle NAME chooses the preset of one (iqv-cosim --help lists them)",
                           0.0, 0.0, "")]
    return []


def assess(data: Mapping[str, np.ndarray], metrics: Mapping[str, Any], run: RunContext) -> Assessment:
    """The :class:`Assessment` of a run (``metrics`` from :func:`~orchestrator.results.metrics.tracking_metrics`)."""
    complete = bool(metrics.get("complete", True)) and not metrics.get("ended_by")  # ended early: not the paper's
    paper = compare_with_paper(run, complete)
    t = np.asarray(data.get("time", ()), dtype=float)
    warnings: list[RunWarning] = _vehicle_warnings(run)
    if len(t) < 2 or "MIA_xe" not in metrics:
        return Assessment(None, {}, tuple(warnings), paper)
    limits = run.limits
    heading = None
    if all(k in data for k in ("psi", "xd_dot", "yd_dot")):
        heading = heading_figures(t, heading_series(data))
    chatters: dict[str, Chatter] = {}
    for name, unit in (("tau_u", "N"), ("tau_r", "N.m")):
        # the commanded input; its last row repeats the last command (no step is taken at t_final)
        cmd, tt = (data[name][:-1], t[:-1]) if name in data else (data[f"{name}_applied"][1:], t[1:])
        c = chatter(tt, cmd, limits.get(f"{name}_max"))
        chatters[name] = c
        if c.time >= CHATTER_MIN_TIME:
            warnings.append(RunWarning(f"chattering_{name}", f"{name} command chatters for {c.time:.0f} s: up to "
                                       f"{c.peak_rate:.0f} sign changes/s (threshold {CHATTER_RATE:g}/s), "
                                       f"amplitude +-{c.amplitude:.3g} {unit}", c.time, CHATTER_MIN_TIME, "s"))
    warnings += _saturation_warnings(metrics, limits, float(t[-1] - t[0]))
    final: Any = metrics.get("final_position_error")  # a float (tracking_metrics always gives it)
    settling = metrics.get("settling_time")
    if settling is None or (isinstance(settling, float) and math.isnan(settling)):
        warnings.append(RunWarning("not_settled", f"not settled: ||e|| = {final:.3g} m at t = {t[-1]:g} s, outside "
                                   f"the settling band {SETTLING_BAND:g} m", float(final), SETTLING_BAND, "m"))
    if final is not None and final > FINAL_ERROR_LIMIT:
        warnings.append(RunWarning("final_error", f"final position error ||e|| = {final:.3g} m "
                                   f"(threshold {FINAL_ERROR_LIMIT:g} m)", float(final), FINAL_ERROR_LIMIT, "m"))
    warnings += _ratio_warnings(metrics, paper)
    return Assessment(heading, chatters, tuple(warnings), paper)


# -- printing -----------------------------------------------------------------------------------------

def _value(row: Row, v: Any, metrics: Mapping[str, Any]) -> str:
    if row.key == "settling_time" and (v is None or (isinstance(v, float) and math.isnan(v))):
        return f"not settled (band {metrics.get('settling_band', SETTLING_BAND):g} m)"
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
        return "n/a"
    return f"{v * row.scale:.4g}"


#: signals listed in the summary of a run without a vessel at most (metrics.json has every one)
MAX_SIGNAL_ROWS = 40


def _cell(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}"
    if v is None:
        return "n/a"
    text = str(v)
    return text if len(text) <= 14 else text[:11] + "..."


def signal_lines(metrics: Mapping[str, Any]) -> list[str]:
    """The table of a run without a vessel: each signal's first, last, min and max (``metrics["signals"]``)."""
    signals = metrics.get("signals") or {}
    width = min(max([len("signal"), *(len(n) for n in signals)]), 48)
    lines = [f"{'signal':<{width}}  {'first':>14}  {'last':>14}  {'min':>14}  {'max':>14}"]
    for name, st in list(signals.items())[:MAX_SIGNAL_ROWS]:
        cells = [_cell(st.get(k)) if k in st else "" for k in ("first", "last", "min", "max")]
        lines.append(f"{name:<{width}}  " + "  ".join(f"{c:>14}" for c in cells))
    if len(signals) > MAX_SIGNAL_ROWS:
        lines.append(f"... and {len(signals) - MAX_SIGNAL_ROWS} more signals (all of them in metrics.json)")
    return lines


def end_line(metrics: Mapping[str, Any]) -> str | None:
    """``ended by Stair at t = 9 s (...)`` for a run an FMU ended itself; None otherwise."""
    if not metrics.get("ended_by"):
        return None
    t = metrics.get("t_end")
    if metrics["ended_by"] == "--stop-on":
        return f"stopped at t = {t:.10g} s: {metrics.get('ended_how', '--stop-on')} held"
    return (f"ended by {metrics['ended_by']} at t = {t:.10g} s: the FMU ended the simulation "
            f"({metrics.get('ended_how', 'its own request')})")


def summary_lines(metrics: Mapping[str, Any]) -> list[str]:
    """The summary table of a ``metrics.json`` dictionary, then the paper note and the warnings.

    A run without a vessel (``signals`` instead of the tracking indices) gets its signal table and no
    paper note; a run an FMU ended says which FMU and when.
    """
    if "signals" in metrics and "MIA_xe" not in metrics:
        lines = signal_lines(metrics)
        end = end_line(metrics)
        lines += [end] if end else []
        return lines + [f"warning: {w['message']}" for w in metrics.get("warnings", [])]
    paper = metrics.get("paper") or {}
    values = paper.get("values") if paper.get("is_paper_case") else None
    ratios = paper.get("ratios") or {}
    lines = [f"{'index':<36}{'unit':<7}{'ours':>12}" + (f"{'paper':>11}{'ratio':>8}" if values else "")]
    for row in ROWS:
        if row.key not in metrics and row.key != "settling_time":
            continue
        if row.key == "settling_time" and "MIA_xe" not in metrics:
            continue
        v = metrics.get(row.key)
        text = _value(row, v, metrics)
        line = f"{row.label:<36}{row.unit:<7}{text:>12}"
        if values and row.key in values:
            line += f"{values[row.key]:>11.4g}{ratios.get(row.key, math.nan):>8.2f}"
        lines.append(line)
    if metrics.get("stern_first"):  # a property of the run, shown with the table (not a warning: see issue 11)
        lines.append(f"note: the vessel goes along its path stern first (mean |psi - psi_d| = "
                     f"{math.degrees(metrics.get('late_mean_abs_heading_offset', math.nan)):.0f} deg > 90 deg over "
                     f"the last {LATE_SHARE:.0%} of the run)")
    diffs = paper.get("differences") or []
    if values:
        table = f"Table {paper['table']}" if paper.get("table") else "Tables 2-4"
        lines.append(f"paper: {table} of Herman 2025; this run is the paper's case unchanged")
    elif diffs:
        lines.append("no paper column: " + "; ".join(diffs))
    end = end_line(metrics)
    if end:
        lines.append(end)
    for w in metrics.get("warnings", []):
        lines.append(f"warning: {w['message']}")
    return lines


def format_summary(metrics: Mapping[str, Any]) -> str:
    """:func:`summary_lines` joined into one text."""
    return "\n".join(summary_lines(metrics))


def warning_lines(metrics: Mapping[str, Any]) -> Sequence[str]:
    """The warning messages of a ``metrics.json`` dictionary."""
    return [w["message"] for w in metrics.get("warnings", [])]
