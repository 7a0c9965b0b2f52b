"""Claiming a campaign's folder: the same campaign resumes, another one is refused unless ``overwrite``.

What a campaign *is* for this purpose is its definition (:func:`definition`): the engine, the design
(its name, ``samples``, ``seed``), the nominal-model setting, the factors (names, kinds, targets, levels
or distributions) and the base scenario.  ``campaign.json`` records it from the first moment of a run
(``complete: false`` until the run ends), so a folder is recognised even after a kill.  The name, the
description and ``keep_timeseries`` are not part of it.  A manifest written before the definition was
recorded is compared on what it holds (engine, design, samples, seed, nominal model, factors).

``overwrite`` removes the earlier campaign's files (rows, table, manifest, plots, kept run folders) and
nothing else.  A folder that holds other files but no campaign is refused unless ``overwrite``.

While a campaign runs, ``DIR/INCOMPLETE`` says so; it is removed when every case has a row, and
says why otherwise (stopped by a signal, an error), as iqv-cosim's run folders do.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

from ..cosim.outputs import LOCK_NAME
from ..errors import IqvError
from ..safe_write import check_no_link, remove, write_atomic
from .factors import CampaignError
from .spec import Campaign
from .store import CSV_FILE, MANIFEST_FILE, ROWS_FILE, TABLE_FILE, prepare, read_manifest

INCOMPLETE = "INCOMPLETE"
#: the files and folders a campaign writes into its folder (what ``overwrite`` removes)
CAMPAIGN_FILES = (ROWS_FILE, TABLE_FILE, CSV_FILE, MANIFEST_FILE, "campaign.toml", INCOMPLETE)
CAMPAIGN_DIRS = ("cases", "plots")
#: the keys of the definition that a manifest without one still records
LEGACY_KEYS = ("engine", "design", "samples", "seed", "nominal_model", "factors")


def factor_doc(f: Any) -> dict[str, Any]:
    """A factor as the manifest records it."""
    return {"name": f.name, "kind": f.kind, "targets": list(f.targets),
            "levels": list(f.levels) if f.levels is not None else None,
            "distribution": str(f.distribution) if f.distribution else None}


def _design(design: str | None, factors: list[dict[str, Any]]) -> str:
    return design or ("random" if any(f.get("distribution") for f in factors) else "grid")


def _plain(value: Any) -> Any:
    return json.loads(json.dumps(value, default=str))


def definition(camp: Campaign) -> dict[str, Any]:
    """What makes two campaigns the same one (see the module docstring), JSON-able."""
    factors = [factor_doc(f) for f in camp.factors]
    return _plain({"engine": camp.engine, "design": _design(camp.design, factors), "samples": camp.samples,
                   "seed": camp.seed, "nominal_model": camp.nominal_model, "factors": factors,
                   "base": dataclasses.asdict(camp.base), "native": camp.native})


def recorded_definition(manifest: dict[str, Any]) -> dict[str, Any] | None:
    """The definition a manifest records (the legacy subset for an older manifest); None if none."""
    if isinstance(manifest.get("definition"), dict):
        return manifest["definition"]
    head = manifest.get("campaign")
    if not isinstance(head, dict):
        return None
    factors = head.get("factors") or []
    return _plain({"engine": manifest.get("engine", "fmu"), "design": _design(head.get("design"), factors),
                   "samples": head.get("samples"), "seed": head.get("seed", 0),
                   "nominal_model": head.get("nominal_model", "follows"), "factors": factors})


def _difference(old: dict[str, Any], new: dict[str, Any]) -> str | None:
    for key in new:
        if key not in old:
            continue
        if old[key] != new[key]:
            if key == "factors":
                a, b = [f.get("name") for f in old[key]], [f.get("name") for f in new[key]]
                return f"factors {', '.join(map(str, a))} there, {', '.join(map(str, b))} here" if a != b else \
                    "the factors' levels or distributions"
            if key == "base":
                fields = sorted(k for k in new[key] if old[key].get(k) != new[key].get(k))
                return f"the base scenario ({', '.join(fields)})"
            return f"{key} {old[key]!r} there, {new[key]!r} here"
    return None


def _checked(manifest: dict[str, Any], path: Path) -> dict[str, Any] | None:
    """The definition a manifest records, its shape checked (one line naming ``campaign.json`` if it is not
    one a campaign wrote); None if it records none."""
    def refuse(why: str) -> CampaignError:
        return CampaignError(f"{path}: not a campaign manifest ({why}); --overwrite starts the campaign afresh "
                             "there")

    for key in ("definition", "campaign"):
        if key in manifest and not isinstance(manifest[key], dict):
            raise refuse(f"'{key}' is a {type(manifest[key]).__name__}, not an object")
    old = recorded_definition(manifest) if isinstance(manifest.get("definition"), dict) else None
    if old is None:
        head = manifest.get("campaign", {})
        factors = head.get("factors") or []
        if not isinstance(factors, list) or not all(isinstance(f, dict) for f in factors):
            raise refuse("'campaign.factors' is not a list of objects")
        old = recorded_definition(manifest)
    if old is None:
        return None
    if not isinstance(old.get("factors", []), list) or not all(isinstance(f, dict) for f in old.get("factors", [])):
        raise refuse("'definition.factors' is not a list of objects")
    if "base" in old and not isinstance(old["base"], dict):
        raise refuse("'definition.base' is not an object")
    return old


def claim_folder(out_dir: Path, camp: Campaign, overwrite: bool = False) -> None:
    """Make sure ``out_dir`` may hold ``camp``: refuse another campaign or foreign files unless ``overwrite``,
    in which case the earlier campaign's files are removed first.

    A symbolic link under one of the campaign's names is refused (one line naming it) unless
    ``overwrite``, which removes the link itself; nothing outside the folder is read or changed.
    """
    if out_dir.is_dir():
        ours = [n for n in (*CAMPAIGN_FILES, *CAMPAIGN_DIRS, LOCK_NAME) if os.path.lexists(out_dir / n)]
        if not overwrite:
            check_no_link(out_dir, *ours)
            if "cases" in ours and (out_dir / "cases").is_dir():  # kept run folders: their names are known in advance
                check_no_link(out_dir / "cases", *(e.name for e in os.scandir(out_dir / "cases")))
        manifest: dict[str, Any] | None
        try:
            manifest = read_manifest(out_dir)
            old = _checked(manifest, out_dir / MANIFEST_FILE)
        except IqvError as exc:
            if not overwrite:
                raise CampaignError(str(exc) if "--overwrite" in str(exc) else
                                    f"{exc}; --overwrite starts the campaign afresh there") from None
            manifest, old = None, None
        why = _difference(old, definition(camp)) if old is not None else None
        ours = [n for n in ours if n != LOCK_NAME]
        foreign = not ours and any(p.name != LOCK_NAME for p in out_dir.iterdir())
        if not overwrite:
            if why is not None:
                head = (manifest or {}).get("campaign")
                name = head.get("name", "?") if isinstance(head, dict) else "?"
                raise CampaignError(f"--out {out_dir} holds another campaign ({name!r}: {why}); choose another "
                                    "folder, or --overwrite to replace it")
            if foreign:
                raise CampaignError(f"--out {out_dir} is not empty and holds no campaign; choose a new or empty "
                                    "folder, or --overwrite to write the campaign's files into it")
        else:
            for n in ours:
                remove(out_dir, n)
    prepare(out_dir)


def mark_incomplete(out_dir: Path, reason: str) -> None:
    """Write ``DIR/INCOMPLETE`` with the reason (one line), whole (temporary name, then rename)."""
    write_atomic(out_dir, INCOMPLETE, (reason.rstrip("\n") + "\n").encode("utf-8"))


def mark_complete(out_dir: Path) -> None:
    """Remove ``DIR/INCOMPLETE``."""
    remove(out_dir, INCOMPLETE)
