"""3-DOF horizontal model of an asymmetric underactuated vehicle (Herman 2025, §2, §3, App. A, B).

Pure functions in the style of Fossen's MSS: each takes a parameter set ``p``
(:class:`plant_fmu.vehicles.VehicleParams` or anything with the same
attributes) and, where needed, the body velocity ``nu = [u, v, r]`` and returns
a matrix, vector or scalar.  Equation numbers are those of the paper;
signs follow ``docs/design.md`` (the paper's text lost its minus
signs).

Equations (paper eqs. 1-2)::

    eta_dot = J(psi) nu,          eta = [x, y, psi]       [m, m, rad]
    M nu_dot + C(nu) nu + D(nu) nu = tau + f_d,  nu = [u, v, r]  [m/s, m/s, rad/s]
    tau = [tau_u, 0, tau_r]  [N, -, N m];  f_d = [f_u, f_v, f_r]  [N, N, N m]

Units: kg, m, s, rad throughout.

``s23`` selects the sign of the m13 term in c23 (ambiguity A3):
``c23 = m11 u + s23 m13 r``; ``+1`` is Fossen's rigid-body form (default),
``-1`` the paper's print.  Plant and controller must use the same value.

Two implementations of the right-hand side exist on purpose:
:func:`rhs` builds M, C, D as matrices and solves with numpy (the readable
reference, used with scipy's ``solve_ivp`` in the tests), and
:class:`VesselDynamics` is the allocation-free scalar form that the plant FMU
steps with fixed-step RK4 (the kernels of :mod:`plant_fmu.kernels`, compiled by
numba when it is installed).  The tests hold them to each other.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from . import kernels
from .compiled import kernel_constants, python_of


def rotation(psi: float) -> np.ndarray:
    """J(psi) of eq. (3): earth-fixed from body-fixed velocities (standard rotation, A2)."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def inertia_matrix(p: Any) -> np.ndarray:
    """M of eq. (2) / Appendix A: full symmetric inertia incl. added mass [kg, kg m, kg m^2]."""
    return np.array([[p.m11, 0.0, p.m13], [0.0, p.m22, p.m23], [p.m13, p.m23, p.m33]])


def coriolis_matrix(p: Any, nu: Sequence[float] | np.ndarray, s23: int = 1) -> np.ndarray:
    """C(nu) of eq. (2) / Appendix A (skew-symmetric).

    c13 = -m22 v - m23 r,  c23 = m11 u + s23 m13 r  (A3).
    """
    u, v, r = nu
    c13 = -p.m22 * v - p.m23 * r
    c23 = p.m11 * u + s23 * p.m13 * r
    return np.array([[0.0, 0.0, c13], [0.0, 0.0, c23], [-c13, -c23, 0.0]])


class DampingCoefficients(NamedTuple):
    """The seven non-zero entries of D(nu) (Appendix A) [SI units of force/velocity]."""

    d11: float
    d13: float
    d22: float
    d23: float
    d31: float
    d32: float
    d33: float


def damping_coefficients(p: Any, u: float, v: float, r: float) -> DampingCoefficients:
    """Entries of D(nu), Appendix A: linear + quadratic + cross-coupling drag (all magnitudes)."""
    au, av, ar = abs(u), abs(v), abs(r)
    return DampingCoefficients(
        d11=p.X_u + p.X_uu * au + p.X_ru * ar,
        d13=p.X_r + p.X_rr * ar + p.X_ur * au,
        d22=p.Y_v + p.Y_vv * av + p.Y_rv * ar,
        d23=p.Y_r + p.Y_vr * av + p.Y_rr * ar,
        d31=p.N_u + p.N_uu * au + p.N_vu * av + p.N_ru * ar,
        d32=p.N_v + p.N_vv * av + p.N_rv * ar + p.N_uv * au,
        d33=p.N_r + p.N_vr * av + p.N_rr * ar + p.N_ur * au,
    )


def damping_matrix(p: Any, nu: Sequence[float] | np.ndarray) -> np.ndarray:
    """D(nu) of eq. (2) / Appendix A; the plant applies -D(nu) nu."""
    d = damping_coefficients(p, *nu)
    return np.array([[d.d11, 0.0, d.d13], [0.0, d.d22, d.d23], [d.d31, d.d32, d.d33]])


