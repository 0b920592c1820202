"""The spectrum plot: S(t) per step, with the bands marked."""

from __future__ import annotations

import io
import os

import numpy as np

from .decomposition import Decomposition


def log_time_axis(method: str, params: dict) -> bool:
    """Whether a spectrum reads best on a log time axis: geometric schedules and the LB baseline."""
    return method == "lb" or params.get("schedule") == "geometric"


def spectrum_figure(dec: Decomposition):
    """A matplotlib figure of ``dec``'s spectrum ``S(t)`` with its band boundaries."""
    return plot_spectrum(
        dec.spectrum_times,
        dec.spectrum,
        dec.band_steps,
        method=dec.method,
        log_scale=log_time_axis(dec.method, dec.params),
        stopped=bool(dec.stop_reason),
    )


def plot_spectrum(t, S, band_steps, *, method: str, log_scale: bool, stopped: bool = False):
    """A matplotlib figure of ``S(t)`` ``(K,)`` with the bands ``band_steps`` ``(B, 2)`` shaded."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 4.2), dpi=110)
    ax = fig.add_subplot()
    t, S, log = np.asarray(t), np.asarray(S), log_scale
    edges = _step_edges(t, log)
    for b, (lo, hi) in enumerate(band_steps):
        left, right = edges[lo], edges[hi + 1]
        ax.axvspan(left, right, color="#4c72b0" if b % 2 == 0 else "#dd8452", alpha=0.12, lw=0)
        if len(band_steps) <= 40:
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
    title = f"{method} spectrum: {len(band_steps)} bands (shaded, numbered)"
    if stopped:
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


def save_spectrum(dec: Decomposition, path: str | os.PathLike) -> None:
    """Write the spectrum plot; the format follows the suffix (png, svg, pdf)."""
    spectrum_figure(dec).savefig(path)


def _step_edges(t: np.ndarray, log: bool) -> np.ndarray:
    """``(K + 1,)`` boundaries between steps, halfway (in log t if ``log``) between neighbours."""
    x = np.log(t) if log else np.asarray(t, dtype=float)
    if len(x) == 1:
        edges = np.array([x[0] - 0.5, x[0] + 0.5])
    else:
        mids = (x[1:] + x[:-1]) / 2
        edges = np.concatenate([[2 * x[0] - mids[0]], mids, [2 * x[-1] - mids[-1]]])
    return np.exp(edges) if log else edges
