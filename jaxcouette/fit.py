r"""Inverse fitting: restitution coefficients from measured Couette data (weighted least squares).

Given measured bulk data of the gas, :math:`(a_i, \gamma_i \pm \sigma_{\gamma,i})`, and/or of a
granular impurity, :math:`(a_i, \chi_i \pm \sigma_{\chi,i})` (all dimensionless: :math:`a` is the
reduced shear rate :math:`\nu^{-1}\partial_y u_x`, :math:`\gamma` the reduced temperature curvature,
:math:`\chi = T_1/T_2` the temperature ratio), :func:`fit_restitution` estimates the parameters
:math:`\theta \subset \{\alpha, \alpha_{12}, \mu = m_1/m_2\}` by minimising

.. math::

    \chi^2(\theta) = \sum_i r_i(\theta)^2, \qquad
    r_i = \frac{\gamma(a_i;\theta) - \gamma_i}{\sigma_{\gamma,i}} \ \text{and/or}\
          \frac{\chi(a_i;\theta) - \chi_i}{\sigma_{\chi,i}},

with the model values from :func:`jaxcouette.solve_gas` / :func:`jaxcouette.solve_impurity`
(derivatives through their implicit-function rules). ``loss`` in the result is this
:math:`\chi^2`.

Reparametrisation (keeps every iterate in range): :math:`\alpha = \sigma(q_\alpha)`,
:math:`\alpha_{12} = \sigma(q_{12})` with the logistic :math:`\sigma(q) = 1/(1+e^{-q})`, and
:math:`\mu = e^{q_\mu}`. The optimisation runs in :math:`q`.

Algorithm (one jittable, ``vmap``-able pure function, :func:`fit_core`): a ``lax.while_loop``
that evaluates the residual vector and its Jacobian :math:`J = \partial r/\partial q` (forward mode,
``jax.jacfwd``, one trace of the solver) at a trial point per iteration, then

1. up to ``adam_steps`` steps of :func:`optax.adam` on :math:`\chi^2` (gradient :math:`2J^Tr`),
   accepted only while they lower :math:`\chi^2`; the first rejected step ends this stage;
2. Levenberg–Marquardt polish :math:`\delta = -(J^TJ + \lambda\,\mathrm{diag}J^TJ)^{-1}J^Tr`,
   :math:`\lambda` divided by 3 on success and multiplied by 10 on failure.

A trial whose residuals or Jacobian are not finite (e.g. a data point falls below the critical
shear rate :math:`a_c(\alpha)` of the trial α, where the theory has no solution and returns NaN)
is **rejected** like a step that raises the loss: NaN losses never enter the iterate.
Convergence: the Gauss–Newton step satisfies :math:`\max|\delta_{GN}| \le` ``xtol`` (in q;
default 1e-8, i.e. :math:`|\Delta\alpha| \le 2.5\times10^{-9}`) or its predicted decrease
:math:`g^T(J^TJ)^{-1}g \le` ``ftol`` :math:`\chi^2` (default 1e-10: within ~1e-5 standard errors;
the solver's 1e-12 root tolerance sets a floor on χ² of that order).

Standard errors: Gauss–Newton/Fisher covariance :math:`C_q = (J^TWJ)^{-1}` at the optimum
(W = diag σ⁻², already in r), mapped to θ by :math:`C_\theta = D C_q D`,
:math:`D = \mathrm{diag}(d\theta/dq)`. When the data carry no uncertainties (unit weights), the
covariance is scaled by the residual variance :math:`s^2 = \chi^2/(n-p)` (like
``scipy.optimize.curve_fit(absolute_sigma=False)``); override with ``scale_covariance``.
"""
from __future__ import annotations

import dataclasses
import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .gas import solve_gas

__all__ = ["FitData", "FitResult", "fit_restitution", "fit_restitution_batch", "fit_core", "model_curves"]

_KNOWN = ("alpha", "alpha12", "mass_ratio")
_DEFAULT_INIT = {"alpha": 0.8, "alpha12": None, "mass_ratio": 1.0}


