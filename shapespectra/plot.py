"""The spectrum plot: S(t) per step, with the bands marked."""

from __future__ import annotations

import io
import os

import numpy as np

from .bands import BandTable
from .errors import MissingExtra

PLOT_EXTRA = "pip install 'shapespectra[plot]'"
"""What installs matplotlib, which draws the plot (the service extra brings it too)."""


def spectrum_figure(table: BandTable):
    """A matplotlib figure of a decomposition's spectrum ``S(t)`` with its bands shaded and numbered.

    Parameters
    ----------
    table : the decomposition's :class:`~shapespectra.bands.BandTable` (``dec.table``)
    """
    try:
        import matplotlib
    except ImportError as exc:
        raise MissingExtra(f"the spectrum plot needs matplotlib: {PLOT_EXTRA}") from exc
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 4.2), dpi=110)
    ax = fig.add_subplot()
    t, S, log = table.spectrum_times, table.spectrum, table.log_time_axis
    edges = _step_edges(t, log)
    for b, (lo, hi) in enumerate(table.band_steps):
        left, right = edges[lo], edges[hi + 1]
        ax.axvspan(left, right, color="#4c72b0" if b % 2 == 0 else "#dd8452", alpha=0.12, lw=0)
        if table.n_bands <= 40:
            ax.text(
                np.sqrt(left * right) if log else (left + right) / 2,
                1.0,
                str(b),
                ha="center",
                va="bottom",
                fontsize=7,
                transform=ax.get_xaxis_transform(),
            )
    ax.plot(t, S, "-o", color="#222222", ms=3, lw=1.2)
    if log:
        ax.set_xscale("log")
    ax.set_xlabel("time t (normalised units: small t = fine detail, large t = coarse shape)")
    ax.set_ylabel("S(t) = sum of mass x |phi(t)|")
    title = f"{table.method} spectrum: {table.n_bands} bands (shaded, numbered)"
    if table.stop_reason:
        title += " - stopped early"
    ax.set_title(title, fontsize=10, pad=14)
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return fig


def figure_png(fig) -> bytes:
    """A figure as PNG bytes."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def save_spectrum(table: BandTable, path: str | os.PathLike) -> None:
    """Write the spectrum plot; the format follows the suffix (png, svg, pdf)."""
    spectrum_figure(table).savefig(path)


def _step_edges(t: np.ndarray, log: bool) -> np.ndarray:
    """``(K + 1,)`` boundaries between steps, halfway (in log t if ``log``) between neighbours."""
    x = np.log(t) if log else np.asarray(t, dtype=float)
    if len(x) == 1:
        edges = np.array([x[0] - 0.5, x[0] + 0.5])
    else:
        mids = (x[1:] + x[:-1]) / 2
        edges = np.concatenate([[2 * x[0] - mids[0]], mids, [2 * x[-1] - mids[-1]]])
    return np.exp(edges) if log else edges
