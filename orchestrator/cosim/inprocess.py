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

The loop is one function, :func:`closed_loop`.  For a law with a compiled-path kernel
(:mod:`controller_fmu.contract`) on one of the paper's trajectories it runs compiled as a whole
(numba, :mod:`plant_fmu.compiled`): one copy per law kernel, cached on disk.  Otherwise (a law
that only has ``step``, a ``reference_fn``, or no numba) the same function runs as Python; the
numbers are the same either way.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from controller_fmu import reference as reference_paths
from plant_fmu import compiled
from plant_fmu.disturbance import paper_disturbance
from plant_fmu.initial_state import PAPER_INITIAL_STATE
from plant_fmu.kernels import saturate, vessel_observe, vessel_step
from plant_fmu.model import VesselDynamics

PLANT_COLUMNS = ("x", "y", "psi", "u", "v", "r", "tau_u_applied", "tau_r_applied", "zeta1", "zeta2", "zeta3",
                 "delta_zeta1", "delta_zeta2", "K", "K1", "K2", "K3")
REF_COLUMNS = ("x_d", "y_d", "xd_dot", "yd_dot", "xd_ddot", "yd_ddot")
DIST_COLUMNS = ("f_u", "f_v", "f_r")

#: the disturbance and the two paths of controller_fmu.reference as compiled-path kernels
disturbance = compiled.jit(paper_disturbance)
_linear = compiled.jit(reference_paths.linear)
_complex = compiled.jit(reference_paths.complex_path)


@compiled.jit
def paper_reference(kind: int, t: float) -> tuple[float, float, float, float, float, float]:
    """``controller_fmu.reference.reference(TRAJECTORIES[kind], t)`` as a kernel (0 linear, 1 complex)."""
    r = _linear(t - 0.0) if kind == 0 else _complex(t - 0.0)     # t_start = 0 ...
    return (r.x_d + 0.0, r.y_d + 0.0, r.xd_dot, r.yd_dot, r.xd_ddot, r.yd_ddot)   # ... x_off = y_off = 0


def law_step(c: Any, meas: tuple[float, ...], ref: tuple[float, ...], state: tuple[float, ...],
             h: float) -> tuple[float, float, tuple[float, ...], tuple[float, ...]]:
    """Placeholder of :func:`closed_loop`'s law: each copy binds a law's kernel (or ``step``) here."""
    raise NotImplementedError("closed_loop runs only as a copy bound to a law (simulate_inprocess)")


def reference_at(kind: int, t: float) -> tuple[float, float, float, float, float, float]:
    """Placeholder of :func:`closed_loop`'s reference (:func:`paper_reference` or a ``reference_fn``)."""
    raise NotImplementedError("closed_loop runs only as a copy bound to a reference (simulate_inprocess)")


def closed_loop(c_law: Any, xc: tuple[float, ...], c_plant: Any, x0: tuple[float, ...], kind: int, t0: float,
                h: float, n: int, n_sub: int, dist_scale: float, tau_u_max: float, tau_r_max: float,
                gauss_seidel: bool, out: np.ndarray) -> None:
    """Steps 0..n of the loop (module docstring) into the rows of ``out`` (n + 1 by the columns).

    ``law_step(c_law, meas, ref, state, h)`` and ``reference_at(kind, t)`` are globals bound per copy
    (:func:`plant_fmu.compiled.specialise`).
    """
    state = x0
    # initialisation: the controller's outputs for the initial sample (its state not advanced);
    # the plant has applied no force yet
    tau_u, tau_r, xc_next, mon = law_step(c_law, state, reference_at(kind, t0), xc, 0.0)
    ctrl = (tau_u, tau_r) + mon
    ctrl_next = ctrl
    ap_u = ap_r = 0.0
    for k in range(n + 1):
        t = t0 + k * h
        ref = reference_at(kind, t)
        f = disturbance(t, dist_scale)
        if gauss_seidel and k < n:          # controller first, on the sample at t_k
            tau_u, tau_r, xc_next, mon = law_step(c_law, state, ref, xc, h)
            ctrl = (tau_u, tau_r) + mon
        x, y, psi, u, v, r = state
        zeta1, zeta2, zeta3, K, K1, K2, K3 = vessel_observe(c_plant, u, v, r)
        out[k, :] = ((t, x, y, psi, u, v, r, ap_u, ap_r, zeta1, zeta2, zeta3, zeta1 - u, zeta2 - v, K, K1, K2, K3)
                     + ref + f + ctrl)
        if k == n:                          # no step at t_final: the last row repeats the last command
            break
        ap_u = saturate(ctrl[0], tau_u_max)
        ap_r = saturate(ctrl[1], tau_r_max)
        if not gauss_seidel:                # Jacobi: everybody steps on the values exchanged at t_k
            tau_u, tau_r, xc_next, mon = law_step(c_law, state, ref, xc, h)
            ctrl_next = (tau_u, tau_r) + mon
        state = vessel_step(c_plant, x, y, psi, u, v, r, ap_u + f[0], f[1], ap_r + f[2], h, n_sub)
        xc = xc_next
        if not gauss_seidel:
            ctrl = ctrl_next


