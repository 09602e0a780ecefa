"""The velocity distribution of an elastic channel at rest: what the DSMC simulates and what its
histograms show (issue 25).

An elastic gas between diffuse walls at rest at T_w is in equilibrium: every species' velocity is
exactly Maxwellian at T_w. Per operator (the BGK-type model's DSMC and hard spheres), per number of
particles per cell N_c = 25, 50, 100 (gas + tracers μ = 2 and 0.5, 20 cells, L = 4, Δt = 0.2,
sampled every 2nd step, the whole channel), the same run (same key: histograms never change the
trajectory) with the three reductions of jaxcouette.dsmc.histograms:

* ``fixed`` (u = 0, T = T_w): the simulated distribution itself, read with the exact frame;
* ``run`` (the run-averaged cell moments: the default);
* ``cell`` (the cell's instantaneous moments, issue 20).

Printed and written: the measured temperature T/T_w of every species (the time-averaged cell
moments), the density over the unit Gaussian in |c| ∈ [3.2, 3.6) and [3.6, 4.0) (c_x, c_y, c_z and
both signs pooled) and χ²/dof against the unit Gaussian over |c| <= 4.

    nice -n 10 python benchmarks/dsmc_equilibrium_tails.py [--steps 12000] [--out benchmarks/results]
"""
import argparse
import json
import math
import os
import time
import warnings

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

from jaxcouette import dsmc  # noqa: E402
from jaxcouette.metadata import jsonable, machine_line, run_metadata  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
SPECIES = ("gas", "impurity0", "impurity1")
MASS = {"gas": 1.0, "impurity0": 2.0, "impurity1": 0.5}
BANDS = ((3.2, 3.6), (3.6, 4.0))


def gauss_mass(lo, hi):
    return 0.5 * (math.erfc(lo / math.sqrt(2)) - math.erfc(hi / math.sqrt(2)))


def run(collisions, nc, reduction, steps, key):
    scene, params = dsmc.couette(alpha=1.0, wall_speed=0.0, length=4.0, particles=nc * 20, cells=20,
                                 mass_ratio=(2.0, 0.5), dt=0.2, sample_every=2, collisions=collisions,
                                 velocity_histograms=dict(bins=30, bins_2d=8, window=1.0, reduction=reduction))
    t = time.time()
    r = dsmc.simulate(scene, params, key=key, steps=steps, transient=100, blocks=64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", dsmc.ShortRunWarning)
        m = dsmc.measure(r)
    out = dict(collisions=collisions, nc=nc, reduction=reduction, seconds=time.time() - t)
    for sp in SPECIES:
        prof = dsmc.profiles(r, sp)
        out[f"{sp}.T"] = float(np.sum(prof["n"] * prof["T"]) / np.sum(prof["n"]))
        h = m.velocity_histograms[sp]
        chi2, dof = 0.0, 0
        for lo, hi in BANDS:
            num, var = 0.0, 0.0
            for k in "xyz":
                e, d, err = h[k]
                c = 0.5 * (e[1:] + e[:-1])
                sel = (np.abs(c) >= lo) & (np.abs(c) < hi)
                w = np.diff(e)[sel]
                num += np.sum(d[sel] * w)
                var += np.sum((err[sel] * w) ** 2)
            ref = 3 * 2 * gauss_mass(lo, hi)
            out[f"{sp}.ratio_{lo:g}_{hi:g}"] = num / ref
            out[f"{sp}.ratio_{lo:g}_{hi:g}_err"] = math.sqrt(var) / ref
        for k in "xyz":
            e, d, err = h[k]
            c = 0.5 * (e[1:] + e[:-1])
            ref = np.array([gauss_mass(a, b) for a, b in zip(e[:-1], e[1:])]) / np.diff(e)
            keep = (np.abs(c) <= 4) & (err > 0)
            chi2 += float(np.sum(((d - ref)[keep] / err[keep]) ** 2))
            dof += int(keep.sum())
        out[f"{sp}.chi2_dof"] = chi2 / dof
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=12_000)
    ap.add_argument("--key", type=int, default=11)
    ap.add_argument("--nc", type=int, nargs="+", default=[25, 50, 100])
    ap.add_argument("--collisions", nargs="+", default=["bgk", "hard_spheres"])
    ap.add_argument("--out", default=os.path.join(HERE, "results"))
    args = ap.parse_args()
    rows = []
    t0 = time.time()
    for coll in args.collisions:
        for nc in args.nc:
            for red in ("fixed", "run", "cell"):
                rows.append(run(coll, nc, red, args.steps, args.key))
                r = rows[-1]
                print(f"{coll} N_c={nc} {red}: " + ", ".join(
                    f"{sp}: T {r[sp + '.T']:.4f}, [3.6,4) {r[sp + '.ratio_3.6_4']:.3f}±{r[sp + '.ratio_3.6_4_err']:.3f}, "
                    f"chi2/dof {r[sp + '.chi2_dof']:.2f}" for sp in SPECIES), flush=True)
    os.makedirs(args.out, exist_ok=True)
    meta = run_metadata(steps=args.steps, key=args.key, nc=args.nc, collisions=args.collisions, cells=20, length=4.0,
                        dt=0.2, sample_every=2, machine=machine_line(), load=os.getloadavg(),
                        seconds=time.time() - t0)
    with open(os.path.join(args.out, "dsmc_equilibrium_tails.json"), "w") as f:
        json.dump(jsonable(dict(meta, rows=rows)), f, indent=1)
    print(f"\n{machine_line()}; load {os.getloadavg()[0]:.1f}; {time.time() - t0:.0f} s\n")
    print("| operator | N_c | reduction | species | T/T_w | density/Gaussian, 3.2 ≤ |c| < 3.6 | 3.6 ≤ |c| < 4 | χ²/dof (|c| ≤ 4) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        for sp in SPECIES:
            print(f"| {r['collisions']} | {r['nc']} | {r['reduction']} | {sp} | {r[sp + '.T']:.4f} | "
                  f"{r[sp + '.ratio_3.2_3.6']:.3f} ± {r[sp + '.ratio_3.2_3.6_err']:.3f} | "
                  f"{r[sp + '.ratio_3.6_4']:.3f} ± {r[sp + '.ratio_3.6_4_err']:.3f} | {r[sp + '.chi2_dof']:.2f} |")


if __name__ == "__main__":
    main()
