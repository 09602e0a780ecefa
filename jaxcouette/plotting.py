r"""Matplotlib helpers shared by every figure of the package (a leaf module: it imports nothing of
jaxcouette, so the fit's residual plot, the figures and the comparison can all use it).

* :func:`new_figure` — a Figure with an Agg canvas (object API: no pyplot, no backend switch,
  nothing global);
* :func:`branch_plot` — a theory line against :math:`a^2` in the package's style: the γ >= 0 branch
  black (or a colour), the γ < 0 principal-value continuation (docs/theory.md §6) blue (or the
  colour, faded), joined at :math:`a_{th}`;
* :func:`data_points` — simulation symbols with error bars against :math:`a^2` (horizontal
  :math:`2a\,\sigma_a`);
* :func:`mark_thresholds` — the threshold :math:`a_{th}^2` (dashed) and the critical :math:`a_c^2`
  (dotted) marked and labelled.

Axes are :math:`a^2` (dimensionless, as in the seed paper's figures).
"""
from __future__ import annotations

import numpy as np

__all__ = ["new_figure", "branch_plot", "data_points", "mark_thresholds"]


def new_figure(figsize):
    """A matplotlib Figure with an Agg canvas: no pyplot, no backend switch, nothing global."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def branch_plot(ax, th, y, ls, label, color=None):
    """``y`` against ``th["a2"]``: the γ >= 0 branch (``th["branch"] > 0``) in black (or ``color``),
    the γ < 0 continuation in blue (or ``color``, faded), joined at a_th."""
    a2, m = th["a2"], th["branch"] > 0
    ax.plot(a2[m], y[m], ls, color=color or "k", lw=1.6, label=label)
    mm = ~m
    # join the two branches at a_th
    idx = np.concatenate([np.nonzero(mm)[0], [np.argmax(m)]])
    ax.plot(a2[idx], y[idx], ls, color=color or "tab:blue", alpha=0.45 if color else 1.0, lw=1.6)


def data_points(ax, pts, key, solid, label, color="k", marker="o"):
    """Symbols ``p[key] ± p[key + "_err"]`` at ``p["a"]**2 ± 2 p["a"] p["a_err"]`` for the point
    dicts ``pts`` (filled when ``solid``); nothing for an empty list."""
    if not pts:
        return
    a = np.array([p["a"] for p in pts])
    ae = np.array([p["a_err"] for p in pts])
    y = np.array([p[key] for p in pts])
    ye = np.array([p[key + "_err"] for p in pts])
    ax.errorbar(a**2, y, xerr=2 * a * ae, yerr=ye, fmt=marker, ms=6, color=color, capsize=3,
                mfc=color if solid else "white", mec=color, lw=1, label=label, zorder=5)


def mark_thresholds(ax, a_th, a_c, *, label=True, boxed=False):
    """Vertical lines at a_th² (dashed) and a_c² (dotted), labelled at the top of the axes.
    ``boxed``: the labels larger, on a white box, and the y-limits frozen first (the seed figures)."""
    ath2, ac2 = float(a_th) ** 2, float(a_c) ** 2
    ax.axvline(ath2, color="gray", ls="--", lw=1)
    ax.axvline(ac2, color="gray", ls=":", lw=1)
    if boxed:
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo, hi)
    if not label:
        return
    tr = ax.get_xaxis_transform()
    kw = dict(color="dimgray", transform=tr, va="top")
    if boxed:
        kw.update(fontsize=11, bbox=dict(facecolor="white", edgecolor="none", alpha=0.8, pad=1))
    y = 0.97 if boxed else 0.98
    ax.text(ath2, y, r" $a_{\rm th}^2$", ha="left", **kw)
    ax.text(ac2, y, r"$a_c^2$ ", ha="right", **kw)
