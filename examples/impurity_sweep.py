"""Theory curves of the seed paper's Fig. 1(b) and Fig. 2: the granular impurity at α = 0.5, ω = 1.

Fig. 1(b): temperature ratio χ = T1/T2 vs a² for mass ratios μ = 2 and 0.5; Fig. 2(a): η1* and N1
vs a² (μ = 2); Fig. 2(b): M1 vs a² (μ = 2). Both branches, a_th and a_c marked. Writes
impurity_sweep.csv / .json / .png to --out. Usage: python examples/impurity_sweep.py --out out
(the same table: ``jaxcouette sweep impurity --alpha 0.5 --mass-ratio 2,0.5``).
"""
import argparse
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

from jaxcouette import figures, sweep  # noqa: E402


def main(argv=None):
    p = argparse.ArgumentParser(description="impurity theory curves (seed Figs. 1b, 2)")
    p.add_argument("--alpha", type=float, default=0.5)
    p.add_argument("--model", default="gk", choices=["gk", "viscosity"])
    p.add_argument("--points", type=int, default=240)
    p.add_argument("--a-max", type=float, default=1.75)
    p.add_argument("--out", default="out")
    args = p.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    mus = (2.0, 0.5)

    a, cp = sweep.shear_grid(alpha=args.alpha, model=args.model, a_max=args.a_max, points=args.points, cluster=True)
    t0 = time.perf_counter()
    table = sweep.gas_table(a, alpha=args.alpha, model=args.model)
    table.update(sweep.impurity_table(a, alpha=args.alpha, mass_ratio=mus, model=args.model))
    elapsed = time.perf_counter() - t0
    print(f"alpha = {args.alpha} ({args.model}), z = {float(cp.z):.6g}: a_th = {float(cp.a_th):.6f}, "
          f"a_c = {float(cp.a_c):.6f}; {len(mus) * a.size} impurity states in {elapsed:.1f} s (incl. compilation)")
    for mu in mus:
        print(f"at a_th: chi(mu={mu:g}) = {float(np.interp(float(cp.a_th), a, table[f'chi_mu{mu:g}'])):.8f}")
    csv, side = sweep.write_table(table, out / "impurity_sweep.csv", alpha=args.alpha, alpha12=args.alpha,
                                  size_ratio=1.0, mass_ratios=list(mus), model=args.model, points=int(a.size),
                                  z=float(cp.z), a_th=float(cp.a_th), a_c=float(cp.a_c), seconds=elapsed)
    try:
        png = figures.plot_impurity_sweep(table, cp, out / "impurity_sweep.png", mass_ratios=mus,
                                          title=rf"granular impurity, $\alpha=\alpha_{{12}}={args.alpha}$, "
                                                rf"$\omega=1$ ({args.model})")
    except ImportError:
        print("matplotlib not installed: skipping the plot (pip install 'jaxcouette[plot]')")
        png = None
    print(f"wrote {csv}, {side}" + (f", {png}" if png else ""))


if __name__ == "__main__":
    main()
