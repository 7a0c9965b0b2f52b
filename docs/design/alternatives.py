"""Measure the alternatives weighed in docs/design.md §7 with the in-process loop (no FMI).

Usage::

    .venv/bin/python docs/design/alternatives.py               # every experiment (about a minute)
    .venv/bin/python docs/design/alternatives.py s23 drag_split  # some of them
    .venv/bin/python docs/design/alternatives.py --list

Each experiment prints one markdown table; docs/design.md quotes them.  Every run is
:func:`orchestrator.cosim.inprocess.simulate_inprocess` (the same pure functions the FMUs wrap; the
FMU co-simulation equals it to 1e-9, tests/cosim/test_cosim.py) with the paper's defaults unless the
experiment changes one of them: gains of ``controller_fmu/data/gains.json``, the disturbance of
§5.4, W = 0.2, nominal model = plant, s23 = +1, start (0.7, 0.7, pi/4) at rest, h = 0.05 s with
10 RK4 substeps, Gauss-Seidel ordering.  "dist" is the report's distance from the paper: the mean
over the six indices of |log(ours/paper)| (0 = identical, 0.29 = a factor 1.33 on average).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np

import orchestrator.cosim.inprocess as inprocess
from controller_fmu.common import wrap_angle
from controller_fmu.contract import LawStep
from controller_fmu.laws import GAINS_FILE, gain_preset, law_class
from controller_fmu.reference import FINAL_TIME, reference
from orchestrator.paper.data import paper_row
from orchestrator.results.metrics import tracking_metrics
from plant_fmu.disturbance import paper_disturbance
from plant_fmu.initial_state import PAPER_INITIAL_STATE
from plant_fmu.model import iqv_coefficients, saturate
from plant_fmu.vehicles import DRAG_NAMES, INERTIA_NAMES, VehicleParams, load_vehicle

VEHICLES = ("cranger", "ropos_c1", "ropos_c2")
TRAJECTORIES = ("linear", "complex")
CASES = tuple((v, t) for t in TRAJECTORIES for v in VEHICLES)
INDICES = ("MIA_xe", "MIA_ye", "RMS_e", "MIAC_tau_u", "MIAC_tau_r", "MIAC_tau")
SHORT = {"cranger": "C-Ranger", "ropos_c1": "ROPOS C1", "ropos_c2": "ROPOS C2"}


@dataclasses.dataclass(frozen=True)
class Outcome:
    """The indices of one run and the steady quantities of its last quarter."""

    metrics: dict[str, float]
    late_u: float               #: mean surge velocity over the last 25 % [m/s]
    late_heading_offset: float  #: mean |wrap(psi - path direction)| over the last 25 % [rad]
    late_error: float           #: mean ||eta1 - eta1d|| over the last 25 % [m]
    max_abs_u: float            #: max |u| over the run [m/s]
    max_abs_v: float            #: max |v| over the run [m/s]
    mean_square: float          #: (1/T) int (x_e^2 + y_e^2) dt, RMS without its square root [m^2]
    dist: float                 #: distance from the paper's row (NaN if the paper has none)


def distance(m: Mapping[str, float], paper: Mapping[str, float] | None) -> float:
    """Mean |log(ours/paper)| over the six indices (orchestrator.suite.report's definition)."""
    if paper is None:
        return math.nan
    vals = [abs(math.log(m[k] / paper[k])) for k in INDICES if m.get(k) and paper.get(k) and m[k] > 0]
    return float(np.mean(vals)) if vals else math.nan


@contextlib.contextmanager
def disturbance(fn: Callable[[float, float], tuple[float, float, float]] | None) -> Iterator[None]:
    """Run the in-process loop with another disturbance function (None: the paper's)."""
    if fn is None:
        yield
        return
    saved = inprocess.paper_disturbance
    inprocess.paper_disturbance = fn
    try:
        yield
    finally:
        inprocess.paper_disturbance = saved


def paper_gains(law: str, vehicle: str, trajectory: str) -> dict[str, float]:
    """The paper's gains: ``<vehicle>/<trajectory>`` of gains.json if present (ADSMC has a set per
    ROPOS case), else ``<gain_preset>/<trajectory>`` through :func:`controller_fmu.laws.gain_preset`."""
    with open(GAINS_FILE, encoding="utf-8") as fh:
        table = json.load(fh)["laws"][law]
    key = f"{vehicle}/{trajectory}"
    return {k: float(v) for k, v in table[key].items()} if key in table else gain_preset(law, vehicle, trajectory)


def run(vehicle: str, law: str, trajectory: str, *, plant: VehicleParams | None = None,
        nominal: VehicleParams | None = None, options: Mapping[str, int] | None = None, s23: int = 1,
        W: float = 0.2, gains: Mapping[str, float] | None = None, h: float = 0.05, n_substeps: int = 10,
        x0: Sequence[float] = PAPER_INITIAL_STATE, ordering: str = "gauss-seidel",
        dist_fn: Callable[[float, float], tuple[float, float, float]] | None = None,
        wrap: Callable[[Any], Any] | None = None) -> Outcome:
    """One closed-loop run; every argument left out is the paper's default."""
    p = plant or load_vehicle(vehicle)
    g = paper_gains(law, vehicle, trajectory)
    g.update(gains or {})
    controller = law_class(law)(nominal or p, g, W=W, s23=s23, **dict(options or {}))
    if wrap is not None:
        controller = wrap(controller)
    with disturbance(dist_fn):
        d = inprocess.simulate_inprocess(p, controller, trajectory, FINAL_TIME[trajectory], h, x0=x0,
                                         n_substeps=n_substeps, s23=s23, ordering=ordering)
    m = tracking_metrics(d, p.tau_u_max, p.tau_r_max).as_dict()
    t = d["time"]
    late = t >= t[-1] - 0.25 * (t[-1] - t[0])
    path_dir = np.arctan2(d["yd_dot"], d["xd_dot"])
    offset = np.array([abs(wrap_angle(a)) for a in d["psi"] - path_dir])
    ex, ey = d["x"] - d["x_d"], d["y"] - d["y_d"]
    c, s = np.cos(d["psi"]), np.sin(d["psi"])
    x_e, y_e = c * ex + s * ey, -s * ex + c * ey
    return Outcome(
        metrics=m, late_u=float(np.mean(d["u"][late])), late_heading_offset=float(np.mean(offset[late])),
        late_error=float(np.mean(np.hypot(ex, ey)[late])), max_abs_u=float(np.max(np.abs(d["u"]))),
        max_abs_v=float(np.max(np.abs(d["v"]))),
        mean_square=float(np.trapezoid(x_e ** 2 + y_e ** 2, t) / (t[-1] - t[0])),
        dist=distance(m, paper_row(vehicle, law, trajectory)))


def fmt(v: float, digits: int = 3) -> str:
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}g}"


