r"""Error bars of time averages from the correlation in the data (one analysis for every DSMC
measurement).

A DSMC estimate :math:`\hat\theta = f(\bar S)` is a smooth function of time-averaged sums
:math:`\bar S = B^{-1}\sum_b S_b` over ``B`` consecutive sampling blocks. Consecutive blocks are
*not* independent (the slow modes of the gas — the global temperature, the flow profile, the
tracer temperature — decorrelate over hundreds of steps), so their scatter must be read with the
autocorrelation of the series. The analysis here, in three steps:

1. **Delta method (linearisation).** The delete-one-block replicates
   :math:`\hat\theta_{(b)} = f\big((B\bar S - S_b)/(B-1)\big)` give the jackknife pseudo-values

   .. math::

       z_b = B\hat\theta - (B-1)\hat\theta_{(b)}
           = \hat\theta + \nabla f\cdot(S_b - \bar S) + O(B^{-1}),

   the influence series of the estimator: a time series whose mean has the variance of
   :math:`\hat\theta` to first order (:func:`pseudo_values`). A derived quantity (a ratio, a fit
   coefficient, a difference to the theory at the measured a) has its own pseudo-values from its
   own replicates; nothing else is assumed about f.

2. **Autocorrelation with an automatic window** (Madras & Sokal 1988, J. Stat. Phys. 50, 109; the
   Γ-method of Wolff 2004, "Monte Carlo errors with less errors", Comput. Phys. Commun. 156, 143). For a
   series :math:`z_1..z_N`

   .. math::

       \hat\Gamma(t) = \frac{1}{N-t}\sum_{i=1}^{N-t}(z_i-\bar z)(z_{i+t}-\bar z),\qquad
       \hat\tau_{\rm int}(W) = \frac12 + \sum_{t=1}^{W}\frac{\hat\Gamma(t)}{\hat\Gamma(0)},

   the window W is the first one with :math:`W \ge c\,\hat\tau_{\rm int}(W)` (Sokal's self-consistent
   window, c = :data:`WINDOW_C` = 6: the truncation misses ~exp(−c) of an exponential tail; at most
   N/4). Until issue 25 the window was Wolff's, the first W with
   :math:`e^{-W/\tau_W} < \tau_W/\sqrt{WN}`, :math:`\tau_W = S/\ln\frac{2\hat\tau+1}{2\hat\tau-1}`, S = 3
   (still available: ``S=``); on 64-member DSMC ensembles (README_DSMC "Error bars") it stopped before
   the slow tails of the gas modes and left the errors of short runs 10–45 % low. With
   :math:`C(W) = \hat\Gamma(0) + 2\sum_{t\le W}\hat\Gamma(t)` corrected for the subtracted mean (each
   :math:`\hat\Gamma(t)` is low by :math:`\approx\sigma^2_{\bar z}`),
   :math:`C' = C\,(1 + (2W+1)/N)`,

   .. math::

       \sigma^2_{\bar z} = C'/N,\qquad \tau_{\rm int} = \frac{C'}{2(\hat\Gamma(0) + C/N)},\qquad
       N_{\rm eff} = \frac{N}{2\tau_{\rm int}},\qquad
       \frac{\delta\sigma}{\sigma} = \sqrt{\frac{W + 1/2 - \tau_{\rm int}}{N}}

   (:func:`autocorrelation_error`). For independent blocks (τ_int = 1/2) the error is the
   delete-one-block jackknife error; for correlated blocks it is larger by √(2τ_int). τ_int is
   floored at 1/2: a windowed sum that nearly cancels (an apparent anticorrelation of the block
   means, noise of a short series) would otherwise give an error far below even the
   independent-block one.
   Covariances of several estimates (the vector case, :func:`covariance_matrix`): the
   correlation coefficients of a Bartlett-weighted (triangular) lag window over twice the largest
   of the components' windows — positive semi-definite for any data — times the components' own
   errors, so the matrix a fit uses is a positive-definite covariance matrix.

3. **Batch means / blocking** (Flyvbjerg & Petersen 1989, J. Chem. Phys. 91, 461; automatic level
   after Jonsson 2018, Phys. Rev. E 98, 043304): :func:`blocking_error` re-blocks the series by
   pairwise averaging until the lag-1 correlation of the batch means is compatible with zero at
   every coarser level (a χ² test); a cross-check of step 2 on the same series.

Limits (what no estimator from one run can do): a run must be long compared with its slowest
correlation time. With :math:`N_{\rm eff}` independent samples the error estimate is itself uncertain
by ~:math:`(2N_{\rm eff})^{-1/2}`, and a correlation tail beyond the window (a mode slower than the
run can resolve) is not seen at all: the error is then too small. :func:`autocorrelation_error`
flags ``too_short`` when no window is found within N/4, when N_eff < :data:`MIN_NEFF`, or
when the series has fewer than :data:`MIN_BLOCKS` blocks; :func:`warn_if_too_short` turns the flags
into a :class:`ShortRunWarning`. **Ensembles** of independent members with the same parameters give
the assumption-free error: the scatter of the members (:func:`ensemble_error`), to be shown beside
the correlation-based error of each member.

Everything here is plain numpy on host arrays (the measurement is a host-side reduction of the
block sums the compiled program returns).
"""
from __future__ import annotations

