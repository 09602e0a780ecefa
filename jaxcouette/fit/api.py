"""The entry points :func:`fit_restitution`, :func:`fit_restitution_batch` and :class:`FitResult`:
checks, settings of the program, the reweighting passes, the result (module docstring of
:mod:`jaxcouette.fit`)."""
from __future__ import annotations

import statistics
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import cache
from .._validate import check_real, choice, show
from ..gas import solve_gas
from ..impurity import solve_impurity
from ..models import CollisionModel, get_model, model_laws
from ..quadrature import get_rule
from .data import PARAMS, as_data, check_data, observation_arrays, pad_points, stack_data
from .intervals import profile_intervals
from .likelihood import SLOTS, FitStatic
from .solve import fit_program


class FitResult(NamedTuple):
    """Result of :func:`fit_restitution` (batch: every array with a leading batch axis).

    Attributes:
        params: {name: estimate}; stderr: {name: Fisher standard error};
        covariance: (p, p) covariance of the fitted parameters in the order of ``names``;
        loss: χ² at the optimum; iterations: solver evaluations of the last minimisation;
        converged: bool; model: the collision model; names: fitted parameter names;
        residuals: (n, k) whitened residuals (Σ residuals² = χ²; column order ``observables``);
        intervals: {name: (lo, hi)} profile-likelihood interval at ``level`` (None: not computed);
        level: their confidence level; dof: degrees of freedom; p_value: P(χ²_dof >= loss);
        pulls: (n, k) normalised residuals r̃/√S_jj per observable;
        shear_rates: (n,) the profiled true shear rates ξ_i (= a_i without ``a_err``);
        model_values: (n, k) the theory at ξ_i and the estimate;
        ambiguity: (n,) γ < 0 branch ambiguity at the estimate (0 for γ >= 0);
        observables: column names of residuals/pulls/model_values; errors_in_a: the method
            (``"none"`` without ``a_err``); notes: remarks (assumed covariances, reweighting
            passes, intervals at bounds);
        system: the :class:`~jaxcouette.system.System` at the estimate (the model, the fitted
            values and the fixed ones; batch: a tuple, one per dataset): ``result.system.theory(a)``
            is the fitted theory.
        values: the complete parameter set at the estimate, fitted and fixed ({alpha, z} for gas
            data — alpha None when z was fitted —, plus alpha12, mass_ratio, size_ratio with χ
            data); what :func:`model_curves` and :func:`plot_fit` draw.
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
    intervals: Any = None
    level: float = 0.6827
    dof: Any = None
    p_value: Any = None
    pulls: Any = None
    shear_rates: Any = None
    model_values: Any = None
    ambiguity: Any = None
    observables: tuple = ()
    errors_in_a: str = "profile"
    notes: tuple = ()
    values: Any = None
    system: Any = None



def _params(params, kind, model, alpha, alpha12, z, d):
    params = (params,) if isinstance(params, str) else tuple(params)
    if not params or len(set(params)) != len(params) or any(p not in PARAMS for p in params):
        raise ValueError(f"params must be distinct names from {PARAMS}, got {params!r}")
    fixed = {"alpha": alpha, "alpha12": alpha12, "z": z}
    for p in params:
        if fixed.get(p) is not None:
            raise ValueError(f"{p} is both fitted (params={params!r}) and fixed ({p}={show(fixed[p])}); "
                             f"give a starting value as init={{{p!r}: ...}} instead")
    for p in ("mass_ratio", "size_ratio"):
        if p in params and d[p] is not None:
            raise ValueError(f"{p} is both fitted (params={params!r}) and fixed (data.{p} = {show(d[p][0])}); "
                             f"leave data.{p} unset and give a starting value as init={{{p!r}: ...}}")
    if "alpha" in params and "z" in params:
        raise ValueError("alpha and z cannot both be fitted: the theory depends on alpha only through the preset's "
                         "z = rho (1 - alpha)/2 (gas data determine z only); fit one of them")
    gas_set = [p for p in ("alpha", "z") if p in params or fixed[p] is not None]
    if len(gas_set) == 0:
        raise ValueError("the gas needs alpha or z: fit one (params=('alpha',) or ('z',)) or fix it (alpha=..., z=...)")
    if len(gas_set) == 2:
        raise ValueError(f"alpha and z both given ({', '.join(f'{p} fitted' if p in params else f'{p}={show(fixed[p])}' for p in gas_set)}): "
                         "with a preset z = rho (1 - alpha)/2, so give one of them")
    if kind == "gas":
        extra = [p for p in params if p not in ("alpha", "z")]
        if extra:
            raise ValueError(f"{', '.join(extra)} can only be fitted from impurity (chi) data: the gas depends on z only")
    m = get_model(model)
    if kind == "impurity" and gas_set[0] == "z" and not isinstance(m, CollisionModel):
        raise ValueError("z with chi data needs a preset CollisionModel (alpha = 1 - 2 z / rho); a CustomModel's "
                         "impurity laws need alpha itself: fit or fix alpha")
    if alpha is not None:
        check_real("alpha", alpha, 0.0, 1.0, lo_open=True)
    if alpha12 is not None:
        check_real("alpha12", alpha12, 0.0, 1.0, lo_open=True)
    if z is not None:
        check_real("z", z, 0.0, None)
        if kind == "impurity":
            check_real("z", z, 0.0, m.rho / 2.0, hi_open=True)
    if kind == "impurity" and d["mass_ratio"] is None and "mass_ratio" not in params:
        raise ValueError("chi data need data.mass_ratio (or params including 'mass_ratio')")
    return params, gas_set[0], m


_DEFAULT_INIT = {"alpha": 0.8, "mass_ratio": 1.0, "size_ratio": 1.0}


def _settings(params, s0, m, kind, d, init, alpha, alpha12, z, opts):
    """Per-dataset settings of the program (free mask, bounds, fixed values, q0, options)."""
    B = d["a"].shape[0]
    slots = SLOTS[kind]
    P = len(slots)
    init = dict(init or {})
    bad = set(init) - set(params)
    if bad:
        raise ValueError(f"init has entries for parameters that are not fitted: {sorted(bad)}")
    rho = m.rho if isinstance(m, CollisionModel) else 1.0
    free = np.zeros((B, P), bool)
    fix = np.zeros((B, P))
    lo = np.zeros((B, P))
    hi = np.ones((B, P))
    tkind = np.zeros((B, P), np.int32)
    th0 = np.zeros((B, P))
    bcast = lambda v: np.broadcast_to(np.asarray(v, dtype=float), (B,))  # noqa: E731

    def start(name, default):
        v = init.get(name)
        v = default if v is None else v
        check_real(f"init[{name!r}]", v)
        return bcast(v)

    # slot 0: alpha or z
    if s0 == "alpha":
        lo[:, 0], hi[:, 0] = 0.0, 1.0
        if "alpha" in params:
            free[:, 0] = True
            th0[:, 0] = start("alpha", _DEFAULT_INIT["alpha"])
        else:
            fix[:, 0] = bcast(alpha)
    else:
        if kind == "gas":
            tkind[:, 0], lo[:, 0] = 1, 0.0
        else:
            lo[:, 0], hi[:, 0] = 0.0, rho / 2.0
        z_default = float(m.z(_DEFAULT_INIT["alpha"])) if isinstance(m, CollisionModel) else 0.1
        if "z" in params:
            free[:, 0] = True
            th0[:, 0] = start("z", z_default)
        else:
            fix[:, 0] = bcast(z)
    if kind == "impurity":
        # slot 1: alpha12 (tied to alpha when neither fitted nor fixed)
        lo[:, 1], hi[:, 1] = 0.0, 1.0
        if "alpha12" in params:
            free[:, 1] = True
            a_guess = init.get("alpha", alpha if alpha is not None else _DEFAULT_INIT["alpha"])
            th0[:, 1] = start("alpha12", a_guess)
        elif alpha12 is not None:
            fix[:, 1] = bcast(alpha12)
        else:
            fix[:, 1] = 0.5  # unused (tied)
        for j, name in ((2, "mass_ratio"), (3, "size_ratio")):
            tkind[:, j], lo[:, j] = 1, 0.0
            if name in params:
                free[:, j] = True
                th0[:, j] = start(name, _DEFAULT_INIT[name])
            else:
                fix[:, j] = d[name] if d[name] is not None else 1.0
    slot_names = (s0,) + slots[1:]
    for j in range(P):
        if np.any(free[:, j]):
            v = th0[:, j]
            name = slot_names[j]
            if tkind[0, j] == 0 and np.any((v <= lo[:, j]) | (v >= hi[:, j])):
                raise ValueError(f"init[{name!r}] must lie in ({lo[0, j]:g}, {hi[0, j]:g}), got {show(v[0] if B == 1 else v)}")
            if tkind[0, j] == 1 and np.any(v <= lo[:, j]):
                raise ValueError(f"init[{name!r}] must be > {lo[0, j]:g}, got {show(v[0] if B == 1 else v)}")
    q0 = _to_q(th0, tkind, lo, hi, free)
    theta_start = np.where(free, th0, fix)
    st = dict(free=free, theta_fix=fix, lo=lo, hi=hi, tkind=tkind, q0=q0,
              s0_is_z=np.full((B,), s0 == "z"), tie12=np.full((B,), kind == "impurity" and "alpha12" not in params
                                                                and alpha12 is None),
              rho=np.full((B,), rho))
    for k, v in opts.items():
        st[k] = np.full((B,), v)
    return st, theta_start


def _to_q(th, tkind, lo, hi, free):
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (th - lo) / np.where(hi > lo, hi - lo, 1.0)
        q = np.where(tkind == 0, np.log(u) - np.log1p(-u), np.log(np.maximum(th - lo, 1e-300)))
    return np.where(free, q, 0.0)


def _phys(theta, st, kind, m):
    """(alpha-or-None, z, alpha12, mu, omega) numpy arrays (B,) from the slot values."""
    s0 = theta[:, 0]
    if kind == "gas":
        z = np.where(st["s0_is_z"], s0, np.asarray(m.z(np.where(st["s0_is_z"], 0.5, s0)), float))
        return None, z, None, None, None
    alpha = np.where(st["s0_is_z"], 1.0 - 2.0 * s0 / st["rho"], s0)
    a12 = np.where(st["tie12"], alpha, theta[:, 1])
    return alpha, None, a12, theta[:, 2], theta[:, 3]


def _domain_error(bad, theta, st, kind, m, rule, a, batched):
    """Raise the ValueError naming the points (B, n mask ``bad``) without a solution at the initial
    parameters, with the reason and a_c from the solvers' own programs (compiled only here)."""
    from ..result import Result, explain

    alpha, z, a12, mu, om = _phys(theta, st, kind, m)
    if kind == "gas":
        s = solve_gas(a, z=z[:, None], rule=rule, errors="nan")
        res, a_c = np.asarray(s.result), np.asarray(s.a_c)
    else:
        s = solve_impurity(a, alpha=alpha[:, None], alpha12=a12[:, None], mass_ratio=mu[:, None],
                           size_ratio=om[:, None], model=m, rule=rule, errors="nan")
        res, a_c = np.asarray(s.result), np.asarray(s.gas.a_c)
    bad = bad[:, :a.shape[1]]
    res = np.where(bad & (res == Result.SUCCESS), Result.MAX_ITERATIONS, res)
    idx = np.argwhere(bad)
    pts = ", ".join((f"dataset {i}: " if batched else "") + f"a = {a[i, j]:.6g} (index {j}, a_c = {a_c[i, j]:.6g})"
                    for i, j in idx[:5])
    code = Result(int(res[tuple(idx[0])]))
    raise ValueError(f"data.a: {len(idx)} point(s) have no Couette solution at the initial parameters: {pts} "
                     f"[{explain(int(code))}; {code.name}]. The theory exists only for "
                     "a >= a_c(alpha): remove points below a_c or start elsewhere (init=...).")



