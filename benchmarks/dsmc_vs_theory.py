"""DSMC vs theory over a sweep of wall speeds (both branches): the seed paper's Figs. 1-2 with our
own data.

For each wall speed a Couette DSMC ("gk" by default, alpha = alpha12 = 0.5, mu = 2) is measured
(a, gamma, eta*, N, M, P_yy/p, kappa*, phi*, chi, eta1*, N1, M1 with jackknife errors) and compared
with jaxcouette.solve_gas / solve_impurity **at the measured a** (THEORY.md §9.3.6). Writes
dsmc_vs_theory.csv and dsmc_vs_theory.png (theory lines, DSMC symbols) under --out.

    python benchmarks/dsmc_vs_theory.py                      # reduced settings, a few minutes
    python benchmarks/dsmc_vs_theory.py --particles 40000 --steps 40000   # THEORY.md §9.5 quality
"""
import argparse
import csv
import math
import os
import platform
import time

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

from jaxcouette import dsmc  # noqa: E402

_WARNED = set()
GAS = ("gamma", "eta", "N", "M", "Pyy", "kappa", "phi")
IMP = ("chi", "eta1", "N1", "M1")


def theory_at(a, args):
    """Theory values at shear rate a (NaN where the theory API is missing or fails)."""
    out = {k: float("nan") for k in GAS + IMP}
    try:
        from jaxcouette import solve_gas
    except ImportError:
        return out
    try:
        g = solve_gas(float(a), alpha=args.alpha, model=args.model)
        for k in GAS:
            out[k] = float(np.asarray(getattr(g, k)))
    except Exception as e:  # noqa: BLE001
        print(f"  theory (gas) failed at a={a:.4f}: {e}")
        return out
    try:
        from jaxcouette import solve_impurity

        i = solve_impurity(float(a), alpha=args.alpha, alpha12=args.alpha, mass_ratio=args.mu,
                           size_ratio=1.0, model=args.model)
        for k in IMP:
            out[k] = float(np.asarray(getattr(i, k)))
    except Exception as e:  # noqa: BLE001
        msg = f"{type(e).__name__}: {e}"
        if msg not in _WARNED:
            _WARNED.add(msg)
            print(f"  theory (impurity) unavailable (first at a={a:.4f}): {msg}")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--speeds", type=float, nargs="+", default=[7.0, 9.0, 12.0, 16.0, 20.0, 25.0],
                    help="relative wall speeds U_w (simulation units, T_w = 1)")
    ap.add_argument("--length", type=float, default=10.0 / math.sqrt(2.0),
                    help="plate separation in wall mean free paths (default 10/sqrt2 = L_sim 10)")
    ap.add_argument("--particles", type=int, default=10_000)
    ap.add_argument("--steps", type=int, default=6000)
    ap.add_argument("--alpha", type=float, default=0.5)
    ap.add_argument("--mu", type=float, default=2.0)
    ap.add_argument("--model", default="gk")
    ap.add_argument("--out", default="out")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    print(f"machine: {platform.platform()} | {os.cpu_count()} CPUs | jax {jax.__version__}")
    print(f"settings: model={args.model} alpha=alpha12={args.alpha} mu={args.mu} length={args.length:.3f} mfp "
          f"particles={args.particles}/species steps={args.steps}")
    rows = []
    for U in args.speeds:
        t = time.perf_counter()
        r = dsmc.run_couette(alpha=args.alpha, wall_speed=U, length=args.length, particles=args.particles,
                             steps=args.steps, mass_ratio=args.mu, model=args.model, key=int(10 * U),
                             progress=False)
        th = theory_at(r["a"], args)
        row = {"U_w": U, "a": r["a"], "a_err": r["a_err"], "wall_s": time.perf_counter() - t}
        for k in GAS + IMP:
            row[k] = r[k]
            row[k + "_err"] = r[k + "_err"]
            row[k + "_theory"] = th[k]
        rows.append(row)
        print(f"U_w={U:5.1f}  a={r['a']:.4f}±{r['a_err']:.4f}  ({row['wall_s']:.0f} s)")
        for k in GAS + IMP:
            print(f"    {k:6s} DSMC {r[k]:9.4f} ± {r[k + '_err']:.4f}   theory {th[k]:9.4f}")
    with open(os.path.join(args.out, "dsmc_vs_theory.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    # summary table
    print("\n" + " | ".join(["U_w", "a"] + [f"{k} DSMC/theory" for k in ("gamma", "eta", "N", "chi")]))
    for r in rows:
        print(" | ".join([f"{r['U_w']:.1f}", f"{r['a']:.4f}"]
                         + [f"{r[k]:.4f}/{r[k + '_theory']:.4f}" for k in ("gamma", "eta", "N", "chi")]))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    amin, amax = min(r["a"] for r in rows), max(r["a"] for r in rows)
    grid = np.linspace(max(0.62, amin - 0.05), amax + 0.1, 40)
    th = [theory_at(a, args) for a in grid]
    keys = ("gamma", "eta", "N", "M", "chi", "eta1", "N1", "M1")
    fig, axs = plt.subplots(2, 4, figsize=(15, 7))
    for ax, k in zip(axs.ravel(), keys):
        ax.plot(grid, [t[k] for t in th], "-", color="C0", label="theory")
        ax.errorbar([r["a"] for r in rows], [r[k] for r in rows], xerr=[r["a_err"] for r in rows],
                    yerr=[r[k + "_err"] for r in rows], fmt="o", color="C3", label="DSMC")
        ax.set_xlabel("a")
        ax.set_title(k)
    axs[0, 0].legend()
    fig.suptitle(f"{args.model}, alpha=alpha12={args.alpha}, mu={args.mu}: DSMC vs theory")
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "dsmc_vs_theory.png"), dpi=110)
    print("wrote", os.path.join(args.out, "dsmc_vs_theory.png"))


if __name__ == "__main__":
    main()
