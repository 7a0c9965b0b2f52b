"""Performance indices of a tracking run (Herman 2025, §5.4 and Appendix B; docs/design.md §2.4).

All functions take sampled signals on a uniform time grid ``t`` (t_0 .. t_N).

* MIA_xe, MIA_ye = (1/T) ∫ |x_e| dt, (1/T) ∫ |y_e| dt with the *body-frame* errors
  [x_e, y_e] = J1^T(psi)(eta1 - eta1d)  [m]
* RMS_e = sqrt((1/T) ∫ (x_e^2 + y_e^2) dt)  [m]  (the square root was lost in print, A17)
* MIAC_tau_u, MIAC_tau_r = (1/T) ∫ |tau| dt of the *applied* (saturated) force and torque,
  MIAC_tau = MIAC_tau_u + MIAC_tau_r (checked against Table 2: 59.611 + 7.1325 = 66.744)
* mean_K, mean_K1..3 = (1/T) ∫ K_i dt  [J] (delta K of Section 6)
* max_abs_delta_zeta1/2 = max |zeta_i - nu_i|
* time_in_saturation_u/r: seconds during which |tau_applied| is at its limit
* settling_time: the first time after which the position error ||eta1 - eta1d|| stays
  below ``band`` (default 0.1 m) until the end (NaN if it never settles)
* final_position_error: ||eta1 - eta1d|| at t_N

Integrals of sampled continuous signals use the trapezoidal rule; the applied force is
piecewise constant (zero-order hold), so its integral is the exact sum over the steps
(row k holds the force applied over [t_(k-1), t_k]).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np


def body_frame_errors(x: np.ndarray, y: np.ndarray, psi: np.ndarray,
                      x_d: np.ndarray, y_d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """[x_e, y_e] = J1^T(psi)([x, y] - [x_d, y_d]) (eq. 27 without Delta) [m]."""
    ex, ey = x - x_d, y - y_d
    c, s = np.cos(psi), np.sin(psi)
    return c * ex + s * ey, -s * ex + c * ey


def time_mean(t: np.ndarray, f: np.ndarray) -> float:
    """(1/T) ∫ f dt by the trapezoidal rule."""
    T = t[-1] - t[0]
    return float(np.trapezoid(f, t) / T)


def held_mean(t: np.ndarray, f_applied: np.ndarray) -> float:
    """(1/T) ∫ f dt of a zero-order-held signal whose row k is the value over [t_(k-1), t_k]."""
    T = t[-1] - t[0]
    return float(np.sum(f_applied[1:] * np.diff(t)) / T)


def settling_time(t: np.ndarray, err: np.ndarray, band: float = 0.1) -> float:
    """First time after which ``err`` stays below ``band`` to the end (NaN if never)."""
    outside = np.nonzero(err >= band)[0]
    if outside.size == 0:
        return float(t[0])
    last = outside[-1]
    return float(t[last + 1]) if last + 1 < len(t) else math.nan


def _index(unit: str, doc: str, optional: bool = False) -> Any:
    """A field of :class:`TrackingMetrics` with its unit (``dataclasses.fields(...)[i].metadata["unit"]``)."""
    return dataclasses.field(default=None if optional else math.nan, metadata={"unit": unit, "doc": doc})


@dataclasses.dataclass(frozen=True)
class TrackingMetrics:
    """The indices of one tracking run (the module docstring), by name, with units as field metadata.

    Optional indices are None when the run lacks their signals (kinetic energy, Δζ: a third-party
    plant) or the thrust limits.  :meth:`as_dict` is what ``metrics.json`` and the campaign tables hold
    (the None ones left out).

    Attributes
    ----------
    MIA_xe, MIA_ye : float
        (1/T) ∫ |x_e| dt and (1/T) ∫ |y_e| dt of the body-frame errors [m] (§5.4).
    RMS_e : float
        sqrt((1/T) ∫ (x_e^2 + y_e^2) dt) [m] (A17, with the square root the print lost).
    MIAC_tau_u, MIAC_tau_r : float
        (1/T) ∫ |tau| dt of the applied (saturated) surge force [N] and yaw moment [N m].
    MIAC_tau : float
        MIAC_tau_u + MIAC_tau_r [N + N m] (as Table 2 sums them).
    mean_K, mean_K1, mean_K2, mean_K3 : float or None
        (1/T) ∫ K_i dt of the kinetic energy K = K1 + K2 + K3 [J] (Section 6); None without K.
    max_abs_delta_zeta1, max_abs_delta_zeta2 : float or None
        max |zeta1 - u|, max |zeta2 - v| of the inertial quasi-velocities (eq. 5) [m/s]; None without them.
    time_in_saturation_u, time_in_saturation_r : float or None
        Time the applied tau_u / tau_r is at its limit [s]; None without the limits.
    max_abs_tau_u_applied, max_abs_tau_r_applied : float or None
        max |tau_u applied| [N], max |tau_r applied| [N m].
    settling_time : float
        The first time after which ||eta1 - eta1d|| stays inside the band [s] (NaN: never).
    final_position_error : float
        ||eta1 - eta1d|| at t_N [m].
    """

    MIA_xe: float = _index("m", "(1/T) int |x_e| dt, body frame")
    MIA_ye: float = _index("m", "(1/T) int |y_e| dt, body frame")
    RMS_e: float = _index("m", "sqrt((1/T) int (x_e^2 + y_e^2) dt)")
    MIAC_tau_u: float = _index("N", "(1/T) int |tau_u applied| dt")
    MIAC_tau_r: float = _index("N.m", "(1/T) int |tau_r applied| dt")
    MIAC_tau: float = _index("N+N.m", "MIAC_tau_u + MIAC_tau_r")
    mean_K: float | None = _index("J", "(1/T) int K dt", optional=True)
    mean_K1: float | None = _index("J", "(1/T) int K1 dt", optional=True)
    mean_K2: float | None = _index("J", "(1/T) int K2 dt", optional=True)
    mean_K3: float | None = _index("J", "(1/T) int K3 dt", optional=True)
    max_abs_delta_zeta1: float | None = _index("m/s", "max |zeta1 - u|", optional=True)
    max_abs_delta_zeta2: float | None = _index("m/s", "max |zeta2 - v|", optional=True)
    time_in_saturation_u: float | None = _index("s", "time tau_u applied is at its limit", optional=True)
    max_abs_tau_u_applied: float | None = _index("N", "max |tau_u applied|", optional=True)
    time_in_saturation_r: float | None = _index("s", "time tau_r applied is at its limit", optional=True)
    max_abs_tau_r_applied: float | None = _index("N.m", "max |tau_r applied|", optional=True)
    settling_time: float = _index("s", "first time after which ||e|| stays inside the band (NaN: never)")
    final_position_error: float = _index("m", "||eta1 - eta1d|| at t_N")

    def as_dict(self) -> dict[str, float]:
        """``{name: value}`` of the indices this run has (None ones left out), in field order."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}

    @classmethod
    def units(cls) -> dict[str, str]:
        """``{name: unit}`` of every index."""
        return {f.name: f.metadata["unit"] for f in dataclasses.fields(cls)}