def table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for r in rows:
        print("| " + " | ".join(x if isinstance(x, str) else fmt(x) for x in r) + " |")
    print()


def compare(title: str, label_a: str, label_b: str, law: str, kwargs_b: Mapping[str, Any],
            cases: Sequence[tuple[str, str]] = CASES, kwargs_a: Mapping[str, Any] | None = None) -> None:
    """Default (a) against one alternative (b): RMS, MIAC tau_u, MIAC tau_r, late error, dist."""
    print(f"### {title}\n")
    rows = []
    for v, t in cases:
        a = run(v, law, t, **dict(kwargs_a or {}))
        b = run(v, law, t, **kwargs_b)
        rows.append([f"{SHORT[v]} {t}",
                     f"{fmt(a.metrics['RMS_e'])} / {fmt(b.metrics['RMS_e'])}",
                     f"{fmt(a.metrics['MIAC_tau_u'])} / {fmt(b.metrics['MIAC_tau_u'])}",
                     f"{fmt(a.metrics['MIAC_tau_r'])} / {fmt(b.metrics['MIAC_tau_r'])}",
                     f"{fmt(a.late_error)} / {fmt(b.late_error)}",
                     f"{a.dist:.3f} / {b.dist:.3f}"])
    table([f"{law} case ({label_a} / {label_b})", "RMS_e [m]", "MIAC τ_u [N]", "MIAC τ_r [N m]",
           "late ‖e‖ [m]", "dist"], rows)


# -- experiments ---------------------------------------------------------------------------------

def exp_defaults() -> None:
    """The defaults themselves (must equal docs/paper/report.md's main runs)."""
    print("### defaults (all 18 paper cases)\n")
    rows = []
    for law in ("bsiqv", "gismc", "adsmc"):
        for v, t in CASES:
            o = run(v, law, t)
            rows.append([f"{SHORT[v]} {t} {law}", *[o.metrics[k] for k in INDICES], o.late_u,
                         o.late_heading_offset, o.late_error, o.dist])
    table(["case", *INDICES, "late u", "heading offset", "late ‖e‖", "dist"], rows)