@functools.partial(
    jax.tree_util.register_dataclass,
    data_fields=["a", "gamma", "gamma_err", "chi", "chi_err", "mass_ratio", "size_ratio"],
    meta_fields=[],
)
@dataclasses.dataclass(frozen=True)
class FitData:
    """Measured Couette bulk data (a pytree; ``None`` entries are allowed and simply absent).

    Attributes:
        a: reduced shear rates :math:`a_i` (shape (n,)); the γ and χ data are taken at the same a.
        gamma, gamma_err: gas curvature γ_i and its standard error (None: no γ data / unit weights).
        chi, chi_err: impurity temperature ratio χ_i = T1/T2 and its error (None: no χ data).
        mass_ratio: impurity μ = m1/m2 (needed with χ data unless fitted; scalar).
        size_ratio: impurity ω = d1/d2 (default 1).

    For :func:`fit_restitution_batch`, every leaf carries a leading batch axis.
    """

    a: Any
    gamma: Any = None
    gamma_err: Any = None
    chi: Any = None
    chi_err: Any = None
    mass_ratio: Any = None
    size_ratio: Any = None


class FitResult(NamedTuple):
    """Result of :func:`fit_restitution`.

    Attributes:
        params: {name: estimate}; stderr: {name: standard error} (Gauss–Newton/Fisher).
        covariance: (p, p) covariance of the fitted parameters, in the order of ``names``.
        loss: final χ² = Σ r_i²; iterations: solver evaluations used; converged: bool.
        model: collision model used; names: fitted parameter names; residuals: final r_i.
    """

    params: dict
    stderr: dict
    covariance: Any
    loss: Any
    iterations: Any
    converged: Any
    model: Any
    names: tuple = ()
    residuals: Any = None


# ----------------------------------------------------------------------------- parametrisation
def _to_theta(name, q):
    return jnp.exp(q) if name == "mass_ratio" else jax.nn.sigmoid(q)


def _dtheta_dq(name, q):
    if name == "mass_ratio":
        return jnp.exp(q)
    s = jax.nn.sigmoid(q)
    return s * (1.0 - s)


def _to_q(name, theta):
    theta = np.asarray(theta, dtype=float)
    if name == "mass_ratio":
        if np.any(theta <= 0):
            raise ValueError(f"initial mass_ratio must be > 0, got {theta}")
        return np.log(theta)
    if np.any((theta <= 0) | (theta >= 1)):
        raise ValueError(f"initial {name} must lie in (0, 1) (open: logistic parametrisation), got {theta}")
    return np.log(theta) - np.log1p(-theta)


class _Config(NamedTuple):
    names: tuple
    model: Any
    rule: Any
    alpha12_is_alpha: bool
    maxiter: int
    adam_steps: int
    learning_rate: float
    xtol: float
    ftol: float


def _physical(q, fixed, data, cfg):
    """Full parameter set (alpha, alpha12, mu, omega) from q and the fixed values."""
    th = {n: _to_theta(n, q[i]) for i, n in enumerate(cfg.names)}
    alpha = th.get("alpha", fixed.get("alpha"))
    if "alpha12" in th:
        alpha12 = th["alpha12"]
    elif cfg.alpha12_is_alpha:
        alpha12 = alpha
    else:
        alpha12 = fixed["alpha12"]
    mu = th.get("mass_ratio", data.mass_ratio)
    omega = 1.0 if data.size_ratio is None else data.size_ratio
    return alpha, alpha12, mu, omega


def _model(q, fixed, data, cfg):
    """Model γ(a_i), χ(a_i) (None where no data) and per-point convergence."""
    alpha, alpha12, mu, omega = _physical(q, fixed, data, cfg)
    if data.chi is None:
        sol = solve_gas(data.a, alpha=alpha, model=cfg.model, rule=cfg.rule, errors="nan")
        return sol.gamma, None, sol.converged
    from .impurity import solve_impurity

    s = solve_impurity(data.a, alpha=alpha, alpha12=alpha12, mass_ratio=mu, size_ratio=omega,
                       model=cfg.model, rule=cfg.rule, errors="nan")
    return s.gas.gamma, s.chi, s.converged


def _residuals(q, fixed, data, cfg):
    g, c, conv = _model(q, fixed, data, cfg)
    parts = []
    if data.gamma is not None:
        parts.append((g - data.gamma) / (1.0 if data.gamma_err is None else data.gamma_err))
    if data.chi is not None:
        parts.append((c - data.chi) / (1.0 if data.chi_err is None else data.chi_err))
    return jnp.concatenate([jnp.ravel(p) for p in parts]), conv


def _gn_step(r, J, lam):
    g = J.T @ r
    H = J.T @ J
    d = jnp.diag(H)
    eps = 1e-14 * jnp.maximum(jnp.max(d), 1e-300)
    A = H + jnp.diag(lam * d + eps)
    return -jnp.linalg.solve(A, g), g, H


