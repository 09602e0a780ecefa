r"""Velocity distributions: DSMC histograms against the exact distribution of the bulk solution
(``jaxcouette distributions``; issues 20, 25).

Three comparisons, each a DSMC run with velocity histograms (:mod:`jaxcouette.dsmc.histograms`,
the run-averaged reduction) beside :func:`jaxcouette.velocity_marginal` /
:func:`jaxcouette.velocity_distribution` at the run's measured a (docs/distribution.md), averaged
over the positions of the histograms' window (the central 20 % of the cells: at run B2 out to
s = 0.59 (T0/m)^{1/2} from the centre plane, where the local c_x marginal at |c| = 4 is 1.3× the
centre's — the comparison with the centre plane alone is wrong there):

* **kinetic model** (the BGK-type model's DSMC, what the theory solves): gas and tracers μ = 2, 0.5
  at a γ > 0 state (default run B2: α = α12 = 0.5, U_w = 20, L = 8, docs/theory.md §9.5) and in the
  uniform shear flow at a_th (a Lees–Edwards box: the theory's homogeneous state without walls) —
  c_x and c_y marginals on a log scale to |c| = 5 with pull panels, χ²/dof over |c| <= 4 with the
  histograms' own errors; the joint (c_x, c_y) density of B2 as contours (the tilt of the shear);
* **hard spheres** at the same wall speed and channel, against the *kinetic model's* exact
  distribution at the hard-sphere run's measured a (gk reduction): what the model gets wrong about
  the distribution — χ²/dof, DSMC/theory at |c| = 2, 3, 4 and the flatness ⟨c⁴⟩/⟨c²⟩² of each marginal
  (:func:`distribution_numbers`);
* **γ < 0** (a < a_th): the gas in channels of increasing width (default L_sim = 10, 20, 30 at
  a ≈ 0.64–0.71) against the theory with its algebraic tail A_i/|c|³
  (:func:`jaxcouette.distribution.negative_gamma_tails`), which a finite channel cuts off.

Float64 must be enabled by the caller (the CLI does it). Figures are written with an Agg canvas
(:func:`jaxcouette.figures.new_figure`), nothing global.
"""
from __future__ import annotations

import json
import math
import pathlib
import time
import warnings
from typing import NamedTuple

import numpy as np

ALPHA = 0.5
MASS_RATIOS = (2.0, 0.5)
#: the kinetic-model and hard-sphere runs: docs/theory.md §9.5 run B2 (U_w, L_sim)
STATE = (20.0, 8.0)
#: one more state of the kinetic model: the uniform shear flow at a_th (Lees–Edwards box, no walls:
#: the theory's homogeneous state exactly, γ = 0), gas and tracers, particles per species and steps
USF_RUN = dict(particles=10_000, steps=16_000)
#: γ < 0 channels (U_w, L_sim) at a ≈ 0.64, 0.69, 0.71 (README_DSMC "Convergence study"); their
#: cells scale with L (5 per unit length at 50 cells for L = 10)
NEGATIVE_RUNS = ((7.0, 10.0), (13.0, 20.0), (18.0, 30.0))
#: the histograms of every run: 60 bins on [-6, 6], 2-D 40² on [-4, 4]², central 20 % of the cells
HISTOGRAMS = dict(bins=60, range=6.0, bins_2d=40, range_2d=4.0, window=0.2)
#: χ² range of the comparisons (|c| <= CMAX) and the plotted range
CMAX, PLOT_CMAX = 4.0, 5.0
SPECIES_LABEL = {"gas": "gas", "impurity0": r"tracer $\mu=2$", "impurity1": r"tracer $\mu=0.5$"}


def _log(progress, msg):
    if progress:
        print(msg, flush=True)


# ------------------------------------------------------------------------------------ theory
#: the other component of the joint density is integrated over [-OTHER_MAX, OTHER_MAX] (trapezoid,
#: OTHER_NODES points) for the marginals off the centre plane
OTHER_MAX, OTHER_NODES = 12.0, 801