def indices_table(title: str, law: str, variants: Sequence[tuple[str, Mapping[str, Any]]],
                  cases: Sequence[tuple[str, str]] = CASES) -> None:
    """The six indices, the late error and dist of each variant, next to the paper's row."""
    print(f"### {title}\n")
    rows = []
    for v, t in cases:
        pr = paper_row(v, law, t)
        rows.append([f"{SHORT[v]} {t}", "paper", *[pr[k] for k in INDICES], "–", "–"])
        for label, kw in variants:
            o = run(v, law, t, **kw)
            rows.append(["", label, *[o.metrics[k] for k in INDICES], o.late_error, o.dist])
    table(["case", "variant", *INDICES, "late ‖e‖", "dist"], rows)


def exp_s23() -> None:
    """A3: c23 = m11 u + s23 m13 r, s23 = +1 (Fossen) against -1 (the print), plant and controller alike."""
    indices_table("A3: s23 = +1 / -1 (plant and BS-IQV alike)", "bsiqv", (("s23 = +1", {}), ("s23 = -1", {"s23": -1})))
    compare("A3: s23 = +1 / -1 (plant only; GISMC ignores m13)", "+1", "-1", "gismc", {"s23": -1},
            cases=(("cranger", "linear"), ("cranger", "complex")))


def exp_cranger_complex() -> None:
    """§4.3/A14: single changes that decide whether BS-IQV tracks C-Ranger's complex path."""
    p = load_vehicle("cranger")
    variants = (("defaults", {}), ("s23 = -1", {"s23": -1}), ("W = 0", {"W": 0.0}),
                ("anti_windup = 1", {"options": {"anti_windup": 1}}),
                ("zeta_dot_method = 1", {"options": {"zeta_dot_method": 1}}),
                ("N_rr = 1 (split 1/572)", {"plant": p.replace(N_rr=1.0)}),
                ("h = 0.005 s, 1 substep", {"h": 0.005, "n_substeps": 1}),
                ("psi0 = 0", {"x0": (0.7, 0.7, 0.0, 0.0, 0.0, 0.0)}))
    indices_table("C-Ranger complex path, BS-IQV: one change at a time", "bsiqv", variants,
                  cases=(("cranger", "complex"),))


def exp_delta_sign() -> None:
    """A7/§4.4: Delta = [delta, 0] (literal) against [-delta, 0], and larger delta for C-Ranger."""
    print("### A7: delta_sign = +1 (literal) / -1 (alternative), BS-IQV\n")
    rows = []
    for v, t in CASES:
        for sign in (1, -1):
            o = run(v, "bsiqv", t, options={"delta_sign": sign})
            rows.append([f"{SHORT[v]} {t}", f"{sign:+d}", o.late_u, o.late_heading_offset, o.late_error,
                         o.metrics["RMS_e"], o.metrics["MIAC_tau_u"], o.metrics["MIAC_tau_r"], o.dist])
    table(["case", "delta_sign", "late u [m/s]", "heading offset [rad]", "late ‖e‖ [m]", "RMS_e",
           "MIAC τ_u", "MIAC τ_r", "dist"], rows)
    print("### A7: C-Ranger linear, delta_sign = -1, larger delta (|Phi23| = "
          f"{abs(iqv_coefficients(load_vehicle('cranger')).Phi23):.4f} m)\n")
    rows = []
    for delta in (0.05, 0.1, 0.2):
        o = run("cranger", "bsiqv", "linear", options={"delta_sign": -1}, gains={"delta": delta})
        rows.append([f"{delta:g}", o.late_u, o.late_heading_offset, o.late_error, o.metrics["RMS_e"],
                     o.metrics["MIAC_tau_u"], o.metrics["MIAC_tau_r"]])
    table(["delta [m]", "late u [m/s]", "heading offset [rad]", "late ‖e‖ [m]", "RMS_e", "MIAC τ_u",
           "MIAC τ_r"], rows)


def exp_lambda2() -> None:
    """A10: Lambda2 as a valid bound (default) against the print (m_bar22 - m_bar11, signed Phi)."""
    compare("A10: lambda2_literal = 0 / 1, BS-IQV", "bound", "print", "bsiqv", {"options": {"lambda2_literal": 1}})