# ----------------------------------------------------------------------------- driver
#: members evaluated together by the fitting program (chunks whose members have all finished are
#: skipped): one at a time for a single fit and small batches (no member waits for another), CHUNK
#: at a time in a large batch (operations large enough for XLA to spread over the CPU's cores);
#: measured on a 2-core CPU (benchmarks/first_result.py --batch)
CHUNK = 16
SMALL_BATCH = 16


def chunk_of(members: int) -> int:
    """Members per evaluation chunk for a program of ``members`` members (see :data:`CHUNK`)."""
    return 1 if members <= SMALL_BATCH else min(CHUNK, members)


def fit_bucket(n: int) -> int:
    """Padded number of points (and batch size) of the fitting programs: the next power of two, at
    least 8 points (at most 2x the work of the data; a few programs serve every size)."""
    return max(8, 1 << (int(n) - 1).bit_length())


def batch_bucket(b: int) -> int:
    """Padded leading (batch or row) axis of a program: the next power of two (at most 2x)."""
    return 1 << (int(b) - 1).bit_length()


def member_bucket(batch: int, nfree: int) -> int:
    """Members of the fitting program of a call: room for the 2·nfree profile searches of every
    dataset, so that the fit, its reweighting passes and its intervals are one program (the members
    a pass does not use are inactive and cost nothing)."""
    return batch_bucket(batch * 2 * nfree)


