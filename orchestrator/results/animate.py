"""An animation of the vessel along its path (``iqv-cosim --animate [gif|mp4]``).

East to the right, North up (:mod:`orchestrator.results.plots`); the desired path dashed, the actual
path drawn as it is travelled, the hull outline at the current pose and the desired point.
GIF is written with matplotlib's Pillow writer (Pillow is a matplotlib dependency), MP4 with its
FFmpeg writer, which needs an ``ffmpeg`` program on PATH.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..errors import ScenarioError
from .plots import HULL_SHARE, STYLE, Annotation, _legend, hull_outline

ANIMATION_FORMATS = ("gif", "mp4")
#: frames per second of the animation [1/s]
FPS = 15
#: the animation lasts about this long, whatever the run's horizon [s]
LENGTH = 12.0
#: figure size [in] and resolution [dots per inch] of the frames
SIZE, DPI = 6.0, 80
#: colours of the GIF palette
PALETTE_COLOURS = 64


def writer_available(fmt: str) -> bool:
    """Whether matplotlib can write ``fmt`` here (``gif``: Pillow; ``mp4``: ffmpeg on PATH)."""
    from matplotlib import animation

    return animation.writers.is_available("pillow" if fmt == "gif" else "ffmpeg")


def check_format(fmt: str) -> None:
    """Raise :class:`ScenarioError` (one line) when ``fmt`` cannot be written here."""
    if fmt not in ANIMATION_FORMATS:
        raise ScenarioError(f"--animate {fmt!r}: use one of {', '.join(ANIMATION_FORMATS)}")
    if not writer_available(fmt):
        hint = "install ffmpeg (e.g. apt-get install ffmpeg) or use --animate gif" if fmt == "mp4" else \
            "matplotlib's Pillow writer is missing (pip install pillow)"
        raise ScenarioError(f"--animate {fmt}: matplotlib has no writer for it here; {hint}")


def write_animation(data: Mapping[str, np.ndarray], path: str | Path, note: Annotation | None = None) -> Path:
    """Write the animation of a run to ``path`` (``.gif`` or ``.mp4``); returns the path."""
    note = note or Annotation()
    import matplotlib
    from matplotlib import animation
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon

    path = Path(path)
    fmt = path.suffix.lstrip(".")
    check_format(fmt)
    t = np.asarray(data["time"], dtype=float)
    x, y, psi = (np.asarray(data[k], dtype=float) for k in ("x", "y", "psi"))
    x_d, y_d = np.asarray(data["x_d"], dtype=float), np.asarray(data["y_d"], dtype=float)
    frames = np.unique(np.linspace(0, len(t) - 1, max(2, min(len(t), int(FPS * LENGTH)))).round().astype(int))
    extent = max(np.ptp(np.concatenate([y, y_d])), np.ptp(np.concatenate([x, x_d])), 1e-3)
    length = 1.5 * HULL_SHARE * extent
    # matplotlib's stubs want the keys typed as its Literal of rc names; STYLE is a plain dict of valid ones
    with matplotlib.rc_context(STYLE):  # type: ignore[arg-type]
        fig = Figure(figsize=(SIZE, SIZE))
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        fig.subplots_adjust(left=0.13, right=0.97, bottom=0.1, top=0.9)
        ax.plot(y_d, x_d, "k--", lw=1.0, label="desired")
        trace, = ax.plot([], [], color="C0", label="actual")
        target, = ax.plot([], [], "kx", ms=6, label="desired point")
        hull = Polygon(hull_outline(x[:1], y[:1], psi[:1], length)[0], closed=True, fc="C0", ec="k", alpha=0.7,
                       label="hull (bow pointed; not to scale)")
        ax.add_patch(hull)
        pad = 0.08 * extent
        ax.set_xlim(min(y.min(), y_d.min()) - pad, max(y.max(), y_d.max()) + pad)
        ax.set_ylim(min(x.min(), x_d.min()) - pad, max(x.max(), x_d.max()) + pad)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("E [m]")
        ax.set_ylabel("N [m]")
        _legend(ax)  # above the axes, never over the path
        clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top")
        if note.title:
            fig.suptitle(note.title, fontsize=10)

        animated = (trace, target, hull, clock)
        for a in animated:
            a.set_animated(True)

        def update(k: int):
            trace.set_data(y[:k + 1], x[:k + 1])
            target.set_data([y_d[k]], [x_d[k]])
            hull.set_xy(hull_outline(x[k:k + 1], y[k:k + 1], psi[k:k + 1], length)[0])
            clock.set_text(f"t = {t[k]:.1f} s   psi = {np.degrees(psi[k]):.0f} deg")
            return animated

        if fmt == "gif":
            _write_gif(fig, ax, update, frames, path)
        else:
            for a in animated:
                a.set_animated(False)
            anim = animation.FuncAnimation(fig, update, frames=frames, blit=False)
            anim.save(str(path), writer=animation.FFMpegWriter(fps=FPS), dpi=DPI)
    return path


def _write_gif(fig, ax, update, frames: np.ndarray, path: Path) -> None:
    """Frames drawn over a background rendered once (blitting), saved as GIF by Pillow.

    What matplotlib's PillowWriter does, without redrawing the axes, ticks and legend for each
    frame (that made a 180-frame GIF take about 30 s here instead of a few).
    """
    from PIL import Image

    fig.set_dpi(DPI)
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    def frame(k: int) -> Image.Image:
        canvas.restore_region(background)
        for artist in update(k):
            ax.draw_artist(artist)
        return Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3].copy())

    # one palette for every frame (from the last, which has every colour), no dithering: the frames
    # then differ only where something moved, which keeps the file small
    palette = frame(int(frames[-1])).quantize(colors=PALETTE_COLOURS, method=Image.Quantize.MEDIANCUT)
    images = [frame(int(k)).quantize(palette=palette, dither=Image.Dither.NONE) for k in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 / FPS), loop=0,
                   optimize=False)