#: compiled copies of closed_loop, one per law kernel
_COMPILED_LOOPS: dict[Any, Callable[..., None]] = {}


def _loop_for(law: Any, reference_fn: Callable[[float], Sequence[float]] | None) -> tuple[Callable[..., None], Any]:
    """The copy of :func:`closed_loop` for ``law`` (and the law's constants it takes)."""
    kernel = getattr(law, "kernel", None)
    if reference_fn is None:
        ref_at: Callable[..., Any] = paper_reference
    else:
        def ref_at(kind: int, t: float) -> tuple[float, ...]:
            return tuple(reference_fn(t))
    if kernel is not None and reference_fn is None and compiled.is_compiled(kernel):
        if kernel not in _COMPILED_LOOPS:
            _COMPILED_LOOPS[kernel] = compiled.specialise(closed_loop, law_step=kernel, reference_at=ref_at)
        return _COMPILED_LOOPS[kernel], law.kernel_constants
    if kernel is not None:                  # pure Python, with the kernel (plain tuples, as compiled)
        loop = compiled.specialise(closed_loop, compiled=False, law_step=kernel, reference_at=ref_at)
        return loop, law.kernel_constants

    def step(c: Any, meas: tuple[float, ...], ref: tuple[float, ...], state: tuple[float, ...],
             h: float) -> tuple[float, float, tuple[float, ...], tuple[float, ...]]:
        out = law.step(meas, ref, state, h)
        return out.tau_u, out.tau_r, tuple(out.state), tuple(out.monitors)
    return compiled.specialise(closed_loop, compiled=False, law_step=step, reference_at=ref_at), None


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
    law : ControlLaw
        A control law (:class:`controller_fmu.contract.ControlLaw`) with its nominal model and gains.
    trajectory : {'linear', 'complex'}
        The paper's desired path p_d(t).
    t_final, h, t0 : float
        Final time, communication step and start time [s]; t_k = t0 + k h.
    x0 : sequence of 6 floats
        Initial state [x, y, psi, u, v, r] [m, m, rad, m/s, m/s, rad/s] (default: the paper's, psi0 = pi/4).
    n_substeps : int
        RK4 substeps of the plant per step.
    disturbance_scale : float
        Factor on the paper's disturbance (0 = off).
    s23 : {1, -1}
        Sign of m13 in c23 = m11 u + s23 m13 r (A3): +1 Fossen, -1 the paper's print.
    ordering : {'gauss-seidel', 'jacobi'}
        The master's algorithm, as in :class:`~orchestrator.cosim.master.CoSimulation`.
    reference_fn : callable, optional
        t -> (x_d, y_d, xd_dot, yd_dot, xd_ddot, yd_ddot) instead of ``trajectory``.

    Returns
    -------
    dict of str to ndarray
        ``time`` [s], the plant's states and applied forces, the reference, the disturbance, the
        commands ``tau_u`` [N], ``tau_r`` [N m] and the law's monitors, one row per t_k.
    """
    if ordering not in ("gauss-seidel", "jacobi"):
        raise ValueError(f"ordering must be 'gauss-seidel' or 'jacobi', not {ordering!r}")
    if reference_fn is None and trajectory not in reference_paths.TRAJECTORIES:
        raise ValueError(f"trajectory must be one of {', '.join(reference_paths.TRAJECTORIES)}, not {trajectory!r}")
    n = int(round((t_final - t0) / h))
    dyn = VesselDynamics(plant, s23)
    xc = tuple(float(v) for v in law.reset())
    cols = ("time",) + PLANT_COLUMNS + REF_COLUMNS + DIST_COLUMNS + ("tau_u", "tau_r") + tuple(law.MONITORS)
    data = np.empty((n + 1, len(cols)))
    loop, c_law = _loop_for(law, reference_fn)
    kind = reference_paths.TRAJECTORIES.index(trajectory) if reference_fn is None else -1
    loop(c_law, xc, dyn.kernel_constants, tuple(float(v) for v in x0), kind, float(t0), float(h), n,
         int(n_substeps), float(disturbance_scale), float(plant.tau_u_max), float(plant.tau_r_max),
         ordering == "gauss-seidel", data)
    return {c: data[:, i] for i, c in enumerate(cols)}