#: the six indices of the paper's Tables 2-4, in its column order
TABLE_INDICES = ("MIA_xe", "MIA_ye", "RMS_e", "MIAC_tau_u", "MIAC_tau_r", "MIAC_tau")
#: the indices of a position error [m]
POSITION_INDICES = ("MIA_xe", "MIA_ye", "RMS_e")


def tracking_metrics(data: Mapping[str, np.ndarray], tau_u_max: float | None = None,
                     tau_r_max: float | None = None, band: float = 0.1) -> TrackingMetrics:
    """All indices of the module docstring from a run's columns, as a :class:`TrackingMetrics`.

    Parameters
    ----------
    data : mapping of str to ndarray
        The run's columns on a uniform grid: ``time, x, y, psi, x_d, y_d, tau_u_applied, tau_r_applied``
        [s, m, m, rad, m, m, N, N m] are needed; ``K, K1..K3, delta_zeta1..2`` are used when present.
    tau_u_max, tau_r_max : float, optional
        The thrust limits [N, N m] for the time in saturation (None: those indices are None).
    band : float, optional
        The settling band on ||eta1 - eta1d|| [m] (default 0.1).

    Returns
    -------
    TrackingMetrics
        The indices by name.
    """
    t = np.asarray(data["time"], dtype=float)
    x_e, y_e = body_frame_errors(data["x"], data["y"], data["psi"], data["x_d"], data["y_d"])
    tu, tr = np.asarray(data["tau_u_applied"]), np.asarray(data["tau_r_applied"])
    dist = np.hypot(data["x"] - data["x_d"], data["y"] - data["y_d"])
    m: dict[str, float] = {
        "MIA_xe": time_mean(t, np.abs(x_e)),
        "MIA_ye": time_mean(t, np.abs(y_e)),
        "RMS_e": math.sqrt(time_mean(t, x_e ** 2 + y_e ** 2)),
        "MIAC_tau_u": held_mean(t, np.abs(tu)),
        "MIAC_tau_r": held_mean(t, np.abs(tr)),
    }
    m["MIAC_tau"] = m["MIAC_tau_u"] + m["MIAC_tau_r"]
    for k in ("K", "K1", "K2", "K3"):
        if k in data:
            m[f"mean_{k}"] = time_mean(t, np.asarray(data[k]))
    for k in ("delta_zeta1", "delta_zeta2"):
        if k in data:
            m[f"max_abs_{k}"] = float(np.max(np.abs(data[k])))
    dt = np.diff(t)
    if tau_u_max is not None:
        m["time_in_saturation_u"] = float(np.sum(dt[np.abs(tu[1:]) >= tau_u_max * (1 - 1e-12)]))
        m["max_abs_tau_u_applied"] = float(np.max(np.abs(tu)))
    if tau_r_max is not None:
        m["time_in_saturation_r"] = float(np.sum(dt[np.abs(tr[1:]) >= tau_r_max * (1 - 1e-12)]))
        m["max_abs_tau_r_applied"] = float(np.max(np.abs(tr)))
    m["settling_time"] = settling_time(t, dist, band)
    m["final_position_error"] = float(dist[-1])
    return TrackingMetrics(**m)