def call(program, tree, static, members):
    """``program(tree, static)`` on the numpy ``tree`` padded along its leading axis to ``members``
    (repeating the last entry, inactive), results as numpy arrays cut back."""
    b = jax.tree_util.tree_leaves(tree)[0].shape[0]
    tree = dict(tree, active=np.asarray(tree.get("active", np.ones(b, bool)), bool))
    pad = lambda v: np.asarray(v) if members == b else np.concatenate([v, np.repeat(v[-1:], members - b, 0)])  # noqa: E731
    tree = jax.tree_util.tree_map(lambda v: pad(np.asarray(v)), tree)
    tree["active"][b:] = False
    with cache.guard():
        out = program(jax.tree_util.tree_map(jnp.asarray, tree), static)
        return {k: np.asarray(v)[:b] for k, v in out.items()}


def _directions(free, nfree):
    """(B, P, F) one-hot columns: the f-th fitted slot of each member."""
    B, P = free.shape
    dirs = np.zeros((B, P, nfree))
    for b in range(B):
        for f, p in enumerate(np.flatnonzero(free[b])):
            dirs[b, p, f] = 1.0
    return dirs


_ERRORS_IN_A = ("profile", "effective")
_AMBIGUITY = ("inflate", "ignore")


def _from_system(data_system, system, model, params, alpha, alpha12, z, d, kind):
    """(model, alpha, alpha12, z, system) of a fit: what the data's :class:`~jaxcouette.system.System`
    (or ``system=``) fixes, for every value that is not fitted; a keyword that contradicts it raises
    naming both values (equal values are fine). Fills ``d``'s mass and size ratio from the tracer."""
    from ..models import canonical_model
    from ..system import System

    if system is not None and not isinstance(system, System):
        raise ValueError(f"system must be a jaxcouette.System, got {type(system).__name__}")
    if system is not None and data_system is not None:
        diff = system.differences(data_system)
        if diff:
            raise ValueError(f"system= contradicts the data's system ({'; '.join(diff)}; system= first)")
    sysd = system if system is not None else data_system
    if sysd is None:
        return ("gk" if model is None else model), alpha, alpha12, z, None

    def clash(name, given, found, where=None):
        if given is not None and found is not None and not np.allclose(given, found, rtol=1e-12, atol=0):
            g = np.asarray(given, dtype=float)
            g = g.reshape(-1)[0] if g.size and np.all(g == g.reshape(-1)[0]) else given
            raise ValueError(f"{where or name}={show(g)} contradicts the data's system ({name} = {show(found)}); "
                             f"leave {where or name} out to use the system's, or fit it (params=(..., {name!r}))")

    if model is not None and canonical_model(model) != sysd.model:
        raise ValueError(f"model={model!r} contradicts the data's system (model = {sysd.model!r}); leave model out "
                         "to use the system's")
    model = sysd.model
    gas_fitted = "alpha" in params or "z" in params
    if not gas_fitted:
        if sysd.alpha is not None:
            clash("alpha", alpha, sysd.alpha)
            if z is not None:
                clash("z", z, sysd.z_value)
            elif alpha is None:
                alpha = sysd.alpha
        else:
            clash("z", z, sysd.z)
            if alpha is not None:
                raise ValueError(f"alpha={show(alpha)} given, but the data's system gives z = {sysd.z} (no alpha)")
            z = sysd.z
    if kind == "impurity" and sysd.tracers:
        if sysd.n_tracers != 1:
            raise ValueError(f"the data's system has {sysd.n_tracers} tracer species: select one "
                             "(System.select, or FitData.from_measurements(..., tracer=...))")
        t = sysd.tracers[0]
        if "alpha12" not in params:
            clash("alpha12", alpha12, t.alpha12)
            alpha12 = t.alpha12 if alpha12 is None else alpha12
        for name in ("mass_ratio", "size_ratio"):
            if name in params:
                continue
            val = getattr(t, name)
            if d[name] is None:
                d[name] = np.full(d["a"].shape[0], val)
            else:
                clash(name, d[name], val, where=f"data.{name}")
    return model, alpha, alpha12, z, sysd


