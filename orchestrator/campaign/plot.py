"""Robustness maps of a campaign (``iqv-sweep plot DIR``, also drawn at the end of a run).

* one numeric factor: the metric against the factor, one line per controller, the paper's setting of the
  factor marked (dotted) and, for a paper case, the paper's value of the metric (dashed);
* two numeric factors: heatmaps per controller side by side with one shared colour scale; cells whose run
  failed are marked ``x``, cells that did not settle (no settling time) ``o``;
* a random design: the metric's empirical distribution (ECDF) per controller, failures counted in the legend.

Other categorical factors (plant, trajectory, nominal_model, ...) split the maps into one figure each.
With more than two numeric factors the first two are mapped and the worst case over the others is shown.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..paper_start import calibrated_psi0
from .store import read_manifest, read_table

DEFAULT_METRICS = ("RMS_e", "MIAC_tau")
GROUPING = ("plant", "trajectory", "nominal_model")


def paper_setting(factor: str, kind: str | None = None) -> float | None:
    """The factor's value in the paper's runs (where it has one); ``kind`` from the manifest (scale: 1)."""
    from plant_fmu.initial_state import PAPER_INITIAL_STATE

    if kind == "scale":
        return 1.0
    if factor.startswith("x0."):
        return PAPER_INITIAL_STATE[("x", "y", "psi", "u", "v", "r").index(factor[3:])]
    if factor.startswith("scale:"):
        return 1.0
    if factor == "model_error" or factor.startswith("error."):
        return 0.0
    if factor == "h":
        return 0.05
    return None


def _factor_names(manifest: dict[str, Any], frame: Any) -> list[str]:
    names = []
    for f in manifest.get("campaign", {}).get("factors", []):
        names += f["targets"] if f["kind"] == "linked" else [f["name"]]
    return [n for n in names if n in frame.columns]


def _numeric(frame: Any, names: list[str]) -> list[str]:
    return [n for n in names if n not in ("controller",) + GROUPING and frame[n].dtype.kind in "fi"
            and frame[n].nunique() > 1]


def _groups(frame: Any, names: list[str]) -> list[tuple[str, Any]]:
    keys = [g for g in GROUPING if g in frame.columns and frame[g].nunique() > 1]
    if not keys:
        return [("", frame)]
    return [("-".join(str(v) for v in (k if isinstance(k, tuple) else (k,))), sub)
            for k, sub in frame.groupby(keys, sort=True)]


def _paper_metric(sub: Any, ctrl: str, metric: str) -> float | None:
    from ..paper_data import paper_row

    if sub["plant"].nunique() != 1 or sub["trajectory"].nunique() != 1:
        return None
    row = paper_row(sub["plant"].iloc[0], ctrl, sub["trajectory"].iloc[0])
    return row.get(metric) if row else None


def _setting_label(factor: str) -> str:
    return "our default ψ0 (the paper states none)" if factor == "x0.psi" else "the paper's setting"


def _line(ax: Any, frame: Any, factor: str, metric: str, kinds: dict[str, str]) -> None:
    labelled = False
    for i, (ctrl, sub) in enumerate(frame.groupby("controller", sort=True)):
        agg = sub.groupby(factor)[metric].max()
        ax.plot(agg.index, agg.values, "o-", color=f"C{i}", ms=3, label=ctrl)
        failed = sub[sub["status"] != "ok"]
        if len(failed):
            ax.plot(failed[factor], np.zeros(len(failed)), "x", color=f"C{i}", label=f"{ctrl} failed")
        pm = _paper_metric(sub, ctrl, metric)
        if pm is not None:
            ax.axhline(pm, color=f"C{i}", ls="--", lw=0.8, label=None if labelled else "the paper's value (dashed)")
            labelled = True
        cal = calibrated_psi0(ctrl) if factor == "x0.psi" else None
        if cal is not None:  # the start the paper presets use for this law
            ax.axvline(cal, color=f"C{i}", ls=":", lw=1.2, label=f"{ctrl}: calibrated ψ0 (the paper states none)")
    mark = paper_setting(factor, kinds.get(factor)) if factor != "x0.psi" else None
    if mark is not None:
        ax.axvline(mark, color="k", ls=":", lw=1, label=_setting_label(factor))
    ax.set_xlabel(factor)
    ax.set_ylabel(metric)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


def _heatmaps(fig: Any, frame: Any, fx: str, fy: str, metric: str, kinds: dict[str, str]) -> None:
    ctrls = sorted(frame["controller"].unique())
    xs, ys = np.sort(frame[fx].unique()), np.sort(frame[fy].unique())
    grids = {}
    for ctrl in ctrls:
        sub = frame[frame["controller"] == ctrl]
        val = sub.groupby([fy, fx])[metric].max().unstack().reindex(index=ys, columns=xs)
        bad = (sub["status"] != "ok").groupby([sub[fy], sub[fx]]).any().unstack().reindex(index=ys, columns=xs)
        unsettled = sub["settling_time"].isna() if "settling_time" in sub else sub[metric].isna()
        uns = unsettled.groupby([sub[fy], sub[fx]]).any().unstack().reindex(index=ys, columns=xs)
        grids[ctrl] = (val.to_numpy(float), bad.fillna(True).to_numpy(bool), uns.fillna(True).to_numpy(bool))
    finite = np.concatenate([g[0][np.isfinite(g[0])] for g in grids.values()] or [np.array([0.0])])
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    axes = fig.subplots(1, len(ctrls), squeeze=False)[0]
    for ax, ctrl in zip(axes, ctrls):
        val, bad, uns = grids[ctrl]
        im = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(val), vmin=vmin, vmax=vmax, cmap="viridis",
                           shading="flat")
        yy, xx = np.meshgrid(ys, xs, indexing="ij")
        ax.plot(xx[bad], yy[bad], "x", color="r", ms=6, label="failed")
        ax.plot(xx[uns & ~bad], yy[uns & ~bad], "o", mfc="none", color="w", ms=5, label="did not settle")
        for f, setter in ((fx, ax.axvline), (fy, ax.axhline)):
            mark = paper_setting(f, kinds.get(f))
            if mark is not None:
                setter(mark, color="k", ls=":", lw=1)
        ax.set_title(ctrl)
        ax.set_xlabel(fx)
        ax.set_ylabel(fy)
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        axes[0].legend(handles[:2], labels[:2], fontsize=7, loc="upper right")
    fig.colorbar(im, ax=list(axes), label=metric)


def _edges(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, float)
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def _ecdf(ax: Any, frame: Any, metric: str) -> None:
    for i, (ctrl, sub) in enumerate(frame.groupby("controller", sort=True)):
        ok = np.sort(sub.loc[sub["status"] == "ok", metric].dropna().to_numpy())
        if ok.size:
            ax.step(ok, np.arange(1, ok.size + 1) / len(sub), where="post", color=f"C{i}",
                    label=f"{ctrl} ({len(sub) - ok.size} of {len(sub)} failed)")
        pm = _paper_metric(sub, ctrl, metric)
        if pm is not None:
            ax.axvline(pm, color=f"C{i}", ls="--", lw=0.8)
    ax.set_xlabel(metric)
    ax.set_ylabel("share of cases ≤ value")
    ax.set_xscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


def plot_campaign(out_dir: str | Path, metrics: list[str] | None = None) -> list[Path]:
    """Draw the maps of a campaign folder into ``out_dir/plots``; return the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    frame = read_table(out_dir)
    manifest = read_manifest(out_dir)
    names = _factor_names(manifest, frame)
    kinds = {f["name"]: f["kind"] for f in manifest.get("campaign", {}).get("factors", [])}
    numeric = _numeric(frame, names)
    design = manifest.get("campaign", {}).get("design")
    randomised = design in ("random", "lhs", "sobol")
    plots = out_dir / "plots"
    plots.mkdir(exist_ok=True)
    written = []
    for metric in metrics or DEFAULT_METRICS:
        if metric not in frame.columns:
            continue
        for tag, sub in _groups(frame, names):
            fig = plt.figure(figsize=(5 + 4 * (len(numeric) >= 2 and not randomised) *
                                      (sub["controller"].nunique() - 1) + 2, 4.2))
            if randomised or not numeric:
                _ecdf(fig.add_subplot(), sub, metric)
            elif len(numeric) == 1:
                _line(fig.add_subplot(), sub, numeric[0], metric, kinds)
            else:
                _heatmaps(fig, sub, numeric[0], numeric[1], metric, kinds)
            other = [n for n in numeric[2:]] if not randomised else []
            title = f"{manifest.get('campaign', {}).get('name', out_dir.name)}: {metric}" + (f" — {tag}" if tag else "")
            if other:
                title += f" (worst over {', '.join(other)})"
            fig.suptitle(title, fontsize=10)
            name = plots / f"{metric}{'-' + tag if tag else ''}.png".replace("/", "_")
            fig.savefig(name, dpi=90, bbox_inches="tight")
            plt.close(fig)
            written.append(name)
    return written
