"""The control laws of iqv-cosim and their gain presets: the one list every other part reads.

The list of laws is the list of entries in ``controller_fmu/data/gains.json``; each name is a
module of this package that defines a class ``Law`` following :class:`controller_fmu.contract.ControlLaw`.
Adding a law therefore means: one module ``controller_fmu/<name>.py`` and its gain presets in
``gains.json``; the build, the scenario layer and the paper suite pick it up from here.

Gain presets are keyed ``<preset>/<trajectory>``, where the vehicle data file
(``plant_fmu/data/<vehicle>.json``) lists its presets in ``gain_preset``, most specific first: ROPOS
Case 1 has ``["ropos_c1", "ropos"]``, so ADSMC's per-case gains and the other laws' family gains
are both found; a symmetric twin lists its parent's.
"""

from __future__ import annotations

import importlib
import json
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ._plant import load_vehicle

if TYPE_CHECKING:
    from .contract import ControlLaw

DATA_DIR = Path(__file__).resolve().parent / "data"
GAINS_FILE = DATA_DIR / "gains.json"


@lru_cache(maxsize=4)  # keyed by path: an FMU instance reads its own copy, one entry per instance would leak
def _gains(path: Path = GAINS_FILE) -> dict[str, dict[str, dict[str, float]]]:
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)["laws"]


def law_names(path: Path = GAINS_FILE) -> tuple[str, ...]:
    """The names of the laws (``bsiqv``, ``adsmc``, ``gismc``, ...), in the order of ``gains.json``."""
    return tuple(_gains(path))


def law_class(name: str) -> type[ControlLaw]:
    """The ``Law`` class of the law ``name`` (``KeyError`` naming the known laws).

    Reads no file, so it is safe inside an FMU (where module-relative paths may point at another
    instance's deleted unzip folder).
    """
    try:
        return importlib.import_module(f"{__package__}.{name}").Law
    except (ImportError, AttributeError):
        raise KeyError(f"unknown control law {name!r}: no module controller_fmu/{name}.py with a class Law") from None


def law_title(name: str) -> str:
    """The law's display name (``BS-IQV``), from its class."""
    return law_class(name).TITLE


def law_summary(name: str) -> str:
    """One line on the law: the first line of its module's docstring."""
    doc = importlib.import_module(f"{__package__}.{name}").__doc__ or name
    return doc.strip().splitlines()[0].rstrip(".")


def gain_preset(law: str, vehicle: str, trajectory: str, root: Path | None = None) -> dict[str, float]:
    """The paper's gains for ``law`` on a vehicle data file name and a trajectory ('linear'/'complex').

    ``root`` is the folder that holds ``plant_fmu/`` and ``controller_fmu/`` (default: these
    packages' own); an FMU passes its vendored copy in its resources folder.
    """
    gains_file = root / "controller_fmu" / "data" / "gains.json" if root else GAINS_FILE
    table = _gains(gains_file)
    if law not in table:
        raise KeyError(f"no gain presets for law {law!r} (have {', '.join(table)})")
    vehicle_file = root / "plant_fmu" / "data" / f"{vehicle}.json" if root else vehicle
    keys = [f"{preset}/{trajectory}" for preset in (load_vehicle(vehicle_file).gain_preset or (vehicle,))]
    for key in keys:
        if key in table[law]:
            return {k: float(v) for k, v in table[law][key].items()}
    raise KeyError(f"no {law} gain preset {' or '.join(keys)} for vehicle {vehicle} (have {', '.join(table[law])})")


def preset_keys(law: str) -> tuple[str, ...]:
    """The ``<gain_preset>/<trajectory>`` keys that have gains for ``law``."""
    return tuple(_gains()[law])


def describe() -> list[dict[str, Any]]:
    """Name, title and one-line summary of every law (for listings and the build)."""
    return [{"name": n, "title": law_title(n), "summary": law_summary(n)} for n in law_names()]
