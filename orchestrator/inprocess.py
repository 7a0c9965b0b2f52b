"""The closed loop run in-process, with the same pure functions the FMUs wrap (no FMI at all).

This is the second implementation the FMU master is held to (``tests``: equal to
1e-9), and a quick way to try a control law while developing it.  It reproduces
the master's two orderings exactly:

* ``gauss-seidel`` (default): at t_k the reference, the disturbance and the
  controller are evaluated on the sample at t_k, then the plant integrates
  [t_k, t_k + h] with the controller's command for t_k;
* ``jacobi``: every component steps on the values exchanged at t_k, so the plant
  integrates [t_k, t_k + h] with the command computed at t_(k-1) (at k = 0 the
  command computed during initialisation, which equals the one for t_0).

Rows are recorded at every t_k with the names the FMUs use, holding what a master
reads at t_k: plant and source outputs at t_k, the controller's current outputs
(Gauss-Seidel: its command for t_k; Jacobi: the one from t_(k-1)), and
``tau_u_applied``/``tau_r_applied`` = the force the plant applied over
[t_(k-1), t_k] (0 in the first row).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from controller_fmu.reference import reference
from plant_fmu.disturbance import paper_disturbance
from plant_fmu.initial_state import PAPER_INITIAL_STATE
from plant_fmu.model import VesselDynamics, saturate

PLANT_COLUMNS = ("x", "y", "psi", "u", "v", "r", "tau_u_applied", "tau_r_applied", "zeta1", "zeta2", "zeta3",
                 "delta_zeta1", "delta_zeta2", "K", "K1", "K2", "K3")
REF_COLUMNS = ("x_d", "y_d", "xd_dot", "yd_dot", "xd_ddot", "yd_ddot")
DIST_COLUMNS = ("f_u", "f_v", "f_r")


def simulate_inprocess(plant: Any, law: Any, trajectory: str = "linear", t_final: float = 80.0,
                       h: float = 0.05, x0: Sequence[float] = PAPER_INITIAL_STATE, n_substeps: int = 10,
                       disturbance_scale: float = 1.0, s23: int = 1, ordering: str = "gauss-seidel",
                       t0: float = 0.0,
                       reference_fn: Callable[[float], Sequence[float]] | None = None) -> dict[str, np.ndarray]:
    """Run plant + law + reference + disturbance; return ``{column: array}`` with ``time`` first.

    Parameters
    ----------
    plant : VehicleParams
        True vehicle parameters (the plant); the law carries its own nominal model.
    law : controller law object (see :mod:`controller_fmu.common`)
    trajectory : 'linear' or 'complex'
    t_final, h, t0 : float
        Final time, communication step and start time [s]; t_k = t0 + k h.
    x0 : [x, y, psi, u, v, r]
    n_substeps : int
        RK4 substeps of the plant per step.
    disturbance_scale : float
        Factor on the paper's disturbance (0 = off).
    ordering : 'gauss-seidel' or 'jacobi'
    """
    if ordering not in ("gauss-seidel", "jacobi"):
        raise ValueError(f"ordering must be 'gauss-seidel' or 'jacobi', not {ordering!r}")
    n = int(round((t_final - t0) / h))
    dyn = VesselDynamics(plant, s23)
    ref_of = reference_fn or (lambda t: reference(trajectory, t))
    state = tuple(float(v) for v in x0)
    xc = tuple(law.initial_state())
    rows: list[tuple[float, ...]] = []
    ctrl_cols = ("tau_u", "tau_r") + tuple(law.MONITORS)

    # initialisation: the controller's outputs for the initial sample (its state not advanced);
    # the plant has applied no force yet
    out = law.step(state, tuple(ref_of(t0)), xc, 0.0)
    ctrl = (out[0], out[1], *out[3])
    applied = (0.0, 0.0)
    gauss_seidel = ordering == "gauss-seidel"
    for k in range(n + 1):
        t = t0 + k * h
        ref = tuple(ref_of(t))
        f = paper_disturbance(t, disturbance_scale)
        if gauss_seidel and k < n:          # controller first, on the sample at t_k
            tau_u, tau_r, xc_next, mon = law.step(state, ref, xc, h)
            ctrl = (tau_u, tau_r, *mon)
        obs = dyn.observe(*state[3:])
        rows.append((t, *state, *applied, *obs[:3], obs[0] - state[3], obs[1] - state[4], *obs[3:],
                     *ref, *f, *ctrl))
        if k == n:                          # no step at t_final: the last row repeats the last command
            break
        applied = (saturate(ctrl[0], plant.tau_u_max), saturate(ctrl[1], plant.tau_r_max))
        if not gauss_seidel:                # Jacobi: everybody steps on the values exchanged at t_k
            tau_u, tau_r, xc_next, mon = law.step(state, ref, xc, h)
            ctrl_next = (tau_u, tau_r, *mon)
        state = dyn.step(state, applied[0] + f[0], f[1], applied[1] + f[2], h, n_substeps)
        xc = xc_next
        if not gauss_seidel:
            ctrl = ctrl_next
    cols = ("time",) + PLANT_COLUMNS + REF_COLUMNS + DIST_COLUMNS + ctrl_cols
    data = np.array(rows)
    return {c: data[:, i] for i, c in enumerate(cols)}
