"""Where the bias of restitution fits to DSMC data comes from (the README's fit example).

The example fits α (from γ and χ) and α12 (from χ) to four Couette DSMC runs (U_w = 10, 14, 18, 22,
L_sim = 10, 10⁴ particles/species, 5000 steps, simulated α = α12 = 0.5). This script reruns that
data set as one ensemble and, at twice the channel width (L_sim = 20, U_w doubled, 4× the steps),
a second one, and fits each with jaxcouette.fit:

1. γ + χ -> (α, α12), errors as measured (the example);
2. γ only -> α;
3. γ + χ with the errors of a propagated (effective variance σ² + (dθ/da)² σ_a² − 2 (dθ/da)
   cov(a, θ), slopes of the theory at the simulated α and the jackknife covariances of the runs);
4. χ only -> α12 with α fixed at its true value.

It also prints χ_DSMC − χ_theory at the measured a per run, and an error-bar calibration: four
seeds at U_w = 14 (spread of the seeds vs the jackknife errors). Writes dsmc_fit_bias.json.

    python benchmarks/dsmc_fit_bias.py [--out out]
"""
import argparse
import json
import os

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxcouette import dsmc, solve_gas, solve_impurity  # noqa: E402
from jaxcouette.fit import FitData, fit_restitution  # noqa: E402
from jaxcouette.metadata import machine_line, run_metadata  # noqa: E402

SPEEDS = [10.0, 14.0, 18.0, 22.0]
TRUE = 0.5
MU = 2.0


def slopes(a):
    """dγ/da and dχ/da of the theory at the simulated α = α12 = 0.5."""
    dg = jax.vmap(jax.grad(lambda x: solve_gas(x, alpha=TRUE).gamma))(jnp.asarray(a))
    dc = jax.vmap(jax.grad(lambda x: solve_impurity(x, alpha=TRUE, mass_ratio=MU).chi))(jnp.asarray(a))
    return np.asarray(dg), np.asarray(dc)


def fits(m):
    a = np.asarray(m.a)
    g, ge = np.asarray(m.gamma), np.asarray(m.gamma_err)
    c, ce = np.asarray(m.chi)[:, 0], np.asarray(m.chi_err)[:, 0]
    dg, dc = slopes(a)
    ge_eff = np.sqrt(ge**2 + dg**2 * m.a_err**2 - 2 * dg * m.cov_a_gamma)
    ce_eff = np.sqrt(ce**2 + dc**2 * m.a_err**2 - 2 * dc * m.cov_a_chi[:, 0])
    out = {}
    for name, data, params, kw in (
            ("gamma+chi", FitData(a=a, gamma=g, gamma_err=ge, chi=c, chi_err=ce, mass_ratio=MU), ("alpha", "alpha12"), {}),
            ("gamma only", FitData(a=a, gamma=g, gamma_err=ge), ("alpha",), {}),
            ("gamma+chi, a errors", FitData(a=a, gamma=g, gamma_err=ge_eff, chi=c, chi_err=ce_eff, mass_ratio=MU),
             ("alpha", "alpha12"), {}),
            ("chi only (alpha fixed)", FitData(a=a, chi=c, chi_err=ce, mass_ratio=MU), ("alpha12",), {"alpha": TRUE})):
        r = fit_restitution(data, params=params, **kw)
        n = (2 if data.chi is not None and data.gamma is not None else 1) * len(a)
        out[name] = dict(params={k: float(r.params[k]) for k in r.names},
                         stderr={k: float(r.stderr[k]) for k in r.names},
                         chi2=float(r.loss), dof=n - len(r.names), converged=bool(r.converged))
    th = solve_impurity(jnp.asarray(a), alpha=TRUE, mass_ratio=MU)
    out["chi_minus_theory"] = (c - np.asarray(th.chi)).tolist()
    out["chi_err"] = ce.tolist()
    out["gamma_minus_theory"] = (g - np.asarray(th.gas.gamma)).tolist()
    out["gamma_err"] = ge.tolist()
    out["gamma_err_eff"] = ge_eff.tolist()
    out["a"] = a.tolist()
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--particles", type=int, default=10_000)
    ap.add_argument("--out", default="out")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    sets = {}
    for label, scale, steps in (("L_sim=10", 1, 5000), ("L_sim=20", 2, 20000)):
        m = dsmc.run_couette(alpha=TRUE, wall_speed=[scale * U for U in SPEEDS], length=scale * 10 / 2**0.5,
                             particles=args.particles, steps=steps, mass_ratio=MU, key=0, progress=True)
        sets[label] = fits(m)
    seeds = dsmc.run_couette(alpha=TRUE, wall_speed=[14.0] * 4, length=10 / 2**0.5, particles=args.particles,
                             steps=5000, mass_ratio=MU, key=1, progress=True)
    cal = {}
    for k in ("a", "gamma", "chi"):
        v = np.ravel(getattr(seeds, k))
        e = np.ravel(getattr(seeds, k + "_err"))
        cal[k] = dict(seed_std=float(np.std(v, ddof=1)), mean_jackknife_err=float(np.mean(e)))
    print(machine_line())
    for label, f in sets.items():
        print(f"\n{label}: a = {np.round(f['a'], 4).tolist()}")
        print("  chi − theory(a):   " + ", ".join(f"{d:+.4f}±{e:.4f}" for d, e in zip(f["chi_minus_theory"], f["chi_err"])))
        print("  gamma − theory(a): " + ", ".join(f"{d:+.4f}±{e:.4f} (eff {ee:.4f})" for d, e, ee in
                                               zip(f["gamma_minus_theory"], f["gamma_err"], f["gamma_err_eff"])))
        for name in ("gamma+chi", "gamma only", "gamma+chi, a errors", "chi only (alpha fixed)"):
            r = f[name]
            est = ", ".join(f"{k} = {v:.4f} ± {r['stderr'][k]:.4f}" for k, v in r["params"].items())
            print(f"  {name:24s} {est}; chi2 = {r['chi2']:.1f} for {r['dof']} dof")
    print("\nerror-bar calibration, 4 seeds at U_w = 14, L_sim = 10: "
          + "; ".join(f"{k}: std of seeds {v['seed_std']:.4f} vs jackknife {v['mean_jackknife_err']:.4f}" for k, v in cal.items()))
    with open(os.path.join(args.out, "dsmc_fit_bias.json"), "w") as fh:
        json.dump(dict(run_metadata(speeds=SPEEDS, particles=args.particles, truth=TRUE, mass_ratio=MU),
                       fits=sets, calibration=cal), fh, indent=1)


if __name__ == "__main__":
    main()