def exp_zeta_dot() -> None:
    """A12: option (a) (v_dot with the tau_zeta3 loop solved) against option (b) (v_dot = H2/N2)."""
    compare("A12: zeta_dot_method = 0 (a) / 1 (b), BS-IQV", "(a)", "(b)", "bsiqv",
            {"options": {"zeta_dot_method": 1}})


class SaturateAfter:
    """BS-IQV with tau_r = tau_zeta3 - Phi13 tau_u from the *unsaturated* tau_u (the other order of A13)."""

    def __init__(self, law: Any) -> None:
        self.law = law
        self.MONITORS = law.MONITORS
        self.tau_r_max = law.nominal.tau_r_max

    def reset(self) -> tuple[float, ...]:
        return self.law.reset()

    def step(self, meas: Sequence[float], ref: Sequence[float], state: Sequence[float], h: float) -> LawStep:
        out = self.law.step(meas, ref, state, h)
        terms = self.law.terms(meas, ref, state)
        tau_r = saturate(terms["tau_zeta3"] - self.law.Phi13 * terms["tau_u"], self.tau_r_max)
        return out._replace(tau_r=tau_r)


def exp_sat_order() -> None:
    """A13: saturate tau_u first, then tau_r from tau_u,sat (default) against tau_r from the unsaturated tau_u."""
    compare("A13: tau_r from tau_u,sat / from the unsaturated tau_u, BS-IQV", "sat first", "unsat", "bsiqv",
            {"wrap": SaturateAfter})


def _flipped(component: int) -> Callable[[float, float], tuple[float, float, float]]:
    """The paper's disturbance with the leading sign of one component lost (and restored as '-')."""
    def f(t: float, scale: float = 1.0) -> tuple[float, float, float]:
        fu, fv, fr = paper_disturbance(t, scale)
        if component == 0:
            fu = scale * (-15.0 + 3.0 * math.sin(0.05 * t))
        elif component == 1:
            fv = scale * (-5.0 * math.sin(0.02 * t) - 1.5 * math.cos(0.01 * t))
        else:
            fr = scale * (-5.0 * math.sin(0.02 * t) + math.cos(0.04 * t))
        return fu, fv, fr
    return f


def exp_disturbance() -> None:
    """A5: the leading sign of f_u, f_v, f_r, on C-Ranger (all three laws), against the paper's MIAC."""
    print("### A5: leading sign of one disturbance component (C-Ranger)\n")
    rows = []
    for law in ("bsiqv", "gismc", "adsmc"):
        for t in TRAJECTORIES:
            pr = paper_row("cranger", law, t)
            for label, fn in (("paper's signs", None), ("-15 + 3 sin", _flipped(0)),
                              ("-5 sin(0.02t) in f_v", _flipped(1)), ("-5 sin(0.02t) in f_r", _flipped(2))):
                o = run("cranger", law, t, dist_fn=fn)
                rows.append([f"{law} {t}", label, o.metrics["MIAC_tau_u"], pr["MIAC_tau_u"],
                             o.metrics["MIAC_tau_r"], pr["MIAC_tau_r"], o.metrics["RMS_e"], pr["RMS_e"], o.dist])
    table(["case", "disturbance", "MIAC τ_u", "paper", "MIAC τ_r", "paper", "RMS_e", "paper", "dist"], rows)


#: the other ways to split Table 1's glued columns, per vehicle family: (C-Ranger value, ROPOS value)
SPLITS = {
    "Y_vv 905 / 25": {"Y_vv": (905.0, 25.0)},
    "N_rr 1 / 572": {"N_rr": (1.0, 572.0)},
    "N_rr 157 / 2": {"N_rr": (157.0, 2.0)},
    "Y_v 901 / 240": {"Y_v": (901.0, 240.0)},
    "N_r 181 / 804": {"N_r": (181.0, 804.0)},
}


def exp_drag_split() -> None:
    """A6: other splits of the glued Table 1 columns, plant and nominal model alike (BS-IQV, GISMC)."""
    print("### A6: Table 1 column split, dist from the paper (ours: 90/525 for Y_vv, 15/72 for N_rr, ...)\n")
    rows = []
    for law in ("bsiqv", "gismc"):
        for v, t in CASES:
            base = load_vehicle(v)
            i = 0 if v == "cranger" else 1
            row = [f"{SHORT[v]} {t} {law}", run(v, law, t).dist]
            for change in SPLITS.values():
                p = base.replace(**{k: val[i] for k, val in change.items()})
                o = run(v, law, t, plant=p)
                row.append(o.dist)
            rows.append(row)
    table(["case", "ours", *SPLITS], rows)
    means = np.nanmean(np.array([r[1:] for r in rows], dtype=float), axis=0)
    table(["mean dist", "ours", *SPLITS], [["all 12 runs", *means]])