def fit_core(q0, fixed, data, cfg):
    """Pure, jittable, vmappable fitting loop (see the module docstring).

    Args:
        q0: (p,) initial unconstrained parameters; fixed: dict of fixed α/α12 values (arrays);
        data: :class:`FitData`; cfg: static :class:`_Config`.

    Returns:
        dict with q, theta, cov_q, loss, residuals, iterations, converged, init_converged,
        init_finite.
    """
    p = len(cfg.names)
    def f(q):
        r, conv = _residuals(q, fixed, data, cfg)
        return r, (r, conv)

    rj = jax.jacfwd(f, has_aux=True)  # one forward-mode trace gives r (aux, primal), J and flags

    def evaluate(q):
        J, (r, conv) = rj(q)
        return r, J, conv

    opt = optax.adam(cfg.learning_rate)
    r0, J0, conv0 = evaluate(q0)
    loss0 = jnp.sum(r0**2)
    ok0 = jnp.isfinite(loss0) & jnp.all(jnp.isfinite(J0))
    loss0 = jnp.where(ok0, loss0, jnp.inf)

    def propose(q, r, J, lam, phase, ostate):
        delta, g, _ = _gn_step(r, J, lam)
        upd, ostate2 = opt.update(2.0 * g, ostate, q)
        use_adam = phase == 0
        trial = jnp.where(use_adam, q + upd, q + delta)
        ostate = jax.tree_util.tree_map(lambda a, b: jnp.where(use_adam, a, b), ostate2, ostate)
        return trial, ostate

    def check(r, J, loss, phase):
        delta, g, H = _gn_step(r, J, 0.0)
        dec = -g @ delta
        small = (jnp.max(jnp.abs(delta)) <= cfg.xtol) | (dec <= cfg.ftol * loss)
        return (phase == 1) & small & jnp.isfinite(loss)

    phase0 = jnp.asarray(0 if cfg.adam_steps > 0 else 1)
    ost0 = opt.init(q0)
    lam0 = jnp.asarray(1e-3)
    trial0, ost0 = propose(q0, r0, J0, lam0, phase0, ost0)
    conv_init = check(r0, J0, loss0, phase0)
    state0 = dict(it=jnp.asarray(0), phase=phase0, q=q0, r=r0, J=J0, loss=loss0, trial=trial0,
                  lam=lam0, ost=ost0, conv=conv_init, done=conv_init | ~ok0)

    def cond(s):
        return ~s["done"]

    def body(s):
        r, J, _ = evaluate(s["trial"])
        loss = jnp.sum(r**2)
        ok = jnp.isfinite(loss) & jnp.all(jnp.isfinite(J))
        better = ok & (loss <= s["loss"])
        sel = lambda new, old: jnp.where(better, new, old)
        q, r, J, loss = sel(s["trial"], s["q"]), sel(r, s["r"]), sel(J, s["J"]), sel(loss, s["loss"])
        it = s["it"] + 1
        was_lm = s["phase"] == 1
        lam = jnp.where(was_lm, jnp.where(better, jnp.maximum(s["lam"] / 3.0, 1e-12), s["lam"] * 10.0), s["lam"])
        phase = jnp.where(was_lm | ~better | (it >= cfg.adam_steps), 1, 0)
        trial, ost = propose(q, r, J, lam, phase, s["ost"])
        conv = check(r, J, loss, phase)
        done = conv | (it >= cfg.maxiter) | (lam > 1e12)
        return dict(it=it, phase=phase, q=q, r=r, J=J, loss=loss, trial=trial, lam=lam, ost=ost,
                    conv=conv, done=done)

    s = jax.lax.while_loop(cond, body, state0)
    H = s["J"].T @ s["J"]
    cov_q = jnp.linalg.inv(H)
    theta = jnp.stack([_to_theta(n, s["q"][i]) for i, n in enumerate(cfg.names)])
    D = jnp.stack([_dtheta_dq(n, s["q"][i]) for i, n in enumerate(cfg.names)])
    cov = D[:, None] * cov_q * D[None, :]
    converged = s["conv"] & jnp.all(jnp.isfinite(cov)) & jnp.all(jnp.diag(cov) > 0)
    return dict(q=s["q"], theta=theta, cov=cov, loss=s["loss"], residuals=s["r"], iterations=s["it"],
                converged=converged, init_converged=conv0, init_finite=ok0, p=p)


