"""Which is wrong where the kinetic solver and the shipped DSMC differ (issue 26, validation (4)):
one state of the seed figures (default U_w = 40, L = 4, α = α12 = 0.5 "gk", tracers μ = 2, 0.5),

* the solver on two grids (the validation grid and one finer by ``--refine`` in every resolution,
  error estimates on both): its grid convergence there;
* the DSMC as an ensemble of independent members at two time steps (``--dt``, the same physical
  time: steps scaled by 1/Δt), each Δt's value the mean of its members with the error of the
  mean from their scatter (independent replicates, not one run's own error bar).

    python benchmarks/kinetic_dsmc_state.py [--wall-speed 40 --length 4] [--members 4] [--particles 10000]
"""
from __future__ import annotations

import argparse
import os
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import common  # noqa: E402

from jaxcouette import dsmc, kinetic  # noqa: E402
from jaxcouette.metadata import machine_line  # noqa: E402

KEYS = ("a", "gamma", "eta", "N", "chi", "eta1", "N1")
MUS = (2.0, 0.5)


def value(x, j):
    x = np.asarray(x)
    return float(x[j]) if x.ndim else float(x)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--wall-speed", type=float, default=40.0)
    ap.add_argument("--length", type=float, default=4.0)
    ap.add_argument("--members", type=int, default=4)
    ap.add_argument("--particles", type=int, default=10_000)
    ap.add_argument("--steps", type=int, default=6000, help="steps at the first dt (the others: scaled)")
    ap.add_argument("--dt", default="0.01,0.005")
    ap.add_argument("--cells", type=int, default=100)
    ap.add_argument("--vx", type=int, default=64)
    ap.add_argument("--vy", type=int, default=48)
    ap.add_argument("--refine", type=float, default=1.5)
    ap.add_argument("--no-dsmc", action="store_true")
    args = ap.parse_args()
    print(machine_line(), flush=True)
    state = dict(alpha=0.5, wall_speed=args.wall_speed, length=args.length, mass_ratio=list(MUS))
    rows = []
    for f in (1.0, args.refine):
        d = kinetic.Discretisation(cells=int(round(args.cells * f)), vx=int(round(args.vx * f)),
                                   vy=2 * int(round(args.vy * f / 2)))
        t0 = time.perf_counter()
        r = kinetic.solve_couette(**state, discretisation=d, error_estimate=True)
        row = dict(source=f"solver {d.cells}x{d.vx}x{d.vy}", seconds=time.perf_counter() - t0, load=os.getloadavg()[0])
        for j, mu in enumerate(MUS):
            for k in KEYS:
                row[f"{k}_mu{mu:g}"] = value(getattr(r, k), j)
                row[f"{k}_mu{mu:g}_err"] = value(getattr(r, k + "_err"), j)
        rows.append(row)
        print(f"  {row['source']}: a = {row['a_mu2']:.5f} ± {row['a_mu2_err']:.1e}, eta = {row['eta_mu2']:.5f}, "
              f"chi(2) = {row['chi_mu2']:.5f}, {row['seconds']:.0f} s", flush=True)
    if not args.no_dsmc:
        for dt in (float(v) for v in args.dt.split(",")):
            steps = int(round(args.steps * float(args.dt.split(",")[0]) / dt))
            t0 = time.perf_counter()
            m = dsmc.run_couette(alpha=0.5, wall_speed=[args.wall_speed] * args.members, length=args.length,
                                 mass_ratio=list(MUS), particles=args.particles, steps=steps, dt=dt, key=11,
                                 progress=False)
            row = dict(source=f"DSMC dt = {dt:g}, {args.members} x {args.particles} particles, {steps} steps",
                       seconds=time.perf_counter() - t0, load=os.getloadavg()[0])
            for j, mu in enumerate(MUS):
                for k in KEYS:
                    v = np.asarray(getattr(m, k), float)
                    v = v[:, j] if v.ndim == 2 else v
                    row[f"{k}_mu{mu:g}"] = float(v.mean())
                    row[f"{k}_mu{mu:g}_err"] = float(v.std(ddof=1) / np.sqrt(v.size))
            rows.append(row)
            print(f"  {row['source']}: a = {row['a_mu2']:.5f} ± {row['a_mu2_err']:.5f}, "
                  f"eta = {row['eta_mu2']:.5f} ± {row['eta_mu2_err']:.5f}, chi(2) = {row['chi_mu2']:.5f} ± "
                  f"{row['chi_mu2_err']:.5f}, {row['seconds']:.0f} s (load {row['load']:.1f})", flush=True)
    cols = [("a", 2.0), ("gamma", 2.0), ("eta", 2.0), ("N", 2.0), ("chi", 2.0), ("chi", 0.5), ("eta1", 2.0)]
    print("\n| source | " + " | ".join(k if k not in ("chi", "eta1") else f"{k} (μ = {mu:g})" for k, mu in cols)
          + " | s (load) |")
    print("|---|" + "---|" * (len(cols) + 1))
    for r in rows:
        print(f"| {r['source']} | " + " | ".join(f"{r[f'{k}_mu{mu:g}']:.5f} ± {r[f'{k}_mu{mu:g}_err']:.1e}"
                                               for k, mu in cols) + f" | {r['seconds']:.0f} ({r['load']:.1f}) |")
    common.write_rows(rows, f"benchmarks/results/kinetic_dsmc_state_U{args.wall_speed:g}_L{args.length:g}.csv",
                      **vars(args))


if __name__ == "__main__":
    main()
