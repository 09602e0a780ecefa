"""Accuracy vs time of the kinetic solver (issue 26) at run B2 (length 8, U_w = 20, α = α12 = 0.5
"gk", μ = 2), and the DSMC's time to the same statistical error.

Grid study: every resolution (cells, v_x, v_y nodes) refined together by a constant ratio; the
reference values are the Richardson extrapolation of the three finest grids (order fitted from
them); the error of each grid is its distance to the reference. Times: the second of two solves
(after compilation; pilot + final solve, no error estimate), on this machine, with its load.

DSMC: one run of B2 (``--dsmc-particles``, ``--dsmc-steps``; its correlation-aware error bars of γ
and χ) gives the time the DSMC needs for a statistical error ε, t(ε) = t_run (σ_run/ε)² — the
DSMC's Δt and cell biases are not included (they are its own discretisation error).

    python benchmarks/kinetic_accuracy.py [--quick] [--no-dsmc]

Writes benchmarks/results/kinetic_accuracy.csv (+ .json) and prints the table.
"""
from __future__ import annotations

import argparse
import os
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import common  # noqa: E402

from jaxcouette import kinetic  # noqa: E402
from jaxcouette.metadata import machine_line  # noqa: E402

STATE = dict(alpha=0.5, wall_speed=20.0, length=8.0, mass_ratio=2.0)
FIELDS = ("a", "gamma", "chi", "eta", "N", "M", "eta1", "N1", "M1")


def grids(quick):
    r = 2 ** 0.5
    base = (36, 28, 16)
    ks = range(4) if quick else range(6)
    # cells and v_y refined by √2 per row (they carry the error); v_x, whose error is far smaller
    # (the distributions are smooth in v_x), by 2^(1/4)
    return [dict(cells=4 * int(round(base[0] * r ** k / 4)), vx=int(round(base[1] * r ** (0.5 * k))),
                 vy=2 * int(round(base[2] * r ** k / 2))) for k in ks]


def solve(d):
    disc = kinetic.Discretisation(cluster=6.0, **d)
    kinetic.solve_couette(**STATE, discretisation=disc, error_estimate=False)  # compile
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    r = kinetic.solve_couette(**STATE, discretisation=disc, error_estimate=False)
    dt = time.perf_counter() - t0
    out = {k: float(getattr(r, k)) for k in FIELDS}
    out.update(d, seconds=dt, load=load0, sweeps=int(r.info["iterations"][0]),
               unknowns=2 * 2 * d["cells"] * d["vx"] * d["vy"])
    return out


def richardson(rows, key):
    """Extrapolated value and fitted order from the three finest rows (ratio √2 per row)."""
    f1, f2, f3 = (rows[i][key] for i in (-3, -2, -1))
    d1, d2 = f2 - f1, f3 - f2
    r = 2 ** 0.5
    if d1 == 0 or d2 == 0 or d2 / d1 <= 0:
        return f3, float("nan")
    p = np.log(abs(d1 / d2)) / np.log(r)
    p = float(np.clip(p, 0.5, 4.0))
    return f3 + d2 / (r ** p - 1), p


def dsmc_time(particles, steps):
    from jaxcouette import dsmc

    t0 = time.perf_counter()
    m = dsmc.run_couette(**STATE, particles=particles, steps=steps, key=3, progress=False)
    dt = time.perf_counter() - t0
    return dict(seconds=dt, gamma=float(m.gamma), gamma_err=float(m.gamma_err), chi=float(m.chi),
                chi_err=float(m.chi_err), particles=particles, steps=steps, load=os.getloadavg()[0])


def report_dsmc(dsmc_row, rows, args):
    g, ge, c, ce = dsmc_row["gamma"], dsmc_row["gamma_err"], dsmc_row["chi"], dsmc_row["chi_err"]
    print(f"\nDSMC B2, {args.dsmc_particles} particles/species, {args.dsmc_steps} steps: {dsmc_row['seconds']:.1f} s "
          f"(load {dsmc_row['load']:.1f}); gamma = {g:.5f} ± {ge:.5f} ({ge / g:.1e}), chi = {c:.4f} ± {ce:.4f} "
          f"({ce / c:.1e})")
    for eps in (1e-2, 3e-3, 1e-3):
        tg = dsmc_row["seconds"] * (ge / (eps * g)) ** 2
        tc = dsmc_row["seconds"] * (ce / (eps * c)) ** 2
        kin = [r for r in rows if r["gamma_relerr"] <= eps]
        kc = [r for r in rows if r["chi_relerr"] <= eps]
        print(f"  relative error {eps:g}: DSMC {tg:.3g} s (gamma), {tc:.3g} s (chi) (statistics only); solver "
              f"{min((r['seconds'] for r in kin), default=float('nan')):.3g} s (gamma), "
              f"{min((r['seconds'] for r in kc), default=float('nan')):.3g} s (chi)")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--no-dsmc", action="store_true")
    ap.add_argument("--dsmc-particles", type=int, default=10_000)
    ap.add_argument("--dsmc-steps", type=int, default=4000)
    ap.add_argument("--dsmc-only", action="store_true",
                    help="only the DSMC run, against the grid study stored in benchmarks/results/kinetic_accuracy.csv")
    args = ap.parse_args()
    print(machine_line(), flush=True)
    if args.dsmc_only:
        import csv
        import json

        with open("benchmarks/results/kinetic_accuracy.csv") as f:
            rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
        ref = json.load(open("benchmarks/results/kinetic_accuracy.json"))["settings"]["reference"]
        d = dsmc_time(args.dsmc_particles, args.dsmc_steps)
        report_dsmc(d, rows, args)
        common.write_rows([d], "benchmarks/results/kinetic_accuracy_dsmc.csv", reference=ref)
        return
    rows = []
    for d in grids(args.quick):
        r = solve(d)
        rows.append(r)
        print(f"  {d}: gamma = {r['gamma']:.8f}, chi = {r['chi']:.8f}, {r['sweeps']} sweeps, {r['seconds']:.2f} s "
              f"(load {r['load']:.1f})", flush=True)
    ref = {}
    for k in FIELDS:
        ref[k], p = richardson(rows, k)
        ref[k + "_order"] = p
    for r in rows:
        for k in FIELDS:
            r[k + "_relerr"] = abs(r[k] / ref[k] - 1)
    print(f"\nreference (Richardson of the three finest): gamma = {ref['gamma']:.8f} (order {ref['gamma_order']:.2f}), "
          f"chi = {ref['chi']:.8f} (order {ref['chi_order']:.2f}), a = {ref['a']:.8f}")
    print("\n| cells | v_x | v_y | sweeps | s (load) | γ | rel. err γ | χ | rel. err χ | rel. err a | rel. err η* |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['cells']} | {r['vx']} | {r['vy']} | {r['sweeps']} | {r['seconds']:.2f} ({r['load']:.1f}) | "
              f"{r['gamma']:.7f} | {r['gamma_relerr']:.1e} | {r['chi']:.6f} | {r['chi_relerr']:.1e} | "
              f"{r['a_relerr']:.1e} | {r['eta_relerr']:.1e} |")
    dsmc_row = None
    if not args.no_dsmc:
        dsmc_row = dsmc_time(args.dsmc_particles, args.dsmc_steps)
        report_dsmc(dsmc_row, rows, args)
    common.write_rows(rows, "benchmarks/results/kinetic_accuracy.csv", state=STATE, reference=ref, dsmc=dsmc_row,
                      quick=args.quick)


if __name__ == "__main__":
    main()