def theory_marginal(c, *, component, a, alpha=ALPHA, model="gk", mass_ratio=None, positions=None, weights=None):
    """The marginal φ_k(c) of the theory at the centre plane (:func:`jaxcouette.velocity_marginal`),
    or — with ``positions`` (scaled distances s/(T0/m2)^{1/2} from the plane of extremal temperature)
    and ``weights`` — its weighted average over those positions: what a histogram over a window
    of cells estimates. Off the centre (k = "x" or "y") the joint density
    :func:`jaxcouette.velocity_distribution` at each position is integrated over the other component
    (trapezoid on [-12, 12], 801 nodes: within 3e-6 of the centre marginal at position 0)."""
    import jaxcouette as jc

    c = np.asarray(c, float)
    kw = dict(a=a, alpha=alpha, model=model, mass_ratio=mass_ratio)
    if positions is None or np.all(np.asarray(positions) == 0) or component == "z":
        return np.asarray(jc.velocity_marginal(c, component=component, **kw))
    if component not in ("x", "y"):
        raise ValueError(f"component must be 'x', 'y' or 'z', got {component!r}")
    pos = np.asarray(positions, float).reshape(-1)
    wt = np.ones_like(pos) if weights is None else np.asarray(weights, float).reshape(-1)
    wt = wt / np.sum(wt)
    o = np.linspace(-OTHER_MAX, OTHER_MAX, OTHER_NODES)
    ow = np.full(o.size, o[1] - o[0])
    ow[[0, -1]] *= 0.5
    flat = c.reshape(-1)
    grid = np.stack(np.broadcast_arrays(flat[:, None], o[None, :]), -1)
    if component == "y":
        grid = grid[..., ::-1]
    out = np.zeros(flat.size)
    for p, w in zip(pos, wt):
        out += w * (np.asarray(jc.velocity_distribution(grid, position=float(p), **kw)) @ ow)
    return out.reshape(c.shape)


def theory_bin_average(edges, *, component, a, alpha=ALPHA, model="gk", mass_ratio=None, positions=None,
                       weights=None, nodes=None):
    """Bin averages of :func:`theory_marginal` over the bins ``edges`` (Gauss–Legendre, ``nodes`` per bin:
    8 at the centre plane, 4 for a window average): what a histogram of exact samples estimates."""
    off = positions is not None and not np.all(np.asarray(positions) == 0) and component != "z"
    nodes = nodes or (4 if off else 8)
    x, w = np.polynomial.legendre.leggauss(nodes)
    lo, hi = edges[:-1], edges[1:]
    c = 0.5 * (hi + lo)[:, None] + 0.5 * (hi - lo)[:, None] * x[None, :]
    phi = theory_marginal(c, component=component, a=a, alpha=alpha, model=model, mass_ratio=mass_ratio,
                          positions=positions, weights=weights)
    return 0.5 * np.sum(phi * w, axis=1)


def theory_joint_bin_average(edges_x, edges_y, *, a, alpha=ALPHA, model="gk", mass_ratio=None, nodes=3,
                             positions=None, weights=None):
    """Bin averages of the joint density :func:`jaxcouette.velocity_distribution` (nodes² per bin),
    at the centre plane or averaged over ``positions`` with ``weights`` (as :func:`theory_marginal`)."""
    import jaxcouette as jc

    x, w = np.polynomial.legendre.leggauss(nodes)

    def pts(e):
        lo, hi = e[:-1], e[1:]
        return (0.5 * (hi + lo)[:, None] + 0.5 * (hi - lo)[:, None] * x[None, :]).ravel()

    cx, cy = pts(edges_x), pts(edges_y)
    grid = np.stack(np.meshgrid(cx, cy, indexing="ij"), -1)
    pos = [None] if positions is None else list(np.asarray(positions, float).reshape(-1))
    wt = np.ones(len(pos)) if weights is None else np.asarray(weights, float).reshape(-1)
    wt = wt / np.sum(wt)
    phi = sum(wi * np.asarray(jc.velocity_distribution(grid, a=a, alpha=alpha, model=model, mass_ratio=mass_ratio,
                                                       position=None if p is None else float(p)))
              for p, wi in zip(pos, wt))
    nx, ny = len(edges_x) - 1, len(edges_y) - 1
    phi = phi.reshape(nx, nodes, ny, nodes)
    return 0.25 * np.einsum("injm,n,m->ij", phi, w, w)


class HistogramComparison(NamedTuple):
    """One DSMC histogram against the theory's bin averages: ``edges``, ``density``, ``err`` (the
    histogram's own correlation-aware error), ``theory``, ``pulls`` = (density − theory)/err,
    ``chi2`` and ``dof`` over the bins with |c| <= ``cmax`` and err > 0."""

    edges: np.ndarray
    density: np.ndarray
    err: np.ndarray
    theory: np.ndarray
    pulls: np.ndarray
    chi2: float
    dof: int
    cmax: float

    @property
    def chi2_dof(self) -> float:
        return self.chi2 / max(self.dof, 1)

    def ratio_at(self, c):
        """DSMC/theory in the bins holding ±c, averaged over both signs."""
        j = np.searchsorted(self.edges, [-c, c], side="right") - 1
        return float(np.mean(self.density[j] / self.theory[j]))


def _species_mass_ratio(m, species):
    if species == "gas":
        return None
    j = m.scene.species.index(species) - 1
    return float(np.asarray(m.params.mass_ratio).reshape(-1)[j])


