"""Compute the kinetic-solver lines of the seed figures (issue 26) and store them as the shipped
data set ``jaxcouette/data/kinetic_cache.json`` (what ``jaxcouette figures`` draws by default).

    python benchmarks/kinetic_figure_lines.py [--out PATH] [--cells 100 --vx 40 --vy 40]

Prints every point beside the theory at its measured a.
"""
from __future__ import annotations

import argparse

import jax

jax.config.update("jax_enable_x64", True)

from jaxcouette import figures, kinetic  # noqa: E402
from jaxcouette.metadata import machine_line  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(figures.KINETIC_CACHE_FILE))
    ap.add_argument("--cells", type=int, default=100)
    ap.add_argument("--vx", type=int, default=40)
    ap.add_argument("--vy", type=int, default=40)
    args = ap.parse_args()
    print(machine_line(), flush=True)
    disc = kinetic.Discretisation(cells=args.cells, vx=args.vx, vy=args.vy, members_per_call=4)
    lines, settings = figures.run_kinetic_lines(discretisation=disc, progress=True)
    figures.save_kinetic_lines(lines, settings, args.out)
    th = figures.theory_curves(points=60)
    import numpy as np

    for name, pts in lines.items():
        print(f"\n{name}: U_w, L, a, gamma (theory at a), chi mu=2 (theory), class")
        for p in pts:
            if p["mu"] != 2.0:
                continue
            a = p["a"]
            ok = th["a"][0] <= a <= th["a"][-1]
            g = np.interp(a, th["a"], th["gamma"]) if ok else float("nan")
            c = np.interp(a, th["a"], th["chi_mu2"]) if ok else float("nan")
            print(f"  {p['U_w']:5.1f} {p['L_sim']:5.1f}  a = {a:.4f}  gamma = {p['gamma']:+.5f} ({g:+.5f})  "
                  f"chi = {p['chi']:.4f} ({c:.4f})  class {p['couette_class']}")
    print(f"\nwrote {args.out} ({settings['seconds']:.0f} s)")


if __name__ == "__main__":
    main()
