"""What the kinetic model costs a user: restitution coefficients fitted to hard-sphere DSMC data.

Reads the hard-sphere rows of ``jaxcouette compare`` (default: the shipped
``docs/hard_spheres/comparison.csv``: α = α12 = 0.5, ω = 1, μ = 2, five wall speeds, each run reduced
in both presets' units) and fits, for each preset, α from γ(a) alone and (α, α12) from γ(a) and χ(a)
(μ = 2 known), with the errors of a (errors-in-variables profile likelihood of jaxcouette.fit). Points
that have no theory value at the simulated α (below that preset's a_c) are dropped. The simulated
truth is α = α12 = 0.5; the distance of the estimates from it is the bias a researcher incurs by
reading hard-sphere (or real) data with the kinetic model.

    python examples/fit_hard_spheres.py [--csv docs/hard_spheres/comparison.csv] [--out out]
"""
import argparse
import csv
import json
import math
import os

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

from jaxcouette.fit import FitData, fit_restitution  # noqa: E402
from jaxcouette.metadata import jsonable, run_metadata  # noqa: E402

TRUTH = 0.5


def rows(path, reduction, mu=2.0):
    with open(path) as f:
        out = [r for r in csv.DictReader(f) if r["operator"] == "hard_spheres" and r["reduction"] == reduction
               and float(r["mu"]) == mu and math.isfinite(float(r["gamma_theory"]))]
    return {k: np.array([float(r[k]) for r in out]) for k in ("a", "a_err", "gamma", "gamma_err", "chi", "chi_err")}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--csv", default=os.path.join(os.path.dirname(__file__), "..", "docs", "hard_spheres",
                                                  "comparison.csv"))
    ap.add_argument("--out", default="out")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    results = {}
    for model in ("gk", "viscosity"):
        d = rows(args.csv, model)
        gas = FitData(a=d["a"], a_err=d["a_err"], gamma=d["gamma"], gamma_err=d["gamma_err"])
        both = FitData(a=d["a"], a_err=d["a_err"], gamma=d["gamma"], gamma_err=d["gamma_err"], chi=d["chi"],
                       chi_err=d["chi_err"], mass_ratio=2.0)
        for label, data, params in (("gamma -> alpha", gas, ("alpha",)),
                                    ("gamma + chi -> alpha, alpha12", both, ("alpha", "alpha12"))):
            r = fit_restitution(data, params=params, model=model, ambiguity="inflate")
            est = {k: (float(r.params[k]), float(r.stderr[k])) for k in r.names}
            results[f"{model}: {label}"] = dict(points=int(len(d["a"])), estimates=est, chi2=float(r.loss),
                                                dof=int(r.dof), p_value=float(r.p_value),
                                                converged=bool(r.converged))
            print(f"{model:9s} {label:30s} n={len(d['a'])}: " + ", ".join(
                f"{k} = {v:.3f} ± {e:.3f} (bias {v - TRUTH:+.3f})" for k, (v, e) in est.items())
                  + f"; chi2 = {r.loss:.1f} / {r.dof} dof (p = {r.p_value:.2g})", flush=True)
    with open(os.path.join(args.out, "fit_hard_spheres.json"), "w") as f:
        json.dump(jsonable(dict(run_metadata(csv=os.path.abspath(args.csv), truth=TRUTH), fits=results)), f, indent=1)


if __name__ == "__main__":
    main()
