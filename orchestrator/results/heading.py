"""The vessel's heading against the path: path tangent psi_d, offset psi - psi_d, stern-first travel.

Our earth frame is North-East (NED seen from above): ``x`` is the north position, ``y`` the
east position and ``psi`` the heading measured from North towards East (the plant integrates
eta_dot = J(psi) nu, eq. 1, with J of eq. 3).  The path tangent is therefore

    psi_d = atan2(yd_dot, xd_dot)        [rad]

and the heading offset is psi - psi_d wrapped to (-pi, pi].  A vessel whose offset stays near
+-pi tracks its path stern-first.  Angles stay in radians here; figures and the printed summary
convert to degrees.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

#: the share of the horizon at the end over which the "late" heading offset is averaged
LATE_SHARE = 0.25
#: a reference speed below this is "standing still": the path tangent is undefined there [m/s]
MIN_PATH_SPEED = 1e-9


def path_tangent(xd_dot: np.ndarray, yd_dot: np.ndarray) -> np.ndarray:
    """psi_d = atan2(yd_dot, xd_dot) [rad], NaN where the reference does not move."""
    xd_dot, yd_dot = np.asarray(xd_dot, dtype=float), np.asarray(yd_dot, dtype=float)
    psi_d = np.arctan2(yd_dot, xd_dot)
    return np.where(np.hypot(xd_dot, yd_dot) > MIN_PATH_SPEED, psi_d, np.nan)


def wrap(angle: np.ndarray) -> np.ndarray:
    """``angle`` wrapped to (-pi, pi] [rad]."""
    out = np.mod(np.asarray(angle, dtype=float) + math.pi, 2 * math.pi) - math.pi
    return np.where(out == -math.pi, math.pi, out)


def unwrap(angle: np.ndarray) -> np.ndarray:
    """``np.unwrap`` over the finite samples (NaN samples stay NaN) [rad]."""
    angle = np.asarray(angle, dtype=float)
    out = np.full_like(angle, np.nan)
    ok = np.isfinite(angle)
    if ok.any():
        out[ok] = np.unwrap(angle[ok])
    return out


class HeadingSeries(NamedTuple):
    """Heading, path tangent and their offset over a run [rad]."""

    psi: np.ndarray        # unwrapped heading
    psi_d: np.ndarray      # unwrapped path tangent (NaN where the reference stands still)
    offset: np.ndarray     # psi - psi_d wrapped to (-pi, pi]


def heading_series(data: Mapping[str, np.ndarray]) -> HeadingSeries:
    """:class:`HeadingSeries` from a run's ``psi``, ``xd_dot`` and ``yd_dot`` columns."""
    psi = unwrap(data["psi"])
    psi_d = path_tangent(data["xd_dot"], data["yd_dot"])
    return HeadingSeries(psi, unwrap(psi_d), wrap(np.asarray(data["psi"], dtype=float) - psi_d))


def continuous_offset(t: np.ndarray, series: HeadingSeries) -> np.ndarray:
    """psi - psi_d without jumps [rad]: the wrapped offset unwrapped in time, centred on the branch travelled.

    The branch is the late offset's (:data:`LATE_SHARE`): a run that ends bow first is shifted by a multiple
    of 2 pi so that its late mean lies in (-pi, pi], one that ends stern first so that it lies in (0, 2 pi]
    (centred on pi).  ``psi_d + continuous_offset`` is then psi drawn on psi_d's branch: the two curves never
    part by a spurious 360 deg.
    """
    t = np.asarray(t, dtype=float)
    off = unwrap(series.offset)
    late = (t >= t[-1] - LATE_SHARE * (t[-1] - t[0])) & np.isfinite(off)
    if not late.any():
        return off
    m = float(np.mean(off[late]))
    stern = abs(math.remainder(m, 2 * math.pi)) > math.pi / 2
    centre = math.pi if stern else 0.0
    return off - 2 * math.pi * round((m - centre) / (2 * math.pi))


class HeadingFigures(NamedTuple):
    """What the heading did over a run (SI: rad)."""

    late_offset: float     # mean |psi - psi_d| over the last LATE_SHARE of the horizon [rad]
    swing: float           # max - min of the unwrapped heading [rad]
    stern_first: bool      # late_offset > pi/2: the vessel travels along its path stern first


def heading_figures(t: np.ndarray, series: HeadingSeries) -> HeadingFigures:
    """:class:`HeadingFigures` of a run (NaN offset if the reference never moves late in the run)."""
    t = np.asarray(t, dtype=float)
    late = (t >= t[-1] - LATE_SHARE * (t[-1] - t[0])) & np.isfinite(series.offset)
    offset = float(np.mean(np.abs(series.offset[late]))) if late.any() else math.nan
    swing = float(np.nanmax(series.psi) - np.nanmin(series.psi))
    return HeadingFigures(offset, swing, bool(offset > math.pi / 2))
