"""Fit α and α12 to DSMC data of a granular gas + impurity in Couette flow (jaxcouette.fit).

The honest test of the inverse problem: the data come from the DSMC simulator (jaxcouette.dsmc),
not from the theory. For each wall speed the DSMC run gives the bulk (a, γ, χ) with jackknife
errors; we then fit the gas restitution α (from γ and χ) and the impurity–gas α12 (from χ), with
the impurity mass ratio μ = 2 known, and compare with the simulated α = α12 = 0.5.

    python examples/fit_restitution.py                 # 4 wall speeds, 1e4 particles, 5000 steps
    python examples/fit_restitution.py --particles 40000 --steps 20000 --speeds 8 12 16 20 24

DSMC results are cached in OUT/dsmc_cache.json (keyed by the run settings), so reruns only fit.
Writes OUT/fit_restitution.png and OUT/fit_restitution.json.
"""
import argparse
import json
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from jaxcouette import dsmc  # noqa: E402
from jaxcouette.fit import FitData, fit_restitution, model_curves  # noqa: E402


def run_dsmc(args):
    """One DSMC ensemble over the wall speeds (one compiled program), cached per settings."""
    cache = os.path.join(args.out, "dsmc_cache.json")
    store = json.load(open(cache)) if os.path.exists(cache) else {}
    key = (f"U={args.speeds}_L={args.length}_N={args.particles}_steps={args.steps}_alpha={args.alpha}"
           f"_mu={args.mass_ratio}_seed={args.seed}")
    if key not in store:
        t = time.time()
        m = dsmc.run_couette(alpha=args.alpha, wall_speed=[float(U) for U in args.speeds], length=args.length,
                             particles=args.particles, steps=args.steps, mass_ratio=args.mass_ratio,
                             key=args.seed, progress=True)
        store[key] = m.rows()
        for U, r in zip(args.speeds, store[key]):
            print(f"DSMC U_w = {U}: a = {r['a']:.4f} ± {r['a_err']:.4f}, gamma = {r['gamma']:.4f} ± "
                  f"{r['gamma_err']:.4f}, chi = {r['chi']:.4f} ± {r['chi_err']:.4f}")
        print(f"DSMC ensemble of {len(args.speeds)} wall speeds: {time.time() - t:.0f} s")
        json.dump(store, open(cache, "w"), indent=1)
    return store[key]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--speeds", type=float, nargs="+", default=[10.0, 14.0, 18.0, 22.0])
    p.add_argument("--length", type=float, default=10 / 2**0.5, help="plate separation in mean free paths")
    p.add_argument("--particles", type=int, default=10_000)
    p.add_argument("--steps", type=int, default=5000)
    p.add_argument("--alpha", type=float, default=0.5, help="simulated alpha = alpha12")
    p.add_argument("--mass-ratio", type=float, default=2.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="fit_restitution_out")
    args = p.parse_args()
    os.makedirs(args.out, exist_ok=True)

    t0 = time.time()
    rows = run_dsmc(args)
    t_dsmc = time.time() - t0
    col = lambda k: np.array([r[k] for r in rows])
    a, g, ge, c, ce = col("a"), col("gamma"), col("gamma_err"), col("chi"), col("chi_err")
    data = FitData(a=a, gamma=g, gamma_err=ge, chi=c, chi_err=ce, mass_ratio=args.mass_ratio)

    t1 = time.time()
    both = fit_restitution(data, params=("alpha", "alpha12"))
    gas_only = fit_restitution(FitData(a=a, gamma=g, gamma_err=ge), params=("alpha",))
    t_fit = time.time() - t1
    dof = 2 * len(a) - 2
    print(f"\nDSMC truth: alpha = alpha12 = {args.alpha}, mass ratio {args.mass_ratio}")
    for name, res in (("gamma + chi -> (alpha, alpha12)", both), ("gamma only -> alpha", gas_only)):
        est = ", ".join(f"{k} = {res.params[k]:.4f} ± {res.stderr[k]:.4f}" for k in res.names)
        print(f"{name}: {est}; chi2 = {res.loss:.2f}, {res.iterations} iterations, converged = {res.converged}")
    print(f"(chi2/dof = {both.loss / max(dof, 1):.2f}; errors ignore the uncertainty of a; "
          f"DSMC {t_dsmc:.0f} s, fits {t_fit:.0f} s)")

    out = {"data": rows, "truth": {"alpha": args.alpha, "alpha12": args.alpha, "mass_ratio": args.mass_ratio},
           "fit_alpha_alpha12": {"params": both.params, "stderr": both.stderr, "chi2": both.loss,
                                 "covariance": np.asarray(both.covariance).tolist(),
                                 "iterations": both.iterations, "converged": both.converged},
           "fit_alpha_gamma_only": {"params": gas_only.params, "stderr": gas_only.stderr, "chi2": gas_only.loss,
                                    "iterations": gas_only.iterations, "converged": gas_only.converged},
           "settings": vars(args), "dsmc_seconds": t_dsmc, "fit_seconds": t_fit}
    json.dump(out, open(os.path.join(args.out, "fit_restitution.json"), "w"), indent=1)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = np.linspace(max(0.9 * a.min(), 0.05), 1.1 * a.max(), 60)
    fitc = model_curves(both, grid, mass_ratio=args.mass_ratio)
    true = model_curves({"alpha": args.alpha}, grid, mass_ratio=args.mass_ratio)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for axi, (y, ye, k, lab) in zip(ax, ((g, ge, "gamma", r"$\gamma$"), (c, ce, "chi", r"$\chi = T_1/T_2$"))):
        axi.errorbar(a, y, yerr=ye, xerr=col("a_err"), fmt="o", label="DSMC")
        axi.plot(grid, fitc[k], "-", label=rf"fit $\alpha$={both.params['alpha']:.3f}, $\alpha_{{12}}$={both.params['alpha12']:.3f}")
        axi.plot(grid, true[k], "--", label=rf"theory at simulated $\alpha$={args.alpha}")
        axi.set_xlabel("reduced shear rate $a$")
        axi.set_ylabel(lab)
        axi.legend(fontsize=8)
    fig.suptitle(f"Couette DSMC (gk, mu = {args.mass_ratio}) vs fitted theory")
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "fit_restitution.png"), dpi=120)
    print(f"wrote {args.out}/fit_restitution.png, {args.out}/fit_restitution.json")


if __name__ == "__main__":
    main()
