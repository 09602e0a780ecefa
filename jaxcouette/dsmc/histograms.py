r"""Opt-in velocity histograms of a DSMC run (issues 20, 25): the sampled distribution of the reduced
peculiar velocity beside the exact marginals of :func:`jaxcouette.velocity_marginal`.

What is sampled (only when the scene asks, ``Scene(velocity_histograms=True)`` or
``couette(..., velocity_histograms=True)``): on every sampling step, for every species s and every
particle in the *window* (the central ``window`` fraction of the cells, default 20 %; the whole box
for Lees–Edwards), the reduced peculiar velocity

.. math:: \mathbf c = (\mathbf v - \mathbf u(y))/(T(y)/m_s)^{1/2},

counted in the 1-D histograms of :math:`c_x, c_y, c_z` (``bins`` equal bins on ``[-range, range]``)
and the 2-D histogram of :math:`(c_x, c_y)` (``bins_2d``² bins on ``[-range_2d, range_2d]²``),
summed over the sampling steps of each block (float64 counts travel with the other block
accumulators; the particle step is untouched, so a scene without histograms compiles exactly the
program it compiled before, and the random stream never depends on this option). Values outside
the range are not counted; one column counts every reduced particle of the window.

**Which u and T** (``reduction``):

* ``"run"`` (default): the **time average over the run so far** of the cell moments of species s
  — cumulative per-cell sums of (1, v, |v|²) over every earlier sampling step, carried from block
  to block (the frame columns of the count vector, :func:`carry_frame`) — interpolated linearly
  between the cell centres to the particle's own y (so the flow's variation across a cell is
  not counted as thermal spread), with :math:`T = m(\langle v^2\rangle - u^2)/3 - m|\Delta\mathbf
  u|^2/36` (Δu = the change of u across one cell: the variance of a linear profile over a cell,
  which the cell's sums contain). The time-averaged moments include the hydrodynamic
  fluctuations of the cell around its mean, so c is reduced by the mean fields of the ensemble:
  the histogram estimates the one-particle distribution of kinetic theory. The first sampling
  step (no earlier moments) is not counted. What is left of the bias of the per-cell reduction
  below: the frame of sampling step k is an average of k−1 earlier steps, in which the particle
  itself still appears while its velocity persists (≈ one collision time), and which fluctuates
  by ∝ (k N_c)^{-1/2}; averaged over a run of K sampling steps that is O(ln K/(K N_c)) instead of
  O(1/N_c) — measured: no bias within 1 % at |c| ≤ 4, N_c = 25 (README_DSMC "Velocity histograms").
* ``"cell"``: the cell's own *instantaneous* moments of the sampling step (the 1/N_c estimator,
  the reduction of issue 20). It constrains every cell to :math:`\sum c_i = 0`,
  :math:`\sum|c_i|^2 = 3N_c`: the reduced velocities are internally studentised, with a density
  that for a Maxwellian is exactly :math:`\propto(1 - c_x^2/3(N_c-1))^{(3N_c-6)/2}` — at
  N_c = 50, 0.78 of the unit Gaussian at |c| = 4. Kept for comparison; biased.
* ``"fixed"``: u = 0 (Lees–Edwards: relative to the imposed flow) and T = the wall temperature
  (Lees–Edwards: the initial temperature): no estimate at all, for equilibrium checks (an elastic
  channel at rest is at exactly that u and T).

Reduction (:func:`reduce_histograms`, what :attr:`Measurement.velocity_histograms` holds): the
density of bin j is :math:`\hat\varphi_j = n_j/(\Delta c \sum_k n_k)` (∫ = 1 over the histogram
range), its error the correlation-aware error of the block pseudo-values of that ratio, with its
N_eff and τ_int and the too-short flags of every other DSMC field (:mod:`jaxcouette.dsmc.errors`;
:func:`histogram_flags` feeds the :class:`~jaxcouette.dsmc.errors.ShortRunWarning` of
:func:`~jaxcouette.dsmc.measure.measure`).

Limits: the BGK-type model's DSMC draws its replacements from Maxwellians with the cell's
*instantaneous* sample moments, a mixture whose tails are heavier than a Maxwellian by O(1/N_c)
(README_DSMC "Velocity histograms": +8 % at |c| = 3.2, +30 % at |c| = 3.9 for N_c = 25 in an
elastic channel at rest); that is the simulated gas, which the ``"run"`` histograms show as it is.
Hard spheres have an exactly Maxwellian equilibrium.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import errors as _errors
from .step import cell_index

__all__ = ["HistogramSettings", "histogram_settings", "histogram_width", "window_cells", "frame_cells",
           "histogram_counts", "carry_frame", "reduce_histograms", "histogram_flags", "COMPONENTS",
           "REDUCTIONS", "FRAME_COLUMNS", "HISTOGRAM_CMAX"]

COMPONENTS = ("x", "y", "z")
#: the cell moments a velocity is reduced with (see the module docstring)
REDUCTIONS = ("run", "cell", "fixed")
#: cumulative per-cell sums of the "run" frame: count, Σv_x, Σv_y, Σv_z, Σ|v|²
FRAME_COLUMNS = 5
#: bins with |c| up to this enter the short-run flags of :func:`histogram_flags`
HISTOGRAM_CMAX = 4.0


class HistogramSettings(NamedTuple):
    """Static histogram settings of a scene: 1-D ``bins`` on [-range, range], 2-D ``bins_2d``² on
    [-range_2d, range_2d]², the central ``window`` fraction of the cells (walls), and the
    ``reduction`` (which cell moments reduce v: ``"run"``, ``"cell"`` or ``"fixed"``, see the
    module docstring)."""

    bins: int = 60
    range: float = 6.0
    bins_2d: int = 40
    range_2d: float = 4.0
    window: float = 0.2
    reduction: str = "run"

    @property
    def counts_width(self) -> int:
        """Columns of the counts (1-D, 2-D, the window total), without the frame columns."""
        return 3 * self.bins + self.bins_2d ** 2 + 1

    @property
    def width(self) -> int:
        """Columns of the counts (see :func:`histogram_width` for the whole vector of a scene)."""
        return self.counts_width

    def window_cells(self, ncells: int):
        """(first, last + 1) cell of the sampling window of a scene of ``ncells`` cells (see
        :func:`window_cells`)."""
        C = ncells
        if C == 1:
            return 0, 1
        n = max(1, int(round(self.window * C)))
        if (C - n) % 2:
            n += 1 if n < C else -1
        lo = (C - n) // 2
        return lo, lo + n

    def frame_cells(self, ncells: int):
        """(first, last + 1) cell of the ``"run"`` frame (see :func:`frame_cells`)."""
        if self.reduction != "run":
            return 0, 0
        lo, hi = self.window_cells(ncells)
        return max(lo - 1, 0), min(hi + 1, ncells)

    def vector_width(self, ncells: int) -> int:
        """Columns of a species' whole histogram vector at ``ncells`` cells: the counts, then
        (``"run"``) :data:`FRAME_COLUMNS` frame sums per frame cell (:func:`histogram_width`)."""
        f0, f1 = self.frame_cells(ncells)
        return self.counts_width + FRAME_COLUMNS * (f1 - f0)

    def edges(self):
        return np.linspace(-self.range, self.range, self.bins + 1)

    def edges_2d(self):
        return np.linspace(-self.range_2d, self.range_2d, self.bins_2d + 1)


def histogram_settings(value):
    """Canonical scene value: None (off), or :class:`HistogramSettings` from True, a dict of its
    fields, or settings. ValueError naming the entry for anything else."""
    if value is None or value is False:
        return None
    if value is True:
        return HistogramSettings()
    if isinstance(value, HistogramSettings):
        d = value._asdict()
    elif isinstance(value, dict):
        bad = set(value) - set(HistogramSettings._fields)
        if bad:
            raise ValueError(f"velocity_histograms: unknown settings {sorted(bad)}; allowed "
                             f"{list(HistogramSettings._fields)}")
        d = {**HistogramSettings()._asdict(), **value}
    elif isinstance(value, (list, tuple)) and len(value) in (len(HistogramSettings._fields) - 1,
                                                             len(HistogramSettings._fields)):
        d = {**HistogramSettings()._asdict(), **dict(zip(HistogramSettings._fields, value))}
    else:
        raise ValueError(f"velocity_histograms must be True/False, None or a dict of "
                         f"{list(HistogramSettings._fields)}, got {value!r}")
    for k in ("bins", "bins_2d"):
        v = d[k]
        if isinstance(v, bool) or not float(v) == int(v) or not 1 <= int(v) <= 10_000:
            raise ValueError(f"velocity_histograms.{k} must be an integer in [1, 10000], got {v!r}")
        d[k] = int(v)
    for k in ("range", "range_2d"):
        v = float(d[k])
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"velocity_histograms.{k} must be a finite number > 0, got {d[k]!r}")
        d[k] = v
    w = float(d["window"])
    if not 0.0 < w <= 1.0:
        raise ValueError(f"velocity_histograms.window must lie in (0, 1], got {d['window']!r}")
    d["window"] = w
    if d["reduction"] not in REDUCTIONS:
        raise ValueError(f"velocity_histograms.reduction must be one of {REDUCTIONS}, got {d['reduction']!r}")
    return HistogramSettings(**d)


def window_cells(scene):
    """(first, last + 1) cell of the sampling window: the central ``window`` fraction of the cells
    (at least one cell, symmetric); Lees–Edwards: the one box cell."""
    return scene.velocity_histograms.window_cells(scene.ncells)


def frame_cells(scene):
    """(first, last + 1) cell whose cumulative moments the ``"run"`` reduction keeps: the window
    and one neighbour on each side (for the interpolation to the particles' y); none otherwise."""
    return scene.velocity_histograms.frame_cells(scene.ncells)


def histogram_width(scene) -> int:
    """Columns of a species' histogram vector: the counts, then (``"run"``) the frame columns,
    :data:`FRAME_COLUMNS` per :func:`frame_cells` cell."""
    return scene.velocity_histograms.vector_width(scene.ncells)


def _bin(x, lo, hi, n):
    """Bin index in [0, n) of x on [lo, hi); -1 outside."""
    j = jnp.floor((x - lo) * (n / (hi - lo))).astype(jnp.int32)
    return jnp.where((x >= lo) & (x < hi) & (j >= 0) & (j < n), jnp.clip(j, 0, n - 1), -1)


def _run_frame(scene, params, frame, y, idx, m):
    """(u, T, ok) at every particle from the cumulative frame sums (nf, 5) of the frame cells:
    moments linearly interpolated between cell centres, T less the within-cell flow variance."""
    f0, f1 = frame_cells(scene)
    nf = f1 - f0
    n = frame[:, 0]
    safe = jnp.maximum(n, 1.0)
    u = frame[:, 1:4] / safe[:, None]
    e = frame[:, 4] / safe
    if nf > 1:  # the change of u across one cell, from the neighbours (one-sided at the ends)
        du = jnp.concatenate([u[1:2] - u[0:1], 0.5 * (u[2:] - u[:-2]), u[-1:] - u[-2:-1]], 0)
    else:
        du = jnp.zeros_like(u)
    T = m * (e - jnp.sum(u * u, 1) - jnp.sum(du * du, 1) / 12.0) / 3.0
    good = (n > 0) & (T > 0)
    j = jnp.clip(idx - f0, 0, nf - 1)
    if scene.ncells == 1 or nf == 1:
        return u[j], T[j], good[j]
    L = params.length.astype(jnp.float64)
    t = (y.astype(jnp.float64) + L / 2) * (scene.cells / L) - idx - 0.5  # in [-0.5, 0.5) of the cell
    k = jnp.where(t >= 0, j + 1, j - 1)
    inside = (k >= 0) & (k < nf)
    k = jnp.clip(k, 0, nf - 1)
    w = jnp.where(inside & good[k], jnp.abs(t), 0.0)
    ui = (1 - w)[:, None] * u[j] + w[:, None] * u[k]
    Ti = (1 - w) * T[j] + w * T[k]
    return ui, Ti, good[j]


def histogram_counts(scene, params, state, acc=None):
    """Histogram counts of one single-run state (pre-collision): a tuple, per species, of float64
    (1, :func:`histogram_width`) increments (:class:`HistogramSettings` layout: x, y, z bins, the
    2-D bins row-major in (c_x, c_y), the window total; then the frame sums of this step).
    ``acc``: the current histogram accumulators of the species (``"run"``: their frame columns
    hold the cumulative moments the step is reduced with; not needed otherwise)."""
    h = scene.velocity_histograms
    C = scene.ncells
    lo_c, hi_c = window_cells(scene)
    f0, f1 = frame_cells(scene)
    K0 = h.counts_width
    if h.reduction == "run" and acc is None:
        raise ValueError("histogram_counts: the 'run' reduction needs the histogram accumulators (acc)")
    out = []
    for s, sp in enumerate(state.species):
        m = 1.0 if s == 0 else params.mass_ratio[s - 1]
        v = sp.v.astype(jnp.float64)
        y = sp.y
        if scene.lees_edwards:
            v = v.at[:, 0].add(-params.shear_rate * y.astype(jnp.float64))
        idx = cell_index(scene, params, y)  # the step's binning
        w = jnp.concatenate([jnp.ones_like(v[:, :1]), v, jnp.sum(v * v, 1, keepdims=True)], 1)
        S = jax.ops.segment_sum(w, idx, num_segments=C)
        if h.reduction == "cell":
            nc = jnp.maximum(S[:, 0], 1.0)
            u = S[:, 1:4] / nc[:, None]
            T = jnp.maximum(m * (S[:, 4] / nc - jnp.sum(u * u, 1)) / 3.0, 0.0)
            up, Tp, ok = u[idx], T[idx], T[idx] > 0
        elif h.reduction == "fixed":
            T0 = params.initial_temperature if scene.lees_edwards else params.wall_temperature
            up = jnp.zeros_like(v)
            Tp = jnp.full(v.shape[:1], 1.0) * T0
            ok = jnp.ones(v.shape[:1], bool)
        else:
            frame = acc[s][0, K0:].reshape(f1 - f0, FRAME_COLUMNS)
            up, Tp, ok = _run_frame(scene, params, frame, y, idx, m)
        scale = jnp.sqrt(jnp.where(ok, Tp / m, 1.0))
        c = (v - up) / scale[:, None]
        inside = (idx >= lo_c) & (idx < hi_c) & ok
        nb, nb2 = h.bins, h.bins_2d
        parts, off = [], 0
        for k in range(3):
            j = _bin(c[:, k], -h.range, h.range, nb)
            parts.append(jnp.where(inside & (j >= 0), off + j, -1))
            off += nb
        jx = _bin(c[:, 0], -h.range_2d, h.range_2d, nb2)
        jy = _bin(c[:, 1], -h.range_2d, h.range_2d, nb2)
        parts.append(jnp.where(inside & (jx >= 0) & (jy >= 0), off + jx * nb2 + jy, -1))
        off += nb2 * nb2
        parts.append(jnp.where(inside, off, -1))
        flat = jnp.concatenate(parts)
        cnt = jax.ops.segment_sum(jnp.ones(flat.shape, jnp.float64), jnp.where(flat < 0, K0, flat),
                                  num_segments=K0 + 1)[:K0]
        if f1 > f0:
            cnt = jnp.concatenate([cnt, S[f0:f1].reshape(-1)])
        out.append(cnt[None, :])
    return tuple(out)


def carry_frame(scene, fresh, done):
    """The accumulators of a new block: ``fresh`` (zeros) with the histogram vectors' frame columns
    taken from ``done`` (the finished block's host arrays): the ``"run"`` reduction's cumulative
    moments go on from block to block. ``fresh``/``done``: tuples of the run's accumulators."""
    h = scene.velocity_histograms
    if h is None or h.reduction != "run":
        return fresh
    S, K0 = len(scene.species), h.counts_width
    out = list(fresh)
    for j in range(S, 2 * S):  # the histogram vectors (then, HCS: its observables)
        a = np.array(fresh[j])
        a[..., K0:] = np.asarray(done[j])[..., K0:]
        out[j] = jnp.asarray(a)
    return tuple(out)


def _densities(counts, h):
    """Densities (x, y, z 1-D; 2-D) of summed counts (..., width)."""
    nb, nb2 = h.bins, h.bins_2d
    d1 = 2 * h.range / nb
    d2 = (2 * h.range_2d / nb2) ** 2
    out = {}
    for k, name in enumerate(COMPONENTS):
        n = counts[..., k * nb:(k + 1) * nb]
        out[name] = n / (d1 * np.sum(n, -1, keepdims=True))
    n = counts[..., 3 * nb:3 * nb + nb2 * nb2]
    out["xy"] = (n / (d2 * np.sum(n, -1, keepdims=True))).reshape(n.shape[:-1] + (nb2, nb2))
    return out


def _frames(scene, blocks):
    """Per block b, the window's count-weighted frame relative to the run's final one, from the
    cumulative frame sums stored at each block's end (``blocks`` (B, width)): ``(shift (B, 3),
    scale (B,))`` (in units of the final frame's thermal speed) with c_final ≈ (1 + scale_b) c_b + shift_b (first order), the frame
    of block b taken as the mean of the snapshots at its start and end."""
    f0, f1 = frame_cells(scene)
    lo, hi = window_cells(scene)
    K0 = scene.velocity_histograms.counts_width
    F = blocks[:, K0:].reshape(blocks.shape[0], f1 - f0, FRAME_COLUMNS)  # cumulative at block ends
    Fm = 0.5 * (np.concatenate([F[:1], F[:-1]], 0) + F)  # during block b (block 0: its end)
    win = slice(lo - f0, hi - f0)

    def moments(G):
        n = np.maximum(G[..., 0], 1.0)
        u = G[..., 1:4] / n[..., None]
        var = (G[..., 4] / n - np.sum(u * u, -1)) / 3.0  # T/m (the flow across a cell is common to both)
        return u, np.sqrt(np.maximum(var, 1e-300))

    ub, sb = moments(Fm[:, win])
    uf, sf = moments(F[-1, win])
    w = np.diff(np.concatenate([np.zeros((1, hi - lo)), F[:, win, 0]], 0), axis=0)  # particles per block and cell
    w = w / np.maximum(np.sum(w, 1, keepdims=True), 1.0)
    shift = np.sum(w[..., None] * (ub - uf[None]) / sf[None, :, None], 1)
    scale = np.sum(w * (sb / sf[None] - 1.0), 1)
    return shift, scale


def _dlog_grad(n, dc, axis):
    """d n/dc of bin counts along ``axis`` (central differences of log n where both neighbours hold
    counts — smooth in the Gaussian-like tails — else of n; zero at the ends)."""
    n = np.moveaxis(np.asarray(n, float), axis, 0)
    g = np.zeros_like(n)
    if n.shape[0] >= 3:
        a, b, c = n[:-2], n[1:-1], n[2:]
        with np.errstate(divide="ignore", invalid="ignore"):
            lg = b * (np.log(c) - np.log(a)) / (2 * dc)
        g[1:-1] = np.where((a > 0) & (c > 0), lg, (c - a) / (2 * dc))
    return np.moveaxis(g, 0, axis)


def _corrected_blocks(scene, blocks):
    """Block counts (B, counts_width) re-referred to the run's final frame (``"run"`` reduction;
    first order in the frame's change, which falls like the run's own statistical error): block b
    was reduced with the frame of its time, c_b, while the histogram is of c_final ≈ (1 + ρ_b) c_b +
    δ_b, so its counts move by −∂_c[(δ_b + ρ_b c) n_b] (n_b ≈ the pooled counts × the block's share);
    1-D and 2-D alike. Without it the frame's lag behind slow flow fluctuations shifted the c_x
    histograms by up to 2 % of the thermal speed at run B2 (10⁴ steps)."""
    h = scene.velocity_histograms
    K0 = h.counts_width
    n = np.asarray(blocks[:, :K0], float)
    if h.reduction != "run" or n.shape[0] < 2:
        return n
    shift, scale = _frames(scene, blocks)
    nb, nb2 = h.bins, h.bins_2d
    d1, d2 = 2 * h.range / nb, 2 * h.range_2d / nb2
    c1 = h.edges()[:-1] + 0.5 * d1
    c2 = h.edges_2d()[:-1] + 0.5 * d2
    tot = n[:, -1]
    share = tot / max(np.sum(tot), 1.0)
    out = n.copy()
    for k in range(3):
        N = n[:, k * nb:(k + 1) * nb].sum(0)
        g = _dlog_grad(N, d1, 0)
        term = (shift[:, k:k + 1] + scale[:, None] * c1[None]) * g[None] + scale[:, None] * N[None]
        out[:, k * nb:(k + 1) * nb] -= share[:, None] * term
    N2 = n[:, 3 * nb:3 * nb + nb2 * nb2].sum(0).reshape(nb2, nb2)
    gx, gy = _dlog_grad(N2, d2, 0), _dlog_grad(N2, d2, 1)
    term = ((shift[:, 0, None, None] + scale[:, None, None] * c2[None, :, None]) * gx[None]
            + (shift[:, 1, None, None] + scale[:, None, None] * c2[None, None, :]) * gy[None]
            + 2 * scale[:, None, None] * N2[None])
    out[:, 3 * nb:3 * nb + nb2 * nb2] -= share[:, None] * term.reshape(n.shape[0], -1)
    return out


def reduce_histograms(scene, counts: dict, ensemble_shape=()):
    """``Measurement.velocity_histograms`` from per-block counts ``counts[species]`` of shape
    ensemble_shape + (blocks, width): ``{species: {"x": (edges, density, err), "y", "z",
    "xy": (edges_x, edges_y, density, err), "neff": {...}, "tau": {...}, "too_short": {...}}}``
    (density ∫ = 1 over the range; errors: the correlation-aware error of the block
    pseudo-values, :mod:`jaxcouette.dsmc.errors`, with per bin its N_eff = blocks/(2τ_int), τ_int
    in blocks and the too-short flag, keyed like the densities). Edges carry the ensemble shape in
    front (so that ``Measurement.member`` slices them)."""
    h = scene.velocity_histograms
    members = list(np.ndindex(*ensemble_shape)) if ensemble_shape else [()]
    e1, e2 = h.edges(), h.edges_2d()
    K0 = h.counts_width
    bcast = lambda e: np.broadcast_to(e, tuple(ensemble_shape) + e.shape).copy()  # noqa: E731
    keys = COMPONENTS + ("xy",)
    out = {}
    for name, arr in counts.items():
        arr = np.asarray(arr, dtype=float)
        res = {q: {k: [] for k in keys} for q in ("val", "err", "neff", "tau", "short")}
        for i in members:
            blocks = _corrected_blocks(scene, arr[i])  # (B, counts_width): the frame columns are not counts
            est = lambda S, nb: _densities(S["n"], h)  # noqa: E731
            with np.errstate(invalid="ignore", divide="ignore"):
                full, reps = _errors.delete_one_replicates(est, {"n": blocks})
                for k in keys:
                    if reps[k].shape[0] < 2:
                        nan = np.full(np.shape(full[k]), np.nan)
                        se = (nan, nan, nan, np.ones(np.shape(full[k]), bool))
                    else:
                        a = _errors.autocorrelation_error(_errors.pseudo_values(full[k], reps[k], 0))
                        se = (a.error, a.neff, a.tau, a.too_short & np.isfinite(full[k]))
                    for q, v in zip(("val", "err", "neff", "tau", "short"), (full[k],) + tuple(se)):
                        res[q][k].append(np.asarray(v))
        shape = tuple(ensemble_shape)
        st = lambda xs: np.stack(xs).reshape(shape + xs[0].shape)  # noqa: E731
        sp = {k: (bcast(e1), st(res["val"][k]), st(res["err"][k])) for k in COMPONENTS}
        sp["xy"] = (bcast(e2), bcast(e2), st(res["val"]["xy"]), st(res["err"]["xy"]))
        sp["neff"] = {k: st(res["neff"][k]) for k in keys}
        sp["tau"] = {k: st(res["tau"][k]) for k in keys}
        sp["too_short"] = {k: st(res["short"][k]) for k in keys}
        out[name] = sp
    return out


def histogram_flags(hist, cmax: float = HISTOGRAM_CMAX):
    """Short-run flags of reduced histograms for :func:`~jaxcouette.dsmc.errors.warn_if_too_short`:
    ``(too_short, neff, tau)`` dicts keyed ``"<species> histogram c_<k>"`` (1-D components), over
    the bins with |c| <= ``cmax`` that hold counts (a bin's N_eff: its own error's)."""
    short, neff, tau = {}, {}, {}
    for name, sp in hist.items():
        for k in COMPONENTS:
            edges, dens, _ = sp[k]
            centre = 0.5 * (edges[..., 1:] + edges[..., :-1])
            use = (np.abs(centre) <= cmax) & (np.asarray(dens) > 0)
            key = f"{name} histogram c_{k}"
            short[key] = np.any(np.asarray(sp["too_short"][k]) & use, axis=-1)
            neff[key] = np.min(np.where(use, sp["neff"][k], np.inf), axis=-1)
            tau[key] = np.max(np.where(use, sp["tau"][k], -np.inf), axis=-1)
    return short, neff, tau
