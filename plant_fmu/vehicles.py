"""Vehicle parameter sets: one JSON data file per vehicle, validated on load.

The data files in ``plant_fmu/data/`` are the single source of truth for every
vehicle parameter (Herman 2025, Table 1, Sections 5.2-5.3 and Appendix A, with
the signs and the Table 1 column split recorded in ``docs/design.md`` §2.2).
Nothing else in the package types these numbers in.

Drag-coefficient naming
-----------------------
All drag coefficients are *positive magnitudes* and the plant term is
``-D(nu) nu`` (``docs/design.md``, A4).  A one-letter suffix is the
linear coefficient (``X_u`` multiplies ``u`` in d11); a two-letter suffix
``ab`` is the paper's ``X_{|a|b}``: the velocity ``b`` modulated by ``|a|``.
So::

    d11 = X_u + X_uu |u| + X_ru |r|          d13 = X_r + X_rr |r| + X_ur |u|
    d22 = Y_v + Y_vv |v| + Y_rv |r|          d23 = Y_r + Y_vr |v| + Y_rr |r|
    d31 = N_u + N_uu |u| + N_vu |v| + N_ru |r|
    d32 = N_v + N_vv |v| + N_rv |r| + N_uv |u|
    d33 = N_r + N_vr |v| + N_rr |r| + N_ur |u|
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from pathlib import Path
from typing import Any

DATA_DIR = Path(__file__).resolve().parent / "data"

#: Inertia terms [kg, kg, kg m^2, kg m, kg m] of M (paper eq. 2, Appendix A).
INERTIA_NAMES = ("m11", "m22", "m33", "m13", "m23")
#: Drag coefficients, in the order of the d_ij sums above (Appendix A).
DRAG_NAMES = (
    "X_u", "X_uu", "X_ru", "X_r", "X_rr", "X_ur",
    "Y_v", "Y_vv", "Y_rv", "Y_r", "Y_vr", "Y_rr",
    "N_u", "N_uu", "N_vu", "N_ru",
    "N_v", "N_vv", "N_rv", "N_uv",
    "N_r", "N_vr", "N_rr", "N_ur",
)
#: Thrust limits |tau_u| <= tau_u_max [N], |tau_r| <= tau_r_max [N m] (paper §5).
LIMIT_NAMES = ("tau_u_max", "tau_r_max")
#: Every numeric model parameter, in FMU registration order.
MODEL_PARAMETER_NAMES = INERTIA_NAMES + DRAG_NAMES + LIMIT_NAMES

#: SI unit of every parameter (FMI unit strings; see plant_fmu.slave_base.UNITS).
PARAMETER_UNITS: dict[str, str] = {
    "m11": "kg", "m22": "kg", "m33": "kg.m2", "m13": "kg.m", "m23": "kg.m",
    "X_u": "kg/s", "X_uu": "kg/m", "X_ru": "kg", "X_r": "kg.m/s", "X_rr": "kg.m", "X_ur": "kg",
    "Y_v": "kg/s", "Y_vv": "kg/m", "Y_rv": "kg", "Y_r": "kg.m/s", "Y_vr": "kg", "Y_rr": "kg.m",
    "N_u": "kg.m/s", "N_uu": "kg", "N_vu": "kg", "N_ru": "kg.m",
    "N_v": "kg.m/s", "N_vv": "kg", "N_rv": "kg.m", "N_uv": "kg",
    "N_r": "kg.m2/s", "N_vr": "kg.m", "N_rr": "kg.m2", "N_ur": "kg.m",
    "tau_u_max": "N", "tau_r_max": "N.m",
}

PARAMETER_DESCRIPTIONS: dict[str, str] = {
    "m11": "M(1,1) = m - X_udot, surge inertia incl. added mass",
    "m22": "M(2,2) = m - Y_vdot, sway inertia incl. added mass",
    "m33": "M(3,3) = J_z - N_rdot, yaw inertia incl. added mass",
    "m13": "M(1,3) = M(3,1), surge-yaw coupling from the centre-of-mass shift",
    "m23": "M(2,3) = M(3,2), sway-yaw coupling from the centre-of-mass shift",
    "tau_u_max": "thrust limit |tau_u| <= tau_u_max",
    "tau_r_max": "torque limit |tau_r| <= tau_r_max",
}
for _n in DRAG_NAMES:
    _axis = {"X": "surge", "Y": "sway", "N": "yaw"}[_n[0]]
    _s = _n[2:]
    PARAMETER_DESCRIPTIONS[_n] = (
        f"{_axis} drag coefficient multiplying {_s} (linear)" if len(_s) == 1
        else f"{_axis} drag coefficient of |{_s[0]}|*{_s[1]} (quadratic/cross)"
    )


@dataclasses.dataclass(frozen=True)
class VehicleParams:
    """Parameters of the 3-DOF horizontal model of one vehicle.

    Attributes are named after the paper's symbols (see the module docstring for
    the drag naming).  Units: kg, m, s, rad; forces in N, torques in N m.
    """

    name: str
    m11: float
    m22: float
    m33: float
    m13: float
    m23: float
    X_u: float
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
    tau_u_max: float
    tau_r_max: float
    #: keys of the gain presets in ``controller_fmu/data/gains.json``, most specific first (e.g.
    #: ``("ropos_c1", "ropos")``: a law with gains for ROPOS Case 1 uses them, else the ROPOS family's)
    gain_preset: tuple[str, ...] = ()
    #: human-readable name, used in FMU descriptions and reports
    title: str = ""
    #: where the numbers come from
    source: str = ""

    def __post_init__(self) -> None:
        validate(self)

    def as_dict(self) -> dict[str, Any]:
        """All fields as a plain dict (JSON-serialisable)."""
        return dataclasses.asdict(self)

    def numeric(self) -> dict[str, float]:
        """The model parameters (``MODEL_PARAMETER_NAMES``) as floats."""
        return {k: float(getattr(self, k)) for k in MODEL_PARAMETER_NAMES}

    def replace(self, **changes: Any) -> VehicleParams:
        """A validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)