def exp_model_error() -> None:
    """A11: W = 0.2 with a perfect nominal model (default) against W = 0 and a 20 % wrong nominal model."""
    print("### A11: BS-IQV with W = 0.2 (default), W = 0, and nominal inertia and drag x 1.2 or x 0.8\n")
    rows = []
    for v, t in CASES:
        p = load_vehicle(v)
        row = [f"{SHORT[v]} {t}"]
        for kw in ({}, {"W": 0.0}, {"nominal": _scaled(p, 1.2)}, {"nominal": _scaled(p, 0.8)}):
            o = run(v, "bsiqv", t, **kw)
            row.append(f"{fmt(o.metrics['RMS_e'])} / {fmt(o.metrics['MIAC_tau'])} / {fmt(o.late_error)}")
        rows.append(row)
    table(["case: RMS_e / MIAC τ / late ‖e‖", "W = 0.2", "W = 0", "nominal x 1.2", "nominal x 0.8"], rows)


def _scaled(p: VehicleParams, f: float) -> VehicleParams:
    return p.replace(**{k: getattr(p, k) * f for k in INERTIA_NAMES + DRAG_NAMES})


def exp_rms() -> None:
    """A17: RMS with the square root (ours) against without, BS-IQV, next to the paper's RMS."""
    print("### A17: RMS_e with and without the square root, BS-IQV\n")
    rows = []
    for v, t in CASES:
        o = run(v, "bsiqv", t)
        pr = paper_row(v, "bsiqv", t)
        rows.append([f"{SHORT[v]} {t}", pr["RMS_e"], o.metrics["RMS_e"], o.mean_square, pr["MIA_xe"], pr["MIA_ye"]])
    table(["case", "paper RMS", "ours sqrt(mean)", "ours mean (no sqrt)", "paper MIA_xe", "paper MIA_ye"], rows)


def exp_speeds() -> None:
    """A16: the largest |u|, |v| of the 18 paper runs against Assumption 5's limits (not enforced)."""
    print("### A16: largest speeds in the 18 paper runs (limits: C-Ranger u 1.5; ROPOS u 1.25, v 0.65 m/s)\n")
    rows = []
    for law in ("bsiqv", "gismc", "adsmc"):
        for v, t in CASES:
            o = run(v, law, t)
            rows.append([f"{SHORT[v]} {t} {law}", o.max_abs_u, o.max_abs_v])
    table(["case", "max |u| [m/s]", "max |v| [m/s]"], rows)


def exp_switching() -> None:
    """A19: tanh (default) against sgn in the baselines' switching terms."""
    for law in ("gismc", "adsmc"):
        compare(f"A19: {law} switching = tanh / sgn", "tanh", "sgn", law, {"options": {"switching": 1}},
                cases=(("cranger", "linear"), ("cranger", "complex"), ("ropos_c1", "linear")))


def exp_adsmc() -> None:
    """A20/§6: the ADSMC reconstruction's options against the placeholder readings."""
    print("### A20: ADSMC variants, C-Ranger and ROPOS C1 (dist from the paper)\n")
    rows = []
    variants = (("default (guidance 1, filter 50 ms)", {}), ("guidance 0", {"guidance": 0}),
                ("accel_filter_ms 0", {"accel_filter_ms": 0}),
                ("both (placeholder)", {"guidance": 0, "accel_filter_ms": 0}))
    for v, t in (("cranger", "linear"), ("cranger", "complex"), ("ropos_c1", "linear")):
        for label, opts in variants:
            o = run(v, "adsmc", t, options=opts)
            rows.append([f"{SHORT[v]} {t}", label, o.metrics["RMS_e"], o.metrics["MIAC_tau_u"], o.late_error, o.dist])
    table(["case", "variant", "RMS_e [m]", "MIAC τ_u [N]", "late ‖e‖ [m]", "dist"], rows)


def exp_gismc_windup() -> None:
    """§5.2: the GISMC anti-windup (our default) against the plain law."""
    compare("§5: GISMC anti_windup = 1 / 0", "1", "0", "gismc", {"options": {"anti_windup": 0}})


