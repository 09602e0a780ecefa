"""Theory curves at a fit and the residual plot (matplotlib only here)."""
from __future__ import annotations

import numpy as np

from ..models import CollisionModel, get_model
from ..system import System
from ..theory import theory_at
from .api import FitResult
from .data import as_data


def model_curves(result_or_params, a, *, alpha=None, alpha12=None, z=None, mass_ratio=None, size_ratio=1.0,
                 model=None, rule="default"):
    """Theory curves γ(a) (and χ(a) when a mass ratio and α are known) at fitted or given parameters.

    ``result_or_params``: a :class:`FitResult` (its complete parameter set ``values`` and its
    model) or a params dict; missing entries come from the keyword arguments (α12 defaults to α;
    with a preset model α = 1 − 2z/ρ when only z is known). Returns a dict with ``gamma`` and
    optionally ``chi`` (NaN where the theory has no solution), from :func:`jaxcouette.theory_at`.
    """
    if isinstance(result_or_params, FitResult):
        p = {k: v for k, v in (result_or_params.values or result_or_params.params).items() if v is not None}
        model = result_or_params.model if model is None else model
    else:
        p = dict(result_or_params)
    model = "gk" if model is None else model
    m = get_model(model)
    al = p.get("alpha", alpha)
    zz = p.get("z", z) if al is None else None
    al_imp = al
    if al is None and zz is not None and isinstance(m, CollisionModel):
        al_imp = m.alpha(float(zz))
    a12 = p.get("alpha12", alpha12 if alpha12 is not None else al_imp)
    mu = p.get("mass_ratio", mass_ratio)
    om = p.get("size_ratio", size_ratio)
    a = np.asarray(a, dtype=float)
    gas = System(alpha=al, z=None if zz is None else float(zz), model=model)
    out = {"gamma": np.asarray(theory_at(a, system=gas, rule=rule).gas.gamma)}
    if mu is not None and al_imp is not None:
        imp = System.of(alpha=al_imp, alpha12=a12, mass_ratio=float(mu), size_ratio=om, model=model)
        out["chi"] = np.asarray(theory_at(a, system=imp, rule=rule).impurity.chi)
    return out


_LABELS = {"gamma": r"$\gamma$", "chi": r"$\chi = T_1/T_2$"}


def plot_fit(result, data, path, *, title=None, dpi=130):
    r"""Data, fitted theory and normalised residuals of one fit, as a PNG at ``path``.

    One column per observable: on top the data with their error bars (horizontal: ``a_err``),
    the theory at the estimate and the profiled true shear rates; below the pulls
    :math:`\tilde r/\sqrt{S_{jj}}` with the ±1, ±2 bands. Points on the γ < 0 branch are drawn
    open, their pulls annotated with the ambiguity A. The title gives χ², the degrees of freedom and the
    p-value. Object-API matplotlib (:func:`jaxcouette.plotting.new_figure`). Returns the path.
    """
    import pathlib

    from ..plotting import new_figure

    d = as_data(data)
    a = np.asarray(d.a, float)
    ae = None if d.a_err is None else np.asarray(d.a_err, float)
    obs = result.observables
    fig = new_figure((5.0 * len(obs) + 1.2, 6.4))
    fig.set_layout_engine("constrained")
    gs = fig.add_gridspec(2, len(obs), height_ratios=(2.2, 1.0))
    lo_a, hi_a = float(np.min(a)), float(np.max(a))
    pad = 0.06 * max(hi_a - lo_a, 0.05)
    grid = np.linspace(max(lo_a - pad, 1e-3), hi_a + pad, 64)  # 64: the solvers' 64-point bucket
    curves = model_curves(result, grid)
    if "gamma" in obs:
        neg = np.asarray(result.model_values)[:, obs.index("gamma")] < 0
    else:
        neg = model_curves(result, np.asarray(result.shear_rates))["gamma"] < 0
    for j, o in enumerate(obs):
        top = fig.add_subplot(gs[0, j])
        bot = fig.add_subplot(gs[1, j], sharex=top)
        y = np.asarray(getattr(d, o), float)
        ye = getattr(d, o + "_err")
        ye = None if ye is None else np.asarray(ye, float)
        fitted = ", ".join(f"{_SYMBOL.get(k, k)} = {v:.4g}" for k, v in result.params.items())
        top.plot(grid, curves[o], "-", color="tab:red", lw=1.5, label=f"theory at the fit ({fitted})")
        for sel, solid, lab in ((~neg, True, "data"), (neg, False, r"data on the $\gamma<0$ branch")):
            if np.any(sel):
                top.errorbar(a[sel], y[sel], yerr=None if ye is None else ye[sel],
                             xerr=None if ae is None else ae[sel], fmt="o", ms=5, color="k", capsize=2,
                             mfc="k" if solid else "white", lw=1, label=lab, zorder=5)
        if ae is not None:
            top.plot(result.shear_rates, np.asarray(result.model_values)[:, j], "x", color="tab:red", ms=6,
                     label=r"theory at the profiled true $a$")
        top.set_ylabel(_LABELS.get(o, o))
        top.grid(alpha=0.3)
        top.legend(fontsize=7.5, loc="best")
        top.tick_params(labelbottom=False)
        pulls = np.asarray(result.pulls)[:, j]
        bot.axhspan(-2, 2, color="0.92", zorder=0)
        bot.axhspan(-1, 1, color="0.82", zorder=0)
        bot.axhline(0, color="gray", lw=0.8)
        bot.plot(a[~neg], pulls[~neg], "o", color="k", ms=5)
        if np.any(neg):
            bot.plot(a[neg], pulls[neg], "o", color="k", mfc="white", ms=5)
            for ai, pi, ambi in zip(a[neg], pulls[neg], np.asarray(result.ambiguity)[neg]):
                bot.annotate(f"A = {ambi:.2g}", (ai, pi), textcoords="offset points", xytext=(7, 0), va="center",
                             fontsize=7)
        lim = max(3.0, 1.25 * float(np.nanmax(np.abs(pulls))) if pulls.size else 3.0)
        bot.set_ylim(-lim, lim)
        bot.set_xlabel(r"reduced shear rate $a$")
        bot.set_ylabel(r"pull $\tilde r/\sqrt{S}$")
        bot.grid(alpha=0.3)
    p_txt = "n/a" if not np.isfinite(result.p_value) else f"{result.p_value:.3g}"
    head = title or "fit of Couette data"
    fig.suptitle(f"{head}\n$\\chi^2$ = {result.loss:.2f} for {result.dof} degrees of freedom (p = {p_txt}); "
                 f"errors in $a$: {result.errors_in_a}", fontsize=10)
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


_SYMBOL = {"alpha": r"$\alpha$", "alpha12": r"$\alpha_{12}$", "mass_ratio": r"$\mu$", "size_ratio": r"$\omega$",
           "z": r"$z$"}