def _window_positions(m, species):
    """(positions, weights) of the window the histogram of ``species`` was sampled in (None: the
    centre plane)."""
    p = m.velocity_histograms[species].get("positions") if hasattr(m.velocity_histograms[species], "get") else None
    return (None, None) if p is None else (np.asarray(p[0], float), np.asarray(p[1], float))


def compare_histogram(m, species, component, *, a=None, model=None, cmax=CMAX) -> HistogramComparison:
    """The histogram ``component`` ("x", "y" or "z") of ``species`` of a single-run measurement
    against the theory of the kinetic model (``model``: default the scene's preset) at ``a``
    (default the measured a), with the run's α and the species' μ, averaged over the positions of
    the histogram's window (``velocity_histograms[species]["positions"]``, :func:`theory_marginal`;
    the z marginal at the centre plane)."""
    e, d, err = (np.asarray(x, float) for x in m.velocity_histograms[species][component])
    a = float(m.a) if a is None else float(a)
    model = m.scene.model if model is None else model
    pos, wt = _window_positions(m, species)
    ref = theory_bin_average(e, component=component, a=a, alpha=float(m.params.alpha), model=model,
                             mass_ratio=_species_mass_ratio(m, species), positions=pos, weights=wt)
    centre = 0.5 * (e[1:] + e[:-1])
    keep = (np.abs(centre) <= cmax) & (err > 0)
    pulls = np.where(err > 0, (d - ref) / np.where(err > 0, err, 1.0), np.nan)
    return HistogramComparison(e, d, err, ref, pulls, float(np.sum(pulls[keep] ** 2)), int(keep.sum()), cmax)


def _flatness(edges, dens):
    """⟨c⁴⟩/⟨c²⟩² of a (bin-averaged) density over its range (midpoint rule per bin)."""
    c = 0.5 * (edges[1:] + edges[:-1])
    w = dens * np.diff(edges)
    w = w / np.sum(w)
    m2, m4 = np.sum(w * c ** 2), np.sum(w * c ** 4)
    return float(m4 / m2 ** 2)


def _second_moment(edges, dens):
    """⟨c²⟩ of a (bin-averaged) density over its range (midpoint rule per bin): for c = V/(T/m)^{1/2}
    the normal stress P_kk/(n T) of the species."""
    c = 0.5 * (edges[1:] + edges[:-1])
    w = dens * np.diff(edges)
    return float(np.sum(w * c ** 2) / np.sum(w))


def distribution_numbers(m, *, species=None, components=("x", "y"), a=None, model=None, cmax=CMAX) -> dict:
    """The comparison in numbers, per species and component: χ²/dof (|c| <= cmax), DSMC/theory at
    |c| = 2, 3, 4, and the flatness ⟨c⁴⟩/⟨c²⟩² of the DSMC histogram and of the theory (3 for a
    Gaussian) and the second moment ⟨c²⟩ (P_kk/nT) of both over the histogram range. Returns
    ``{"<species>.c_<k>": {...}}``."""
    out = {}
    for sp in species or list(m.velocity_histograms):
        for k in components:
            h = compare_histogram(m, sp, k, a=a, model=model, cmax=cmax)
            out[f"{sp}.c_{k}"] = dict(chi2=h.chi2, dof=h.dof, chi2_dof=h.chi2_dof,
                                      ratio_2=h.ratio_at(2.0), ratio_3=h.ratio_at(3.0), ratio_4=h.ratio_at(4.0),
                                      second_moment_dsmc=_second_moment(h.edges, h.density),
                                      second_moment_theory=_second_moment(h.edges, h.theory),
                                      flatness_dsmc=_flatness(h.edges, h.density),
                                      flatness_theory=_flatness(h.edges, h.theory))
    return out


# --------------------------------------------------------------------------------------- DSMC
def run_histograms(*, collisions="bgk", alpha=ALPHA, wall_speed=STATE[0], length=STATE[1], particles=20_000,
                   steps=10_000, key=0, mass_ratios=MASS_RATIOS, cells=50, model="gk", histograms=None,
                   progress=True):
    """One Couette run (or an ensemble, with sequences of ``wall_speed``/``length``) with velocity
    histograms: :func:`jaxcouette.dsmc.run_couette` with ``velocity_histograms`` (default
    :data:`HISTOGRAMS`); the short-run warning is kept (returned with the measurement)."""
    from jaxcouette import dsmc

    extra = {} if not mass_ratios else dict(mass_ratio=tuple(mass_ratios))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", dsmc.ShortRunWarning)
        m = dsmc.run_couette(alpha=alpha, wall_speed=wall_speed, length=length, particles=particles, steps=steps,
                             key=key, cells=cells, model=model, collisions=collisions,
                             velocity_histograms=dict(HISTOGRAMS if histograms is None else histograms),
                             progress=progress, **extra)
    notes = [str(w.message) for w in caught if issubclass(w.category, dsmc.ShortRunWarning)]
    for n in notes:
        _log(progress, f"[distributions]   ShortRunWarning: {n[:300]}")
    return m, notes