import math
import warnings
from typing import NamedTuple

import numpy as np

__all__ = ["SeriesError", "Blocking", "ShortRunWarning", "MIN_BLOCKS", "MIN_NEFF", "WINDOW_C", "WINDOW_S",
           "MIN_EIGENVALUE",
           "autocovariance", "autocorrelation_error", "blocking_error", "covariance_matrix", "covariance",
           "pseudo_values", "delete_one_replicates", "ensemble_error", "ar1_tau_int",
           "warn_if_too_short", "positive_definite_correlation"]

#: Fewest blocks of a run for which the correlation analysis is meaningful.
MIN_BLOCKS = 32
#: Fewest effective samples N/(2τ_int) below which an error is flagged as unreliable (the
#: error of the error is then > 16 %, and slow tails are likely missed).
MIN_NEFF = 20.0
#: Sokal's window constant: W is the first window with W >= c τ_int(W). On the 64-member DSMC
#: ensembles of issue 25 (benchmarks/dsmc_error_bars.py, 51 replicate ratios) c = 6 gives a
#: geometric-mean scatter/error of 1.05 (Wolff's S = 3: 1.10); on AR(1) series it is within 3 % of
#: the exact error of the mean.
WINDOW_C = 6.0
#: Wolff's window parameter S (τ_W = S/ln((2τ+1)/(2τ−1))) of the rule used until issue 25
#: (``autocorrelation_error(x, S=WINDOW_S)``).
WINDOW_S = 3.0


class ShortRunWarning(UserWarning):
    """A run too short (too few blocks or effective samples) to estimate its own error."""


class SeriesError(NamedTuple):
    """Γ-method analysis of the mean of a series (arrays of the component shape):
    ``mean``, ``error`` (standard error of the mean), ``tau`` (τ_int in blocks), ``tau_err``,
    ``neff`` = N/(2τ_int), ``window`` W, ``error_err`` (standard error of ``error``), ``too_short``
    (bool: see the module docstring), ``n`` (the series length)."""

    mean: np.ndarray
    error: np.ndarray
    tau: np.ndarray
    tau_err: np.ndarray
    neff: np.ndarray
    window: np.ndarray
    error_err: np.ndarray
    too_short: np.ndarray
    n: int


class Blocking(NamedTuple):
    """Flyvbjerg–Petersen blocking of a series: per level k (block length 2^k) the error estimate
    ``errors[k]`` and its uncertainty ``errors_err[k]``; the automatically chosen ``level``, its
    ``error`` and ``neff`` = s_0²/error² (s_0² the variance of one sample: N/(2τ_int))."""

    errors: np.ndarray
    errors_err: np.ndarray
    level: np.ndarray
    error: np.ndarray
    neff: np.ndarray


def ar1_tau_int(rho):
    r"""Integrated autocorrelation time of an AR(1) series :math:`x_t = \rho x_{t-1} + \epsilon_t`:
    :math:`\tau_{\rm int} = \frac12\frac{1+\rho}{1-\rho}` (|ρ| < 1), in steps of the series."""
    rho = np.asarray(rho, dtype=float)
    if np.any(np.abs(rho) >= 1):
        raise ValueError(f"rho must lie in (-1, 1), got {rho}")
    return 0.5 * (1 + rho) / (1 - rho)


def _as_series(x, name="x"):
    x = np.asarray(x, dtype=float)
    if x.ndim == 0 or x.shape[0] < 2:
        raise ValueError(f"{name}: a series needs at least 2 samples along axis 0, got shape {x.shape}")
    return x


