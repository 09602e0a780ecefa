r"""Profile-likelihood intervals (module docstring of :mod:`jaxcouette.fit`), run on the fitting program.

For each fitted parameter and side, a secant / regula-falsi search in the optimisation variable q
on the signed root :math:`r(q) = \pm\sqrt{\chi^2_{prof}(q) - \chi^2_{min}}` for :math:`r = \pm\sqrt\Delta`,
every trial a fit with that parameter fixed, started at the quadratic prediction of the profile path
(the other parameters at :math:`\hat q + \Delta q_j\,C_{\cdot j}/C_{jj}`, C the covariance of q: exact
for a quadratic likelihood) and from the previous trial's roots. A profile fit is a fit with one slot
fixed, so every trial of every search of a call — every dataset of a batch, every parameter, both
sides — is a member of one call of the fitting program (:func:`jaxcouette.fit.solve.fit_program`,
the same compiled program as the fit itself); the secant bookkeeping between the rounds is numpy on
the host, and a search that has converged drops out (its member is inactive: no work). The search is
the one of jaxcouette 0.2 (the same trial points, so the same interval ends); the ends are located
to :math:`|r - \sqrt\Delta| \le 10^{-3}\sqrt\Delta`, in at most :data:`MAX_TRIALS` rounds.
"""
from __future__ import annotations

import numpy as np

__all__ = ["profile_intervals", "MAX_TRIALS"]

MAX_TRIALS = 12


def _theta_np(q, tkind, lo, hi):
    with np.errstate(over="ignore"):
        return np.where(tkind == 0, lo + (hi - lo) / (1.0 + np.exp(-q)), lo + np.exp(np.minimum(q, 700.0)))


