"""DSMC throughput and accuracy-vs-cost benchmark (jaxcouette.dsmc).

Prints particle-updates per second (particles × steps / wall time, compilation excluded) for the
gas-only and gas + impurity Couette scenes at 10^5 particles per species, and a small table of the
statistical error of the USF reduced shear rate and of η* versus particle number and run length.
Saves CSV files under --out (default out/).

    python benchmarks/dsmc_throughput.py [--particles 100000] [--steps 300] [--quick]
"""
import argparse
import csv
import os
import platform
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402

from jaxcouette import dsmc  # noqa: E402

ENGINE = sys.modules["jaxcouette.dsmc.simulate"]


def machine():
    return (f"{platform.platform()} | {platform.processor() or platform.machine()} | "
            f"{os.cpu_count()} CPUs | jax {jax.__version__} ({jax.default_backend()}) | float64")


def throughput(scene, steps):
    st = dsmc.init_state(scene, 0)
    b = ENGINE._initial_budgets(scene)
    for _ in range(2):  # adapt random tables and compile
        st, _, mx = ENGINE._chunk(scene, b, st, jnp.int32(100), False)
        b = ENGINE._adapt(b, mx, scene)
    res = {}
    for sample in (False, True):
        n = steps // scene.sample_every if sample else steps
        st, _, _ = ENGINE._chunk(scene, b, st, jnp.int32(max(1, n // 10)), sample)
        jax.block_until_ready(st)
        t = time.perf_counter()
        st, _, _ = ENGINE._chunk(scene, b, st, jnp.int32(n), sample)
        jax.block_until_ready(st)
        dt = time.perf_counter() - t
        nsteps = n * (scene.sample_every if sample else 1)
        npart = scene.gas.particles + (scene.impurity.particles if scene.impurity else 0)
        res["sampling" if sample else "plain"] = (npart * nsteps / dt, dt / nsteps)
    return res


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--particles", type=int, default=100_000)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--quick", action="store_true", help="skip the accuracy-vs-cost table")
    ap.add_argument("--out", default="out")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    print("machine:", machine())
    rows = []
    for label, mr in (("gas only", None), ("gas + impurity", 2.0)):
        sc = dsmc.couette_scene(alpha=0.5, wall_speed=20.0, length=8.0, particles=args.particles,
                                mass_ratio=mr)
        r = throughput(sc, args.steps)
        for mode, (ups, sps) in r.items():
            rows.append({"scene": label, "mode": mode, "particles_per_species": args.particles,
                         "updates_per_s": ups, "updates_per_s_per_core": ups / (os.cpu_count() or 1),
                         "ms_per_step": 1e3 * sps})
    print(f"\n{'scene':16s} {'steps':9s} {'particle-updates/s':>19s} {'per core':>10s} {'ms/step':>8s}")
    for r in rows:
        print(f"{r['scene']:16s} {r['mode']:9s} {r['updates_per_s']:19.3g} {r['updates_per_s_per_core']:10.3g}"
              f" {r['ms_per_step']:8.2f}")
    with open(os.path.join(args.out, "dsmc_throughput.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    if args.quick:
        return
    # accuracy vs cost: homogeneous USF (gk, alpha = 0.5): error bars of a and eta* (jackknife)
    acc = []
    for N, steps in ((5_000, 2000), (20_000, 2000), (20_000, 8000), (80_000, 2000)):
        t = time.perf_counter()
        r = dsmc.run_usf(alpha=0.5, particles=N, steps=steps, dt=0.02, key=1, progress=False)
        wall = time.perf_counter() - t
        acc.append({"particles": N, "steps": steps, "wall_s": wall, "a": r["a"], "a_err": r["a_err"],
                    "eta": r["eta"], "eta_err": r["eta_err"], "N": r["N"], "N_err": r["N_err"]})
    print(f"\nUSF accuracy vs cost (gk, alpha=0.5; theory a_th=0.76547, eta*=0.64, N=0.6):")
    print(f"{'particles':>9s} {'steps':>6s} {'wall s':>7s} {'a':>8s} {'±':>7s} {'eta*':>7s} {'±':>7s} {'N':>7s} {'±':>7s}")
    for r in acc:
        print(f"{r['particles']:9d} {r['steps']:6d} {r['wall_s']:7.1f} {r['a']:8.4f} {r['a_err']:7.4f} "
              f"{r['eta']:7.4f} {r['eta_err']:7.4f} {r['N']:7.4f} {r['N_err']:7.4f}")
    with open(os.path.join(args.out, "dsmc_accuracy_vs_cost.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(acc[0]))
        w.writeheader()
        w.writerows(acc)
    print("error ∝ (particles × sampled steps)^(-1/2); cost ∝ particles × steps (O(N) per step).")


if __name__ == "__main__":
    main()