_fit_core_jit = jax.jit(fit_core, static_argnums=3)
_fit_core_batch = jax.jit(jax.vmap(fit_core, in_axes=(0, 0, 0, None)), static_argnums=3)


# ----------------------------------------------------------------------------- user wrappers
def _as_data(data):
    if isinstance(data, FitData):
        return data
    if isinstance(data, dict):
        return FitData(**{k: data.get(k) for k in ("a", "gamma", "gamma_err", "chi", "chi_err", "mass_ratio", "size_ratio")})
    raise TypeError(f"data must be a FitData or a dict, got {type(data).__name__}")


def _validate(data, params, batched):
    """Concrete checks; returns data with float64 numpy leaves."""
    if data.a is None:
        raise ValueError("data.a (shear rates) is required")
    if data.gamma is None and data.chi is None:
        raise ValueError("data needs gamma and/or chi values")
    if data.chi is None and data.chi_err is not None or data.gamma is None and data.gamma_err is not None:
        raise ValueError("an uncertainty was given without the corresponding values")
    conv = lambda x: None if x is None else np.asarray(x, dtype=np.float64)
    d = FitData(**{f.name: conv(getattr(data, f.name)) for f in dataclasses.fields(FitData)})
    nd = 2 if batched else 1
    if d.a.ndim != nd:
        raise ValueError(f"data.a must be {'(batch, n)' if batched else '1-D (n,)'}, got shape {d.a.shape}")
    for name in ("a", "gamma", "gamma_err", "chi", "chi_err", "mass_ratio", "size_ratio"):
        v = getattr(d, name)
        if v is None:
            continue
        if not np.all(np.isfinite(v)):
            bad = np.argwhere(~np.isfinite(v))[0]
            raise ValueError(f"data.{name} has non-finite entries (first at index {tuple(int(i) for i in bad)}); "
                             "remove those points before fitting")
        if name in ("gamma", "gamma_err", "chi", "chi_err") and v.shape != d.a.shape:
            raise ValueError(f"data.{name} has shape {v.shape}, expected the shape of data.a {d.a.shape}")
    if np.any(d.a < 0):
        raise ValueError("data.a (shear rates) must be >= 0")
    for name in ("gamma_err", "chi_err", "mass_ratio", "size_ratio"):
        v = getattr(d, name)
        if v is not None and np.any(v <= 0):
            raise ValueError(f"data.{name} must be > 0")
    if d.chi is not None and d.mass_ratio is None and "mass_ratio" not in params:
        raise ValueError("chi data need data.mass_ratio (or params including 'mass_ratio')")
    if d.chi is None and ("alpha12" in params or "mass_ratio" in params):
        raise ValueError("alpha12 / mass_ratio can only be fitted from impurity (chi) data")
    n_res = (d.gamma is not None) + (d.chi is not None)
    if n_res * d.a.shape[-1] < len(params):
        raise ValueError(f"{n_res * d.a.shape[-1]} data values cannot determine {len(params)} parameters")
    return d