def run_usf_histograms(*, alpha=ALPHA, particles=USF_RUN["particles"], steps=USF_RUN["steps"], key=0,
                       mass_ratios=MASS_RATIOS, model="gk", progress=True):
    """The uniform shear flow at a_th (:func:`jaxcouette.dsmc.run_usf`, Lees–Edwards box: every
    particle counted) with velocity histograms; returns (measurement, short-run warnings)."""
    from jaxcouette import dsmc

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", dsmc.ShortRunWarning)
        m = dsmc.run_usf(alpha=alpha, mass_ratio=tuple(mass_ratios), particles=particles, steps=steps, key=key,
                         model=model, velocity_histograms=dict(HISTOGRAMS), progress=progress)
    notes = [str(w.message) for w in caught if issubclass(w.category, dsmc.ShortRunWarning)]
    for n in notes:
        _log(progress, f"[distributions]   ShortRunWarning: {n[:300]}")
    return m, notes


def run_kinetic_model(*, particles=20_000, steps=10_000, key=0, cells=50, usf_particles=USF_RUN["particles"],
                      usf_steps=USF_RUN["steps"], progress=True):
    """The kinetic-model runs of ``jaxcouette distributions``: run B2 (Couette, :data:`STATE`) and the
    uniform shear flow at a_th; returns ``{"kinetic_model": (m, notes), "kinetic_model_usf": (m, notes)}``."""
    U, L = STATE
    return {"kinetic_model": run_histograms(wall_speed=U, length=L, particles=particles, steps=steps, key=key,
                                            cells=cells, progress=progress),
            "kinetic_model_usf": run_usf_histograms(particles=usf_particles, steps=usf_steps, key=key,
                                                    progress=progress)}


# ------------------------------------------------------------------------------------ figures
def _new_figure(size):
    from .figures import new_figure

    return new_figure(size)


def _state_label(m, what):
    a = float(m.a)
    if m.scene.lees_edwards:
        return (rf"{what}: uniform shear flow (Lees–Edwards), $\alpha=\alpha_{{12}}={float(m.params.alpha):g}$, "
                rf"$a={a:.4f}\pm{float(m.a_err):.4f}$ ($a_{{\rm th}}$), $\gamma=0$")
    return (rf"{what}: $\alpha=\alpha_{{12}}={float(m.params.alpha):g}$, $U_w={float(m.params.wall_speed):g}$, "
            rf"$L={float(m.params.length):g}$ ($\lambda/\sqrt{{2}}$), $a={a:.3f}\pm{float(m.a_err):.3f}$, "
            rf"$\gamma={float(m.gamma):.4f}$")


