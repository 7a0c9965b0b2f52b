"""Robustness maps of a campaign (``iqv-sweep plot DIR``, also drawn at the end of a run).

* one numeric factor: the metric against the factor, one line per controller, the paper's setting of the
  factor marked (dotted; for ``x0.psi`` each controller's calibrated ψ0, the default start, since the
  paper states none) and, for a paper case, the paper's value of the metric (dashed);
* two numeric factors: heatmaps per controller side by side with one shared colour scale; cells whose run
  failed are marked ``x``, cells that did not settle (no settling time) ``o``; the same settings marked;
* a random design: the metric's empirical distribution (ECDF) per controller, failures counted in the legend.

An unfinished campaign (``INCOMPLETE`` in its folder, ``complete: false`` in ``campaign.json``) says so in
every title: ``INCOMPLETE: 54 of 200 cases``.  ``metrics`` other than the table's numeric columns are
refused (one line naming them).

Other categorical factors (plant, trajectory, nominal_model, ...) split the maps into one figure each.
With more than two numeric factors the first two are mapped and the worst case over the others is shown.
Every axis and colour bar names its quantity and unit (:func:`axis_label`: metrics from
:data:`orchestrator.results.summary.UNITS`, component parameters from their FMU's ``unit`` attribute, relative
errors and scale factors as ``[-]``); every plot with more than one series has a legend.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..paper.start import calibrated_psi0
from ..safe_write import real_folder, write_atomic
from .factors import CampaignError
from .folder import INCOMPLETE
from .store import FIRST_COLUMNS, read_manifest, read_table

DEFAULT_METRICS = ("RMS_e", "MIAC_tau")
GROUPING = ("plant", "trajectory", "nominal_model")
#: the units of the late-window statistics and other columns the summary's table does not list
EXTRA_UNITS = {"late_mean_abs_ye": "m", "late_mean_abs_xe": "m", "late_mean_position_error": "m",
               "late_ye_trend": "m/s", "late_mean_u": "m/s", "late_heading_offset": "rad", "max_abs_S2": "-",
               "wall_s": "s", "step_s": "s"}
#: the factors of the scenario itself: (quantity, unit)
SCENARIO_FACTORS = {"x0.x": ("initial x", "m"), "x0.y": ("initial y", "m"), "x0.psi": ("initial heading ψ0", "rad"),
                    "x0.u": ("initial surge speed u0", "m/s"), "x0.v": ("initial sway speed v0", "m/s"),
                    "x0.r": ("initial yaw rate r0", "rad/s"), "h": ("communication step h", "s"),
                    "t_final": ("horizon", "s"), "model_error": ("model error (relative)", "-")}
DEFAULT_FMUS = {"reference": "reference.fmu", "disturbance": "disturbance.fmu"}


def _fmu_unit(frame: Any, role: str, var: str) -> str | None:
    """The unit the component's FMU states for ``var`` (None if it states none or cannot be read)."""
    from ..cosim.plan import resolve_fmu
    from ..errors import IqvError
    from ..fmu import describe_fmu

    name = DEFAULT_FMUS.get(role)
    if role in frame.columns and frame[role].nunique() >= 1:
        name = f"{frame[role].iloc[0]}.fmu"
    if name is None:
        return None
    try:
        v = describe_fmu(resolve_fmu(name, build_missing=False)).variables.get(var)
    except (IqvError, OSError, ValueError):
        return None
    unit = getattr(v, "unit", None) or getattr(getattr(v, "declaredType", None), "unit", None)
    return str(unit) if unit else None


def axis_label(name: str, frame: Any, kind: str | None = None) -> str:
    """``quantity [unit]`` of a factor or metric column, for an axis or a colour bar."""
    from ..results.summary import UNITS

    if name in UNITS or name in EXTRA_UNITS:
        return f"{name} [{UNITS.get(name) or EXTRA_UNITS[name]}]"
    if name in SCENARIO_FACTORS:
        what, unit = SCENARIO_FACTORS[name]
        return f"{what} [{unit}]"
    if name.startswith("error."):
        return f"relative error of the nominal {name[6:]} [-]"
    if kind == "scale" or name.startswith("scale:"):
        return f"{name}: factor on the plant FMU's values [-]"
    role, _, var = name.partition(".")
    if var and role in ("plant", "controller", "reference", "disturbance"):
        fmu_unit = _fmu_unit(frame, role, var)
        return f"{name} [{fmu_unit}]" if fmu_unit else f"{name} [unit not stated by the FMU]"
    return f"{name} [-]"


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
    names: list[str] = []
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
    from ..paper.data import paper_row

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
    ax.set_xlabel(axis_label(factor, frame, kinds.get(factor)))
    ax.set_ylabel(axis_label(metric, frame) + " (worst case over the other factors)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)  # beside the data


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
        ax.plot(xx[uns & ~bad], yy[uns & ~bad], "o", mfc="none", color="w", mec="k", ms=5, label="did not settle")
        shown: set[str] = set()
        for f, setter in ((fx, ax.axvline), (fy, ax.axhline)):
            if f == "x0.psi":  # the default start is the law's calibrated psi0, as in the line plots
                mark = calibrated_psi0(ctrl)
                label = f"{ctrl}: calibrated ψ0 (the paper states none)"
            else:
                mark, label = paper_setting(f, kinds.get(f)), _setting_label(f)
            if mark is not None:
                setter(mark, color="k", ls=":", lw=1, label=None if label in shown else label)
                shown.add(label)
        ax.set_title(ctrl)
    axes[0].set_ylabel(axis_label(fy, frame, kinds.get(fy)), fontsize=8)
    for ax in axes[1:]:
        ax.sharey(axes[0])
        ax.tick_params(labelleft=False)
    fig.supxlabel(axis_label(fx, frame, kinds.get(fx)), fontsize=8, y=0.1)
    handles: dict[str, Any] = {}
    for ax in axes:  # one legend for the row, below it: never over a cell
        for h, lbl in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lbl, h)
    fig.subplots_adjust(bottom=0.25, wspace=0.08)
    fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=min(len(handles), 4), fontsize=7,
               frameon=False, bbox_to_anchor=(0.45, -0.04))
    fig.colorbar(im, ax=list(axes), label=axis_label(metric, frame))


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
            ax.axvline(pm, color=f"C{i}", ls="--", lw=0.8, label=f"{ctrl}: the paper's value (dashed)")
    ax.set_xlabel(axis_label(metric, frame) + " (log scale)")
    ax.set_ylabel("share of cases ≤ value [-]")
    ax.set_xscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