class IQV(NamedTuple):
    """Inertial quasi-velocity decomposition (eqs. 4-8): N = Phi^T M Phi diagonal."""

    Phi13: float
    Phi23: float
    N1: float
    N2: float
    N3: float


def iqv_coefficients(p: Any) -> IQV:
    """Phi13 = -m13/m11, Phi23 = -m23/m22 and N = diag(m11, m22, m33 - m13^2/m11 - m23^2/m22)."""
    return IQV(
        Phi13=-p.m13 / p.m11,
        Phi23=-p.m23 / p.m22,
        N1=p.m11,
        N2=p.m22,
        N3=p.m33 - p.m13 * p.m13 / p.m11 - p.m23 * p.m23 / p.m22,
    )


def iqv_decomposition(p: Any) -> tuple[np.ndarray, np.ndarray]:
    """(Phi_hat, N) of eqs. (5)-(8) as matrices; nu = Phi_hat zeta and N = Phi_hat^T M Phi_hat."""
    q = iqv_coefficients(p)
    Phi = np.array([[1.0, 0.0, q.Phi13], [0.0, 1.0, q.Phi23], [0.0, 0.0, 1.0]])
    return Phi, np.diag([q.N1, q.N2, q.N3])


def quasi_velocities(p: Any, nu: Sequence[float]) -> np.ndarray:
    """zeta = Phi_hat^-1 nu: zeta1 = u - Phi13 r, zeta2 = v - Phi23 r, zeta3 = r (eq. 5) [m/s, m/s, rad/s]."""
    u, v, r = nu
    q = iqv_coefficients(p)
    return np.array([u - q.Phi13 * r, v - q.Phi23 * r, r])


def delta_zeta(p: Any, nu: Sequence[float]) -> np.ndarray:
    """Delta zeta_i = zeta_i - nu_i (Section 6): [-Phi13 r, -Phi23 r, 0]."""
    return quasi_velocities(p, nu) - np.asarray(nu, dtype=float)


def kinetic_energies(p: Any, nu: Sequence[float]) -> tuple[float, float, float, float]:
    """(K, K1, K2, K3) with K_i = N_i zeta_i^2 / 2 and K = sum K_i = nu^T M nu / 2 [J]."""
    q = iqv_coefficients(p)
    z1, z2, z3 = quasi_velocities(p, nu)
    K1, K2, K3 = 0.5 * q.N1 * z1 * z1, 0.5 * q.N2 * z2 * z2, 0.5 * q.N3 * z3 * z3
    return K1 + K2 + K3, K1, K2, K3


def coupling_index(p: Any) -> float:
    """chi of Appendix B: (||Phi||_2 - 1) / (||Phi_max||_2 - 1), spectral norm.

    Phi_max uses m13,max = sqrt(m33 m11 / 2) and m23,max = sqrt(m33 m22 / 2).
    """
    Phi, _ = iqv_decomposition(p)
    m13max = math.sqrt(0.5 * p.m33 * p.m11)
    m23max = math.sqrt(0.5 * p.m33 * p.m22)
    Phimax = np.array([[1.0, 0.0, -m13max / p.m11], [0.0, 1.0, -m23max / p.m22], [0.0, 0.0, 1.0]])
    return float((np.linalg.norm(Phi, 2) - 1.0) / (np.linalg.norm(Phimax, 2) - 1.0))


def iqv_forces(p: Any, nu: Sequence[float], s23: int = 1) -> tuple[float, float, float]:
    """(H1, H2, H3) of eqs. (12)-(14): Phi^T(-C(nu) nu - D(nu) nu) in IQV coordinates.

    H1 = (m22 v + m23 r) r - d11 u - d13 r
    H2 = -(m11 u + s23 m13 r) r - d22 v - d23 r
    H3 = -(m22 v + m23 r) u + (m11 u + s23 m13 r) v + Phi13 (m22 v + m23 r) r
         - Phi23 (m11 u + s23 m13 r) r - (Phi13 d11 + d31) u - (Phi23 d22 + d32) v
         - (Phi13 d13 + Phi23 d23 + d33) r
    """
    u, v, r = nu
    q = iqv_coefficients(p)
    d = damping_coefficients(p, u, v, r)
    a = p.m22 * v + p.m23 * r           # = -c13
    b = p.m11 * u + s23 * p.m13 * r     # = c23
    H1 = a * r - d.d11 * u - d.d13 * r
    H2 = -b * r - d.d22 * v - d.d23 * r
    H3 = (-a * u + b * v + q.Phi13 * a * r - q.Phi23 * b * r
          - (q.Phi13 * d.d11 + d.d31) * u - (q.Phi23 * d.d22 + d.d32) * v
          - (q.Phi13 * d.d13 + q.Phi23 * d.d23 + d.d33) * r)
    return H1, H2, H3