def _marginal_panel(ax, axp, h: HistogramComparison, smooth_c, smooth_phi, title, *, show_gauss=True,
                    dsmc_label="DSMC", show_chi2=True, lower="pulls"):
    """One marginal (log scale, DSMC points with errors, the theory's curve) and below it the pulls
    (``lower="pulls"``: (DSMC − theory)/error, ±2 shaded) or (``"ratio"``, for a comparison the
    theory is not meant to pass: hard spheres against the kinetic model) DSMC/theory on a log scale
    with the flatness ⟨c⁴⟩/⟨c²⟩² of both instead of χ²."""
    centre = 0.5 * (h.edges[1:] + h.edges[:-1])
    inr = np.abs(centre) <= PLOT_CMAX
    ok = inr & (h.density > 0)
    ax.errorbar(centre[ok], h.density[ok], yerr=h.err[ok], fmt="o", ms=3, color="tab:red", lw=0.8,
                capsize=1.5, label=dsmc_label, zorder=3)
    ax.plot(smooth_c, smooth_phi, "-", color="k", lw=1.3, label="theory (exact, window average)")
    if show_gauss:
        ax.plot(smooth_c, np.exp(-smooth_c ** 2 / 2) / math.sqrt(2 * math.pi), ":", color="gray", lw=1,
                label="unit Gaussian")
    ax.set_yscale("log")
    ax.set_xlim(-PLOT_CMAX, PLOT_CMAX)
    ax.set_ylim(max(1e-7, 0.3 * np.min(h.density[ok])) if ok.any() else 1e-7, 1.0)
    ax.set_title(title, fontsize=10)
    if show_chi2 and lower == "pulls":
        ax.text(0.03, 0.95, rf"$\chi^2/{{\rm dof}} = {h.chi2:.1f}/{h.dof}$" + "\n" + rf"$|c|\leq{h.cmax:g}$",
                transform=ax.transAxes, va="top", fontsize=8)
    elif show_chi2:
        ax.text(0.03, 0.95, "DSMC / theory:\n"
                f"$\\langle c^2\\rangle$ {_second_moment(h.edges, h.density):.3f} / "
                f"{_second_moment(h.edges, h.theory):.3f}\n"
                "$\\langle c^4\\rangle/\\langle c^2\\rangle^2$ "
                f"{_flatness(h.edges, h.density):.2f} / {_flatness(h.edges, h.theory):.2f}",
                transform=ax.transAxes, va="top", fontsize=7.5,
                bbox=dict(facecolor="white", edgecolor="none", alpha=0.85, pad=1.5))
    ax.grid(alpha=0.3)
    ax.tick_params(labelbottom=False)
    if lower == "ratio":
        okr = ok & (h.theory > 0)
        r = h.density[okr] / h.theory[okr]
        axp.errorbar(centre[okr], r, yerr=h.err[okr] / h.theory[okr], fmt="o", ms=2.5, color="tab:red", lw=0.8,
                     capsize=1)
        axp.axhline(1, color="k", lw=0.8)
        axp.set_yscale("log")
        axp.set_ylim(0.03, 30)
        axp.set_yticks([0.1, 0.3, 1, 3, 10])
        axp.set_yticklabels(["0.1", "0.3", "1", "3", "10"])
        axp.minorticks_off()
        axp.set_xlim(-PLOT_CMAX, PLOT_CMAX)
        axp.set_ylabel("DSMC/theory", fontsize=8)
        axp.grid(alpha=0.3)
        return
    p = np.where(inr & np.isfinite(h.pulls), h.pulls, np.nan)
    axp.axhspan(-2, 2, color="0.9")
    axp.bar(centre, p, width=np.diff(h.edges), color=np.where(np.abs(centre) <= h.cmax, "tab:red", "0.6"))
    axp.axhline(0, color="k", lw=0.8)
    axp.set_xlim(-PLOT_CMAX, PLOT_CMAX)
    lim = max(4.0, float(np.nanmax(np.abs(p))) * 1.1 if np.any(np.isfinite(p)) else 4.0)
    axp.set_ylim(-lim, lim)
    axp.set_ylabel("pull", fontsize=8)
    axp.grid(alpha=0.3)


def _smooth(m, species, component, a, model, n=161):
    c = np.linspace(-PLOT_CMAX, PLOT_CMAX, n)
    pos, wt = _window_positions(m, species)
    phi = theory_marginal(c, component=component, a=a, alpha=float(m.params.alpha), model=model,
                          mass_ratio=_species_mass_ratio(m, species), positions=pos, weights=wt)
    return c, phi