def autocovariance(x):
    r"""Sample autocovariance :math:`\hat\Gamma(t) = \frac{1}{N-t}\sum_i (x_i-\bar x)(x_{i+t}-\bar x)`,
    t = 0..N−1, along axis 0 of ``x`` (N, ...) (FFT, zero-padded: O(N log N))."""
    x = _as_series(x)
    N = x.shape[0]
    d = x - x.mean(axis=0)
    nfft = 1 << (2 * N - 1).bit_length()
    f = np.fft.rfft(d, n=nfft, axis=0)
    ac = np.fft.irfft(f * np.conj(f), n=nfft, axis=0)[:N]
    return ac / (N - np.arange(N)).reshape((N,) + (1,) * (x.ndim - 1))


def _window(rho, N, S=None, c=WINDOW_C):
    """Automatic window of one normalised autocorrelation function ρ(t), t = 0..: Sokal's
    (first W >= c τ(W)) or, with ``S``, Wolff's; returns (W, found). At most N/4."""
    Wmax = max(1, N // 4)
    cum = 0.5 + np.cumsum(rho[1:Wmax + 1])
    for W in range(1, len(cum) + 1):
        tau = cum[W - 1]
        if S is None:
            if W >= c * max(tau, 0.5):
                return W, True
            continue
        if tau <= 0.5:  # anticorrelated or uncorrelated so far: the window ends here
            return W, True
        tau_w = S / math.log((2 * tau + 1) / (2 * tau - 1))
        if math.exp(-W / tau_w) - tau_w / math.sqrt(W * N) < 0:
            return W, True
    return len(cum), False


def autocorrelation_error(x, *, c: float = WINDOW_C, S: float = None, min_neff: float = MIN_NEFF) -> SeriesError:
    """Γ-method (Madras–Sokal, Wolff 2004) standard error of the mean of the series ``x`` (N, ...)
    along axis 0, each trailing component with its own automatic window (equations in the module
    docstring).

    Args:
        x: the series (N >= 2 samples; e.g. the pseudo-values of an estimate over time blocks).
        c: Sokal's window constant (> 0): W is the first window with W >= c τ_int(W).
        S: instead, Wolff's window parameter (> 0; the rule until issue 25).
        min_neff: below this N_eff the result is flagged ``too_short``.

    Returns:
        :class:`SeriesError`. A constant series has error 0, τ_int = 1/2. NaN components give NaN.
    """
    if S is not None and not S > 0:
        raise ValueError(f"S must be > 0, got {S}")
    if not c > 0:
        raise ValueError(f"c must be > 0, got {c}")
    x = _as_series(x)
    N = x.shape[0]
    shape = x.shape[1:]
    flat = x.reshape(N, -1)
    G = autocovariance(flat)
    out = {k: np.full(flat.shape[1], np.nan) for k in ("error", "tau", "tau_err", "neff", "error_err")}
    window = np.zeros(flat.shape[1], dtype=int)
    short = np.zeros(flat.shape[1], dtype=bool)
    for j in range(flat.shape[1]):
        g = G[:, j]
        if not np.all(np.isfinite(g)):  # a NaN estimate (e.g. no heat flux): NaN error, no flag
            continue
        if g[0] <= 0:  # constant series
            out["error"][j], out["tau"][j], out["tau_err"][j] = 0.0, 0.5, 0.0
            out["neff"][j], out["error_err"][j] = float(N), 0.0
            window[j] = 0
            continue
        W, found = _window(g / g[0], N, S=S, c=c)
        C = g[0] + 2 * np.sum(g[1:W + 1])
        Cc = C * (1 + (2 * W + 1) / N)
        v = g[0] + C / N
        if Cc < v:  # τ_int < 1/2: an apparent anticorrelation of the blocks (noise of short series)
            Cc = v  # never below the independent-block (jackknife) error
        tau = Cc / (2 * v)
        out["error"][j] = math.sqrt(Cc / N)
        out["tau"][j] = tau
        out["tau_err"][j] = 2 * tau * math.sqrt(max(W + 0.5 - tau, 0.0) / N)
        out["neff"][j] = N / (2 * tau)
        out["error_err"][j] = out["error"][j] * math.sqrt(max(W + 0.5 - tau, 0.0) / N)
        window[j] = W
        short[j] = (not found) or out["neff"][j] < min_neff or N < MIN_BLOCKS
    mean = x.mean(axis=0)
    rs = (lambda a: a.reshape(shape)) if shape else (lambda a: a.reshape(()))  # noqa: E731
    return SeriesError(np.asarray(mean), *(rs(out[k]) for k in ("error", "tau", "tau_err", "neff")),
                       rs(window), rs(out["error_err"]), rs(short), N)


def _chi2_quantile(p, k):
    """χ² quantile (Wilson–Hilferty; 1 % accurate for k >= 1 at p = 0.99) without scipy."""
    z = {0.99: 2.3263478740, 0.95: 1.6448536270}[p]
    h = 2.0 / (9.0 * k)
    return k * (1 - h + z * math.sqrt(h)) ** 3


def blocking_error(x, *, p: float = 0.99) -> Blocking:
    r"""Flyvbjerg–Petersen blocking of the mean of ``x`` (N, ...) along axis 0.

    Level k: the series of N_k = ⌊N/2^k⌋ block means of length 2^k (pairwise averaging, a trailing
    odd sample dropped); :math:`\sigma_k^2 = s_k^2/N_k` (s² with N_k − 1), uncertain by
    :math:`\sigma_k/\sqrt{2(N_k-1)}`. The level is the first k at which
    :math:`\sum_{j\ge k} N_j\hat\rho_{1,j}^2` (lag-1 autocorrelation of the block means at level j,
    ~χ² with one degree of freedom per level for independent blocks) is below the p-quantile of
    χ² with as many degrees of freedom as levels (Jonsson 2018). Levels stop at N_k >= 4.
    If no level passes, the last one is taken."""
    x = _as_series(x)
    shape = x.shape[1:]
    y = x.reshape(x.shape[0], -1)
    errs, ees, Ms = [], [], []
    while y.shape[0] >= 4:
        n = y.shape[0]
        d = y - y.mean(0)
        s2 = np.sum(d * d, 0) / (n - 1)
        g1 = np.sum(d[:-1] * d[1:], 0) / n
        v = np.sum(d * d, 0) / n
        with np.errstate(invalid="ignore", divide="ignore"):
            Ms.append(n * (g1 / v) ** 2)
        errs.append(np.sqrt(s2 / n))
        ees.append(np.sqrt(s2 / n) / math.sqrt(2 * (n - 1)))
        m = n // 2
        y = 0.5 * (y[0:2 * m:2] + y[1:2 * m:2])
    errs, ees, Ms = np.asarray(errs), np.asarray(ees), np.nan_to_num(np.asarray(Ms))
    L = len(errs)
    tail = np.cumsum(Ms[::-1], axis=0)[::-1]  # Σ_{j >= k} M_j
    q = np.array([_chi2_quantile(p, L - k) for k in range(L)])[:, None]
    ok = tail < q
    level = np.where(ok.any(0), np.argmax(ok, 0), L - 1)
    err = errs[level, np.arange(errs.shape[1])]
    s0 = errs[0] * math.sqrt(x.shape[0])  # standard deviation of one sample
    with np.errstate(invalid="ignore", divide="ignore"):
        neff = (s0 / err) ** 2
    return Blocking(errs.reshape((L,) + shape), ees.reshape((L,) + shape), level.reshape(shape),
                    err.reshape(shape), neff.reshape(shape))


def covariance_matrix(x, *, c: float = WINDOW_C, S: float = None):
    r"""Covariance matrix of the means of the p components of ``x`` (N, p), consistent with
    :func:`autocorrelation_error`: diagonal = the squared errors of each component (own window);
    off-diagonal = :math:`r_{ij}\sigma_i\sigma_j` with the correlation coefficient of the
    Bartlett-weighted (triangular lag window) covariance over M = 2 max_i W_i lags,

    .. math::

        C_{ij} = \tilde\Gamma_{ij}(0) + \sum_{t=1}^{M}\Big(1-\frac{t}{M+1}\Big)
                 \big[\tilde\Gamma_{ij}(t)+\tilde\Gamma_{ji}(t)\big],
        \qquad r_{ij} = C_{ij}/\sqrt{C_{ii}C_{jj}},

    :math:`\tilde\Gamma_{ij}(t) = \frac1N\sum_k (x_{k,i}-\bar x_i)(x_{k+t,j}-\bar x_j)`. With
    these weights and the 1/N autocovariances C is positive semi-definite for any data (a flat
    window is not: on short runs its cross terms gave |r| > 1 and indefinite matrices); the
    triangular weights bias C low by ~W/M for each entry alike, which cancels in r to first order.
    As a guard r is projected onto the positive-definite correlation matrices (eigenvalues raised
    to at least :data:`MIN_EIGENVALUE`, then the unit diagonal restored; the identity when it
    already is one), so the matrix can be inverted by a fit. Returns (matrix (p, p),
    :class:`SeriesError` of the components)."""
    x = _as_series(x)
    if x.ndim != 2:
        raise ValueError(f"x must be (N, p), got shape {x.shape}")
    N, p = x.shape
    se = autocorrelation_error(x, c=c, S=S)
    C = _bartlett(x, 2 * int(np.max(se.window, initial=0)))
    with np.errstate(invalid="ignore", divide="ignore"):
        dg = np.sqrt(np.diag(C))
        r = np.clip(C / np.outer(dg, dg), -1.0, 1.0)
    r = np.where(np.isfinite(r), r, 0.0)
    np.fill_diagonal(r, 1.0)
    r = positive_definite_correlation(r)
    return r * np.outer(se.error, se.error), se


def _bartlett(x, M):
    """Σ_{|t| <= M} (1 − |t|/(M+1)) Γ̃(t) of the (N, p) series with 1/N autocovariances (PSD)."""
    N = x.shape[0]
    M = min(M, N - 1)
    d = np.nan_to_num(x - x.mean(0))
    C = d.T @ d / N
    for t in range(1, M + 1):
        G = d[:-t].T @ d[t:] / N
        C = C + (1 - t / (M + 1)) * (G + G.T)
    return C


#: Smallest eigenvalue of a correlation matrix returned by :func:`covariance_matrix`.
MIN_EIGENVALUE = 1e-3


def positive_definite_correlation(r):
    """The correlation matrix ``r`` with its eigenvalues raised to at least :data:`MIN_EIGENVALUE`
    and the unit diagonal restored (r itself when it already is positive definite that way)."""
    lam, V = np.linalg.eigh(0.5 * (r + r.T))
    if lam.size == 0 or lam.min() >= MIN_EIGENVALUE:
        return r
    r = (V * np.maximum(lam, MIN_EIGENVALUE)) @ V.T
    d = np.sqrt(np.diag(r))
    r = r / np.outer(d, d)
    np.fill_diagonal(r, 1.0)
    return r


def covariance(x, y, *, c: float = WINDOW_C, S: float = None):
    r"""Elementwise covariance of the means of two series ``x``, ``y`` (N, ...) (trailing shapes
    broadcast: a scalar estimate against per-species ones), by the rule of :func:`covariance_matrix`
    for each pair: :math:`r\sigma_x\sigma_y`, r Bartlett-weighted over twice the larger of the two
    windows (|r| <= 1 by construction).
    ``covariance(x, x)`` is ``autocorrelation_error(x).error ** 2``."""
    x, y = _as_series(x, "x"), _as_series(y, "y")
    if x.shape[0] != y.shape[0]:
        raise ValueError(f"x and y must have the same length, got {x.shape[0]} and {y.shape[0]}")
    nd = max(x.ndim, y.ndim)
    x = x.reshape(x.shape + (1,) * (nd - x.ndim))
    y = y.reshape(y.shape + (1,) * (nd - y.ndim))
    shape = np.broadcast_shapes(x.shape, y.shape)
    x, y = np.broadcast_to(x, shape).reshape(shape[0], -1), np.broadcast_to(y, shape).reshape(shape[0], -1)
    N = shape[0]
    sx, sy = autocorrelation_error(x, c=c, S=S), autocorrelation_error(y, c=c, S=S)
    dx, dy = x - x.mean(0), y - y.mean(0)
    M = np.minimum(2 * np.maximum(sx.window, sy.window), N - 1)

    def windowed(a, b):
        out = np.sum(a * b, 0) / N
        for t in range(1, int(M.max(initial=0)) + 1):
            lag = (np.sum(a[:-t] * b[t:], 0) + np.sum(b[:-t] * a[t:], 0)) / N
            out = out + np.where(t <= M, (1 - t / (M + 1)) * lag, 0.0)
        return out

    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.clip(windowed(dx, dy) / np.sqrt(windowed(dx, dx) * windowed(dy, dy)), -1.0, 1.0)
    r = np.where(np.isfinite(r), r, np.where(np.isfinite(sx.error * sy.error), 0.0, np.nan))
    return (r * sx.error * sy.error).reshape(shape[1:])


def pseudo_values(full, replicates, axis=0):
    r"""Jackknife pseudo-values :math:`z_b = B\hat\theta - (B-1)\hat\theta_{(b)}` of delete-one-block
    ``replicates`` (block axis ``axis``) around the all-block estimate ``full``: the delta-method
    linearisation of the estimator, one value per block (see the module docstring)."""
    rep = np.asarray(replicates, dtype=float)
    B = rep.shape[axis]
    f = np.expand_dims(np.asarray(full, dtype=float), axis)
    return B * f - (B - 1) * rep


def delete_one_replicates(estimator, sums: dict):
    """(full, replicates) of ``estimator(summed_sums, nblocks) -> dict``: the estimate from all
    blocks, and the B delete-one-block estimates stacked on a leading axis.

    ``sums``: name -> (B, ...) per-block sums (additive over blocks)."""
    B = next(iter(sums.values())).shape[0]
    tot = {k: v.sum(0) for k, v in sums.items()}
    full = {k: np.asarray(v, dtype=float) for k, v in estimator(tot, B).items()}
    if B < 2:
        return full, {k: np.asarray(v)[None] for k, v in full.items()}
    reps = [estimator({k: tot[k] - sums[k][b] for k in sums}, B - 1) for b in range(B)]
    return full, {k: np.stack([np.asarray(r[k], dtype=float) for r in reps]) for k in full}


def ensemble_error(values, groups=None, axis=0):
    r"""Assumption-free error of independent replicates: for each member, the standard deviation
    (ddof = 1) of the values of the members in its group (members with identical settings),
    :math:`\sigma = [\sum_i (\theta_i-\bar\theta)^2/(n-1)]^{1/2}` — the error of *one* member's
    value (the error of the group mean is σ/√n). NaN for groups of one.

    Args:
        values: (E, ...) member values along ``axis``.
        groups: (E,) group labels (default: one group of all members).
    """
    v = np.moveaxis(np.asarray(values, dtype=float), axis, 0)
    E = v.shape[0]
    g = np.zeros(E, dtype=int) if groups is None else np.asarray(groups)
    if g.shape != (E,):
        raise ValueError(f"groups must have one label per member ({E}), got shape {g.shape}")
    out = np.full(v.shape, np.nan)
    for lab in np.unique(g):
        idx = np.flatnonzero(g == lab)
        if idx.size >= 2:
            out[idx] = np.std(v[idx], axis=0, ddof=1)
    return np.moveaxis(out, 0, axis)


def warn_if_too_short(too_short: dict, neff: dict, *, tau: dict = None, block_steps=None, what="run",
                      stacklevel=3) -> bool:
    """Issue one :class:`ShortRunWarning` naming the quantities (``name -> bool array``) whose
    error cannot be estimated from the run itself, with their smallest N_eff and (``tau``: name ->
    τ_int in blocks) the largest measured τ_int among the flagged members, in blocks and (with
    ``block_steps``, steps per block) in steps; True if warned."""
    bad = {}
    for k, v in too_short.items():
        v = np.asarray(v)
        if not np.any(v):
            continue
        n = float(np.nanmin(np.where(v, np.asarray(neff[k], dtype=float), np.inf)))
        t = np.nan
        if tau is not None and k in tau:
            tv = np.where(v, np.asarray(tau[k], dtype=float), -np.inf)
            t = float(np.nanmax(tv)) if np.any(np.isfinite(tv)) else np.nan
        bad[k] = (n, t)

    def describe(k, n, t):
        parts = [f"N_eff {n:.0f}"] if np.isfinite(n) else []
        if np.isfinite(t):
            parts.append(f"τ_int {t:.1f} blocks" + (f" = {t * block_steps:.0f} steps" if block_steps else ""))
        return f"{k} ({', '.join(parts)})" if parts else k

    if not bad:
        return False
    names = ", ".join(describe(k, n, t) for k, (n, t) in bad.items())
    warnings.warn(f"{what} too short to estimate its own error for {names}: fewer than "
                  f"{MIN_NEFF:.0f} effective independent samples or {MIN_BLOCKS} blocks, or no "
                  "autocorrelation window within a quarter of the run. The errors are then too "
                  "small; run longer, or use an ensemble of independent members (ensemble error).",
                  ShortRunWarning, stacklevel=stacklevel)
    return True