def profile_intervals(run, prob, out, names, col, delta, B):
    """Profile-likelihood intervals {name: (lo (B,), hi (B,))} and notes (module docstring).

    ``prob``: the per-dataset settings and data of the fit (numpy, leading axis B) with the final
    model error; ``out``: the fit at the estimate; ``run(rows)`` runs the fitting program on the
    member settings ``rows`` (numpy, leading axis = rows; ``rows["active"]`` marks the members to
    fit) and returns numpy results.
    """
    target = np.sqrt(delta)  # (B,)
    P = prob["free"].shape[1]
    b_idx, j_idx, side = (np.array(v) for v in zip(*[(b, j, s) for b in range(B) for j in col for s in (-1.0, 1.0)]))
    R = b_idx.size
    cjj = np.maximum(out["cov_q"][b_idx, j_idx, j_idx], 1e-300)
    se_q = np.sqrt(cjj)
    eye = np.eye(P, dtype=bool)
    path = out["cov_q"][b_idx, :, j_idx] / cjj[:, None]  # d q_free / d q_j along the profile (quadratic)
    path = np.where(np.isfinite(path) & prob["free"][b_idx] & ~eye[j_idx], path, 0.0)
    rows = {k: np.asarray(v)[b_idx] for k, v in prob.items() if k != "data"}
    rows["data"] = {k: np.asarray(v)[b_idx] for k, v in prob["data"].items()}
    onehot = eye[j_idx]
    rows["free"] = rows["free"] & ~onehot
    rows["dirs"] = np.where(onehot[:, :, None], 0.0, rows["dirs"])  # the profiled direction is fixed
    rows["adam_steps"] = np.zeros_like(rows["adam_steps"])
    tk, lo, hi = (prob[k][b_idx, j_idx] for k in ("tkind", "lo", "hi"))
    qhat, chi2min, tg = out["q"][b_idx], out["loss"][b_idx], target[b_idx]
    qj = qhat[np.arange(R), j_idx]
    x = se_q * tg
    x_in, r_in = np.zeros(R), np.zeros(R)
    x_out, r_out = np.full(R, np.inf), np.full(R, np.inf)
    done, at_bound = np.zeros(R, bool), np.zeros(R, bool)
    warm = out["roots"][b_idx]
    for _ in range(MAX_TRIALS):
        if np.all(done):
            break
        th = _theta_np(qj + side * x, tk, lo, hi)
        fix = np.where(onehot, th[:, None], rows["theta_fix"])
        o = run(dict(rows, theta_fix=fix, q0=qhat + side[:, None] * x[:, None] * path, warm0=warm, active=~done))
        upd = ~done
        ok = np.isfinite(o["loss"])
        with np.errstate(invalid="ignore"):
            r = np.where(ok, np.sqrt(np.maximum(o["loss"] - chi2min, 0.0)), np.inf)  # outside the domain: beyond
        inside = upd & (r < tg)
        newin = inside & (x > x_in)
        x_in, r_in = np.where(newin, x, x_in), np.where(newin, r, r_in)
        newout = upd & ~inside & (x < x_out)
        x_out, r_out = np.where(newout, x, x_out), np.where(newout, r, r_out)
        close = np.abs(r - tg) <= 1e-3 * tg
        done_now = done | (upd & ok & close)
        # next trial: secant between the bracket ends (finite r), else expand
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            bracketed = np.isfinite(x_out) & np.isfinite(r_out)
            width = np.where(np.isfinite(x_out), x_out - x_in, 0.0)
            sec = x_in + (tg - r_in) * width / np.where(r_out > r_in, r_out - r_in, 1.0)
            sec = np.clip(sec, x_in + 0.05 * width, x_in + 0.95 * width)
            bisect = 0.5 * (x_in + np.where(np.isfinite(x_out), x_out, 2 * x_in))
            grow = np.where(r_in > 0, x_in * tg / np.maximum(r_in, 1e-3 * tg), 2 * x_in)
        nxt = np.where(bracketed, sec, np.where(np.isfinite(x_out), bisect, np.minimum(grow, 2.5 * x_in + se_q)))
        hit_bound = ~np.isfinite(x_out) & (x_in > 40.0 * se_q + 30.0)
        at_bound = at_bound | (upd & hit_bound & ~done_now)
        done_now = done_now | (upd & hit_bound)
        x = np.where(~upd, x, np.where(done_now, np.where(close, x, x_in), nxt))
        good = upd & ok & np.all(np.isfinite(o["roots"]), axis=(1, 2))
        warm = np.where(good[:, None, None], o["roots"], warm)
        done = done_now
    unresolved = ~done
    xe = np.where(np.isfinite(x_out) & unresolved, 0.5 * (x_in + x_out), x)
    qe = qj + side * np.where(at_bound, np.inf, xe)
    th = _theta_np(np.clip(qe, -745.0, 700.0), tk, lo, hi)
    # an end that ran into failing profile fits (the theory has no solution beyond) within 1e-6 of
    # the parameter's own bound is that bound
    bound = np.where(side < 0, lo, np.where(tk == 0, hi, np.inf))
    near = unresolved & ~np.isfinite(r_out) & (np.abs(th - bound) <= 1e-6 * (hi - lo))
    at_bound = at_bound | near
    th = np.where(at_bound, bound, th)
    notes, res = [], {}
    for name, j in zip(names, col):
        ends = []
        for sd, where_ in ((-1.0, "lower"), (1.0, "upper")):
            sel = (j_idx == j) & (side == sd)  # rows of this end, in dataset order
            if np.any(at_bound[sel]):
                notes.append(f"the {name} interval reaches the parameter bound on the {where_} side (the likelihood "
                             "does not rise by the level before it)")
            if np.any((unresolved & ~at_bound)[sel]):
                notes.append(f"the {name} interval end on the {where_} side is the edge of the theory's domain (profile "
                             "fits beyond it have no solution), not a likelihood level")
            ends.append(th[sel])
        res[name] = (ends[0], ends[1])  # theta increases with q: side -1 is the lower end
    return res, notes