def _prepare(data, params, model, rule, init, alpha, alpha12, maxiter, adam_steps, learning_rate, xtol, ftol, batched):
    params = tuple(params)
    if not params or len(set(params)) != len(params) or any(p not in _KNOWN for p in params):
        raise ValueError(f"params must be distinct names from {_KNOWN}, got {params!r}")
    if not jax.config.jax_enable_x64:
        from ._config import X64_MESSAGE, PrecisionError

        raise PrecisionError(X64_MESSAGE)
    d = _validate(_as_data(data), params, batched)
    B = d.a.shape[0] if batched else None
    if "alpha" not in params and alpha is None:
        raise ValueError("alpha is not fitted: pass its value, alpha=...")
    alpha12_is_alpha = "alpha12" not in params and alpha12 is None
    init = dict(init or {})
    unknown = set(init) - set(params)
    if unknown:
        raise ValueError(f"init has entries for parameters that are not fitted: {sorted(unknown)}")
    q0 = []
    init_vals = {}
    for n in params:
        v = init.get(n)
        if v is None:
            if n == "alpha12":
                v = init.get("alpha", _DEFAULT_INIT["alpha"] if alpha is None else alpha)
            elif n == "mass_ratio" and d.mass_ratio is not None:
                v = d.mass_ratio
            else:
                v = _DEFAULT_INIT[n]
        v = np.asarray(v, dtype=float)
        if batched:
            v = np.broadcast_to(v, (B,))
        init_vals[n] = v
        q0.append(_to_q(n, v))
    q0 = np.stack(q0, axis=-1)
    fixed = {}
    if "alpha" not in params:
        fixed["alpha"] = np.asarray(alpha, dtype=float)
    if "alpha12" not in params and alpha12 is not None:
        fixed["alpha12"] = np.asarray(alpha12, dtype=float)
    for k, v in fixed.items():
        if np.any((v <= 0) | (v > 1)):
            raise ValueError(f"{k} must lie in (0, 1], got {v}")
        if batched:
            fixed[k] = np.broadcast_to(v, (B,)).copy()
    if batched and d.mass_ratio is not None:
        d = dataclasses.replace(d, mass_ratio=np.broadcast_to(d.mass_ratio, (B,)).copy())
    if batched and d.size_ratio is not None:
        d = dataclasses.replace(d, size_ratio=np.broadcast_to(d.size_ratio, (B,)).copy())
    # --- the data must be inside the theory's domain at the initial guess (a >= a_c(alpha0))
    a0 = init_vals.get("alpha", fixed.get("alpha"))
    a0 = np.asarray(a0)[:, None] if batched else a0
    gs = solve_gas(d.a, alpha=a0, model=model, rule=rule, errors="nan")
    gconv = np.asarray(gs.converged)
    if not np.all(gconv):
        bad = np.argwhere(~gconv)
        ac = np.asarray(gs.a_c)
        aa = np.broadcast_to(d.a, gconv.shape)
        pts = ", ".join(f"a = {aa[tuple(i)]:.6g} (a_c = {ac[tuple(i)]:.6g})" for i in bad[:5])
        raise ValueError(
            f"{len(bad)} data point(s) have no Couette solution at the initial alpha: {pts}; the theory "
            "exists only for a >= a_c(alpha). Remove points below a_c or start from a larger alpha (init=...)."
        )
    cfg = _Config(params, model, rule, alpha12_is_alpha, int(maxiter), int(adam_steps), float(learning_rate),
                  float(xtol), float(ftol))
    return d, q0, fixed, cfg


def _check_init(out, batched):
    if not np.all(np.asarray(out["init_converged"])) or not np.all(np.asarray(out["init_finite"])):
        raise ValueError(
            "the model cannot be evaluated at every data point at the initial guess (below a_c, or no "
            "admissible impurity temperature ratio chi); remove those points or change init=..."
        )


def _scale(d, scale_covariance):
    if scale_covariance is not None:
        return bool(scale_covariance)
    return (d.gamma is not None and d.gamma_err is None) or (d.chi is not None and d.chi_err is None)


def _result(out, cfg, scale, n_res):
    names = cfg.names
    theta = np.asarray(out["theta"])
    cov = np.asarray(out["cov"])
    loss = np.asarray(out["loss"])
    if scale:
        dof = max(n_res - len(names), 1)
        cov = cov * (loss / dof)[..., None, None]
    se = np.sqrt(np.diagonal(cov, axis1=-2, axis2=-1))
    return FitResult(
        params={n: theta[..., i] for i, n in enumerate(names)},
        stderr={n: se[..., i] for i, n in enumerate(names)},
        covariance=cov,
        loss=loss,
        iterations=np.asarray(out["iterations"]),
        converged=np.asarray(out["converged"]),
        model=cfg.model,
        names=names,
        residuals=np.asarray(out["residuals"]),
    )


