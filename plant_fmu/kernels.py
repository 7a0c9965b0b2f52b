"""The vessel's hot path as compiled-path kernels: RK4 of eqs. (1)-(2), the IQV observables, saturation.

These are the scalar, allocation-free forms that the plant FMU steps with (through
:class:`plant_fmu.model.VesselDynamics`) and that the in-process twin
(:mod:`orchestrator.cosim.inprocess`) runs in its compiled loop.  Everything that depends only on the
parameters is computed once by :func:`vessel_constants`; the kernels take those constants as
their first argument ``c`` (the numbers of :class:`VesselConstants`, read by name as ``c[VCI.m11]``) and
plain floats otherwise.  With numba installed they are compiled (:mod:`plant_fmu.compiled`); without
it they run as the Python they are, with identical results.

The matrix form in :mod:`plant_fmu.model` (:func:`plant_fmu.model.rhs`) is the readable reference
the tests hold these kernels to.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from .compiled import field_index, jit
from .vehicles import DRAG_NAMES


class VesselConstants(NamedTuple):
    """What the RK4 step and the observables need of a parameter set (Appendix A, eqs. 2, 5-8)."""

    m11: float          #: M(1,1) [kg]
    m22: float          #: M(2,2) [kg]
    m23: float          #: M(2,3) [kg m]
    s23m13: float       #: s23 * m13, the m13 term of c23 = m11 u + s23 m13 r (A3) [kg m]
    i11: float          #: entries of M^-1 (symmetric)
    i12: float
    i13: float
    i22: float
    i23: float
    i33: float
    X_u: float          #: drag coefficients (magnitudes, plant_fmu.vehicles)
    X_uu: float
    X_ru: float
    X_r: float
    X_rr: float
    X_ur: float
    Y_v: float
    Y_vv: float
    Y_rv: float
    Y_r: float
    Y_vr: float
    Y_rr: float
    N_u: float
    N_uu: float
    N_vu: float
    N_ru: float
    N_v: float
    N_vv: float
    N_rv: float
    N_uv: float
    N_r: float
    N_vr: float
    N_rr: float
    N_ur: float
    Phi13: float        #: -m13/m11 (eq. 5)
    Phi23: float        #: -m23/m22
    N1: float           #: N = Phi^T M Phi = diag(N1, N2, N3) (eqs. 6-8)
    N2: float
    N3: float


#: the position of each constant in ``c``: kernels read ``c[VCI.m11]`` (:func:`plant_fmu.compiled.field_index`)
VCI = field_index(VesselConstants)


def vessel_constants(p: Any, s23: int = 1) -> VesselConstants:
    """The constants of :func:`vessel_step` and :func:`vessel_observe` for parameters ``p``.

    M^-1 is the adjugate of M over its determinant, in plain scalar arithmetic: the same operations in
    every build (the PythonFMU and FMI 3.0 plants, the in-process twin, the native C plants translated
    from this function and the hand-written ``plant_fmu/native/plant.c``), so no result depends on the
    LAPACK a numpy was built with.  It differs from numpy's ``linalg.inv`` in the last bit of some entries.
    """
    m11, m22, m33, m13, m23 = float(p.m11), float(p.m22), float(p.m33), float(p.m13), float(p.m23)
    a11 = m22 * m33 - m23 * m23
    a12 = m13 * m23
    a13 = -m13 * m22
    a22 = m11 * m33 - m13 * m13
    a23 = -m11 * m23
    a33 = m11 * m22
    det = m11 * a11 + m13 * a13
    drag = {n: float(getattr(p, n)) for n in DRAG_NAMES}
    return VesselConstants(
        m11=float(p.m11), m22=float(p.m22), m23=float(p.m23), s23m13=float(s23) * float(p.m13),
        i11=a11 / det, i12=a12 / det, i13=a13 / det, i22=a22 / det, i23=a23 / det, i33=a33 / det, **drag,
        Phi13=-p.m13 / p.m11, Phi23=-p.m23 / p.m22, N1=float(p.m11), N2=float(p.m22),
        N3=p.m33 - p.m13 * p.m13 / p.m11 - p.m23 * p.m23 / p.m22)


@jit
def saturate(value: float, limit: float) -> float:
    """Clip ``value`` to [-limit, limit] (the thrust limits of §5 live in the plant)."""
    return limit if value > limit else (-limit if value < -limit else value)


@jit
def vessel_step(c: Any, x: float, y: float, psi: float, u: float, v: float, r: float,
                X: float, Y: float, Nz: float, h: float, n_sub: int) -> tuple[float, float, float, float, float, float]:
    """Advance [x, y, psi, u, v, r] by ``h`` seconds with ``n_sub`` fixed RK4 substeps (eqs. 1-2).

    X = tau_u + f_u, Y = f_v [N] and Nz = tau_r + f_r [N m] are the total forces, held constant over
    the step (zero-order hold of the communication step).  Returns the new state.  ``n_sub = 0``
    takes no step and returns the right-hand side at the state instead (:func:`vessel_derivatives`):
    the one place the equations of motion are written in scalar form.
    """
    m11, m22, m23, s23m13, i11, i12 = c[VCI.m11], c[VCI.m22], c[VCI.m23], c[VCI.s23m13], c[VCI.i11], c[VCI.i12]
    i13, i22, i23, i33 = c[VCI.i13], c[VCI.i22], c[VCI.i23], c[VCI.i33]
    X_u, X_uu, X_ru, X_r, X_rr, X_ur = c[VCI.X_u], c[VCI.X_uu], c[VCI.X_ru], c[VCI.X_r], c[VCI.X_rr], c[VCI.X_ur]
    Y_v, Y_vv, Y_rv, Y_r, Y_vr, Y_rr = c[VCI.Y_v], c[VCI.Y_vv], c[VCI.Y_rv], c[VCI.Y_r], c[VCI.Y_vr], c[VCI.Y_rr]
    N_u, N_uu, N_vu, N_ru, N_v, N_vv = c[VCI.N_u], c[VCI.N_uu], c[VCI.N_vu], c[VCI.N_ru], c[VCI.N_v], c[VCI.N_vv]
    N_rv, N_uv, N_r, N_vr, N_rr, N_ur = c[VCI.N_rv], c[VCI.N_uv], c[VCI.N_r], c[VCI.N_vr], c[VCI.N_rr], c[VCI.N_ur]

    def f(psi: float, u: float, v: float, r: float) -> tuple[float, float, float, float, float, float]:
        # eta_dot = J(psi) nu; M nu_dot = tau + f_d - C(nu) nu - D(nu) nu (drag sums of Appendix A)
        au, av, ar = abs(u), abs(v), abs(r)
        d11 = X_u + X_uu * au + X_ru * ar
        d13 = X_r + X_rr * ar + X_ur * au
        d22 = Y_v + Y_vv * av + Y_rv * ar
        d23 = Y_r + Y_vr * av + Y_rr * ar
        d31 = N_u + N_uu * au + N_vu * av + N_ru * ar
        d32 = N_v + N_vv * av + N_rv * ar + N_uv * au
        d33 = N_r + N_vr * av + N_rr * ar + N_ur * au
        c13 = -m22 * v - m23 * r
        c23 = m11 * u + s23m13 * r
        b1 = X - c13 * r - d11 * u - d13 * r
        b2 = Y - c23 * r - d22 * v - d23 * r
        b3 = Nz + c13 * u + c23 * v - d31 * u - d32 * v - d33 * r
        cs, sn = math.cos(psi), math.sin(psi)
        return (cs * u - sn * v, sn * u + cs * v, r,
                i11 * b1 + i12 * b2 + i13 * b3,
                i12 * b1 + i22 * b2 + i23 * b3,
                i13 * b1 + i23 * b2 + i33 * b3)

    if n_sub == 0:
        return f(psi, u, v, r)
    dt = h / n_sub
    hd = 0.5 * dt
    w = dt / 6.0
    for _ in range(n_sub):
        k1 = f(psi, u, v, r)
        k2 = f(psi + hd * k1[2], u + hd * k1[3], v + hd * k1[4], r + hd * k1[5])
        k3 = f(psi + hd * k2[2], u + hd * k2[3], v + hd * k2[4], r + hd * k2[5])
        k4 = f(psi + dt * k3[2], u + dt * k3[3], v + dt * k3[4], r + dt * k3[5])
        x += w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        y += w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        psi += w * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
        u += w * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
        v += w * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
        r += w * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5])
    return x, y, psi, u, v, r


@jit
def vessel_derivatives(c: Any, psi: float, u: float, v: float, r: float, X: float, Y: float,
                       Nz: float) -> tuple[float, float, float, float, float, float]:
    """(x_dot, y_dot, psi_dot, u_dot, v_dot, r_dot) of eqs. (1)-(2) for total forces X, Y [N] and Nz [N m]."""
    return vessel_step(c, 0.0, 0.0, psi, u, v, r, X, Y, Nz, 0.0, 0)


@jit
def vessel_observe(c: Any, u: float, v: float, r: float) -> tuple[float, float, float, float, float, float, float]:
    """(zeta1, zeta2, zeta3, K, K1, K2, K3): quasi-velocities (eq. 5) and kinetic energies K_i = N_i zeta_i^2 / 2."""
    Phi13, Phi23, N1, N2, N3 = c[VCI.Phi13], c[VCI.Phi23], c[VCI.N1], c[VCI.N2], c[VCI.N3]
    zeta1 = u - Phi13 * r
    zeta2 = v - Phi23 * r
    K1 = 0.5 * N1 * zeta1 * zeta1
    K2 = 0.5 * N2 * zeta2 * zeta2
    K3 = 0.5 * N3 * r * r
    return zeta1, zeta2, r, K1 + K2 + K3, K1, K2, K3