def _fit(data, *, batched, params, model, rule, init, alpha, alpha12, z, errors_in_a, foot_iterations, ambiguity,
         max_ambiguity, intervals, level, maxiter, adam_steps, learning_rate, xtol, ftol, scale_covariance, system):
    if not jax.config.jax_enable_x64:
        from .._config import X64_MESSAGE, PrecisionError

        raise PrecisionError(X64_MESSAGE)
    choice("errors_in_a", errors_in_a, _ERRORS_IN_A)
    choice("ambiguity", ambiguity, _AMBIGUITY)
    from .._validate import scalar

    maxiter = scalar("maxiter", maxiter, 1, integer=True)
    adam_steps = scalar("adam_steps", adam_steps, 0, integer=True)
    foot_iterations = scalar("foot_iterations", foot_iterations, 1, integer=True)
    learning_rate = scalar("learning_rate", learning_rate, 0.0, lo_open=True)
    xtol = scalar("xtol", xtol, 0.0)
    ftol = scalar("ftol", ftol, 0.0)
    level = scalar("level", level, 0.0, 1.0, lo_open=True, hi_open=True)
    if max_ambiguity is not None:
        max_ambiguity = scalar("max_ambiguity", max_ambiguity, 0.0, lo_open=True)
    if isinstance(data, (list, tuple)):
        if not batched:
            raise TypeError("fit_restitution takes one dataset; use fit_restitution_batch for a list")
        data = stack_data(data)
    data = as_data(data)
    notes = list(data.notes)
    d = check_data(data, batched)
    kind = "gas" if d["chi"] is None else "impurity"
    params = (params,) if isinstance(params, str) else tuple(params)
    model, alpha, alpha12, z, used = _from_system(data.system, system, model, params, alpha, alpha12, z, d, kind)
    params, s0, m = _params(params, kind, model, alpha, alpha12, z, d)
    obs, y, Cyy, cay, a_var, mask, obs_notes, weighted = observation_arrays(d, kind, batched)
    notes += [n for n in obs_notes if n not in notes]
    B, n = d["a"].shape
    n_obs = int(mask[0].sum())
    if n_obs < len(params):
        raise ValueError(f"{n_obs} data values cannot determine {len(params)} parameters")
    foot = foot_iterations if (errors_in_a == "profile" and np.any(a_var > 0)) else 0
    opts = dict(maxiter=maxiter, adam_steps=adam_steps, lr=learning_rate, xtol=xtol, ftol=ftol, foot_iters=foot)
    st, theta_start = _settings(params, s0, m, kind, d, init, alpha, alpha12, z, opts)
    st["dirs"] = _directions(st["free"], len(params))
    members = member_bucket(B, len(params))
    static = FitStatic(kind, model_laws(m)[0], get_rule(rule), nfree=len(params), chunk=chunk_of(members))
    nb = fit_bucket(n)
    data_arrays = dict(a=pad_points(d["a"], nb), a_var=pad_points(a_var, nb), y=pad_points(y, nb), Cyy=pad_points(Cyy, nb), cay=pad_points(cay, nb),
                       mask=np.concatenate([mask, np.zeros((B, nb - n, mask.shape[-1]))], axis=1))
    def problem(settings, extra, warm):
        return dict(settings, warm0=warm, data=dict(data_arrays, extra_var=pad_points(extra, nb)))

    def run(settings, extra, warm):
        out = call(fit_program, problem(settings, extra, warm), static, members)
        for k in ("e", "pulls", "xi", "g", "amb", "ok"):
            out[k] = out[k][:, :n]
        return out

    def model_var(g, amb):
        if ambiguity == "ignore":
            return np.zeros_like(y)
        return (np.where(np.isfinite(amb), amb, 0.0)[..., None] * g) ** 2 * mask

    # --- the theory at the initial guess and the measured a (one evaluation of the same program, from
    # the solvers' own starts): the domain check (a >= a_c, admissible chi), the first warm start of
    # the root solves at xi - h, xi, xi + h and the initial model error of gamma < 0 points
    one, none = np.ones(B, np.int64), np.zeros(B, np.int64)
    pre = run(dict(st, maxiter=one, foot_iters=none, adam_steps=none), np.zeros_like(y),
              np.full((B, 3 * nb, y.shape[-1]), np.nan))
    bad = ~pre["first_ok"][:, :n] & np.any(mask > 0, axis=-1)
    if np.any(bad):
        _domain_error(bad, theta_start, st, kind, m, rule, d["a"], batched)
    extra = model_var(pre["g"], pre["amb"])
    out = run(st, extra, pre["roots"])
    if not np.all(out["init_ok"]) or not np.all(out["init_finite"]):
        raise ValueError("the model cannot be evaluated at every data point at the initial guess (below a_c, or no "
                         "admissible impurity temperature ratio chi); remove those points or change init=...")
    passes = 1
    while passes < 6:  # reweighting passes of the gamma < 0 model error (module docstring)
        new = model_var(out["g"], out["amb"])
        if not (np.any(extra > 0) or np.any(new > 0)):
            break
        change = np.max(np.abs(np.sqrt(new) - np.sqrt(extra)) / np.sqrt(np.diagonal(Cyy, axis1=-2, axis2=-1)))
        if change < 1e-3:
            break
        extra = new
        warm = dict(st, q0=out["q"], adam_steps=np.zeros(B, np.int64))
        out = run(warm, extra, out["roots"])
        passes += 1
    if passes > 1:
        notes.append(f"gamma < 0 model error (ambiguity x |value|) reweighted in {passes} passes")
    # --- refuse points where the continuation is O(1) ambiguous
    if max_ambiguity is not None:
        over = (out["amb"] > max_ambiguity) & np.any(mask > 0, axis=-1)
        if np.any(over):
            idx = np.argwhere(over)
            pts = ", ".join((f"dataset {i}: " if batched else "") + f"a = {d['a'][i, j]:.6g} (index {j}, gamma = "
                            f"{out['g'][i, j, 0]:.4g}, ambiguity {out['amb'][i, j]:.3g})" for i, j in idx[:5])
            raise ValueError(f"data.a: {len(idx)} point(s) lie where the gamma < 0 continuation is not trustworthy "
                             f"(ambiguity > max_ambiguity = {max_ambiguity:g}, docs/theory.md §6): {pts}. Remove them, or "
                             "pass max_ambiguity=None to keep them (down-weighted by the ambiguity rule).")
    names = params
    slots = SLOTS[kind]
    col = [slots.index("alpha" if p == "z" else p) for p in names]
    dof = n_obs - len(names)
    scale = (not weighted) if scale_covariance is None else bool(scale_covariance)
    s2 = out["loss"] / max(dof, 1) if scale else np.ones(B)
    cov = out["cov"][:, col][:, :, col] * s2[:, None, None]
    se = np.sqrt(np.diagonal(cov, axis1=-2, axis2=-1))
    ivals = None
    if intervals:
        delta = statistics.NormalDist().inv_cdf(0.5 * (1.0 + level)) ** 2
        ivals, inotes = profile_intervals(lambda rows: call(fit_program, rows, static, members),
                                          problem(st, extra, out["roots"]), out, names, col, s2 * delta, B)
        notes += inotes
    from jax.scipy.special import gammaincc

    pval = np.asarray(gammaincc(0.5 * max(dof, 1), 0.5 * out["loss"])) if dof > 0 else np.full(B, np.nan)
    keepcols = [j for j in range(mask.shape[-1]) if np.any(mask[..., j] > 0)]
    alpha_v, z_v, a12_v, mu_v, om_v = _phys(out["theta"], st, kind, m)
    if kind == "gas":
        values = {"alpha": None if s0 == "z" else out["theta"][:, 0], "z": z_v}
    else:
        values = {"alpha": alpha_v, "z": np.asarray(m.z(alpha_v), float), "alpha12": a12_v, "mass_ratio": mu_v,
                  "size_ratio": om_v}
    res = FitResult(
        params={p: out["theta"][:, c] for p, c in zip(names, col)},
        stderr={p: se[:, i] for i, p in enumerate(names)},
        covariance=cov, loss=out["loss"], iterations=out["iterations"], converged=out["converged"], model=model,
        names=names, residuals=out["e"][..., keepcols], intervals=ivals, level=level, dof=dof, p_value=pval,
        pulls=out["pulls"][..., keepcols], shear_rates=out["xi"], model_values=out["g"][..., keepcols],
        ambiguity=np.where(np.isfinite(out["amb"]), out["amb"], 0.0), observables=tuple(obs[j] for j in keepcols),
        errors_in_a=errors_in_a if np.any(a_var > 0) else "none", notes=tuple(notes), values=values,
        system=_estimate_systems(values, m, kind, B))
    if batched:
        return res
    one = lambda v: v[0]  # noqa: E731
    return res._replace(
        params={k: float(v[0]) for k, v in res.params.items()}, stderr={k: float(v[0]) for k, v in res.stderr.items()},
        covariance=one(res.covariance), loss=float(res.loss[0]), iterations=int(res.iterations[0]),
        converged=bool(res.converged[0]), residuals=one(res.residuals), p_value=float(res.p_value[0]),
        pulls=one(res.pulls), shear_rates=one(res.shear_rates), model_values=one(res.model_values),
        ambiguity=one(res.ambiguity), values={k: (None if v is None else float(v[0])) for k, v in values.items()},
        system=res.system[0],
        intervals=None if ivals is None else {k: (float(lo[0]), float(hi[0])) for k, (lo, hi) in ivals.items()})