#: the names :func:`late_window_statistics` returns
LATE_WINDOW_NAMES = ("late_mean_abs_ye", "late_mean_abs_xe", "late_mean_position_error", "late_ye_trend", "late_mean_u",
                     "late_heading_offset", "max_abs_S2", "final_S1", "final_w1_hat", "final_w2_hat",
                     "start_share_MIA_xe", "start_share_MIA_ye", "start_share_RMS_e")
#: the start transient: the first this many seconds of a run [s] (how much of a whole-run index they hold)
START_WINDOW = 20.0


def start_shares(data: Mapping[str, np.ndarray], t_cut: float = START_WINDOW) -> dict[str, float]:
    """The share of each whole-run error integral (MIA_xe, MIA_ye, RMS_e²) accrued over [t_0, t_0 + t_cut].

    The same integrands and rule as :func:`tracking_metrics` (the paper's whole-run window): 0.98 for MIA_ye
    means that 98 % of the index comes from the first ``t_cut`` seconds (NaN for a run shorter than that or an
    integral of 0).
    """
    t = np.asarray(data["time"], dtype=float)
    x_e, y_e = body_frame_errors(data["x"], data["y"], data["psi"], data["x_d"], data["y_d"])
    early = t <= t[0] + t_cut + 1e-9
    out = {}
    for name, f in (("MIA_xe", np.abs(x_e)), ("MIA_ye", np.abs(y_e)), ("RMS_e", x_e ** 2 + y_e ** 2)):
        total = float(np.trapezoid(f, t))
        ok = t[-1] > t[0] + t_cut and total > 0
        out[f"start_share_{name}"] = float(np.trapezoid(f[early], t[early]) / total) if ok else math.nan
    return out


def late_window(t: np.ndarray, share: float = 0.25) -> np.ndarray:
    """Mask of the samples in the last ``share`` of the horizon, t >= t_N - share (t_N - t_0)."""
    return t >= t[-1] - share * (t[-1] - t[0])


def heading_offset(psi: np.ndarray, xd_dot: np.ndarray, yd_dot: np.ndarray) -> np.ndarray:
    """|psi - atan2(yd_dot, xd_dot)| with the difference wrapped to (-pi, pi] (A15): the heading's angle to
    the path direction [rad]."""
    a = np.fmod(psi - np.arctan2(yd_dot, xd_dot) + math.pi, 2.0 * math.pi)
    return np.abs(np.where(a <= 0.0, a + 2.0 * math.pi, a) - math.pi)


def late_window_statistics(data: Mapping[str, np.ndarray], share: float = 0.25) -> dict[str, float]:
    """The steady behaviour of a run over the last ``share`` of its horizon (the paper report's evidence).

    ``late_mean_abs_ye``, ``late_mean_abs_xe`` (body-frame errors, eq. 27 without Delta) and
    ``late_mean_position_error`` ‖eta1 - eta1d‖ [m]; ``late_ye_trend``, the slope of a straight line
    fitted to |y_e| [m/s]; ``late_mean_u`` [m/s]; ``late_heading_offset`` (:func:`heading_offset`) [rad];
    from the controller's monitors when present: ``max_abs_S2`` and the final ``S1``, ``w1_hat``,
    ``w2_hat`` (NaN otherwise); and how much of each whole-run error index the start holds
    (:func:`start_shares`).  Needs ``time, x, y, psi, u, x_d, y_d, xd_dot, yd_dot``.
    """
    t = np.asarray(data["time"], dtype=float)
    late = late_window(t, share)
    x_e, y_e = body_frame_errors(data["x"], data["y"], data["psi"], data["x_d"], data["y_d"])
    dist = np.hypot(data["x"] - data["x_d"], data["y"] - data["y_d"])
    offset = heading_offset(data["psi"], data["xd_dot"], data["yd_dot"])
    out = {
        "late_mean_abs_ye": float(np.mean(np.abs(y_e[late]))),
        "late_mean_abs_xe": float(np.mean(np.abs(x_e[late]))),
        "late_mean_position_error": float(np.mean(dist[late])),
        "late_ye_trend": float(np.polyfit(t[late], np.abs(y_e[late]), 1)[0]) if late.sum() >= 2 else math.nan,
        "late_mean_u": float(np.mean(data["u"][late])),
        "late_heading_offset": float(np.mean(offset[late])),
        "max_abs_S2": float(np.max(np.abs(data["S2"]))) if "S2" in data else math.nan,
    }
    for name in ("S1", "w1_hat", "w2_hat"):
        out[f"final_{name}"] = float(data[name][-1]) if name in data else math.nan
    out.update(start_shares(data))
    return out