def exp_ordering() -> None:
    """A18: Gauss-Seidel (default, no extra delay) against Jacobi (one step of delay)."""
    compare("A18: ordering Gauss-Seidel / Jacobi, BS-IQV", "GS", "Jacobi", "bsiqv", {"ordering": "jacobi"})


def exp_arithmetic() -> None:
    """The hand checks of §2: force balance, N3, chi, loop gains."""
    print("### arithmetic checks\n")
    cr, r1, r2 = load_vehicle("cranger"), load_vehicle("ropos_c1"), load_vehicle("ropos_c2")
    U_lin = 0.2 * math.sqrt(2.0)
    drag = (cr.X_u + cr.X_uu * U_lin) * U_lin
    print(f"* C-Ranger surge drag at the linear path's speed {U_lin:.4f} m/s: (X_u + X_uu U) U = {drag:.2f} N")
    fu_mean = float(np.mean([paper_disturbance(t)[0] for t in np.arange(0.0, 80.0001, 0.05)]))
    print(f"* mean f_u over 0-80 s: {fu_mean:.2f} N -> forward needs {drag - fu_mean:.1f} N, "
          f"stern-first {drag + fu_mean:.1f} N; with f_u = -15 + 3 sin: forward {drag - (fu_mean - 30.0):.1f} N")
    tc = np.arange(0.0, 120.0001, 0.05)
    U = np.array([math.hypot(ref.xd_dot, ref.yd_dot) for ref in (reference("complex", t) for t in tc)])
    drag_c = float(np.mean((cr.X_u + cr.X_uu * U) * U))
    fu_c = float(np.mean([paper_disturbance(t)[0] for t in tc]))
    print(f"* complex path: mean speed {np.mean(U):.4f} m/s, mean surge drag along it {drag_c:.2f} N, "
          f"mean f_u over 0-120 s {fu_c:.2f} N -> forward {drag_c - fu_c:.1f} N, stern-first {drag_c + fu_c:.1f} N")
    bad_Xu = (1207.0 + cr.X_uu * U_lin) * U_lin
    print(f"* C-Ranger with X_u = 1207 (the split 1207/25): surge drag at {U_lin:.4f} m/s = {bad_Xu:.0f} N")
    for name, p in (("C-Ranger", cr), ("ROPOS C1", r1), ("ROPOS C2", r2)):
        q = iqv_coefficients(p)
        print(f"* {name}: Phi13 = {q.Phi13:.5f}, Phi23 = {q.Phi23:.5f}, N3 = {q.N3:.2f}, "
              f"m23/delta = {p.m23 / 0.05:.0f} vs m22 = {p.m22:g}, |Phi23|/0.05 = {abs(q.Phi23) / 0.05:.3f}")
    q = iqv_coefficients(cr.replace(m33=28.67))
    print(f"* C-Ranger with m33 = 28.67 (the other split of '28.67457'): N3 = {q.N3:.2f} (paper 25.97)")
    print()


EXPERIMENTS: dict[str, Callable[[], None]] = {
    "arithmetic": exp_arithmetic, "defaults": exp_defaults, "s23": exp_s23,
    "cranger_complex": exp_cranger_complex, "delta_sign": exp_delta_sign, "lambda2": exp_lambda2,
    "zeta_dot": exp_zeta_dot, "sat_order": exp_sat_order, "disturbance": exp_disturbance,
    "drag_split": exp_drag_split, "model_error": exp_model_error, "rms": exp_rms, "speeds": exp_speeds,
    "switching": exp_switching, "adsmc": exp_adsmc, "gismc_windup": exp_gismc_windup, "ordering": exp_ordering,
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help=f"experiments (default all): {', '.join(EXPERIMENTS)}")
    ap.add_argument("--list", action="store_true", help="list the experiments and exit")
    args = ap.parse_args(argv)
    if args.list:
        for n, fn in EXPERIMENTS.items():
            print(f"{n:14s} {(fn.__doc__ or '').strip().splitlines()[0]}")
        return 0
    unknown = [n for n in args.names if n not in EXPERIMENTS]
    if unknown:
        print(f"unknown experiment(s) {', '.join(unknown)}; have {', '.join(EXPERIMENTS)}", file=sys.stderr)
        return 2
    for n in args.names or EXPERIMENTS:
        EXPERIMENTS[n]()
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