def plot_marginals(m, path, *, title, a=None, model=None, dsmc_label="DSMC", lower="pulls"):
    """c_x and c_y marginals (rows; log scale to |c| = 5, pull panels below — or with
    ``lower="ratio"`` DSMC/theory, see :func:`_marginal_panel`) of every species (columns) of a
    single-run measurement against the theory at ``a`` (default: measured)."""
    a = float(m.a) if a is None else float(a)
    model = m.scene.model if model is None else model
    species = list(m.velocity_histograms)
    fig = _new_figure((4.3 * len(species), 8.8))
    gs = fig.add_gridspec(5, len(species), height_ratios=[3, 1, 0.55, 3, 1], hspace=0.08, wspace=0.25)
    for j, sp in enumerate(species):
        for r, k in enumerate(("x", "y")):
            ax, axp = fig.add_subplot(gs[3 * r, j]), fig.add_subplot(gs[3 * r + 1, j])
            h = compare_histogram(m, sp, k, a=a, model=model)
            c, phi = _smooth(m, sp, k, a, model)
            _marginal_panel(ax, axp, h, c, phi, f"{SPECIES_LABEL.get(sp, sp)}: $c_{k}$", dsmc_label=dsmc_label,
                            lower=lower)
            if j == 0:
                ax.set_ylabel(rf"$\varphi_{k}(c_{k})$")
            axp.set_xlabel(rf"$c_{k} = V_{k}/(T/m)^{{1/2}}$", fontsize=9)
            if j == 0 and r == 0:
                ax.legend(loc="lower center", fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.subplots_adjust(left=0.07, right=0.98, top=0.92, bottom=0.07)
    fig.savefig(path, dpi=110)
    return path


def plot_joint(m, path, *, title, a=None, model=None):
    """The joint (c_x, c_y) density of every species: DSMC histogram (filled contours) and theory
    (black lines) at the same levels; the tilt along c_x c_y < 0 is the shear stress."""
    a = float(m.a) if a is None else float(a)
    model = m.scene.model if model is None else model
    species = list(m.velocity_histograms)
    fig = _new_figure((4.4 * len(species), 5.0))
    axs = fig.subplots(1, len(species), squeeze=False)[0]
    levels = np.exp(np.linspace(math.log(1e-4), math.log(0.15), 9))
    for ax, sp in zip(axs, species):
        ex, ey, d2, e2 = m.velocity_histograms[sp]["xy"]
        ex, ey, d2 = (np.asarray(x, float) for x in (ex, ey, d2))
        pos, wt = _window_positions(m, sp)
        th = theory_joint_bin_average(ex, ey, a=a, alpha=float(m.params.alpha), model=model,
                                      mass_ratio=_species_mass_ratio(m, sp), positions=pos, weights=wt)
        cx, cy = 0.5 * (ex[1:] + ex[:-1]), 0.5 * (ey[1:] + ey[:-1])
        cf = ax.contourf(cx, cy, np.log10(np.maximum(d2.T, 1e-6)), levels=np.log10(levels), cmap="Reds",
                         extend="both")
        cs = ax.contour(cx, cy, np.log10(th.T), levels=np.log10(levels), colors="k", linewidths=0.9,
                        linestyles="solid")
        ax.clabel(cs, cs.levels[::2], fmt=lambda v: f"{10 ** v:.0e}", fontsize=6)
        ax.set_aspect("equal")
        ax.set_xlabel(r"$c_x$")
        ax.set_ylabel(r"$c_y$")
        ax.set_title(f"{SPECIES_LABEL.get(sp, sp)}: $\\varphi_{{xy}}(c_x, c_y)$", fontsize=10)
    fig.suptitle(title + "\nfilled: DSMC histogram; black: theory (same levels, "
                 r"$10^{-4}$…$0.15$ logarithmic)", fontsize=9)
    fig.subplots_adjust(left=0.06, right=0.9, top=0.84, bottom=0.1, wspace=0.25)
    cb = fig.colorbar(cf, cax=fig.add_axes((0.92, 0.15, 0.012, 0.65)))
    cb.set_ticks([-4, -3, -2, -1])
    cb.set_ticklabels([r"$10^{-4}$", r"$10^{-3}$", r"$10^{-2}$", r"$10^{-1}$"])
    cb.set_label(r"$\varphi_{xy}(c_x, c_y)$ (DSMC)")
    fig.savefig(path, dpi=110)
    return path


def plot_negative_gamma(runs, path, *, component="x", tail_cmax=100.0):
    """γ < 0: the gas marginal ``component`` of channels of increasing width (one row each). Left:
    DSMC against the theory at each channel's a (window average) on a log scale to |c| = 5, pulls
    below. Right: the tail compensated by |c|³ on log–log axes, |c|³ φ (the mean of ±c) of the DSMC
    (to the histogram's range) and of the theory at the centre plane (to |c| = ``tail_cmax``)
    against its algebraic limit A = lim |c|³ φ (dashed, :func:`jaxcouette.distribution.negative_gamma_tails`):
    where the c⁻³ tail sets in (|c| ≳ 20 at a ≈ 0.7) against what a histogram can reach; below it
    DSMC/theory."""
    import jaxcouette as jc

    from .distribution import negative_gamma_tails
    from .gas import solve_gas

    fig = _new_figure((11, 3.6 * len(runs)))
    gs = fig.add_gridspec(3 * len(runs) - 1, 2, height_ratios=([3, 1, 0.55] * len(runs))[:-1], hspace=0.08,
                          wspace=0.22)
    for i, (label, m) in enumerate(runs):
        a, al, model = float(m.a), float(m.params.alpha), m.scene.model
        g = solve_gas(a, alpha=al, model=model, errors="nan")
        tails = negative_gamma_tails(a=a, alpha=al, model=model)
        amp = float(getattr(tails, "A" + component))
        h = compare_histogram(m, "gas", component, a=a)
        c, phi = _smooth(m, "gas", component, a, model)
        mant, ex = f"{amp:.2e}".split("e")
        head = f"{label}: $a={a:.3f}$, $\\gamma={float(g.gamma):.4f}$"
        ax, axp = fig.add_subplot(gs[3 * i, 0]), fig.add_subplot(gs[3 * i + 1, 0])
        _marginal_panel(ax, axp, h, c, phi, head)
        if i == 0:
            ax.legend(loc="lower center", fontsize=7)
        # the compensated tail
        ax, axr = fig.add_subplot(gs[3 * i, 1]), fig.add_subplot(gs[3 * i + 1, 1])
        ctr = 0.5 * (h.edges[1:] + h.edges[:-1])
        pos = ctr > 1.5
        neg = np.searchsorted(ctr, -ctr[pos])  # the mirror bins (symmetric edges)
        d = 0.5 * (h.density[pos] + h.density[neg])
        e = 0.5 * np.hypot(h.err[pos], h.err[neg])
        th = 0.5 * (h.theory[pos] + h.theory[neg])
        cc = ctr[pos]
        ok = d > 0
        ax.errorbar(cc[ok], cc[ok] ** 3 * d[ok], yerr=cc[ok] ** 3 * e[ok], fmt="o", ms=3, color="tab:red", lw=0.8,
                    capsize=1.5, label="DSMC (mean of $\\pm c$)", zorder=3)
        ct = np.geomspace(1.5, tail_cmax, 120)
        pt = np.asarray(jc.velocity_marginal(ct, component=component, a=a, alpha=al, model=model))
        ax.plot(ct, ct ** 3 * pt, "-", color="k", lw=1.3, label="theory (centre plane)")
        ax.plot(ct, ct ** 3 * np.exp(-ct ** 2 / 2) / math.sqrt(2 * math.pi), ":", color="gray", lw=1,
                label="unit Gaussian")
        ax.axhline(amp, ls="--", color="tab:blue", lw=1.2, label=f"$A_{component}={mant}\\times10^{{{int(ex)}}}$")
        ax.axvspan(float(h.edges[-1]), tail_cmax, color="0.95", zorder=0)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlim(1.5, tail_cmax)
        ax.set_ylim(0.3 * amp, 1.0)
        ax.set_ylabel(rf"$|c_{component}|^3\,\varphi_{component}$", fontsize=9)
        ax.set_title(head + r": the tail $|c|^3\varphi\to A$", fontsize=10)
        ax.tick_params(labelbottom=False)
        ax.grid(alpha=0.3, which="both")
        ax.legend(loc="upper right", fontsize=7)
        okr = ok & (th > 0)
        axr.errorbar(cc[okr], d[okr] / th[okr], yerr=e[okr] / th[okr], fmt="o", ms=2.5, color="tab:red", lw=0.8,
                     capsize=1)
        axr.axhline(1, color="k", lw=0.8)
        axr.set_xscale("log")
        axr.set_xlim(1.5, tail_cmax)
        axr.set_ylim(0.5, 1.5)
        axr.set_ylabel("DSMC/theory", fontsize=8)
        axr.grid(alpha=0.3, which="both")
        if i == len(runs) - 1:
            axp.set_xlabel(rf"$c_{component}$", fontsize=9)
            axr.set_xlabel(rf"$|c_{component}|$ (shaded: beyond the histogram)", fontsize=9)
    fig.suptitle(r"$\gamma<0$ ($a<a_{\rm th}$): gas $c_" + component + r"$ marginal in channels of increasing "
                 r"width against the theory (left) and its $|c|^{-3}$ tail (right)", fontsize=10)
    H = 3.6 * len(runs)
    fig.subplots_adjust(left=0.07, right=0.98, top=1 - 0.75 / H, bottom=0.45 / H)
    fig.savefig(path, dpi=110)
    return path


# ------------------------------------------------------------------------------------ pipeline
def _rows(tag, m, a=None, model=None, components=("x", "y")):
    rows = []
    for sp in m.velocity_histograms:
        for k in components:
            h = compare_histogram(m, sp, k, a=a, model=model)
            for j in range(len(h.density)):
                rows.append(dict(run=tag, species=sp, component=k, c_lo=h.edges[j], c_hi=h.edges[j + 1],
                                 density=h.density[j], err=h.err[j], theory=h.theory[j], pull=h.pulls[j]))
    return rows


def _summary(m, notes, **kw):
    return dict(a=float(m.a), a_err=float(m.a_err), gamma=float(m.gamma), gamma_err=float(m.gamma_err),
                chi=np.asarray(m.chi, float).tolist(), short_run_warnings=notes,
                numbers=distribution_numbers(m, **kw))


def make_distributions(out, *, particles=20_000, steps=10_000, key=0, cells=50, usf_particles=USF_RUN["particles"],
                       usf_steps=USF_RUN["steps"], hard_spheres=True, hs_particles=10_000, hs_steps=None,
                       negative_gamma=True, neg_particles=10_000, neg_steps=20_000, neg_runs=NEGATIVE_RUNS,
                       progress=True):
    """The whole ``jaxcouette distributions`` pipeline: the kinetic-model runs (:func:`run_kinetic_model`:
    B2, figures ``distributions_marginals.png`` and ``distributions_joint.png``; the uniform shear flow
    at a_th, ``distributions_marginals_usf.png``), the hard-sphere run at B2 against the
    model's theory (``distributions_hard_spheres.png``), the γ < 0 channels
    (``distributions_negative_gamma.png``); every bin in ``distributions.csv``, settings, versions
    and the numbers of :func:`distribution_numbers` in ``distributions.json``. Returns the paths."""
    import csv

    from .metadata import run_metadata

    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    written, rows, summary, seconds = [], [], {}, {}
    U, L = STATE
    _log(progress, f"[distributions] kinetic-model DSMC: alpha = {ALPHA}, U_w = {U:g}, L = {L:g}, gas + tracers "
                   f"mu = {', '.join(f'{x:g}' for x in MASS_RATIOS)}, {particles} particles/species, {cells} cells, "
                   f"{steps} steps; then the uniform shear flow at a_th ({usf_particles} particles/species, "
                   f"{usf_steps} steps) ...")
    t = time.perf_counter()
    runs = run_kinetic_model(particles=particles, steps=steps, key=key, cells=cells, usf_particles=usf_particles,
                             usf_steps=usf_steps, progress=progress)
    seconds["kinetic_model"] = time.perf_counter() - t
    for tag, (m, notes) in runs.items():
        _log(progress, f"[distributions]   {tag}: a = {float(m.a):.4f} ± {float(m.a_err):.4f}")
        label = _state_label(m, "kinetic-model DSMC")
        suffix = "_usf" if m.scene.lees_edwards else ""
        written.append(plot_marginals(m, out / f"distributions_marginals{suffix}.png",
                                      title=label + "; theory at the measured a"))
        if not suffix:
            written.append(plot_joint(m, out / "distributions_joint.png", title=label))
        rows += _rows(tag, m)
        summary[tag] = _summary(m, notes)
    if hard_spheres:
        _log(progress, f"[distributions] hard-sphere DSMC, same walls and channel, {hs_particles} particles/species ...")
        t = time.perf_counter()
        mh, nh = run_histograms(collisions="hard_spheres", particles=hs_particles, steps=hs_steps or steps,
                                key=key, cells=cells, progress=progress)
        seconds["hard_spheres"] = time.perf_counter() - t
        _log(progress, f"[distributions]   a = {float(mh.a):.4f} (gk reduction) ({seconds['hard_spheres']:.0f} s)")
        written.append(plot_marginals(mh, out / "distributions_hard_spheres.png", dsmc_label="hard-sphere DSMC",
                                      lower="ratio",
                                      title=_state_label(mh, "inelastic hard spheres (DSMC)")
                                      + "; kinetic-model theory at the same a"))
        rows += _rows("hard_spheres", mh)
        summary["hard_spheres"] = _summary(mh, nh)
    if negative_gamma:
        runs = []
        for (u, Ls) in neg_runs:
            ncell = int(round(cells * Ls / 10.0))
            _log(progress, f"[distributions] gamma < 0 channel: U_w = {u:g}, L = {Ls:g}, {ncell} cells, "
                           f"{neg_particles} gas particles, {neg_steps} steps ...")
            t = time.perf_counter()
            mg, ng = run_histograms(wall_speed=u, length=Ls, particles=neg_particles, steps=neg_steps, key=key,
                                    cells=ncell, mass_ratios=(), progress=progress)
            seconds[f"negative_gamma_L{Ls:g}"] = time.perf_counter() - t
            _log(progress, f"[distributions]   a = {float(mg.a):.4f}, gamma = {float(mg.gamma):.4f}")
            tag = f"L = {Ls:g}"
            runs.append((tag, mg))
            rows += _rows(f"negative_gamma_L{Ls:g}", mg)
            summary[f"negative_gamma_L{Ls:g}"] = _summary(mg, ng)
        written.append(plot_negative_gamma(runs, out / "distributions_negative_gamma.png"))
    with open(out / "distributions.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    written.append(out / "distributions.csv")
    meta = run_metadata(alpha=ALPHA, alpha12=ALPHA, mass_ratios=list(MASS_RATIOS), state=list(STATE),
                        usf_particles=usf_particles, usf_steps=usf_steps, cells=cells,
                        particles=particles, steps=steps, key=key, hard_spheres=hard_spheres, hs_particles=hs_particles,
                        hs_steps=hs_steps or steps, negative_gamma=negative_gamma,
                        negative_runs=[list(r) for r in neg_runs], neg_particles=neg_particles, neg_steps=neg_steps,
                        histograms=HISTOGRAMS, cmax=CMAX)
    meta.update(results=summary, seconds=seconds, seconds_total=time.perf_counter() - t0,
                files=[p.name for p in written])
    from .metadata import jsonable

    (out / "distributions.json").write_text(json.dumps(jsonable(meta), indent=1))
    written.append(out / "distributions.json")
    _log(progress, f"[distributions] wrote {len(written)} files to {out} in {meta['seconds_total']:.0f} s")
    return written
