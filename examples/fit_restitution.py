"""Fit the theory to DSMC data of a granular gas + impurity in Couette flow (jaxcouette.fit).

The honest test of the inverse problem: the data come from the DSMC simulator (jaxcouette.dsmc),
not from the theory. For each wall speed the DSMC run gives the bulk (a, γ, χ) with jackknife
errors *and* their covariances (a, γ and χ are measured from the same time blocks); the fit
treats the measured shear rate as uncertain (errors-in-variables profile likelihood). Fits:

1. γ only -> z = ζ/ν (model-free: the gas data determine z and nothing else);
2. γ only -> α through the preset ("gk": z = (1 − α)/2);
3. γ + χ -> (α, α12) with μ known;
4. for comparison, (3) with a treated as exact (today's common practice).

Each fit reports χ², degrees of freedom, p-value, normalised residuals (pulls) and
profile-likelihood intervals; the simulated truth is α = α12 = 0.5, μ = 2.

    python examples/fit_restitution.py                 # 6 wall speeds, 1e4 particles, 5000 steps
    python examples/fit_restitution.py --particles 40000 --steps 20000 --speeds 8 12 16 20 24
    python examples/fit_restitution.py --out out/fit --figure docs/fit_dsmc_residuals.png   # the README's figure

DSMC results are cached in OUT/dsmc_cache.json (keyed by the run settings), so reruns only fit.
Writes OUT/fit_restitution.json, OUT/fit_gamma_chi_residuals.png, OUT/fit_z_residuals.png.
"""
import argparse
import dataclasses
import json
import os
import time

import jax

jax.config.update("jax_enable_x64", True)


from jaxcouette import dsmc  # noqa: E402
from jaxcouette.fit import FitData, fit_restitution, plot_fit  # noqa: E402
from jaxcouette.metadata import jsonable, run_metadata  # noqa: E402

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


def summary(name, res, truth=None):
    est = ", ".join(f"{k} = {res.params[k]:.4f} ± {res.stderr[k]:.4f} [{res.intervals[k][0]:.4f}, "
                    f"{res.intervals[k][1]:.4f}]" for k in res.names)
    print(f"{name}: {est}\n    chi2 = {res.loss:.2f} for {res.dof} dof (p = {res.p_value:.3g}); "
          f"errors in a: {res.errors_in_a}; converged = {res.converged}")
    print("    pulls " + ", ".join(f"{o}: " + " ".join(f"{v:+.2f}" for v in res.pulls[:, j])
                                    for j, o in enumerate(res.observables)))
    return {"params": res.params, "stderr": res.stderr, "intervals": res.intervals, "chi2": res.loss,
            "dof": res.dof, "p_value": res.p_value, "pulls": res.pulls, "observables": res.observables,
            "shear_rates": res.shear_rates, "ambiguity": res.ambiguity, "notes": res.notes,
            "converged": res.converged, "truth": truth}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--speeds", type=float, nargs="+", default=[7.0, 10.0, 13.0, 16.0, 20.0, 24.0])
    p.add_argument("--length", type=float, default=10.0,
                   help="plate separation L in simulation units (L/√2 mean free paths; dsmc.run_couette)")
    p.add_argument("--particles", type=int, default=10_000)
    p.add_argument("--steps", type=int, default=5000)
    p.add_argument("--alpha", type=float, default=0.5, help="simulated alpha = alpha12")
    p.add_argument("--mass-ratio", type=float, default=2.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="fit_restitution_out")
    p.add_argument("--figure", default=None, metavar="PNG",
                   help="also write the gamma + chi residual plot here (the README's docs/fit_dsmc_residuals.png)")
    args = p.parse_args()
    os.makedirs(args.out, exist_ok=True)

    t0 = time.time()
    rows = run_dsmc(args)
    t_dsmc = time.time() - t0
    t1 = time.time()
    data = FitData.from_measurements(rows)  # a, a_err, gamma, chi, errors and block covariances
    gas = FitData.from_measurements(rows, observables=("gamma",))
    naive = dataclasses.replace(data, a_err=None, cov_a_gamma=None, cov_a_chi=None)
    fits = {
        "gamma -> z": (fit_restitution(gas, params=("z",)), {"z": 0.5 * (1 - args.alpha)}),
        "gamma -> alpha (gk)": (fit_restitution(gas, params=("alpha",)), {"alpha": args.alpha}),
        "gamma + chi -> alpha, alpha12": (fit_restitution(data, params=("alpha", "alpha12")),
                                          {"alpha": args.alpha, "alpha12": args.alpha}),
        "gamma + chi -> alpha, alpha12 (a taken as exact)": (
            fit_restitution(naive, params=("alpha", "alpha12")),
            {"alpha": args.alpha, "alpha12": args.alpha}),
    }
    t_fit = time.time() - t1
    print(f"\nDSMC truth: alpha = alpha12 = {args.alpha} (z = {0.5 * (1 - args.alpha):g} for gk), "
          f"mass ratio {args.mass_ratio}; {len(rows)} wall speeds")
    out = {"data": rows, "fits": {}}
    for name, (res, truth) in fits.items():
        out["fits"][name] = summary(name, res, truth)
    print(f"(DSMC {t_dsmc:.0f} s, fits {t_fit:.0f} s)")
    both = fits["gamma + chi -> alpha, alpha12"][0]
    zfit = fits["gamma -> z"][0]
    p1 = plot_fit(both, data, os.path.join(args.out, "fit_gamma_chi_residuals.png"),
                  title=f"DSMC (kinetic model, gk, α = α12 = {args.alpha}, μ = {args.mass_ratio:g})")
    p2 = plot_fit(zfit, gas, os.path.join(args.out, "fit_z_residuals.png"), title="DSMC gas data, z = ζ/ν fitted")
    if args.figure:
        import shutil

        shutil.copyfile(p1, args.figure)
        print(f"wrote {args.figure}")
    out.update(run_metadata(**vars(args)), dsmc_seconds=t_dsmc, fit_seconds=t_fit)
    json.dump(jsonable(out), open(os.path.join(args.out, "fit_restitution.json"), "w"), indent=1)
    print(f"wrote {args.out}/fit_restitution.json, {p1}, {p2}")


if __name__ == "__main__":
    main()
