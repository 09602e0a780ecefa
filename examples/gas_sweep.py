"""Sweep of the gas solution: γ(a) and the reduced rheology for α = 0.5 (both branches).

Writes ``gas_sweep.csv`` (+ ``gas_sweep.json`` with the settings and versions) and ``gas_sweep.png``
to ``--out``. Usage: ``python examples/gas_sweep.py --out out``. The same table from the command
line: ``jaxcouette sweep gas --alpha 0.5 --out out/sweep.csv``.
"""
import argparse
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

from jaxcouette import figures, sweep  # noqa: E402


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--alpha", type=float, default=0.5)
    p.add_argument("--model", default="gk", choices=["gk", "viscosity"])
    p.add_argument("--points", type=int, default=400)
    p.add_argument("--a-max", type=float, default=2.0)
    p.add_argument("--out", default="out")
    args = p.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    a, cp = sweep.shear_grid(alpha=args.alpha, model=args.model, a_max=args.a_max, points=args.points, cluster=True)
    t0 = time.perf_counter()
    table = sweep.gas_table(a, alpha=args.alpha, model=args.model)
    elapsed = time.perf_counter() - t0
    print(f"alpha = {args.alpha} ({args.model}): z = {float(cp.z):.6g}, a_th = {float(cp.a_th):.9f}, "
          f"a_c = {float(cp.a_c):.9f}, gamma_c = {float(cp.gamma_c):.9g}")
    print(f"{a.size} shear rates solved in {elapsed:.2f} s (including compilation)")
    print(f"{'a':>8} {'gamma':>12} {'eta*':>10} {'N':>10} {'M':>10} {'kappa*':>10} {'phi*':>10}")
    for i in np.linspace(0, a.size - 1, 12).astype(int):
        print(f"{a[i]:8.4f} {table['gamma'][i]:12.6g} " + " ".join(f"{table[k][i]:10.6f}" for k in
                                                                   ("eta", "N", "M", "kappa", "phi")))
    csv, side = sweep.write_table(table, out / "gas_sweep.csv", alpha=args.alpha, model=args.model,
                                  points=int(a.size), a_max=args.a_max, z=float(cp.z), a_th=float(cp.a_th),
                                  a_c=float(cp.a_c), gamma_c=float(cp.gamma_c), seconds=elapsed)
    try:
        png = figures.plot_gas_sweep(table, cp, out / "gas_sweep.png",
                                     title=rf"$\alpha={args.alpha}$ ({args.model})")
    except ImportError:
        print("matplotlib not installed: skipping the plot (pip install 'jaxcouette[plot]')")
        png = None
    print(f"wrote {csv}, {side}" + (f", {png}" if png else ""))


if __name__ == "__main__":
    main()