def _estimate_systems(values, m, kind, B):
    """One :class:`~jaxcouette.system.System` per dataset at the estimate (None where a value is not
    a valid system value, e.g. a fit that did not converge)."""
    from ..system import System, Tracer

    out = []
    for b in range(B):
        v = {k: (None if x is None else float(np.asarray(x)[b])) for k, x in values.items()}
        try:
            gas = {"alpha": v["alpha"]} if v.get("alpha") is not None else {"z": v["z"]}
            tr = ((Tracer(v["mass_ratio"], v["size_ratio"], v["alpha12"]),) if kind == "impurity" else ())
            out.append(System(**gas, model=m, tracers=tr, scalar_tracer=kind == "impurity"))
        except (ValueError, TypeError):
            out.append(None)
    return tuple(out)


def _signature_defaults():
    return dict(params=("alpha",), model=None, system=None, rule="default", init=None, alpha=None, alpha12=None, z=None,
                errors_in_a="profile", foot_iterations=2, ambiguity="inflate", max_ambiguity=0.25, intervals=True,
                level=0.6827, maxiter=100, adam_steps=0, learning_rate=0.05, xtol=1e-8, ftol=1e-10,
                scale_covariance=None)


def fit_restitution(data, *, params=("alpha",), model=None, system=None, rule="default", init=None, alpha=None,
                    alpha12=None,
                    z=None, errors_in_a="profile", foot_iterations=2, ambiguity="inflate", max_ambiguity=0.25,
                    intervals=True, level=0.6827, maxiter=100, adam_steps=0, learning_rate=0.05, xtol=1e-8,
                    ftol=1e-10, scale_covariance=None):
    r"""Maximum-likelihood fit of model parameters to measured Couette data (module docstring).

    Args:
        data: :class:`FitData` (or a dict of its fields), e.g. from :meth:`FitData.from_measurements`.
        params: names to fit, from ``PARAMS = ("alpha", "alpha12", "mass_ratio", "size_ratio", "z")``.
            Gas (γ) data determine ``"alpha"`` *or* ``"z"`` only; the impurity parameters need χ data.
        model: collision-frequency model (as in :func:`~jaxcouette.solve_gas`). Default: the data's
            system's (``data.system``, e.g. DSMC runs), else ``"gk"``; a model that contradicts the
            data's system raises.
        system: a :class:`~jaxcouette.system.System` for data that carry none (or the same as
            theirs): the model and every value not fitted (α or z, α12, μ, ω) come from it; a
            keyword that contradicts it raises, naming both values.
        rule: quadrature rule (as in :func:`~jaxcouette.solve_gas`).
        init: {name: starting value}; defaults α = 0.8 (z of α = 0.8 for z), α12 = the α guess,
            μ = ω = 1.
        alpha, z: the gas parameter when not fitted (one of them); alpha12: fixed α12 when not
            fitted (None: α12 = α). μ and ω, when not fitted, come from ``data``.
        errors_in_a: ``"profile"`` (default: exact errors-in-variables profile likelihood, the true
            shear rates profiled with ``foot_iterations`` Gauss–Newton steps) or ``"effective"``
            (effective variance at the measured a). Irrelevant without ``data.a_err``.
        ambiguity: ``"inflate"`` (default) adds the model error ambiguity·|value| to points on the
            γ < 0 branch; ``"ignore"`` does not. max_ambiguity: refuse points whose ambiguity at
            the estimate exceeds it (None: never).
        intervals: also compute profile-likelihood intervals at ``level`` (default 0.6827, ±1σ).
        maxiter: iteration budget (solver evaluations); adam_steps, learning_rate: an optax Adam
            stage before Levenberg–Marquardt (default 0: none; it took 18 evaluations of the 24 of
            a typical fit and saves none, ``benchmarks/fit_speed.py``; jaxcouette 0.2 used 20);
            xtol, ftol: convergence tolerances (module docstring).
        scale_covariance: multiply the covariance (and the interval threshold) by χ²/(n−p)
            (default: only when the data carry no uncertainties).

    Returns:
        :class:`FitResult` (floats and (n, k) arrays): estimates, Fisher standard errors,
        profile intervals, χ², dof, p-value, whitened residuals and pulls, the profiled shear
        rates, the ambiguity of every point, notes.

    Raises:
        ValueError, naming the field: mismatched lengths, non-finite values, non-positive errors or
        ratios, covariances that are not positive definite, a parameter both fitted and fixed,
        α and z together, impurity parameters without χ data, points below a_c (or without an
        admissible χ) at the initial guess, points above ``max_ambiguity`` at the estimate.
    """
    kw = {k: v for k, v in locals().items() if k != "data"}
    return _fit(data, batched=False, **kw)


def fit_restitution_batch(data, **kwargs):
    """Independent fits of a batch of datasets in one ``jax.vmap`` of the fitting program.

    Args:
        data: a :class:`FitData` whose value leaves have a leading batch axis (``a`` of shape
            (B, n); ``mass_ratio``/``size_ratio`` (B,) or scalars), or a list of FitData with
            identical structure and shapes (stacked here).
        kwargs: as :func:`fit_restitution` (``init``, ``alpha``, ``alpha12``, ``z`` scalars or (B,)).

    Returns:
        :class:`FitResult` whose entries are numpy arrays with the batch axis first.
    """
    opts = _signature_defaults()
    bad = set(kwargs) - set(opts)
    if bad:
        raise TypeError(f"unexpected keyword arguments {sorted(bad)}")
    opts.update(kwargs)
    return _fit(data, batched=True, **opts)

