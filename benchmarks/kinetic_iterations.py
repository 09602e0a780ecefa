"""Sweeps of the kinetic solver's steady iteration vs channel length, and the ensemble (vmap) program
vs one solve per wall speed (issue 26).

* Iterations: gas only, α = 0.5 "gk", the cell width fixed (Δy = 0.08, as 100 cells at length 8),
  B2's wall speed U_w = 20 (T_w = 1; the same velocity grid for every length), lengths 8…64
  (a falls with the width: 1.06 at 8, below a_th from ~12 on), Anderson windows 8 and 20;
  tolerance 1e-10; the count is every sweep of the solve (the pilot solves that design the grids,
  to 1e-5, and the final solve that starts from them: ``info["sweeps_total"]``). The slow modes of the sweep are hydrodynamic (shear and heat diffusion across
  the channel), so the count grows with the width.
* Ensemble: four wall speeds at length 8 in one ``vmap``-ed program vs four separate solves.

    python benchmarks/kinetic_iterations.py [--lengths 8,16,32,64] [--windows 8,20] [--vx 24 --vy 16]
"""
from __future__ import annotations

import argparse
import os
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)

import common  # noqa: E402

from jaxcouette import kinetic  # noqa: E402
from jaxcouette.metadata import machine_line  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--lengths", default="8,16,32,64")
    ap.add_argument("--windows", default="8,20")
    ap.add_argument("--vx", type=int, default=32)
    ap.add_argument("--vy", type=int, default=24)
    ap.add_argument("--no-ensemble", action="store_true")
    ap.add_argument("--out", default=str(pathlib.Path(__file__).resolve().parent / "results" / "kinetic_iterations.csv"))
    args = ap.parse_args()
    print(machine_line(), flush=True)
    rows = []
    for m in (int(v) for v in args.windows.split(",")):
        for L in (float(v) for v in args.lengths.split(",")):
            K = int(round(12.5 * L / 4)) * 4
            disc = kinetic.Discretisation(cells=K, vx=args.vx, vy=args.vy, anderson=m, max_iter=20000)
            t0 = time.perf_counter()
            r = kinetic.solve_couette(alpha=0.5, wall_speed=20.0, length=L, discretisation=disc, error_estimate=False)
            dt = time.perf_counter() - t0
            row = dict(window=m, length=L, mean_free_paths=L / 2 ** 0.5, cells=K, sweeps=int(r.info["sweeps_total"][0]),
                       final_sweeps=int(r.info["iterations"][0]), pilot_sweeps=r.info["pilot_iterations"],
                       residual=float(r.info["residual"][0]), a=float(r.a), gamma=float(r.gamma), seconds=dt,
                       load=os.getloadavg()[0])
            rows.append(row)
            common.write_rows(rows, args.out, vx=args.vx, vy=args.vy, partial=True)  # a long run keeps its rows
            print(f"  window {m:3d}, length {L:5.1f} ({L / 2 ** 0.5:5.1f} mfp), {K} cells: {row['sweeps']} sweeps "
                  f"(residual {row['residual']:.1e}), a = {row['a']:.4f}, {dt:.1f} s incl. compile (load {row['load']:.1f})",
                  flush=True)
    print("\n| Anderson window | length (mfp) | cells | sweeps (pilots + final) | a | s (incl. compile; load) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['window']} | {r['length']:g} ({r['mean_free_paths']:.1f}) | {r['cells']} | {r['sweeps']} | "
              f"{r['a']:.3f} | {r['seconds']:.0f} ({r['load']:.1f}) |")
    ens = None
    if not args.no_ensemble:
        disc = kinetic.Discretisation(cells=100, vx=40, vy=40)
        U = [12.0, 16.0, 20.0, 24.0]
        kw = dict(alpha=0.5, length=8.0, mass_ratio=2.0, discretisation=disc, error_estimate=False)
        kinetic.solve_couette(wall_speed=U, **kw)
        kinetic.solve_couette(wall_speed=U[0], **kw)  # compile both programs first
        t0 = time.perf_counter()
        kinetic.solve_couette(wall_speed=U, **kw)
        t_ens = time.perf_counter() - t0
        t0 = time.perf_counter()
        for u in U:
            kinetic.solve_couette(wall_speed=u, **kw)
        t_one = time.perf_counter() - t0
        ens = dict(wall_speeds=U, seconds_ensemble=t_ens, seconds_separate=t_one, load=os.getloadavg()[0])
        print(f"\nensemble of {len(U)} wall speeds (vmap): {t_ens:.1f} s; one solve each: {t_one:.1f} s "
              f"(ratio {t_one / t_ens:.2f}; load {ens['load']:.1f})")
    common.write_rows(rows, args.out, ensemble=ens, vx=args.vx, vy=args.vy)


if __name__ == "__main__":
    main()