class Completeness(NamedTuple):
    """How much of a campaign its folder holds: ``finished`` rows of ``total`` cases (None: not recorded)."""

    incomplete: bool
    finished: int
    total: int | None

    @property
    def title(self) -> str:
        """``INCOMPLETE: 54 of 200 cases`` (for a figure's title and the one line ``iqv-sweep plot`` prints)."""
        of = f" of {self.total}" if self.total is not None else ""
        return f"INCOMPLETE: {self.finished}{of} cases"


def completeness(out_dir: str | Path, frame: Any = None, manifest: dict[str, Any] | None = None) -> Completeness:
    """Whether the campaign in ``out_dir`` is unfinished (``INCOMPLETE`` there or ``complete: false`` in its
    manifest), with the number of cases in its table and in the campaign."""
    out_dir = Path(out_dir)
    frame = read_table(out_dir) if frame is None else frame
    manifest = read_manifest(out_dir) if manifest is None else manifest
    total = manifest.get("n_cases")
    total = total if isinstance(total, int) and not isinstance(total, bool) else None
    incomplete = (out_dir / INCOMPLETE).exists() or manifest.get("complete") is False
    return Completeness(incomplete, len(frame), total)


def numeric_metrics(frame: Any, factors: list[str]) -> list[str]:
    """The table's columns that :func:`campaign_figures` can map: numeric, neither a factor nor bookkeeping
    (index, seed, worker, timings, ...); the default metrics first."""
    skip = set(factors) | set(GROUPING) | {c for c in FIRST_COLUMNS if c not in ("wall_s", "step_s")}
    cols = [c for c in frame.columns if c not in skip and frame[c].dtype.kind in "fiu"]
    from ..results.summary import UNITS

    return sorted(cols, key=lambda c: (c not in DEFAULT_METRICS, c not in UNITS,
                                       DEFAULT_METRICS.index(c) if c in DEFAULT_METRICS else 0))


def _check_metrics(metrics: list[str], frame: Any, factors: list[str]) -> None:
    known = numeric_metrics(frame, factors)
    listed = ", ".join(known[:6]) + (", ..." if len(known) > 6 else "")
    for m in metrics:
        if m not in known:
            what = "is not a numeric column of the results table" if m in frame.columns else "is not in the table"
            raise CampaignError(f"--metric {m!r} {what}; numeric metrics: {listed or '(none)'}")


def plot_campaign(out_dir: str | Path, metrics: list[str] | None = None) -> list[Path]:
    """Draw the maps of a campaign folder into ``out_dir/plots``; return the files written."""
    import matplotlib.pyplot as plt

    from ..results.stamp import stamp

    written = []
    for name, fig in campaign_figures(out_dir, metrics):
        def save(fh: Any, fig: Any = fig) -> None:
            fig.savefig(fh, format="png", dpi=90, bbox_inches="tight", metadata=stamp((__name__,)))

        try:  # plots/ must be a real folder and each file is written whole, never through a link
            written.append(write_atomic(real_folder(name.parent.parent, name.parent.name), name.name, save))
        finally:
            plt.close(fig)
    return written


def campaign_figures(out_dir: str | Path, metrics: list[str] | None = None) -> list[tuple[Path, Any]]:
    """The maps of a campaign folder as (file to write, matplotlib figure), not saved yet."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    frame = read_table(out_dir)
    manifest = read_manifest(out_dir)
    names = _factor_names(manifest, frame)
    kinds = {f["name"]: f["kind"] for f in manifest.get("campaign", {}).get("factors", [])}
    numeric = _numeric(frame, names)
    if metrics:
        _check_metrics(metrics, frame, names)
    state = completeness(out_dir, frame, manifest)
    design = manifest.get("campaign", {}).get("design")
    randomised = design in ("random", "lhs", "sobol")
    plots = out_dir / "plots"
    figures = []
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
            if state.incomplete:
                title = f"{state.title} — {title}"
            fig.suptitle(title, fontsize=10)
            figures.append((plots / f"{metric}{'-' + tag if tag else ''}.png".replace("/", "_"), fig))
    return figures