def fit_restitution(data, *, params=("alpha",), model="gk", rule="default", init=None, alpha=None,
                    alpha12=None, maxiter=100, adam_steps=20, learning_rate=0.05, xtol=1e-8, ftol=1e-10,
                    scale_covariance=None):
    r"""Fit α (and optionally α12 and/or μ) to measured Couette data by weighted least squares.

    Args:
        data: :class:`FitData` (or a dict with its fields): shear rates ``a`` with γ and/or χ
            values, optional uncertainties (``gamma_err``, ``chi_err``; standard errors, same units
            as the values) and, for χ data, ``mass_ratio`` μ = m1/m2 and ``size_ratio`` ω = d1/d2.
        params: names to fit, from ``("alpha", "alpha12", "mass_ratio")``.
        model, rule: collision model preset and quadrature rule (as in :func:`solve_gas`).
        init: {name: initial value}; defaults α = 0.8, α12 = the α guess, μ = data.mass_ratio or 1.
        alpha: fixed gas α when ``"alpha"`` is not fitted; alpha12: fixed α12 when not fitted
            (None: α12 = α, also while α is being fitted).
        maxiter: iteration budget (solver evaluations); adam_steps, learning_rate: the optax Adam
            stage (0 skips it); xtol, ftol: convergence tolerances (module docstring).
        scale_covariance: multiply the covariance by χ²/(n−p) (default: only when uncertainties
            are missing).

    Returns:
        :class:`FitResult` with float estimates, standard errors from (JᵀWJ)⁻¹, χ² loss, iteration
        count and convergence flag.

    Raises:
        ValueError: non-finite data, bad shapes or parameters, or data points where the theory has
            no solution at the initial guess (a < a_c(α₀), checked with
            ``solve_gas(errors="nan").converged`` before fitting; for χ data, also points without an
            admissible χ at the initial guess). During the iterations, trial points with NaN loss
            are rejected (the theory returns NaN below a_c), never accepted.
    """
    d, q0, fixed, cfg = _prepare(data, params, model, rule, init, alpha, alpha12, maxiter, adam_steps,
                                 learning_rate, xtol, ftol, batched=False)
    out = _fit_core_jit(jnp.asarray(q0), {k: jnp.asarray(v) for k, v in fixed.items()}, d, cfg)
    _check_init(out, False)
    n_res = ((d.gamma is not None) + (d.chi is not None)) * d.a.shape[-1]
    r = _result(out, cfg, _scale(d, scale_covariance), n_res)
    return r._replace(params={k: float(v) for k, v in r.params.items()},
                      stderr={k: float(v) for k, v in r.stderr.items()},
                      loss=float(r.loss), iterations=int(r.iterations), converged=bool(r.converged))


def fit_restitution_batch(data, **kwargs):
    """Independent fits of a batch of datasets in one ``jax.vmap`` of :func:`fit_core`.

    Args:
        data: a :class:`FitData` whose leaves have a leading batch axis (``a`` of shape (B, n); the
            scalar ``mass_ratio``/``size_ratio`` may be (B,) or scalars), or a list of FitData with
            identical structure and shapes (stacked here).
        kwargs: as :func:`fit_restitution` (``init``, ``alpha``, ``alpha12`` may be scalars or (B,)).

    Returns:
        :class:`FitResult` whose entries are numpy arrays with the batch axis first.
    """
    if isinstance(data, (list, tuple)):
        ds = [_as_data(x) for x in data]
        data = jax.tree_util.tree_map(lambda *xs: np.stack([np.asarray(x, dtype=float) for x in xs]), *ds)
    scale_covariance = kwargs.pop("scale_covariance", None)
    opts = dict(params=("alpha",), model="gk", rule="default", init=None, alpha=None, alpha12=None, maxiter=100,
                adam_steps=20, learning_rate=0.05, xtol=1e-8, ftol=1e-10)
    bad = set(kwargs) - set(opts)
    if bad:
        raise TypeError(f"unexpected keyword arguments {sorted(bad)}")
    opts.update(kwargs)
    d, q0, fixed, cfg = _prepare(data, batched=True, **opts)
    out = _fit_core_batch(jnp.asarray(q0), {k: jnp.asarray(v) for k, v in fixed.items()}, d, cfg)
    _check_init(out, True)
    n_res = ((d.gamma is not None) + (d.chi is not None)) * d.a.shape[-1]
    return _result(out, cfg, _scale(d, scale_covariance), n_res)


def model_curves(result_or_params, a, *, alpha=None, alpha12=None, mass_ratio=None, size_ratio=1.0,
                 model="gk", rule="default"):
    """Theory curves γ(a) (and χ(a) when a mass ratio is known) at fitted or given parameters.

    ``result_or_params``: a :class:`FitResult` or a params dict; missing entries come from the
    keyword arguments (α12 defaults to α). Returns a dict with ``gamma`` and optionally ``chi``
    (NaN where the theory has no solution).
    """
    p = result_or_params.params if isinstance(result_or_params, FitResult) else dict(result_or_params)
    al = p.get("alpha", alpha)
    a12 = p.get("alpha12", alpha12 if alpha12 is not None else al)
    mu = p.get("mass_ratio", mass_ratio)
    a = jnp.asarray(a, dtype=float)
    out = {"gamma": np.asarray(solve_gas(a, alpha=al, model=model, rule=rule, errors="nan").gamma)}
    if mu is not None:
        from .impurity import solve_impurity

        out["chi"] = np.asarray(solve_impurity(a, alpha=al, alpha12=a12, mass_ratio=mu, size_ratio=size_ratio,
                                               model=model, rule=rule, errors="nan").chi)
    return out