#: Clip a value to [-limit, limit] (the thrust limits of §5 live in the plant); the pure-Python form of
#: :func:`plant_fmu.kernels.saturate`, for callers outside the compiled kernels.
saturate = python_of(kernels.saturate)


def rhs(t: float, state: Sequence[float], p: Any, tau: Sequence[float],
        f_d: Sequence[float] = (0.0, 0.0, 0.0), s23: int = 1) -> np.ndarray:
    """Right-hand side of eqs. (1)-(2), matrix form (reference implementation).

    Parameters
    ----------
    t : float
        Time [s] (unused; the forces are given).
    state : sequence of 6 floats
        [x, y, psi, u, v, r] in [m, m, rad, m/s, m/s, rad/s].
    p : VehicleParams
        True parameters of the vehicle.
    tau : sequence of 3 floats
        Applied generalised force [tau_u, 0, tau_r] [N, N, N m] (already saturated).
    f_d : sequence of 3 floats
        Disturbance [f_u, f_v, f_r] [N, N, N m], added to tau.
    s23 : {1, -1}
        c23 sign switch (A3).

    Returns
    -------
    ndarray of 6
        [x_dot, y_dot, psi_dot, u_dot, v_dot, r_dot].
    """
    nu = np.asarray(state[3:6], dtype=float)
    eta_dot = rotation(state[2]) @ nu
    force = np.asarray(tau, dtype=float) + np.asarray(f_d, dtype=float)
    nu_dot = np.linalg.solve(inertia_matrix(p),
                             force - coriolis_matrix(p, nu, s23) @ nu - damping_matrix(p, nu) @ nu)
    return np.concatenate([eta_dot, nu_dot])


class VesselDynamics:
    """Allocation-free scalar form of eqs. (1)-(2) with fixed-step RK4 (the plant FMU's hot path).

    Everything that depends only on the parameters (M^-1, coefficients) is computed once in the
    constructor (:func:`plant_fmu.kernels.vessel_constants`); :meth:`step` and :meth:`observe` call
    the kernels of :mod:`plant_fmu.kernels` (compiled when numba is installed).

    Parameters
    ----------
    p : VehicleParams
        True parameters of the vehicle (validated: M must be positive definite).
    s23 : {1, -1}
        c23 sign switch (A3).
    """

    def __init__(self, p: Any, s23: int = 1) -> None:
        self.p = p
        self.s23 = float(s23)
        self.iqv = iqv_coefficients(p)
        #: the kernels' constants, by name
        self.constants = kernels.vessel_constants(p, s23)
        #: the same numbers as the kernels take them (see :func:`kernel_constants`)
        self.kernel_constants = kernel_constants(self.constants)

    def step(self, state: Sequence[float], X: float, Y: float, Nz: float,
             h: float, n_sub: int = 10) -> tuple[float, ...]:
        """Advance [x, y, psi, u, v, r] by ``h`` seconds with ``n_sub`` RK4 substeps.

        The total forces X = tau_u + f_u, Y = f_v, Nz = tau_r + f_r are held
        constant over the step (zero-order hold of the communication step).
        """
        x, y, psi, u, v, r = state
        return kernels.vessel_step(self.kernel_constants, x, y, psi, u, v, r, X, Y, Nz, h, n_sub)

    def derivatives(self, psi: float, u: float, v: float, r: float,
                    X: float, Y: float, Nz: float) -> tuple[float, ...]:
        """(x_dot, y_dot, psi_dot, u_dot, v_dot, r_dot) for total forces X, Y [N] and moment Nz [N m]."""
        return kernels.vessel_derivatives(self.kernel_constants, psi, u, v, r, X, Y, Nz)

    def observe(self, u: float, v: float, r: float) -> tuple[float, ...]:
        """(zeta1, zeta2, zeta3, K, K1, K2, K3) for the current velocity (eqs. 5, Section 6)."""
        return kernels.vessel_observe(self.kernel_constants, u, v, r)