class ParameterError(ValueError):
    """A parameter set that the model cannot use (the message names the parameter)."""


def validate(p: Any) -> None:
    """Check a parameter set; raise :class:`ParameterError` naming the culprit.

    Checks: every model parameter finite; thrust limits > 0; drag coefficients
    >= 0 (they are magnitudes, docs/design.md A4); M symmetric positive
    definite (M is symmetric by construction, so this is m11 > 0, m22 > 0 and
    det M > 0 via its Schur complement N3 = m33 - m13^2/m11 - m23^2/m22 > 0).
    """
    name = getattr(p, "name", "?")
    for k in MODEL_PARAMETER_NAMES:
        val = getattr(p, k)
        if not isinstance(val, (int, float)) or not math.isfinite(val):
            raise ParameterError(f"vehicle '{name}': parameter {k} = {val!r} is not a finite number")
    for k in LIMIT_NAMES:
        if getattr(p, k) <= 0.0:
            raise ParameterError(f"vehicle '{name}': thrust limit {k} = {getattr(p, k)!r} must be > 0")
    for k in DRAG_NAMES:
        if getattr(p, k) < 0.0:
            raise ParameterError(
                f"vehicle '{name}': drag coefficient {k} = {getattr(p, k)!r} must be >= 0 "
                "(coefficients are magnitudes; the plant applies -D(nu) nu)")
    if p.m11 <= 0.0:
        raise ParameterError(f"vehicle '{name}': m11 = {p.m11!r} must be > 0 (M not positive definite)")
    if p.m22 <= 0.0:
        raise ParameterError(f"vehicle '{name}': m22 = {p.m22!r} must be > 0 (M not positive definite)")
    n3 = p.m33 - p.m13 * p.m13 / p.m11 - p.m23 * p.m23 / p.m22  # inf/nan (never an exception) on overflow
    if not (n3 > 0.0 and math.isfinite(n3)):
        raise ParameterError(
            f"vehicle '{name}': M is not positive definite: N3 = m33 - m13^2/m11 - m23^2/m22 = {n3:.6g} <= 0 "
            f"(m33={p.m33!r}, m13={p.m13!r}, m23={p.m23!r})")


def vehicle_names() -> list[str]:
    """Names of the shipped vehicle data files (without ``.json``)."""
    return sorted(f.stem for f in DATA_DIR.glob("*.json"))


def load_vehicle(name_or_path: str | Path) -> VehicleParams:
    """Load and validate a vehicle: a shipped name (``"cranger"``) or a JSON path."""
    path = Path(name_or_path)
    if path.suffix != ".json":
        path = DATA_DIR / f"{name_or_path}.json"
    try:
        data = path.read_bytes() if path.is_file() else None
    except OSError:
        data = None
    if data is None:
        raise ParameterError(f"no vehicle data file {path} (shipped: {', '.join(vehicle_names())})")
    return _parse_vehicle(data, str(path))


# an FMU reads its vehicle again at every reset: parsed and validated once per content (VehicleParams is frozen)
@functools.lru_cache(maxsize=8)
def _parse_vehicle(data: bytes, where: str) -> VehicleParams:
    return vehicle_from_dict(json.loads(data), where=where)


def vehicle_from_dict(data: dict[str, Any], where: str = "<dict>") -> VehicleParams:
    """Build a validated :class:`VehicleParams` from a dict (e.g. a parsed data file)."""
    fields = {f.name for f in dataclasses.fields(VehicleParams)}
    unknown = sorted(set(data) - fields)
    if unknown:
        raise ParameterError(f"{where}: unknown parameter(s) {', '.join(unknown)}")
    missing = [k for k in ("name",) + MODEL_PARAMETER_NAMES if k not in data]
    if missing:
        raise ParameterError(f"{where}: missing parameter(s) {', '.join(missing)}")
    data = dict(data)
    preset = data.get("gain_preset", ())
    data["gain_preset"] = (preset,) if isinstance(preset, str) else tuple(preset)
    return VehicleParams(**data)
